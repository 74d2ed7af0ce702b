"""Where the insertion's learned schedule pays in force: for each held-out seed, the peak
pressing contact force of the best fixed row (J_R + spiral search, FRI robot) and of a learned
schedule, when it happens, and the peg's speed along the hole's axis at its first contact.

    python scripts/insertion_diagnostic.py agents/pretrained/insertion/JR_fri_spiral_search.json [--seeds 10]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_gym  # noqa: F401  (registers the ids)
from dualarm_gym.agents import AnalyticAgent, load_constant
from dualarm_gym.experiments.insertion import agent_kwargs


def _episode(agent, kwargs: dict, seed: int) -> dict:
    env = gym.make("DualArmInsertion-v0", conditions="insertion", split="heldout", **kwargs)
    u = env.unwrapped
    obs, _ = env.reset(seed=seed)
    peg = u.model.body("peg").id
    peak, t_peak, v_contact, t_contact = 0.0, 0.0, None, None
    gains = []
    while True:
        action, _ = agent.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        gains.append(np.asarray(action, dtype=float))
        press = -info["contact_normal_force"]
        if press > peak:
            peak, t_peak = press, info["time"]
        if v_contact is None and info["in_contact"]:
            axis = u.data.site_xmat[u.model.site("hole_mouth").id].reshape(3, 3)[:, 1]
            v_contact = float(-u.data.cvel[peg][3:] @ axis)  # towards the hole [m/s]
            t_contact = info["time"]
        if terminated or truncated:
            break
    env.close()
    return {"peak": peak, "t_peak": t_peak, "t_contact": t_contact, "v_contact": v_contact,
            "success": bool(info["is_success"]), "time": info["time"],
            "action": np.mean(gains, axis=0)}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("schedule", type=Path)
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    learned, _, _ = load_constant(args.schedule)
    kwargs = agent_kwargs(args.schedule)
    fixed_kwargs = {k: v for k, v in kwargs.items() if k not in ("reward", "reward_force", "reward_weights")}
    print("seed | row | success, time (s) | first contact (s), peg speed there (mm/s) | peak (N) at (s)")
    rows = {"fixed": [], "learned": []}
    for seed in range(args.seeds):
        for name, agent, kw in (("fixed", AnalyticAgent(6), fixed_kwargs), ("learned", learned, kwargs)):
            r = _episode(agent, kw, seed)
            rows[name].append(r)
            v = "-" if r["v_contact"] is None else f"{1000 * r['v_contact']:.0f}"
            print(f"{seed} | {name} | {r['success']}, {r['time']:.2f} | {r['t_contact']}, {v} | "
                  f"{r['peak']:.1f} at {r['t_peak']:.2f}")  # fmt: skip
    for name, rs in rows.items():
        touched = [r for r in rs if r["t_contact"] is not None]
        at_contact = np.mean([abs(r["t_peak"] - r["t_contact"]) < 0.1 for r in touched])
        print(
            f"{name}: mean peak {np.mean([r['peak'] for r in rs]):.1f} N; the peak within 0.1 s of the "
            f"first contact in {100 * at_contact:.0f} % of the episodes; mean approach speed "
            f"{1000 * np.mean([r['v_contact'] for r in rs if r['v_contact'] is not None]):.0f} mm/s; "
            f"mean action {np.round(np.mean([r['action'] for r in rs], axis=0), 2).tolist()}"
        )


if __name__ == "__main__":
    main()
