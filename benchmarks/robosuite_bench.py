"""robosuite's TwoArmLift (two Pandas, OSC_POSE arm controllers) env steps per second.

Runs inside the robosuite virtual environment that ``benchmarks.run`` creates; it imports only
robosuite, mujoco, numpy and the standard library (not dualarm_gym, not this package), and writes
its result as JSON to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time


def measure(steps: int, warmup: int, repeats: int, control_freq: float) -> dict:
    import mujoco
    import numpy as np
    import robosuite
    from robosuite.controllers import load_composite_controller_config

    config = load_composite_controller_config(controller="BASIC")
    env = robosuite.make(
        "TwoArmLift",
        robots=["Panda", "Panda"],
        controller_configs=config,
        has_renderer=False,
        has_offscreen_renderer=False,
        use_camera_obs=False,
        control_freq=control_freq,
        horizon=10**9,
        ignore_done=True,
    )
    env.reset()
    action = np.zeros(env.action_dim)
    for _ in range(warmup):
        env.step(action)
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(action)
        rates.append(steps / (time.perf_counter() - t0))
    timestep = float(env.sim.model.opt.timestep)
    result = {
        "env": "TwoArmLift",
        "robots": ["Panda", "Panda"],
        "arm_controllers": sorted(
            {
                part.get("type", "?")
                for name, part in config["body_parts"].items()
                if name in ("left", "right")
            }
        ),
        "control_freq": control_freq,
        "physics_timestep_s": timestep,
        "physics_steps_per_env_step": round(1.0 / (control_freq * timestep)),
        "steps": steps,
        "repeats": repeats,
        "steps_per_s": statistics.median(rates),
        "samples": rates,
        "robosuite": robosuite.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }
    env.close()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--control-freq", type=float, default=125)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    result = measure(args.steps, args.warmup, args.repeats, args.control_freq)
    with open(args.out, "w") as f:
        json.dump(result, f)


if __name__ == "__main__":
    main()
