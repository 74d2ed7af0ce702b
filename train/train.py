"""Train a residual-gain PPO policy, or resume one.

    dualarm-train DualArmTable-v0 --jacobian JR_prime --seed 0 --n-envs 2
    dualarm-train DualArmTable-v0 --hyperparams train/hyperparams/ppo_fast.yml   # 16 batched envs
    dualarm-train --resume runs/DualArmTable-v0_JR_prime_0_<stamp> --timesteps 800000

(``python -m dualarm_gym.train.train``, or ``python -m train.train`` from the checkout's root, is the
same command.)

Ctrl-C, SIGTERM or SIGHUP saves a checkpoint and exits with status 128 + signal number.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys

from dualarm_gym.console import say
from dualarm_gym.errors import DualArmError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dualarm-train", description=__doc__.splitlines()[0])
    p.add_argument("env_id", nargs="?", help="DualArmTable-v0 or DualArmCabinet-v0")
    p.add_argument("--jacobian", help="JR or JR_prime (default: the hyperparameter file's)")
    p.add_argument("--control-hz", type=float, help="control and policy rate [Hz]")
    p.add_argument("--gains", help="gain preset: paper, tuned, adaptive or indirect")
    p.add_argument("--episode-seconds", type=float, help="episode length [s]")
    p.add_argument(
        "--env-kwargs",
        help="JSON of further env kwargs over the hyperparameter file's, e.g. "
        '\'{"action_mode": "impedance"}\'',
    )
    p.add_argument("--seed", type=int, help="run seed (default 0)")
    p.add_argument("--timesteps", type=int, help="total env steps (with --resume: the new total)")
    p.add_argument("--n-envs", type=int, help="parallel envs (default: the hyperparameter file's n_envs)")
    p.add_argument(
        "--vec-env",
        choices=("batch", "subproc", "dummy"),
        help="batch: the batched native env, all envs in one call on native threads (default); "
        "subproc: SB3's SubprocVecEnv, a process per env; dummy: SB3's DummyVecEnv",
    )
    p.add_argument("--threads", type=int, help="native threads of the batched env (default: the cores)")
    p.add_argument("--hyperparams", help="YAML keyed by env id (default: the shipped hyperparams/ppo.yml)")
    p.add_argument("--run-dir", help="run folder (default runs/<env>_<jacobian>_<seed>_<timestamp>)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue this run from its newest checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    from dualarm_gym.agents import training

    parser = build_parser()
    args = parser.parse_args(argv)
    command = shlex.join(sys.orig_argv) if argv is None else shlex.join(["dualarm-train", *argv])
    try:
        if args.resume:
            fixed = {"env_id": args.env_id, "--jacobian": args.jacobian, "--control-hz": args.control_hz,
                     "--gains": args.gains, "--episode-seconds": args.episode_seconds, "--seed": args.seed,
                     "--hyperparams": args.hyperparams, "--run-dir": args.run_dir,
                     "--vec-env": args.vec_env, "--threads": args.threads,
                     "--env-kwargs": args.env_kwargs}  # fmt: skip
            given = [k for k, v in fixed.items() if v is not None]
            if given:
                raise DualArmError(
                    f"--resume continues {args.resume!r} with its recorded settings; drop {given} "
                    "(only --timesteps and --n-envs may change)"
                )
            result = training.resume(
                args.resume,
                args.timesteps,
                n_envs=args.n_envs,
                progress=not args.no_progress,
                command=command,
            )
        else:
            if args.env_id is None:
                raise DualArmError(
                    "give an env id (DualArmTable-v0 or DualArmCabinet-v0) or --resume RUN_DIR"
                )
            try:
                extra = json.loads(args.env_kwargs) if args.env_kwargs else {}
            except json.JSONDecodeError as e:
                raise DualArmError(f"--env-kwargs must be a JSON object: {e}") from None
            if not isinstance(extra, dict):
                raise DualArmError(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
            for flag, key in (("--jacobian", "jacobian"), ("--control-hz", "control_hz"),
                              ("--gains", "gains"), ("--episode-seconds", "episode_seconds")):  # fmt: skip
                given = getattr(args, key)
                if given is not None and key in extra and extra[key] != given:
                    raise DualArmError(
                        f"{flag} {given!r} and --env-kwargs' {key} {extra[key]!r} disagree; give it once"
                    )
            config = training.make_config(
                args.env_id,
                env_kwargs=extra,
                jacobian=args.jacobian,
                control_hz=args.control_hz,
                gains=args.gains,
                episode_seconds=args.episode_seconds,
                seed=0 if args.seed is None else args.seed,
                timesteps=args.timesteps,
                n_envs=args.n_envs,
                hyperparams=args.hyperparams or training.DEFAULT_HYPERPARAMS,
                vec_env=args.vec_env or "batch",
                n_threads=args.threads,
            )
            result = training.train(config, args.run_dir, progress=not args.no_progress, command=command)
    except DualArmError as e:
        parser.error(str(e))
    say(
        f"{result.num_timesteps} timesteps in {result.run_dir} "
        f"({result.seconds:.0f} s this session, {result.steps_per_second:.0f} env steps/s)"
    )
    if result.interrupted is not None:
        say(f"interrupted: checkpoint saved; continue with: dualarm-train --resume {result.run_dir}")
        return 128 + result.interrupted
    return 0


if __name__ == "__main__":
    sys.exit(main())
