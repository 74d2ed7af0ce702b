"""``dualarm-eval``: the command line of the evaluation and of the paper's experiments."""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from dualarm_gym.console import int_at_least
from dualarm_gym.controller import JACOBIANS
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation.metrics import SETTLE_SECONDS, check_duration, check_settle_seconds
from dualarm_gym.evaluation.report import format_table
from dualarm_gym.evaluation.store import MAX_SEED
from dualarm_gym.experiments import ablation, comparison, heldout, insertion
from dualarm_gym.experiments import agents as agent_comparison
from dualarm_gym.tasks import EXPERIMENTS, PAPER_TASKS

DESCRIPTION = """\
Score the analytic dual-arm controllers and trained policies, one episode per seed, into a
results folder; rerun the same command to resume an interrupted evaluation.

  dualarm-eval                   J_R vs J'_R: the analytic controllers per task, Jacobian, control
                                 rate and gain preset (results/eval)
  dualarm-eval --agent PATH ...  trained policies beside the analytic JR and JR_prime controllers
                                 at their own settings (results/agent_eval)
  dualarm-eval --ablation        the robot-side ablation of the paper's findings (results/ablation)
  dualarm-eval --heldout         the held-out comparison on the randomised FRI robot (results/heldout)
"""


def _settle_type(text: str) -> float:
    """An argparse ``type`` for ``--settle-seconds``: a finite float >= 0 (the episode's length,
    which it must be shorter than, is checked where it is known)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(
            f"must be finite, >= 0 and shorter than the episode [s], got {text!r}"
        )
    return value


def build_parser(prog: str = "dualarm-eval") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog,
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    mode = parser.add_argument_group("what to evaluate (default: the J_R/J'_R comparison)")
    mode.add_argument(
        "--agent",
        action="append",
        metavar="PATH",
        help="a trained policy (run folder, agent folder or model .zip), repeatable: score it beside "
        "the analytic JR and JR_prime controllers at its settings",
    )
    mode.add_argument(
        "--ablation",
        action="store_true",
        help="the robot-side ablation instead: paper gains, both experiments, J_R and J'_R, both "
        "projectors, from the ideal robot to robot='fri'",
    )
    mode.add_argument(
        "--insertion",
        action="store_true",
        help="experiment III instead, the bimanual peg-in-hole: J_R and J'_R alone and with the "
        "spiral search, on the ideal, the FRI and the tared FRI robot, in- and out-of-distribution "
        "block pose errors; success rate, time to insert, peak force (results/insertion; --agent "
        "adds learned rows, each paired with the best fixed row)",
    )
    mode.add_argument(
        "--heldout",
        action="store_true",
        help="the held-out comparison instead: the randomised FRI robot's held-out conditions; "
        "analytic presets, best constant residual, per-condition oracle, residual, VICES-style and "
        "delta-pose PPO; table and cabinet; 30 seeds from 1000 unless --seeds/--seed-start",
    )
    where = parser.add_argument_group("results")
    where.add_argument(
        "--out",
        type=Path,
        help="results folder: a new or empty one, or one of the same kind of evaluation to resume "
        "(default results/eval, results/agent_eval, results/ablation or results/heldout)",
    )
    episodes = parser.add_argument_group("episodes")
    episodes.add_argument(
        "--seeds", type=int_at_least(1), help="number of seeds (default 3; 20 with --agent)"
    )
    episodes.add_argument(
        "--seed-start", type=int_at_least(0), help="first seed (default 0; 1000 with --agent: held out)"
    )
    episodes.add_argument(
        "--episode-seconds",
        "--duration",
        dest="episode_seconds",
        type=float,
        help="episode length [s] (default 30; with --agent, the agents' own; not with --heldout)",
    )
    episodes.add_argument(
        "--settle-seconds",
        type=_settle_type,
        help=f"leading time left out of the metrics [s], >= 0 and shorter than the episode (default "
        f"{SETTLE_SECONDS:g}; samples from it on; with --agent, after it; not with --heldout)",
    )
    sweep = parser.add_argument_group("the J_R/J'_R comparison (not with --agent)")
    sweep.add_argument(
        "--tasks", nargs="+", help="default: table cabinet mobile_table (with --heldout: table cabinet)"
    )
    sweep.add_argument("--jacobians", nargs="+", help="default: JR JR_prime")
    sweep.add_argument("--rates", nargs="+", type=int, help="control rates [Hz], default 125 1000")
    sweep.add_argument("--gains", nargs="+", help="gain presets, default paper tuned")
    sweep.add_argument(
        "--robot",
        nargs="+",
        metavar="MODEL",
        help="dual-arm robots (lwr panda iiwa ur5e, docs/robots.md), default lwr; the other arms "
        "run the table and the cabinet",
    )
    sweep.add_argument("--video", action="store_true", help="also render one MP4 per case (headless)")
    running = parser.add_argument_group("running")
    running.add_argument(
        "--workers", type=int_at_least(1), default=None, help="worker processes (default: all cores)"
    )
    running.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run the episodes as Ray tasks (pip install 'dualarm_gym[ray]'): on an embedded local Ray "
        "with --workers CPUs, or on the cluster at ADDRESS ('auto', 'ray://host:10001'); the default is "
        "worker processes on this machine",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    agent_mode = bool(args.agent)
    n_seeds = args.seeds if args.seeds is not None else (30 if args.insertion else 20 if agent_mode else 3)
    # the insertion's learned rows are scored on the fixed rows' seeds (its splits' conditions are
    # drawn apart from training's: docs/insertion.md)
    start = 0 if args.insertion else 1000 if agent_mode else 0
    seed_start = args.seed_start if args.seed_start is not None else start
    settle = SETTLE_SECONDS if args.settle_seconds is None else args.settle_seconds
    try:
        # every conflict up front, before any episode runs or any folder is made
        comparison.check_distinct(
            {f"--{k}": getattr(args, k) for k in ("tasks", "jacobians", "rates", "gains", "robot")
             if getattr(args, k) is not None}
        )  # fmt: skip
        if args.heldout:
            n_seeds = args.seeds if args.seeds is not None else len(heldout.SEEDS)
            seed_start = args.seed_start if args.seed_start is not None else heldout.SEEDS[0]
        if seed_start + n_seeds - 1 > MAX_SEED:
            raise DualArmError(
                f"--seed-start {seed_start} with --seeds {n_seeds} gives seeds up to "
                f"{seed_start + n_seeds - 1}; seeds run from 0 to {MAX_SEED} (2**63 - 1, what an "
                "episode file records)"
            )
        seeds = tuple(range(seed_start, seed_start + n_seeds))
        if args.robot is not None and (args.heldout or args.ablation):
            raise DualArmError(
                "--robot applies to the J_R/J'_R comparison; --heldout and --ablation model the "
                "KUKA LWR under FRI (docs/fri.md) and run the LWR pair"
            )
        if args.heldout:
            if agent_mode or args.ablation or args.insertion:
                raise DualArmError(
                    "--heldout scores its own rows; give no --agent, --ablation or --insertion"
                )
            if args.settle_seconds is not None:
                raise DualArmError(
                    f"--heldout scores every row after the first {SETTLE_SECONDS:g} s, as its "
                    f"policies' cards do; give no --settle-seconds (got {args.settle_seconds:g})"
                )
            if args.episode_seconds is not None:
                raise DualArmError(
                    "--heldout runs the episode length its policies were trained on; give no "
                    f"--episode-seconds (got {args.episode_seconds:g})"
                )
            if not set(seeds) <= set(heldout.SEEDS):
                raise DualArmError(
                    f"--heldout scores the seeds its per-condition oracle was searched on, "
                    f"{heldout.SEEDS[0]}..{heldout.SEEDS[-1]}; --seed-start {seeds[0]} with --seeds "
                    f"{len(seeds)} gives {seeds[0]}..{seeds[-1]}"
                )
            # one table per split: the extrapolation split, then the in-distribution split on the
            # same number of seeds of its own (docs/heldout.md)
            out = args.out or Path("results/heldout")
            shift = heldout.INDIST_SEEDS[0] - heldout.SEEDS[0]
            for split, split_seeds, folder in (
                ("heldout", seeds, out),
                ("indist", tuple(s + shift for s in seeds), out.with_name(f"{out.name}_indist")),
            ):
                report = heldout.heldout(
                    folder,
                    seeds=split_seeds,
                    tasks=args.tasks or tuple(heldout.TASK_IDS),
                    workers=args.workers,
                    split=split,
                )
                print(heldout.format_report(report))
        elif args.insertion:
            if args.ablation or args.robot is not None or args.settle_seconds is not None:
                raise DualArmError(
                    "--insertion runs its own rows on the LWR pair; give no --ablation, --robot or "
                    "--settle-seconds"
                )
            out = args.out or Path("results/insertion")
            duration = check_duration(10.0 if args.episode_seconds is None else args.episode_seconds)
            agents = [(f"residual {Path(p).name}", p, insertion.agent_kwargs(p)) for p in (args.agent or ())]
            insertion.run(out, seeds, duration=duration, workers=args.workers, agents=agents)
            print(f"results in {out}/")
        elif args.ablation:
            if agent_mode:
                raise DualArmError("--ablation scores the analytic controllers; give no --agent")
            out = args.out or Path("results/ablation")
            duration = check_duration(30.0 if args.episode_seconds is None else args.episode_seconds)
            ablation.run(
                out,
                seeds,
                duration,
                args.workers,
                settle_seconds=check_settle_seconds(settle, duration),
            )
            print(f"results in {out}/")
        elif agent_mode:
            given = [
                f"--{k}"
                for k in ("tasks", "jacobians", "rates", "gains", "robot")
                if getattr(args, k) is not None
            ]
            if args.video:
                given.append("--video")
            if given:
                raise DualArmError(
                    f"{given} apply to the J_R/J'_R comparison; with --agent the analytic rows take "
                    "each agent's settings"
                )
            out = args.out or Path("results/agent_eval")
            report = agent_comparison.evaluate_agents(
                out,
                args.agent,
                seeds,
                args.episode_seconds,
                settle,
                args.workers,
                ray_address=args.ray,
            )
            for s in report["settings"]:
                print(f"{s['env_id']} {s['env_kwargs']}, seeds {seeds[0]}..{seeds[-1]}")
            print(format_table(report))
            print(f"results in {out}/")
        else:
            out = args.out or Path("results/eval")
            robot_models = tuple(args.robot or ("lwr",))
            only_lwr = robot_models == ("lwr",)
            comparison.evaluate(
                out,
                args.tasks or (PAPER_TASKS if only_lwr else EXPERIMENTS),
                args.jacobians or JACOBIANS,
                args.rates or (125, 1000),
                args.gains or ("paper", "tuned"),
                seeds,
                30.0 if args.episode_seconds is None else args.episode_seconds,
                args.workers,
                args.video,
                settle_seconds=settle,
                ray_address=args.ray,
                robot_models=robot_models,
            )
            print(f"results in {out}/")
    except DualArmError as err:
        parser.error(str(err))
    except KeyboardInterrupt:  # what was finished is kept (see worker_pool's note)
        return 128 + signal.SIGINT
    return 0


if __name__ == "__main__":
    sys.exit(main())
