"""Agents for the dualarm_gym envs: the analytic controller and residual-gain PPO policies.

``dualarm_gym.agents.load(path)`` loads a trained policy (a run folder, an agent folder or its ``model.zip``);
:mod:`dualarm_gym.agents.training` trains them and :mod:`dualarm_gym.evaluation` scores them beside the
analytic baselines; :mod:`dualarm_gym.agents.constant` holds the constant residuals (the best fixed
gains). stable-baselines3 (the ``[train]`` extra) is imported only where a policy is loaded or trained.
"""

from dualarm_gym.agents.constant import ConstantAgent, PerSeedConstant, load_constant
from dualarm_gym.agents.policies import PRETRAINED_DIR, AnalyticAgent, ResidualPPOAgent, load

__all__ = [
    "PRETRAINED_DIR",
    "AnalyticAgent",
    "ConstantAgent",
    "PerSeedConstant",
    "ResidualPPOAgent",
    "load",
    "load_constant",
]
