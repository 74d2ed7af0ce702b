"""The command lines: ``dualarm-eval`` (:mod:`~dualarm_gym.cli.evaluate`) and ``dualarm-info``
(:mod:`~dualarm_gym.cli.info`)."""
