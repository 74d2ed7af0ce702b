"""Where every shipped fallback hands over (docs/fallback_probe.md): each of the tables' rows with
a fallback (agents/pretrained/heldout/), loaded and run as the tables run it, on both test
splits' 30 seeds. Prints, per row and split, the episodes it handed to
the analytic controller in the probe, right at its end (before the policy's first action) and
later, with the seeds of the in-distribution ones.

    .venv/bin/python scripts/fallback_switches.py     (2 processes; about 5 minutes on 2 cores)
"""

import sys
from multiprocessing import Pool
from pathlib import Path

from fallback_probe import table_rows

from dualarm_gym.evaluation.runner import load_agent, make_env, run_episode
from dualarm_gym.experiments.heldout import INDIST_SEEDS, SEEDS


def switches(job: tuple[str, str]) -> tuple[str, str, list[int], list[int], list[int]]:
    path, split = job
    (row,) = [c for c in table_rows(split) if c.agent_path == path]
    agent, env = load_agent(path), make_env(row)
    probe = int(agent.bounds.get("probe_steps", 0))
    inside, at_end, later = [], [], []
    for seed in INDIST_SEEDS if split == "indist" else SEEDS:
        run_episode(agent, env, seed)
        step = agent.fell_back
        if step is not None:
            (inside if step < probe else at_end if step == probe else later).append(seed)
    env.close()
    return Path(path).name, split, inside, at_end, later


def main() -> int:
    paths = [c.agent_path for c in table_rows("indist") if c.kind.endswith("_fallback") and c.agent_path]
    jobs = [(p, split) for p in paths for split in ("indist", "heldout")]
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
