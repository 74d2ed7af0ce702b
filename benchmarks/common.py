"""Timing helpers, the machine description and resident-memory reads shared by the benchmarks."""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from importlib import metadata

ENV_ID = "DualArmTable-v0"
ENV_KWARGS = {"gains": "paper", "jacobian": "JR"}  # the configuration every number here is for
INSERTION_ID = "DualArmInsertion-v0"  # experiment III, timed by the overhead section too


def make_env(control_hz: float = 125, robot: str = "ideal", robot_model: str = "lwr", env_id: str = ENV_ID):
    """``gym.make`` of the benchmarked configuration (module level, so subprocess workers can
    unpickle it), with the ideal robot side or another (``robot``), on the LWR pair or another
    dual-arm (``robot_model``, docs/robots.md); ``env_id``: another task's env (the insertion's
    with its study's gains, :data:`dualarm_gym.experiments.insertion.GAINS`)."""
    import gymnasium as gym

    import dualarm_gym  # noqa: F401  (registers the env ids)

    extra = {} if robot_model == "lwr" else {"robot_model": robot_model}
    kwargs = dict(ENV_KWARGS)
    if env_id == INSERTION_ID:
        from dualarm_gym.experiments.insertion import GAINS

        kwargs["gains"] = GAINS
    return gym.make(env_id, control_hz=control_hz, robot=robot, **kwargs, **extra)


def time_per_call_us(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean wall time of one ``fn()`` [µs], after a warm-up."""
    for _ in range(max(calls // 10, 10)):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(samples)


def rss_kib() -> int:
    """Resident set size of this process [KiB], from ``/proc/self/status`` (peak RSS elsewhere)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak // 1024 if sys.platform == "darwin" else peak


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def idle_cores(window_s: float = 1.0) -> float | None:
    """How many cores' worth of CPU sat idle over ``window_s`` (from ``/proc/stat``): other load on
    the machine skews every number here, scaling over workers most."""

    def read():
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
        return fields[3] + fields[4], sum(fields)  # idle + iowait, total [jiffies]

    try:
        idle0, total0 = read()
        time.sleep(window_s)
        idle1, total1 = read()
    except (OSError, ValueError, IndexError):
        return None
    cores = os.cpu_count() or 1
    return cores * (idle1 - idle0) / max(total1 - total0, 1)


def machine_info() -> dict:
    """CPU model, core counts, load, and the versions of everything that sets the numbers."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "usable_cores": usable,
        "loadavg_at_start": load,
        "idle_cores_at_start": idle_cores(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "python_executable": sys.executable,
        **{
            name: _version(name)
            for name in ("mujoco", "numpy", "gymnasium", "stable-baselines3", "torch", "dualarm_gym")
        },
    }
