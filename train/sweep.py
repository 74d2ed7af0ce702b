"""Sweep training over seeds and hyperparameters as Ray Tune trials, each in its own run folder.

    dualarm-sweep DualArmTable-v0 --seeds 0 1 2 --grid learning_rate=3e-4,1e-3 --root runs/sweep

(``python -m dualarm_gym.train.sweep``; needs ``pip install "dualarm_gym[ray]"``.) Running the same
command again after an interruption or a kill resumes: finished trials are kept, the others go on
from their newest checkpoint. The same command with a larger ``--timesteps`` trains every trial on
from where it finished to the new budget (a smaller one leaves finished trials as they are).
Results: ``<root>/sweep.json`` and the run folders.
"""

from __future__ import annotations

import argparse
import sys

from dualarm_gym.errors import DualArmError


def _value(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def parse_grid(items: list[str] | None) -> dict[str, list]:
    """``["learning_rate=3e-4,1e-3", "n_epochs=5,10"]`` -> ``{name: [values]}``."""
    grid: dict[str, list] = {}
    for item in items or []:
        name, sep, values = item.partition("=")
        if not sep or not name or not values:
            raise DualArmError(f"--grid takes NAME=V1,V2,..., got {item!r}")
        grid[name.strip()] = [_value(v.strip()) for v in values.split(",")]
    return grid


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dualarm-sweep", description=__doc__.splitlines()[0])
    p.add_argument("env_id", help="DualArmTable-v0, DualArmCabinet-v0 or DualArmMobileTable-v0")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="training seeds (default 0)")
    p.add_argument(
        "--grid", action="append", metavar="NAME=V1,V2", help="a hyperparameter's values, repeatable"
    )
    p.add_argument(
        "--root", default="runs/sweep", help="folder of the trials' run folders (default runs/sweep)"
    )
    p.add_argument(
        "--timesteps",
        type=int,
        help="total env steps per trial (default: the file's n_timesteps); a rerun with a larger "
        "value trains the finished trials on to it",
    )
    p.add_argument("--hyperparams", help="YAML keyed by env id (default: the shipped hyperparams/ppo.yml)")
    p.add_argument("--n-envs", type=int, help="envs per trial (default: the file's n_envs)")
    p.add_argument("--vec-env", choices=("batch", "subproc", "dummy"), default="batch")
    p.add_argument(
        "--cpus-per-trial", type=int, default=2, help="CPUs per trial, its native threads (default 2)"
    )
    p.add_argument("--max-concurrent", type=int, help="trials at once (default: as the CPUs allow)")
    p.add_argument("--ray", metavar="ADDRESS", help="a Ray cluster to join (default: an embedded local Ray)")
    p.add_argument("--num-cpus", type=int, help="CPUs of the embedded local Ray (default: all)")
    return p


def main(argv: list[str] | None = None) -> int:
    from dualarm_gym.agents import sweep, training

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        trials = sweep.trials(
            args.env_id,
            args.root,
            args.seeds,
            parse_grid(args.grid),
            timesteps=args.timesteps,
            hyperparams=args.hyperparams or training.DEFAULT_HYPERPARAMS,
            n_envs=args.n_envs,
            vec_env=args.vec_env,
        )
        results = sweep.sweep(
            trials,
            args.root,
            cpus_per_trial=args.cpus_per_trial,
            max_concurrent=args.max_concurrent,
            ray_address=args.ray,
            num_cpus=args.num_cpus,
        )
    except DualArmError as e:
        parser.error(str(e))
    except ImportError as e:
        parser.error(f'dualarm-sweep needs Ray Tune: pip install "dualarm_gym[ray]" ({e})')
    for r in results:
        steps, sessions = r.get("num_timesteps", 0), r.get("sessions", 0)
        print(f"{r['trial']}: {r['status']}, {steps} steps, {sessions} session(s)")
    print(f"results in {args.root}/{sweep.SWEEP_FILE}")
    return 0 if all(r["status"] == "done" for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
