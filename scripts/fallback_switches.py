"""Where every shipped fallback hands over (docs/fallback_probe.md): each row with a fallback in
agents/pretrained/heldout/, loaded as a user loads it, on both test splits' 30 seeds (the tables'
episodes: its own env kwargs on the split). Prints, per row and split, the episodes it handed to
the analytic controller in the probe, right at its end (before the policy's first action) and
later, with the seeds of the in-distribution ones.

    .venv/bin/python scripts/fallback_switches.py     (2 processes; about 5 minutes on 2 cores)
"""

import sys
from multiprocessing import Pool
from pathlib import Path

import gymnasium as gym

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym import agents
from dualarm_gym.agents.constant import load_constant
from dualarm_gym.evaluation.runner import agent_settings, run_episode
from dualarm_gym.experiments.heldout import INDIST_SEEDS, SEEDS

HELDOUT = Path("agents/pretrained/heldout")


def rows() -> list[Path]:
    folders = sorted(p for p in HELDOUT.glob("*_fallback") if (p / "fallback.json").is_file())
    return folders + sorted(HELDOUT.glob("*_fallback.json"))


def switches(job: tuple[Path, str]) -> tuple[str, str, list[int], list[int], list[int]]:
    path, split = job
    agent = load_constant(path)[0] if path.suffix == ".json" else agents.load(path)
    env_id, kwargs = agent_settings(path)
    kwargs.pop("action_mode", None)
    env = gym.make(env_id, **{**kwargs, "split": split})
    probe = int(agent.bounds.get("probe_steps", 0))
    inside, at_end, later = [], [], []
    for seed in INDIST_SEEDS if split == "indist" else SEEDS:
        run_episode(agent, env, seed)
        step = agent.fell_back
        if step is not None:
            (inside if step < probe else at_end if step == probe else later).append(seed)
    env.close()
    return path.name, split, inside, at_end, later


def main() -> int:
    jobs = [(p, split) for p in rows() for split in ("indist", "heldout")]
    with Pool(2) as pool:
        found = pool.map(switches, jobs)
    print("| row | split | in the probe | at its end | later | in distribution: seeds |")
    print("|---|---|---|---|---|---|")
    for name, split, inside, at_end, later in found:
        seeds = ", ".join(str(s) for s in inside + at_end + later) if split == "indist" else ""
        print(f"| {name} | {split} | {len(inside)} | {len(at_end)} | {len(later)} | {seeds or '-'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
