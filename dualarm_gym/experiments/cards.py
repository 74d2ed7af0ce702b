"""The model cards of the held-out comparison's learned rows: a Hugging Face SB3-style
``README.md`` beside each policy, with its held-out numbers (``python -m
dualarm_gym.experiments.heldout --cards``), and how closely they reproduce on another CPU."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dualarm_gym.evaluation.report import change_text, ci_text, jacobian_name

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
    best = case["best_fixed"]
    cmp = case["against_best_fixed"].get(row, {})
    red = cmp.get("force_rmse_reduction")
    gap = case.get("gap_closed", {}).get(row)
    budget = case["budgets"].get(row, {})
    env_id = meta["env_id"]
    mode = meta["env_kwargs"].get("action_mode", "gains")
    n = len(report["seeds"])
    kwargs = meta["env_kwargs"]
    # the env kwargs the training command gives over its hyperparameter file's
    extra = {k: kwargs[k] for k, default in _COMMAND_DEFAULTS.items() if kwargs.get(k, default) != default}
    hyper = Path(config.get("hyperparams_file", "train/hyperparams/heldout.yml")).name
    command = (
        f"dualarm-train {env_id} --hyperparams train/hyperparams/{hyper} --jacobian {jac}"
        + (f" --env-kwargs '{json.dumps(extra)}'" if extra else "")
        + f" --seed {meta.get('seed', 0)} --run-dir runs/{folder.name}"
    )
    controller = f"`{kwargs.get('gains', 'tuned')}`" + (
        " controller, on the tared F/T sensor," if kwargs.get("robot") == "fri_tare" else " controller"
    )
    room = case.get("oracle_room", {}).get(row)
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
        f"- budget: {meta['num_timesteps']} env steps"
        + (
            f", {budget['wall_seconds']:.0f} s wall time on 2 CPU cores shared with other jobs"
            if "wall_seconds" in budget
            else ""
        )
        + f", seed {meta.get('seed', 0)}",
        f"- hyperparameters: `{Path(config.get('hyperparams_file', 'train/hyperparams/heldout.yml')).name}` "
        "(in `dualarm_gym/train/hyperparams/`)",
        "",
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
        f"`{METRICS_FILE}` beside this card.",
        "",
    ]
    if (folder / video).is_file():
        lines += [
            f"Replay video (held-out seed {report['seeds'][0]}): `{video}` beside this card, made by "
            "`python -m dualarm_gym.experiments.heldout --video`.",
            "",
        ]
    return "\n".join(lines)
