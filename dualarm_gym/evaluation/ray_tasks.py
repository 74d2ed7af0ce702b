"""The episodes of an evaluation as Ray tasks (``dualarm-eval --ray``; the ``[ray]`` extra).

Every episode is the same function of its contender and seed on Ray as in a local worker process,
so the files agree (``tests/test_ray.py``).
"""

from __future__ import annotations

import os
from collections.abc import Callable

from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation.store import atomic_savez, episode_path


def run_on_ray(todo, address: str, workers: int | None, bar, episode_arrays: Callable[..., dict]) -> None:
    """The episodes ``todo`` (``(contender, seed, results folder, fingerprint)``) as Ray tasks of
    ``episode_arrays(contender, seed, fingerprint)`` (:func:`dualarm_gym.evaluation.runner.episode_arrays`),
    one CPU each; the driver writes their files, so a cluster's workers need no access to the
    results folder. ``address``: ``""`` starts an embedded local
    Ray (``workers`` CPUs, default all cores) unless one is running already; otherwise a cluster's
    address (``"auto"``, ``"ray://host:10001"``), whose workers must have dualarm_gym installed
    and reach the agents' files."""
    try:
        import ray
    except ImportError as e:
        raise DualArmError(f'--ray needs Ray: pip install "dualarm_gym[ray]" ({e})') from None
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers or os.cpu_count() or 1, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(episode_arrays)
        pending = {remote.remote(c, s, key): (c, s, out) for c, s, out, key in todo}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                c, s, out = pending.pop(ref)
                atomic_savez(episode_path(out, c.name, s), **ray.get(ref))
                bar.update()
    finally:
        if started:
            ray.shutdown()
