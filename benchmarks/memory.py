"""Resident memory of one env over many steps, sampled at fixed intervals.

Run in a fresh interpreter (``python -m benchmarks.memory``, which :func:`measure` does) so that
nothing else the benchmark loaded (torch, other envs) sits in the baseline or grows meanwhile.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent


def sample(steps: int, every: int, control_hz: float, warmup: int = 1000, seed: int = 0) -> dict:
    """RSS [KiB] after ``warmup`` zero-action steps and then every ``every`` steps up to ``steps``."""
    import numpy as np

    from benchmarks.common import make_env, rss_kib

    env = make_env(control_hz)
    env.reset(seed=seed)
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    episodes = 1

    def run(n: int) -> None:
        nonlocal episodes
        for _ in range(n):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
                episodes += 1

    run(warmup)
    at, rss = [0], [rss_kib()]
    while at[-1] < steps:
        n = min(every, steps - at[-1])
        run(n)
        at.append(at[-1] + n)
        rss.append(rss_kib())
    env.close()
    return {
        "steps": steps,
        "every": every,
        "warmup_steps": warmup,
        "control_hz": control_hz,
        "episodes": episodes,
        "at_step": at,
        "rss_kib": rss,
        "growth_pct": 100.0 * (rss[-1] - rss[0]) / rss[0],
        "max_growth_pct": 100.0 * (max(rss) - rss[0]) / rss[0],
    }


def measure(steps: int, every: int, control_hz: float = 125, timeout_s: float = 900) -> dict:
    """:func:`sample` in a fresh interpreter of this Python."""
    cmd = [
        sys.executable,
        "-m",
        "benchmarks.memory",
        "--steps",
        str(steps),
        "--every",
        str(every),
        "--control-hz",
        str(control_hz),
    ]
    proc = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True, timeout=timeout_s)
    if proc.returncode != 0:
        raise RuntimeError(f"memory worker failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--every", type=int, default=10_000)
    parser.add_argument("--control-hz", type=float, default=125)
    args = parser.parse_args(argv)
    hz = int(args.control_hz) if float(args.control_hz).is_integer() else args.control_hz
    print(json.dumps(sample(args.steps, args.every, hz)))


if __name__ == "__main__":
    main()
