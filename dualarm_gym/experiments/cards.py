"""The model cards of the held-out comparison's learned rows: a Hugging Face SB3-style
``README.md`` beside each policy, with its held-out numbers (``python -m
dualarm_gym.experiments.heldout --cards``), and how closely they reproduce on another CPU."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation.report import change_text, ci_text, jacobian_name
from dualarm_gym.evaluation.runner import Contender, run_contender
from dualarm_gym.storage import atomic_write_json, atomic_write_text

CARD_FILE = "README.md"
VIDEO_FILE = "replay.mp4"  # the first held-out seed, beside the card
METRICS_FILE = "heldout_metrics.json"  # the card's numbers, per seed (tests reproduce them)
# How closely a card's numbers reproduce on another CPU, from scripts/cross_cpu_drift.py (the
# measured values in docs/testing.md, "Recorded data on any CPU"): an episode that keeps contact
# reproduces per seed to CARD_RTOL (largest drift measured 4.6e-4); one out of contact for at least
# BOUNCING of its samples bounces off the surface, and each impact amplifies the last bits, so its
# numbers are chaotic (force RMSE moved by up to a factor 1.6 between the variations measured)
CARD_RTOL = 5e-3
BOUNCING = 0.1


def reproducibility_note(per_seed: dict[str, dict[str, float]]) -> str:
    """The card's sentence on how its numbers reproduce on another CPU."""
    bouncing = sum(e["out_of_contact"] >= BOUNCING for e in per_seed.values())
    return (
        f"Reproducibility: per seed, an episode that keeps contact reproduces to {CARD_RTOL:.1%} "
        f"on another CPU; one out of contact for {BOUNCING:.0%} of its samples or more bounces off "
        f"the surface and is chaotic, its numbers varying between CPUs ({bouncing} of the "
        f'{len(per_seed)} here; the means move accordingly: docs/testing.md, "Recorded data on any CPU").'
    )


# env kwargs a card's training command states where they differ from these (heldout.yml's)
_COMMAND_DEFAULTS = {
    "action_mode": "gains",
    "robot": "fri",
    "gains": "tuned",
    "reward_force": "reading",
    "reward_weights": {"force": 50.0, "motion": 1.0, "action": 0.01},
}


