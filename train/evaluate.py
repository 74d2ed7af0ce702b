"""Alias of ``dualarm-eval --agent``: trained policies beside the analytic JR and JR_prime controllers.

    python -m train.evaluate agents/pretrained/table_JR agents/pretrained/table_JR_prime \
        --seeds 30 --seed-start 1000 --out results/agent_eval

is ``dualarm-eval --agent agents/pretrained/table_JR --agent agents/pretrained/table_JR_prime
--seeds 30 --seed-start 1000 --out results/agent_eval`` (see ``dualarm-eval --help``).
"""

from __future__ import annotations

import argparse
import sys

from dualarm_gym.cli import evaluate


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m train.evaluate", description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="+", help="run folders, agent folders or model .zip files")
    for option in ("--seeds", "--seed-start", "--episode-seconds", "--settle-seconds", "--out", "--workers"):
        p.add_argument(option, help=f"dualarm-eval's {option}")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    forwarded = [a for m in args.models for a in ("--agent", m)]
    for option in ("seeds", "seed_start", "episode_seconds", "settle_seconds", "out", "workers"):
        if getattr(args, option) is not None:
            forwarded += ["--" + option.replace("_", "-"), getattr(args, option)]
    return evaluate.main(forwarded)


if __name__ == "__main__":
    sys.exit(main())
