"""Model selection over training seeds: which run's ``best/`` to ship, chosen on validation
episodes of the training conditions, the zero action among the candidates.

Every run trained with ``zero_init`` and ``fixed_eval_seeds`` (train/hyperparams/score.yml)
evaluates its policy on the same validation episodes (seed
:data:`dualarm_gym.agents.residual_setup.VALIDATION_SEED`, deterministic actions) at step 0,
where the policy is exactly the zero action (the analytic controller), and every
``eval_every`` steps after; its ``best/`` is the best of these, the zero action included. This
picks, over the runs of several training seeds, the ``best/`` with the highest validation
return (the score: minus the sum of squared contact-force errors) and copies it to ``--out``
with its run's ``config.json`` and a ``selection.json`` that reports every seed::

    python -m dualarm_gym.experiments.select runs/heldout_score/table_JR_s{0,1,2} \\
        --out agents/pretrained/heldout/table_JR_score

The policy search's records (:mod:`dualarm_gym.experiments.policy_search`, one file per
``--seed``) are chosen between the same way: each record's own choice (the zero action, its start
or a generation's mean) was made on the same validation episodes, seeds ``VALIDATION_SEED + i``,
and the record whose choice scored highest there is written to ``--out`` with a ``"selection"``
entry that reports every seed and each file's SHA-256::

    python -m dualarm_gym.experiments.select runs/search/cabinet_JR_s{0,1,2}.json \\
        --out agents/pretrained/heldout/cabinet_JR_search.json

A search whose gains have cliffs (the cabinet: ``docs/indist_room.md``) can score best on its 32
validation episodes and lose badly to the zero action on a few others. ``--paired-episodes N``
chooses the search seed on ``N`` fresh validation episodes of the training conditions instead
(seeds ``VALIDATION_SEED + V`` on, past the ``V`` that each search chose on), by the mean of the
worst ``--alpha`` share (default 0.1, EPOpt's) of each choice's paired improvement over the zero
action on them: the seed that loses least where it loses (Rajeswaran et al. 2017)::

    python -m dualarm_gym.experiments.select runs/search/cabinet_JR_prime_s{0,1,2}.json \\
        --paired-episodes 256 --out agents/pretrained/heldout/cabinet_JR_prime_search.json

No seed is picked on the test splits: the held-out and in-distribution tables score the shipped
policy on episodes that no run or selection saw.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_gym.agents.agent_files import META_FILE, MODEL_FILE, VECNORM_FILE
from dualarm_gym.agents.residual_setup import VALIDATION_SEED
from dualarm_gym.agents.run_folder import CONFIG_FILE
from dualarm_gym.console import say
from dualarm_gym.errors import DualArmError
from dualarm_gym.storage import atomic_write_json, json_text

SELECTION_FILE = "selection.json"
EVALUATIONS = Path("eval") / "evaluations.npz"


def run_record(run: Path) -> dict[str, Any]:
    """What a finished run says of its validation: every evaluation's step and mean return, the
    zero action's (step 0), and its ``best/``'s.

    Raises:
        DualArmError: the run is not finished, was not trained with ``zero_init`` and
            ``fixed_eval_seeds``, or its files are missing or damaged.
    """
    run = Path(run)
    try:
        config = json.loads((run / CONFIG_FILE).read_text())
        ppo = config["ppo"]
        evaluations = np.load(run / EVALUATIONS)
        steps, results = evaluations["timesteps"], evaluations["results"]
        best = json.loads((run / "best" / META_FILE).read_text())
    except (OSError, ValueError, KeyError) as e:
        raise DualArmError(f"{run}: not a finished run with evaluations and a best/ ({e!r})") from e
    if not (run / MODEL_FILE).is_file():
        raise DualArmError(f"{run}: the run has not finished (no {MODEL_FILE}); resume it first")
    if not (ppo.get("zero_init") and ppo.get("fixed_eval_seeds")):
        raise DualArmError(
            f"{run}: selection needs runs trained with zero_init and fixed_eval_seeds (their step-0 "
            "evaluation is the zero action, every evaluation on the same episodes)"
        )
    if len(steps) == 0 or int(steps[0]) != 0:
        raise DualArmError(f"{run}: its first evaluation is not at step 0 (the zero action)")
    means = results.mean(axis=1)
    hold = int(ppo.get("action_hold", 1))  # SB3's timesteps are decisions of that many env steps
    return {
        "run": str(run),
        "seed": int(config["seed"]),
        "env_id": config["env_id"],
        "env_kwargs": config["env_kwargs"],
        "n_eval_episodes": int(results.shape[1]),
        "eval_envs": int(ppo.get("eval_envs", 1)),
        "action_hold": hold,
        "evaluations": {int(s) * hold: float(m) for s, m in zip(steps, means, strict=True)},
        "zero_action": float(means[0]),
        "best": float(best["eval_mean_reward"]),
        "best_step": int(best["num_timesteps"]) * hold,
        "env_steps": int(max((s.get("to_timesteps", 0) for s in config.get("sessions", [])), default=0))
        * hold,
        "seconds": round(float(sum(s.get("seconds", 0.0) for s in config.get("sessions", []))), 1),
    }


def select(runs: Sequence[str | Path], out: str | Path) -> dict[str, Any]:
    """Copy the best ``best/`` of ``runs`` (one env, settings and validation episodes; training
    seeds differ) to ``out``; returns the selection's record (also ``out/selection.json``).

    Raises:
        DualArmError: fewer than 3 runs, runs of other settings, or runs not fit for selection.
    """
    if len(runs) < 3:
        raise DualArmError(f"select among at least 3 training seeds, got {len(runs)} run(s)")
    records = [run_record(Path(r)) for r in runs]
    first = records[0]
    for r in records[1:]:
        same = (r["env_id"], r["env_kwargs"], r["n_eval_episodes"], r["eval_envs"]) == (
            first["env_id"], first["env_kwargs"], first["n_eval_episodes"], first["eval_envs"]
        )  # fmt: skip
        if not same:
            raise DualArmError(
                f"{r['run']} was trained or validated otherwise than {first['run']} "
                f"({r['env_id']} {r['env_kwargs']} against {first['env_id']} {first['env_kwargs']}); "
                "select among seeds of one run's settings"
            )
    if len({r["seed"] for r in records}) != len(records):
        raise DualArmError(f"the runs repeat a training seed: {[r['seed'] for r in records]}")
    chosen = max(records, key=lambda r: r["best"])
    record = {
        "validation": {
            "seed": VALIDATION_SEED,
            "episodes": first["n_eval_episodes"],
            "split": "train",
            "envs": first["eval_envs"],
        },
        "selected_seed": chosen["seed"],
        "selected_run": chosen["run"],
        "selected_step": chosen["best_step"],
        "zero_action_won": chosen["best_step"] == 0,
        "runs": records,
    }
    out = Path(out)
    if out.exists() and not (out / SELECTION_FILE).is_file():
        raise DualArmError(
            f"--out {out} exists and is not an earlier selection (no {SELECTION_FILE}); give a new folder"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        source = Path(chosen["run"])
        for name in (MODEL_FILE, VECNORM_FILE, META_FILE):
            shutil.copy2(source / "best" / name, tmp / name)
        shutil.copy2(source / CONFIG_FILE, tmp / CONFIG_FILE)
        (tmp / SELECTION_FILE).write_text(json_text(record), encoding="utf-8")
        if out.exists():
            old = out.with_name(f".{out.name}.old")
            if old.exists():
                shutil.rmtree(old)
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old)
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return record


# a search record's settings that its seeds must share (everything but the seed and what it made)
_SEARCH_SETTINGS = ("budget_steps", "popsize", "episodes_per_generation", "sigma0", "cvar", "hold", "start")


def search_record(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """What a policy search's record says of its choice (its seed, the zero action's validation
    return, its chosen candidate's, and the settings its seeds must share), and the record itself,
    parsed from the same bytes as its SHA-256.

    Raises:
        DualArmError: the file is not a search's record, or has a fallback or a selection already.
    """
    path = Path(path)
    try:
        text = path.read_bytes()
        doc = json.loads(text)
        rec, validation = doc["search"], doc["search"]["validation"]
        returns, index = validation["returns"], int(rec["selected_index"])
        settings = {k: rec.get(k) for k in _SEARCH_SETTINGS}
        settings.update(
            env_id=doc["env_id"], env_kwargs=doc["env_kwargs"], validation_seed=validation["seed"]
        )
        settings["validation_episodes"] = validation["episodes"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise DualArmError(f"{path}: not a policy search's record ({e!r})") from e
    for key in ("fallback", "selection"):
        if key in doc:
            raise DualArmError(f"{path} has a {key} already: select among the searches' own records")
    summary = {
        "file": str(path),
        "sha256": hashlib.sha256(text).hexdigest(),
        "seed": int(rec["seed"]),
        "zero_action": float(returns[0]),
        "best": float(returns[index]),
        "selected": rec["selected"],
        "env_steps": int(rec["env_steps"]),
        "seconds": float(rec["seconds"]),
        "settings": settings,
    }
    return summary, doc


def paired_validation(docs: Sequence[dict[str, Any]], seeds: Sequence[int], alpha: float) -> dict[str, Any]:
    """Each search record's chosen schedule and the zero action on ``seeds`` (validation episodes
    of the records' env, one batched env): the zero action's returns and, per record, the mean,
    the worst and the CVaR at ``alpha`` of its paired improvement over them."""
    from dualarm_gym.experiments import policy_search

    if not 0.0 < alpha <= 1.0:
        raise DualArmError(f"--alpha is the share of worst episodes, in (0, 1], got {alpha!r}")
    first = docs[0]
    params = np.array([np.zeros_like(np.asarray(first["schedule"]["params"], dtype=float))]
                      + [np.asarray(d["schedule"]["params"], dtype=float) for d in docs])  # fmt: skip
    hold = int(first["schedule"].get("hold", 1))
    chunk = 16
    venv = policy_search.make_batch(first["env_id"], first["env_kwargs"], len(params) * chunk)
    try:
        returns = np.concatenate(
            [
                policy_search.batch_returns(venv, params, list(seeds[i : i + chunk]), hold)
                for i in range(0, len(seeds), chunk)
            ],
            axis=1,
        )
    finally:
        venv.close()
    gain = returns[1:] - returns[0]
    return {
        "zero_action_mean": float(returns[0].mean()),
        "runs": [
            {"mean": float(g.mean()), "worst": float(g.min()), "cvar": float(policy_search.cvar(g, alpha))}
            for g in gain
        ],
    }


def select_search(
    files: Sequence[str | Path], out: str | Path, paired_episodes: int = 0, alpha: float = 0.1
) -> dict[str, Any]:
    """Write the search record of ``files`` (one search's settings, other seeds) whose choice
    scored best on the validation episodes to ``out``, with a ``"selection"`` entry (also
    returned) reporting every seed.

    Args:
        files: the searches' own records, one per training seed (at least 3).
        out: the file to write (new, or an earlier selection).
        paired_episodes: 0: choose on each record's own validation return. ``N > 0``: run every
            record's choice and the zero action on ``N`` fresh validation episodes (seeds from
            ``VALIDATION_SEED`` + the records' validation episodes on) and choose the highest mean
            of the worst ``alpha`` share of its paired improvement over the zero action.
        alpha: that share, in (0, 1].

    Raises:
        DualArmError: fewer than 3 records, records of other settings or of one seed, ``out``
            a file that is not an earlier selection, ``paired_episodes`` < 0 or ``alpha`` outside (0, 1].
    """
    if paired_episodes < 0:
        raise DualArmError(f"--paired-episodes is a number of episodes >= 0 (0: off), got {paired_episodes}")
    if len(files) < 3:
        raise DualArmError(f"select among at least 3 training seeds, got {len(files)} record(s)")
    records, docs = map(list, zip(*(search_record(f) for f in files), strict=True))
    first = records[0]
    for r in records[1:]:
        if r["settings"] != first["settings"]:
            differ = sorted(k for k in first["settings"] if r["settings"][k] != first["settings"][k])
            raise DualArmError(
                f"{r['file']} was searched otherwise than {first['file']} (their {differ} differ); "
                "select among seeds of one search's settings"
            )
    if len({r["seed"] for r in records}) != len(records):
        raise DualArmError(f"the records repeat a training seed: {[r['seed'] for r in records]}")
    paired = None
    if paired_episodes:
        start = VALIDATION_SEED + first["settings"]["validation_episodes"]
        seeds = list(range(start, start + paired_episodes))
        paired = {"seed": start, "episodes": paired_episodes, "alpha": alpha, "split": "train",
                  **paired_validation(docs, seeds, alpha)}  # fmt: skip
        for r, p in zip(records, paired.pop("runs"), strict=True):
            r["paired"] = p
    key = (lambda r: r["paired"]["cvar"]) if paired else (lambda r: r["best"])
    win = max(range(len(records)), key=lambda i: key(records[i]))
    winner = records[win]
    out = Path(out)
    if out.exists():
        try:
            earlier = "selection" in json.loads(out.read_text())
        except (OSError, ValueError, TypeError):
            earlier = False
        if not earlier:
            raise DualArmError(f"--out {out} exists and is not an earlier selection; give a new file")
    settings = first["settings"]
    record = {
        "validation": {
            "seed": settings["validation_seed"],
            "episodes": settings["validation_episodes"],
            "split": "train",
        },
        "selected_seed": winner["seed"],
        "selected_file": winner["file"],
        "zero_action_won": winner["selected"] == "zero action",
        "runs": [{k: v for k, v in r.items() if k != "settings"} for r in records],
    }
    if paired:
        record["paired_validation"] = paired
    atomic_write_json(out, {**docs[win], "selection": record})
    return record


def selection_lines(record: dict[str, Any]) -> list[str]:
    """Every seed's validation returns, the chosen one marked (for the console and the cards)."""
    v = record["validation"]
    lines = [
        f"validation: {v['episodes']} episodes of the training conditions (seed {v['seed']}), "
        "return = minus the sum of squared contact-force errors [N²] per episode",
        "| seed | zero action | best | at step | |",
        "|---|---|---|---|---|",
    ]
    for r in record["runs"]:
        mark = "selected" if r["seed"] == record["selected_seed"] else ""
        at = r["best_step"] if "best_step" in r else r["selected"]  # a PPO run's step, a search's candidate
        lines.append(f"| {r['seed']} | {r['zero_action']:.2f} | {r['best']:.2f} | {at} | {mark} |")
    p = record.get("paired_validation")
    if p:
        lines += [
            f"chosen on {p['episodes']} fresh validation episodes (seed {p['seed']}): each choice's "
            f"improvement over the zero action (mean return {p['zero_action_mean']:.2f}), paired",
            f"| seed | mean | worst | worst {p['alpha']:.0%} (CVaR) | |",
            "|---|---|---|---|---|",
        ]
        for r in record["runs"]:
            q, mark = r["paired"], "selected" if r["seed"] == record["selected_seed"] else ""
            row = f"{q['mean']:+.2f} | {q['worst']:+.2f} | {q['cvar']:+.2f}"
            lines.append(f"| {r['seed']} | {row} | {mark} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m dualarm_gym.experiments.select", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "runs", nargs="+", help="finished run folders or policy search records (.json), one per training seed"
    )
    parser.add_argument("--out", required=True, help="where the selected best/ (or record) is written")
    parser.add_argument(
        "--paired-episodes", type=int, default=0,
        help="searches: choose on this many fresh validation episodes, by the worst share of the "
        "paired improvement over the zero action (0: on each record's own validation)",
    )  # fmt: skip
    parser.add_argument(
        "--alpha", type=float, default=None,
        help="with --paired-episodes: that worst share, in (0, 1] (default 0.1)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    try:
        searches = [str(r).endswith(".json") for r in args.runs]
        if any(searches) and not all(searches):
            raise DualArmError("give run folders or search records (.json), not both")
        if not all(searches) and args.paired_episodes:
            raise DualArmError("--paired-episodes chooses between search records (.json), not run folders")
        if args.alpha is not None and not args.paired_episodes:
            raise DualArmError("--alpha is the worst share of the paired episodes: give --paired-episodes N")
        alpha = 0.1 if args.alpha is None else args.alpha
        record = (
            select_search(args.runs, args.out, args.paired_episodes, alpha)
            if all(searches)
            else select(args.runs, args.out)
        )
    except DualArmError as e:
        parser.error(str(e))
    for line in selection_lines(record):
        say(line)
    say(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