def card_text(
    case_key: str,
    row: str,
    case: dict[str, Any],
    report: dict[str, Any],
    folder: Path,
    video: str,
    labels: Mapping[str, str],
) -> str:
    """The model card of the learned row ``row`` of the held-out case ``case_key`` (``"<task>
    <jacobian>"``) of ``report`` (:func:`dualarm_gym.experiments.heldout.heldout`), whose policy is
    in ``folder``; ``labels``: each row's name in the tables."""
    task, jac = case_key.split()
    meta = json.loads((folder / "agent.json").read_text())
    config = json.loads((folder / "config.json").read_text()) if (folder / "config.json").is_file() else {}
    s = case["summaries"][row]
    budget = case["budgets"].get(row, {})
    env_id = meta["env_id"]
    mode = meta["env_kwargs"].get("action_mode", "gains")
    n = len(report["seeds"])
    kwargs = meta["env_kwargs"]
    # the env kwargs the training command gives over its hyperparameter file's
    extra = {k: kwargs[k] for k, default in _COMMAND_DEFAULTS.items() if kwargs.get(k, default) != default}
    hyper = Path(
        meta.get("hyperparams_file") or config.get("hyperparams_file", "train/hyperparams/heldout.yml")
    ).name
    rma = meta.get("algo") == "RMA"  # an RMA student: its teacher's training, then its own
    command = (
        f"dualarm-train {env_id} --hyperparams train/hyperparams/{hyper} --jacobian {jac}"
        + (f" --env-kwargs '{json.dumps(extra)}'" if extra else "")
        + f" --seed {meta.get('seed', 0)} --run-dir runs/{meta['teacher'] if rma else folder.name}"
    )
    if rma:
        command += (
            f"`, then `python -m dualarm_gym.agents.adaptation --teacher runs/{meta['teacher']} "
            f"--out runs/{folder.name} --seed {meta.get('student_seed', 0)}"
        )
    controller = f"`{kwargs.get('gains', 'tuned')}`" + (
        " controller, on the tared F/T sensor," if kwargs.get("robot") == "fri_tare" else " controller"
    )
    lines = [
        "---",
        "library_name: stable-baselines3",
        f"tags: [{env_id}, deep-reinforcement-learning, reinforcement-learning, stable-baselines3, "
        "residual-rl]",
        "model-index:",
        "- name: PPO",
        "  results:",
        "  - task: {type: reinforcement-learning, name: reinforcement-learning}",
        f"    dataset: {{name: {env_id} held-out conditions, type: {env_id}}}",
        "    metrics:",
        f"    - {{type: force_rmse_N, value: '{ci_text(s['force_rmse'])}', "
        f"name: force RMSE on {n} held-out seeds}}",
        "---",
        "",
        f"# {labels[row]} on {env_id}, {jacobian_name(jac)}",
        "",
        f"A PPO policy (stable-baselines3 {meta.get('stable_baselines3', '?')}) acting on top of the "
        f"analytic {controller} of dualarm_gym through the `{mode}` action "
        "space, trained on the randomised FRI robot's training conditions and scored on held-out conditions "
        "(the outer parts of every condition's range; docs/conditions.md)"
        + (f"; it sees its last {meta['frame_stack']} observations" if meta.get("frame_stack", 1) > 1 else "")
        + (
            f". It is an RMA student (Kumar et al. 2021): its teacher's policy, trained told the drawn "
            f"conditions through an encoding z, acting on an estimate of z from its last "
            f"{meta.get('history')} observations and actions ({meta.get('student_env_steps')} env steps "
            "of its own rollouts on the training conditions, `dualarm_gym.agents.adaptation`)"
            if rma
            else ""
        )
        + (
            "; its critic also saw the drawn conditions (an asymmetric actor-critic), its policy did not"
            if meta.get("privileged") == "critic"
            else ""
        )
        + (
            "; rewarded on MuJoCo's contact force, which it does not observe"
            if kwargs.get("reward_force") == "contact"
            else ""
        )
        + ".",
        "",
        "## Usage",
        "",
        "```python",
        "import gymnasium as gym",
        "from dualarm_gym import agents",
        "",
        f'agent = agents.load(agents.PRETRAINED_DIR / "heldout" / "{folder.name}")',
        'env = gym.make(agent.env_id, **{**agent.env_kwargs, "split": "heldout"})',
        "obs, info = env.reset(seed=1000)",
        "action, _ = agent.predict(obs, deterministic=True)",
        "```",
        "",
        "## Training",
        "",
        f"- env: `{env_id}`, kwargs `{json.dumps(meta['env_kwargs'], sort_keys=True)}`",
        f"- command: `{command}`",
        f"- budget: {meta['num_timesteps'] * meta.get('action_hold', 1)} env steps"
        + (
            f", {budget['wall_seconds']:.0f} s wall time on 2 CPU cores shared with other jobs"
            if "wall_seconds" in budget
            else ""
        )
        + f", seed {meta.get('seed', 0)}",
        f"- hyperparameters: `{hyper}` (in `dualarm_gym/train/hyperparams/`)",
        "",
    ]
    lines += evaluation_lines(row, case, report, labels, METRICS_FILE)
    if (folder / video).is_file():
        lines += [
            f"Replay video (held-out seed {report['seeds'][0]}): `{video}` beside this card, made by "
            "`python -m dualarm_gym.experiments.heldout --video`.",
            "",
        ]
    return "\n".join(lines)


