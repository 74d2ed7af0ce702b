"""Agents for the dualarm_gym envs: the analytic controller and residual-gain PPO policies.

``dualarm_gym.agents.load(path)`` loads a trained policy (a run folder, an agent folder or its ``model.zip``)
from its files as read once (``read_agent``; a damaged file raises ``DamagedAgent``), and
``check_env(agent, env)`` refuses an env of another robot than the policy's (``AgentMismatch``);
:mod:`dualarm_gym.agents.training` trains them and :mod:`dualarm_gym.evaluation` scores them beside the
analytic baselines; :mod:`dualarm_gym.agents.constant` holds the constant residuals (the best fixed
gains). stable-baselines3 (the ``[train]`` extra) is imported only where a policy is loaded or trained.
"""

from dualarm_gym.agents.agent_files import AgentMismatch, AgentSnapshot, DamagedAgent
from dualarm_gym.agents.constant import ConstantAgent, PerSeedConstant, load_constant
from dualarm_gym.agents.policies import (
    PRETRAINED_DIR,
    AnalyticAgent,
    ResidualPPOAgent,
    check_env,
    check_robot,
    load,
    read_agent,
    trained_robot,
)

__all__ = [
    "PRETRAINED_DIR",
    "AgentMismatch",
    "AgentSnapshot",
    "AnalyticAgent",
    "ConstantAgent",
    "DamagedAgent",
    "PerSeedConstant",
    "ResidualPPOAgent",
    "check_env",
    "check_robot",
    "load",
    "load_constant",
    "read_agent",
    "trained_robot",
]
