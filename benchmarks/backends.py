"""The numpy reference against the compiled step: one env step through ``gym.make``, resets included.

Both backends run ``DualArmTable-v0`` with the zero action, at 125 Hz and at 1 kHz, one after the
other in one process (so a shared machine's slow moments fall on both); each figure is the median
of ``repeats`` timed runs of ``n`` steps after 50 untimed ones. It prints the per-step costs and
their ratio; it checks no target (the numpy path is the oracle and the fallback, not the product).

    python -m benchmarks.backends [--steps N] [--repeats K]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import dualarm_gym  # noqa: F401  (registers the env ids)


def per_step_us(control_hz: int, backend: str, n: int, repeats: int = 3) -> float:
    """Median cost [µs] of one zero-action step of ``backend`` (episodes reset as they end)."""
    env = gym.make("DualArmTable-v0", control_hz=control_hz, backend=backend)
    try:
        action = np.zeros(env.action_space.shape, np.float32)
        env.reset(seed=0)
        for _ in range(50):
            env.step(action)
        runs = []
        for _ in range(repeats):
            env.reset(seed=0)
            start = time.perf_counter()
            for _ in range(n):
                _, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    env.reset()
            runs.append((time.perf_counter() - start) / n * 1e6)
    finally:
        env.close()
    return statistics.median(runs)


def measure(steps: int = 2000, repeats: int = 3) -> dict[str, dict[str, float]]:
    """``{hz: {"numpy_us", "compiled_us", "ratio"}}``; the compiled step runs 10x the steps."""
    out = {}
    for hz in (125, 1000):
        numpy_us = per_step_us(hz, "numpy", steps, repeats)
        compiled_us = per_step_us(hz, "native", 10 * steps, repeats)
        out[str(hz)] = {"numpy_us": numpy_us, "compiled_us": compiled_us, "ratio": numpy_us / compiled_us}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.backends", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--steps", type=int, default=2000, help="numpy steps per timed run (compiled: 10x)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per figure (the median is shown)")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        parser.error(f"--steps and --repeats must be >= 1, got {args.steps} and {args.repeats}")
    for hz, r in measure(args.steps, args.repeats).items():
        print(
            f"{hz:>4} Hz: numpy reference {r['numpy_us']:.0f} us, compiled step {r['compiled_us']:.0f} us "
            f"per step: {r['ratio']:.1f}x"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