def evaluation_lines(
    row: str, case: dict[str, Any], report: dict[str, Any], labels: Mapping[str, str], metrics_file: str
) -> list[str]:
    """A card's held-out section: the row beside the best fixed row, the tuned preset and the
    oracle; its change against the best fixed row, its share of the oracle's room, its share of
    the J'_R gap, and how its numbers reproduce."""
    best, n = case["best_fixed"], len(report["seeds"])
    cmp = case["against_best_fixed"].get(row, {})
    red = cmp.get("force_rmse_reduction")
    room, gap = case.get("oracle_room", {}).get(row), case.get("gap_closed", {}).get(row)
    lines = [
        f"## Held-out evaluation ({n} seeds {report['seeds'][0]}-{report['seeds'][-1]}, mean [95 % CI])",
        "",
        "| controller | force RMSE (N) | F/T reading RMSE (N) | out of contact | \\|e_x\\| (mm) | "
        "\\|e_z\\| (mm) |",
        "|---|---|---|---|---|---|",
    ]
    for r in dict.fromkeys([row, best, "tuned", case.get("oracle", "oracle")]):
        if r in case["summaries"]:
            t = case["summaries"][r]
            lines.append(
                f"| {labels[r]}{' (this policy)' if r == row else ''} | {ci_text(t['force_rmse'])} | "
                f"{ci_text(t['reading_rmse'])} | {t['out_of_contact']['mean']:.1%} | "
                f"{ci_text(t['err_x'], 1e3, 1)} | "
                f"{ci_text(t['err_z'], 1e3, 1)} |"
            )
    lines.append("")
    if red is not None:
        verdict = "met" if cmp.get("target_met") else "not met"
        lines.append(
            f"Force RMSE against the best fixed controller ({labels[best]}): "
            f"{change_text({'estimate': -red['estimate'], 'ci95': [-red['ci95'][1], -red['ci95'][0]]})}; "
            f"target (≥ 25 % lower, no more contact loss, no larger x/z error): {verdict}."
        )
    if room is not None:
        lines.append(f"Share of the oracle's room over the best fixed controller: {change_text(room)}.")
    if gap is not None:
        lines.append(f"Share of the tuned J'_R-to-J_R force-RMSE gap closed: {change_text(gap)}.")
    names = ("force_rmse", "out_of_contact")
    lines += [
        "",
        reproducibility_note({str(e["seed"]): {m: e[m] for m in names} for e in case["per_seed"][row]}),
        "",
        "Reproduce: `dualarm-eval --heldout` (results/heldout/table.md); the per-seed values are in "
        f"`{metrics_file}` beside this card.",
        "",
    ]
    return lines


_MODEL_TEXT = {
    "linear": "a ridge regression",
    "neighbours": "the candidate with the lowest mean cost on the nearest training conditions",
}


