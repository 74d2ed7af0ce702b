"""Gymnasium environments of dualarm_gym (registered on ``import dualarm_gym``)."""

from dualarm_gym.envs.dual_arm_env import DualArmEnv

ENV_IDS = {
    "DualArmTable-v0": "table",
    "DualArmCabinet-v0": "cabinet",
    "DualArmMobileTable-v0": "mobile_table",
}


def register_envs() -> None:
    import gymnasium as gym

    for env_id, task in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                env_id, entry_point="dualarm_gym.envs.dual_arm_env:DualArmEnv", kwargs={"task": task}
            )


__all__ = ["DualArmEnv", "ENV_IDS", "register_envs"]
