"""Benchmarks of dualarm_gym that print measured ratios: ``python -m benchmarks.run [--quick]``.

The modules here use only dualarm_gym's public API (``gym.make``, ``env.unwrapped.model/data/step``
and the functions of :mod:`dualarm_gym.controller` and :mod:`dualarm_gym.kinematics` by name), so
they keep measuring while the controller and the env change. ``robosuite_bench`` runs in its own
virtual environment and imports neither dualarm_gym nor anything of this package.
"""
