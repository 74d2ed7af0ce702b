"""dualarm_gym: the modular relative Jacobian dual-arm controllers of Jamisola et al. in MuJoCo."""

from dualarm_gym.errors import DualArmError
from dualarm_gym.model import load_model

__version__ = "0.1.0"

from dualarm_gym.envs import register_envs  # noqa: E402
from dualarm_gym.tasks import SCENES, TASKS, Success, Task, register_task, register_trajectory  # noqa: E402

register_envs()

__all__ = [
    "SCENES",
    "TASKS",
    "DualArmError",
    "Success",
    "Task",
    "load_model",
    "register_envs",
    "register_task",
    "register_trajectory",
]
