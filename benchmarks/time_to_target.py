"""Time to target: residual PPO on the table task, trained on the batched env, scored held out.

    python -m benchmarks.time_to_target [--seeds 0 1 2] [--hyperparams FILE] [--timesteps N]
                                        [--eval-seeds 20] [--out results/time_to_target]

For each training seed: ``dualarm-train`` (the package's own :func:`dualarm_gym.agents.training.train`,
so run folders, checkpoints and evaluation callbacks included) with the fast hyperparameters
(``train/hyperparams/ppo_fast.yml`` by default), then one ``dualarm-eval --agent`` over all the
runs on held-out seeds (1000 on). A seed meets the target when its training took at most
:data:`WALL_TARGET_S` of wall time and its policy cuts the force RMSE of its analytic baseline
(same Jacobian, same settings) by at least 30 % without a larger mean |e_x| or |e_z|
(``report.json``'s ``target_met``). Prints one line per seed and writes ``time_to_target.json``.
It takes the training time of every seed plus about a minute of evaluation; it is not part of
``python -m benchmarks.run``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as ``python benchmarks/time_to_target.py``
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import batch, common  # noqa: E402

WALL_TARGET_S = 120.0
FAST_HYPERPARAMS = batch.FAST_HYPERPARAMS


def main(argv: list[str] | None = None) -> int:
    from dualarm_gym.agents import training
    from dualarm_gym.evaluation.report import format_table
    from dualarm_gym.experiments.agents import evaluate_agents

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env-id", default="DualArmTable-v0")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds")
    p.add_argument("--hyperparams", type=Path, default=FAST_HYPERPARAMS)
    p.add_argument("--timesteps", type=int, help="default: the hyperparameter file's n_timesteps")
    p.add_argument("--eval-seeds", type=int, default=20, help="held-out episodes, seeds 1000 on")
    p.add_argument("--out", type=Path, default=Path("results/time_to_target"))
    args = p.parse_args(argv)

    machine = common.machine_info()
    print(
        f"machine: {machine['cpu_model']}, {machine['cpu_count']} cores, load {machine['loadavg_at_start']}, "
        f"idle cores {machine['idle_cores_at_start']:.2f}",
        flush=True,
    )
    runs = []
    for seed in args.seeds:
        config = training.make_config(
            args.env_id, seed=seed, timesteps=args.timesteps, hyperparams=args.hyperparams
        )
        run_dir = args.out / f"seed{seed}_{time.strftime('%Y%m%d-%H%M%S')}"
        result = training.train(config, run_dir, progress=False, command=shlex_join(sys.argv))
        runs.append({"seed": seed, "run_dir": str(run_dir), "train_wall_s": result.seconds,
                     "timesteps": result.num_timesteps, "steps_per_s": result.steps_per_second})  # fmt: skip
        print(
            f"seed {seed}: {result.num_timesteps} steps in {result.seconds:.1f} s "
            f"({result.steps_per_second:.0f} steps/s) on {config.n_envs} {config.vec_env} envs",
            flush=True,
        )
    t0 = time.perf_counter()
    seeds = tuple(range(1000, 1000 + args.eval_seeds))
    report = evaluate_agents(args.out / "eval", [r["run_dir"] for r in runs], seeds, progress=False)
    eval_wall = time.perf_counter() - t0
    by_source = {c["agent"]: c for c in report["comparisons"]}
    labels = {a["source"]: a["label"] for a in report["agents"] if a["kind"] == "residual"}
    met_all = True
    for r in runs:
        c = by_source[labels[str(Path(r["run_dir"]).resolve())]]
        red = c["force_rmse_reduction"]
        r.update(
            force_rmse_reduction=red["estimate"],
            force_rmse_reduction_ci95=red["ci95"],
            position_error_worse_on=c["position_error_worse_on"],
            quality_met=c["target_met"],
            met=bool(c["target_met"] and r["train_wall_s"] <= WALL_TARGET_S),
        )
        met_all &= r["met"]
        lo, hi = red["ci95"]
        print(
            f"seed {r['seed']}: force RMSE {red['estimate']:.1%} [{lo:.1%}, {hi:.1%}] below the analytic "
            f"baseline, position error worse on {c['position_error_worse_on'] or 'none'}; trained in "
            f"{r['train_wall_s']:.0f} s; target (>= 30 %, <= {WALL_TARGET_S:.0f} s): "
            f"{'met' if r['met'] else 'NOT MET'}"
        )
    print(format_table(report))
    print(f"evaluation: {len(seeds)} held-out seeds in {eval_wall:.0f} s; all seeds met: {met_all}")
    doc = {"command": shlex_join(sys.argv), "machine": machine, "hyperparams": str(args.hyperparams),
           "wall_target_s": WALL_TARGET_S, "eval_seeds": list(seeds), "runs": runs,
           "all_met": met_all}  # fmt: skip
    (args.out / "time_to_target.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    return 0 if met_all else 1


def shlex_join(argv: list[str]) -> str:
    import shlex

    return shlex.join(getattr(sys, "orig_argv", argv))


if __name__ == "__main__":
    sys.exit(main())
