"""Agents for the dualarm_gym envs: the analytic controller and residual-gain PPO policies.

``agents.load(path)`` loads a trained policy (a run folder, an agent folder or its ``model.zip``);
:mod:`agents.training` trains them and :mod:`agents.evaluation` compares them with the analytic
baselines. stable-baselines3 (the ``[train]`` extra) is imported only where a policy is loaded or
trained.
"""

from agents.policies import AnalyticAgent, ResidualPPOAgent, load

__all__ = ["AnalyticAgent", "ResidualPPOAgent", "load"]
