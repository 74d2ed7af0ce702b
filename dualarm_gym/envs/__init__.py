"""Gymnasium environments of dualarm_gym (registered on ``import dualarm_gym``).

Each id has both entry points: ``gym.make(env_id)`` builds one :class:`DualArmEnv`;
``gym.make_vec(env_id, num_envs=N)`` builds the batched :class:`DualArmVectorEnv`, which steps
all N in one call on native threads (``vectorization_mode="sync"`` / ``"async"`` still give
Gymnasium's own vector envs over ``gym.make``).
"""

from dualarm_gym.envs.dual_arm_env import DualArmEnv
from dualarm_gym.envs.vector import DualArmVectorEnv
from dualarm_gym.tasks import env_ids, register_env_id

# The ids of the shipped tasks (Gymnasium id -> task name), from the task table.
ENV_IDS = env_ids()


def register_envs() -> None:
    """Register the id of every task in :data:`dualarm_gym.tasks.TASKS` that declares one."""
    for env_id, task in env_ids().items():
        register_env_id(env_id, task)


__all__ = ["DualArmEnv", "DualArmVectorEnv", "ENV_IDS", "register_envs"]