def distilled_card_text(case_key: str, row: str, case: dict[str, Any], report: dict[str, Any], path: Path,
                        labels: Mapping[str, str]) -> str:  # fmt: skip
    """The card of a distilled oracle (:mod:`dualarm_gym.experiments.distill`) in the agent file
    ``path``, beside it as ``<name>.md``."""
    task, jac = case_key.split()
    doc = json.loads(path.read_text())
    env_id, kwargs, ctx = doc["env_id"], doc["env_kwargs"], doc["contextual"]
    hz = float(kwargs.get("control_hz", 125))
    budget = case["budgets"].get(row, {})
    validation = doc.get("validation_force_rmse", {})
    lines = [
        f"# {labels[row]} on {env_id}, {jacobian_name(jac)}",
        "",
        "The per-condition oracle distilled (dualarm_gym.experiments.distill): the analytic "
        f"`{kwargs.get('gains', 'tuned')}` controller"
        + (" on the tared F/T sensor" if kwargs.get("robot") == "fri_tare" else "")
        + f" for a probe of {ctx['probe_steps']} steps ({ctx['probe_steps'] / hz:.2f} s), then one gains "
        f"residual held for the rest of the episode, chosen by {_MODEL_TEXT[ctx['model']['kind']]} "
        f"from {len(ctx['model']['features'])} features of what the robot senses in the probe (F/T "
        "reading, tracking errors, twist, joint speeds). Made from the best held actions searched "
        f"on {len(doc.get('training_seeds', []))} training conditions; it never sees a condition.",
        "",
        "## Usage",
        "",
        "```python",
        "import gymnasium as gym",
        "from dualarm_gym.agents import load_constant",
        "",
        f'agent, env_id, env_kwargs = load_constant("agents/pretrained/heldout/baselines/{path.name}")',
        'env = gym.make(env_id, **{**env_kwargs, "split": "heldout"})',
        "obs, info = env.reset(seed=1000)",
        "action, state = agent.predict(obs, episode_start=[True])  # then pass state back each step",
        "```",
        "",
        "## Training",
        "",
        f"- env: `{env_id}`, kwargs `{json.dumps(kwargs, sort_keys=True)}`",
        f"- command: `python -m dualarm_gym.experiments.distill {env_id} --env-kwargs '{json.dumps(kwargs)}' "
        f"--seeds 0-{len(doc.get('training_seeds', [0])) - 1} --validation-seeds "
        f"{min(doc.get('validation_seeds', [0]))}-{max(doc.get('validation_seeds', [0]))} --out {path.name}` "
        "(scripts/heldout_distilled.sh)",
        f"- budget: {doc['steps_used']} env steps"
        + (
            f", {budget['wall_seconds']:.0f} s wall time on 2 CPU cores shared with another job"
            if "wall_seconds" in budget
            else ""
        ),
        f"- model `{doc.get('selected', '?')}`, picked on the validation seeds (training conditions) "
        "by its mean force RMSE there: " + ", ".join(f"{k} {v:.3f} N" for k, v in validation.items()),
        "",
    ]
    return "\n".join(lines + evaluation_lines(row, case, report, labels, f"{path.stem}.{METRICS_FILE}"))


def write_cards(report: dict[str, Any], labels: Mapping[str, str], learned: set[str]) -> list[Path]:
    """A Hugging Face SB3-style ``README.md`` and the per-seed metrics beside each policy of the
    rows ``learned`` of a held-out ``report``; a distilled oracle's (a JSON file) beside its file."""
    if report.get("diagnostic") or report["env"]["split"] != "heldout":
        raise DualArmError(
            "model cards hold the held-out table's numbers, not a diagnostic's or the training split's"
        )
    written = []
    for key, case in report["cases"].items():
        for row, path in case["sources"].items():
            if path is None or row not in learned:
                continue
            names = ("force_rmse", "reading_rmse", "out_of_contact", "err_x", "err_z")
            per_seed = {str(e["seed"]): {m: e[m] for m in names} for e in case["per_seed"][row]}
            p = Path(path)
            if p.suffix == ".json":  # a distilled oracle: its card and metrics beside its file
                card, metrics = p.with_suffix(".md"), p.with_name(f"{p.stem}.{METRICS_FILE}")
                text = distilled_card_text(key, row, case, report, p, labels)
            else:
                card, metrics = p / CARD_FILE, p / METRICS_FILE
                text = card_text(key, row, case, report, p, VIDEO_FILE, labels)
            atomic_write_text(card, text)
            atomic_write_json(metrics, {"env": report["env"], "per_seed": per_seed})
            written.append(card)
    return written


def record_videos(report: dict[str, Any], learned: set[str]) -> list[Path]:
    """``replay.mp4`` beside each policy of the rows ``learned``: its first held-out seed (headless)."""
    out = []
    for case in report["cases"].values():
        for row, path in case["sources"].items():
            if path is None or row not in learned or path.endswith(".json"):
                continue
            meta = json.loads((Path(path) / "agent.json").read_text())
            kwargs = {**meta["env_kwargs"], "split": "heldout"}
            c = Contender(f"video_{Path(path).name}", row, row, meta["env_id"], kwargs, path)
            target = Path(path) / VIDEO_FILE
            run_contender(c, report["seeds"][0], video=target)
            out.append(target)
    return out
