"""Where the insertion's learned schedule pays in force, and where an episode fails: for each
held-out seed, the peak pressing contact force of the best fixed row (J_R + spiral search, FRI
robot) and of a learned schedule, when it happens, and the peg's speed along the hole's axis at
its first contact; and the peg's path across the mouth: how close its axis came to the hole's axis
(the end face's centre in the frame of site ``hole_mouth``), and for how long it was within the
capture range (the episode's clearance and half the chamfer: 0.95-1.55 mm), with the peg on the
mouth's plane; how deep its end face went below the mouth (a peg that went in and stopped short
of the bottom is stuck); and how far the peg drew back from the block after touching it (a force
loop that reads a press it does not make pulls the peg off).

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

HALF_CHAMFER = 0.75e-3  # [m]: the capture range is the episode's clearance and half the 1.5 mm chamfer
INSIDE = 3e-3  # [m]: an end face this far below the mouth's plane went into the hole
LEFT = 0.01  # [m]: a peg drawn back this far from the mouth after touching has left the block


def _episode(agent, kwargs: dict, seed: int) -> dict:
    env = gym.make("DualArmInsertion-v0", conditions="insertion", split="heldout", **kwargs)
    u = env.unwrapped
    obs, reset_info = env.reset(seed=seed)
    clearance = reset_info["conditions"]["clearance"]
    capture = clearance + HALF_CHAMFER
    peg = u.model.body("peg").id
    mouth, tip = u.model.site("hole_mouth").id, u.model.site("peg_tip").id
    peak, t_peak, v_contact, t_contact = 0.0, 0.0, None, None
    gains, lateral, within, retreat, depth = [], [], 0.0, 0.0, 0.0
    state, start = None, np.ones(1, dtype=bool)
    while True:
        action, state = agent.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        obs, _, terminated, truncated, info = env.step(action)
        gains.append(np.asarray(action, dtype=float))
        press = -info["contact_normal_force"]
        if press > peak:
            peak, t_peak = press, info["time"]
        if v_contact is None and info["in_contact"]:
            axis = u.data.site_xmat[u.model.site("hole_mouth").id].reshape(3, 3)[:, 1]
            v_contact = float(-u.data.cvel[peg][3:] @ axis)  # towards the hole [m/s]
            t_contact = info["time"]
        rel = u.data.site_xmat[mouth].reshape(3, 3).T @ (u.data.site_xpos[tip] - u.data.site_xpos[mouth])
        if t_contact is not None:  # how far the end face drew back from the mouth after touching
            retreat = max(retreat, float(rel[1]))
        depth = max(depth, float(-rel[1]))
        if rel[1] < 0.003:  # the end face at or below 3 mm above the mouth's plane
            d = float(np.hypot(rel[0], rel[2]))
            lateral.append(d)
            within += u.dt * (d < capture)
        if terminated or truncated:
            break
    env.close()
    return {"peak": peak, "t_peak": t_peak, "t_contact": t_contact, "v_contact": v_contact,
            "success": bool(info["is_success"]), "time": info["time"],
            "action": np.mean(gains, axis=0), "closest": min(lateral, default=np.inf),
            "within": within, "retreat": retreat, "depth": depth, "clearance": clearance,
            "capture": capture}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("schedule", type=Path)
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    learned, _, _ = load_constant(args.schedule)
    kwargs = agent_kwargs(args.schedule)
    fixed_kwargs = {k: v for k, v in kwargs.items() if k not in ("reward", "reward_force", "reward_weights")}
    print("seed | row | clearance (mm) | success, time (s) | first contact (s), peg speed there (mm/s) | "
          "peak (N) at (s) | closest to the axis (mm), time within the capture range (s) | deepest (mm) | "
          "drawn back (mm)")  # fmt: skip
    rows = {"fixed": [], "learned": []}
    for seed in range(args.seeds):
        for name, agent, kw in (("fixed", AnalyticAgent(6), fixed_kwargs), ("learned", learned, kwargs)):
            r = _episode(agent, kw, seed)
            rows[name].append(r)
            v = "-" if r["v_contact"] is None else f"{1000 * r['v_contact']:.0f}"
            print(f"{seed} | {name} | {1000 * r['clearance']:.2f} | {r['success']}, {r['time']:.2f} | "
                  f"{r['t_contact']}, {v} | {r['peak']:.1f} at {r['t_peak']:.2f} | "
                  f"{1000 * r['closest']:.2f}, {r['within']:.2f} | {1000 * r['depth']:.1f} | "
                  f"{1000 * r['retreat']:.0f}")  # fmt: skip
    for name, rs in rows.items():
        touched = [r for r in rs if r["t_contact"] is not None]
        at_contact = np.mean([abs(r["t_peak"] - r["t_contact"]) < 0.1 for r in touched])
        print(
            f"{name}: mean peak {np.mean([r['peak'] for r in rs]):.1f} N; the peak within 0.1 s of the "
            f"first contact in {100 * at_contact:.0f} % of the episodes; mean approach speed "
            f"{1000 * np.mean([r['v_contact'] for r in rs if r['v_contact'] is not None]):.0f} mm/s; "
            f"mean action {np.round(np.mean([r['action'] for r in rs], axis=0), 2).tolist()}"
        )
        failed = [r for r in rs if not r["success"]]
        left = [r for r in failed if r["retreat"] > LEFT]
        print(
            f"{name}: {len(left)} of the {len(failed)} failed episodes drew the peg back more than "
            f"{1000 * LEFT:.0f} mm from the block after touching it (up to "
            f"{1000 * max((r['retreat'] for r in left), default=0.0):.0f} mm): the force loop pulled it off"
        )
        failed = [r for r in failed if r["retreat"] <= LEFT]
        stuck = [r for r in failed if r["depth"] > INSIDE]
        print(
            f"{name}: of the {len(failed)} others, {len(stuck)} went in more than {1000 * INSIDE:.0f} mm and "
            f"stopped short of the bottom (clearances {[round(1000 * r['clearance'], 2) for r in stuck]} mm)"
        )
        failed = [r for r in failed if r["depth"] <= INSIDE]
        passed = [r for r in failed if r["closest"] < r["capture"]]
        far = [r["closest"] for r in failed if r["closest"] >= r["capture"]]
        print(
            f"{name}: of the {len(failed)} others, {len(passed)} passed within the capture range of the "
            f"hole's axis (for {np.mean([r['within'] for r in passed]) if passed else 0:.2f} s on average) "
            f"without going in; the others came no closer than "
            f"{1000 * min(far, default=np.nan):.1f} mm"
        )
        lost = [r for r in rs if not r["success"]]
        tight = sum(r["clearance"] < 0.0005 for r in rs)
        print(
            f"{name}: failed {sum(r['clearance'] < 0.0005 for r in lost)} of {tight} episodes of a clearance "
            f"below 0.5 mm, {sum(r['clearance'] >= 0.0005 for r in lost)} of {len(rs) - tight} above"
        )


if __name__ == "__main__":
    main()
