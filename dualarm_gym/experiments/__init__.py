"""The paper's experiments, definitions on top of the evaluation (:mod:`dualarm_gym.evaluation`),
which never imports them: the J_R/J'_R comparison (:mod:`~dualarm_gym.experiments.comparison`),
trained policies beside the analytic controllers (:mod:`~dualarm_gym.experiments.agents`), the
robot-side ablation (:mod:`~dualarm_gym.experiments.ablation`), the held-out comparison
(:mod:`~dualarm_gym.experiments.heldout`, its model cards :mod:`~dualarm_gym.experiments.cards`)
and the best constant residuals it needs (:mod:`~dualarm_gym.experiments.baselines`)."""
