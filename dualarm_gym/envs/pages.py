"""Each env's documentation page, in Gymnasium's env-page format, made from the code's tables.

Nothing on a page is written by hand: the observation comes from
:data:`dualarm_gym.layout.OBSERVATION`, the action spaces from :data:`dualarm_gym.layout.ACTION_MODES`,
the reward from :data:`dualarm_gym.layout.REWARD_TERMS` and
:class:`~dualarm_gym.tasks.RewardWeights`, the arguments from
:class:`~dualarm_gym.config.EnvConfig` (defaults) and the env's docstring (meanings), the start
state from :data:`dualarm_gym.tasks.TASKS`, and the ids from :data:`dualarm_gym.envs.ENV_IDS`.
``tests/test_env_pages.py`` regenerates every page and compares it with the file in ``docs/envs``,
so a page cannot drift from the code::

    python -m dualarm_gym.envs.pages --write docs/envs
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import re
from pathlib import Path

from dualarm_gym import layout, tasks
from dualarm_gym.config import EnvConfig
from dualarm_gym.envs import ENV_IDS
from dualarm_gym.envs.dual_arm_env import DualArmEnv
from dualarm_gym.errors import choice_error
from dualarm_gym.model import load_model
from dualarm_gym.step_spec import MAX_JOINT_SPEED
from dualarm_gym.tasks import RewardWeights

# What changed in each version of every id (a new entry with each new version).
VERSION_HISTORY: dict[str, tuple[str, ...]] = {
    "v0": (
        "first release (dualarm_gym 0.1.0)",
        "a diverged simulation ends the episode as `terminated` (it was `truncated`), its reward "
        'every missing step at its worst (it was -10); `reward="score"`, the evaluation\'s own '
        "score as the return, whose loss of contact ends the episode (`terminated`, "
        '`info["contact_lost"]`); truncation is only the time limit',
        "a task may define a success (`tasks.Success`): reaching it ends the episode as `terminated` "
        'with `info["is_success"]`; the shipped force-tracking tasks define none. The target is '
        "the episode's target table (`Task.target_table`), read by both backends: past the time "
        "limit it holds its last value",
        "`DualArmInsertion-v0` added: experiment III, a bimanual peg-in-hole that ends at its success; "
        '`trajectory="spiral"` (the classical search), `reward="insert"` (-1 a step until the success) '
        'and the `"insertion"` conditions (the held block\'s pose error)',
        'the `"insertion"` conditions draw the peg\'s clearance in its hole too (`clearance`, 0.2-0.8 mm '
        "per side; the scene's is 0.5 mm): the insertion's randomised episodes are not those of before",
    )
}

_EFFECT_MEANING = {
    "log2_kp": "motion stiffness on relative axis {axis} (its damping follows with the square root)",
    "log2_kd": "motion damping on relative axis {axis}",
    "log2_kf": "force law's proportional gain kf",
    "log2_kf_i": "force law's integral gain kf_i",
    "log2_kd_force": "force law's damping along y_R",
    "pose_offset": "shift of the relative target on axis {axis}",
    "force_offset": "shift of the force set-point along y_R",
}
_AXES = ("x", "y", "z", "rx", "ry", "rz")


def _md(text: str) -> str:
    """reStructuredText markup of the docstrings as Markdown."""
    text = re.sub(r":\w+:`~?([\w.]+)`", lambda m: f"`{m.group(1).rsplit('.', 1)[-1]}`", text)
    return re.sub(r"``(.+?)``", r"`\1`", text)


def _docstring_section(doc: str, section: str) -> dict[str, str]:
    """``name -> text`` of a Google-style docstring section (``Args:``, ``Attributes:``); an entry
    ``a, b: text`` gives both names the text."""
    lines = inspect.cleandoc(doc).splitlines()
    start = lines.index(f"{section}:") + 1
    out: dict[str, list[str]] = {}
    current: list[str] = []
    for line in lines[start:]:
        if line and not line.startswith(" "):
            break
        m = re.match(r"    ([\w, ]+): (.*)", line)
        if m:
            current = [m.group(2)]
            for name in m.group(1).split(","):
                out[name.strip()] = current
        elif line.strip():
            current.append(line.strip())
    return {name: _md(" ".join(parts)) for name, parts in out.items()}


def _cell(text: str) -> str:
    """``text`` inside a Markdown table cell (a ``|`` would end the cell)."""
    return text.replace("|", "\\|")


def _default(field: dataclasses.Field) -> str:
    """An :class:`EnvConfig` field's default as Python source, strings in double quotes."""
    if field.default_factory is not dataclasses.MISSING:
        value = field.default_factory()
    else:
        value = field.default
    if dataclasses.is_dataclass(value):
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    text = repr(value)
    return f'`"{value}"`' if isinstance(value, str) else f"`{text}`"


def _box(low, high, size: int) -> str:
    return f"`Box({low}, {high}, ({size},), float32)`"


def _spaces(task: tasks.Task) -> tuple[layout.ObservationLayout, dict[str, int]]:
    """The observation layout and each action mode's size for ``task``: one motor per column."""
    n_columns = load_model(task.scene).nu
    return layout.ObservationLayout(n_columns), {m: len(e) for m, e in layout.ACTION_MODES.items()}


def _action_section(task: tasks.Task, config: EnvConfig) -> list[str]:
    scale = {
        "gain": f"factor `2 ** ({config.residual_scale:g} a)`",
        "position": f"`{config.target_scale[0]:g} a` m",
        "rotation": f"`{config.target_scale[1]:g} a` rad",
        "force": f"`{config.force_target_scale:g} × {abs(task.force):g} a` N",
    }
    out = [
        "Every entry lies in [-1, 1]; the all-zero action is the analytic controller. "
        f'`action_mode` picks the space (default `"{config.action_mode}"`); `residual_scale`, '
        "`target_scale` and `force_target_scale` set what `a = ±1` means.",
        "",
    ]
    for mode, entries in layout.ACTION_MODES.items():
        out += [f'`action_mode="{mode}"`: {_box(-1.0, 1.0, len(entries))}', ""]
        out += ["| index | name | acts on | at the default settings |", "|---|---|---|---|"]
        for i, (name, effects, kind) in enumerate(entries):
            acts = "; ".join(_EFFECT_MEANING[e].format(axis=_AXES[j]) for e, j in effects)
            out.append(f"| {i} | `{name}` | {acts} | {scale[kind]} |")
        out.append("")
    return out


def _observation_section(obs: layout.ObservationLayout) -> list[str]:
    out = [
        "Entries in order (`env.unwrapped.observation_structure` gives `name -> size`); every "
        "value is clipped into its bounds, which a run that has not diverged does not reach. "
        "Frames: S2 is the reference end-effector; `y_R` its y axis, the force axis.",
        "",
        "| indices | name | size | low | high | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for entry in layout.OBSERVATION:
        where, size = obs.slices[entry.name], obs.structure[entry.name]
        indices = f"{where.start}" if size == 1 else f"{where.start}-{where.stop - 1}"
        low = -entry.high if entry.low is None else entry.low
        out.append(f"| {indices} | `{entry.name}` | {size} | {low:g} | {entry.high:g} | {_cell(entry.doc)} |")
    return out + [""]


def _reward_section(task: tasks.Task, config: EnvConfig) -> list[str]:
    meaning = _docstring_section(RewardWeights.__doc__ or "", "Attributes")
    weights = config.reward_weights
    out = [
        "The reward is the sum of its weighted terms; each is in `info` as `reward_<term>` "
        "(`reward_weights` sets the weights by name).",
        "",
        "| term | `info` key | weight (default) | weighted quantity |",
        "|---|---|---|---|",
    ]
    for term in layout.REWARD_TERMS:
        quantity = _cell(meaning[term].removeprefix("weight of ").removesuffix(" [-]."))
        out.append(f"| {term} | `reward_{term}` | {getattr(weights, term):g} | {quantity} |")
    return out + [
        "",
        f"F_err is the desired minus the measured force along `y_R` (here F_des = {task.force:g} N "
        f"after a {task.force_ramp:g} s ramp); (e_x, e_z) the relative position error, "
        f'scaled by {task.motion_scale:g} m in this task. This is the `reward="dense"` '
        'objective (the default); `reward="score"` is the evaluation\'s score: the squared force '
        "error in N² (capped at twice the desired force) at t > the force ramp only, no motion or "
        "action term by default, and a contact lost for 0.25 s ends the episode. An episode that "
        "ends before its time limit (a loss of contact, a diverged simulation) gets, at its last "
        "step, every step it no longer has at its worst reward (`reward_end`).",
        "",
    ]


def _start_section(task: tasks.Task, config: EnvConfig) -> list[str]:
    out = [
        f"The reference arm is the {task.reference} arm (its end-effector is S2); the tool arm, "
        f"the {task.tool} arm, carries the stylus. At `reset` both arms are put exactly at the "
        "task's start configuration (rad), at rest:",
        "",
        f"* {task.reference} (reference): `{list(task.q_reference)}`",
        f"* {task.tool} (tool): `{list(task.q_tool)}`",
        "",
        f"The stylus starts 1 mm from {', '.join(f'`{s}`' for s in task.surfaces)}; the desired "
        f"force ramps from 0 to {task.force:g} N over {task.force_ramp:g} s.",
    ]
    if task.grasp is not None:
        out.append(f"The grasp (equality constraint `{task.grasp}`) is switched on at the start.")
    lo, hi = config.friction_range
    out += [
        f"The contact friction of stylus and surface is drawn uniformly from [{lo:g}, {hi:g}] "
        f"(`friction_range`) and the F/T noise (σ = {config.force_noise:g} N, `force_noise`) from "
        "the seeded generator; with `conditions=` the randomised conditions are drawn too and "
        'reported in `info["conditions"]` (none by default).',
        "",
    ]
    return out


def env_page(env_id: str) -> str:
    """The Markdown page of ``env_id`` (a key of :data:`dualarm_gym.envs.ENV_IDS`)."""
    if env_id not in ENV_IDS:
        raise choice_error("env id", env_id, ENV_IDS)
    task = tasks.get_task(ENV_IDS[env_id])
    config = EnvConfig(task=task.name)
    obs, action_sizes = _spaces(task)
    if not task.description:
        raise ValueError(f"task {task.name!r} has no description (Task.description) for its page")
    steps = round(config.episode_seconds * config.control_hz)
    args = _docstring_section(DualArmEnv.__doc__ or "", "Args")
    version = env_id.rsplit("-", 1)[1]
    lines = [
        f"# {env_id}",
        "",
        "<!-- Generated by `python -m dualarm_gym.envs.pages --write docs/envs`: do not edit. -->",
        "",
        "| | |",
        "|---|---|",
        f"| Action Space | {_box(-1.0, 1.0, action_sizes[config.action_mode])} |",
        f"| Observation Space | {_box('low', 'high', obs.size)} |",
        f'| import | `gymnasium.make("{env_id}")` (after `import dualarm_gym`) |',
        "",
        "## Description",
        "",
        f"Task `{task.name}`. {_md(task.description)}",
        "",
        "The two arms are controlled as one manipulator through the relative Jacobian "
        '(`jacobian="JR"`, with the wrench transformation matrix Ψ, or `"JR_prime"`, without); '
        "the policy's action changes the analytic controller's gains or targets. The policy acts "
        f"at `control_hz` ({config.control_hz:g} Hz by default); physics runs at 1 kHz.",
        "",
        "## Action Space",
        "",
        *_action_section(task, config),
        "## Observation Space",
        "",
        f"{obs.size} values ({obs.n_columns} controlled joints).",
        "",
        *_observation_section(obs),
        "## Rewards",
        "",
        *_reward_section(task, config),
        "## Starting State",
        "",
        *_start_section(task, config),
        "## Episode End",
        "",
        "The episode is truncated after "
        f"`episode_seconds × control_hz` steps ({steps} by default: {config.episode_seconds:g} s at "
        f"{config.control_hz:g} Hz). It is terminated when the simulation diverges (a joint speed "
        f'above {MAX_JOINT_SPEED:g} rad/s or a non-finite state; then `info["diverged"]` is True) '
        'and, with `reward="score"`, when the stylus has lost contact for 0.25 s after the force '
        'ramp (`info["contact_lost"]`). '
        + (
            'It is terminated with `info["is_success"]` True when the task\'s success is reached '
            f"(site `{task.success.site}` inside a box in site `{task.success.frame}`'s frame, "
            f'from {list(task.success.low)} to {list(task.success.high)} m); `info["is_success"]` '
            "is False at every other step."
            if task.success is not None
            else "The task has no success to reach: `info` has no `is_success`."
        ),
        "",
        "## Arguments",
        "",
        f'`gymnasium.make("{env_id}", **kwargs)` takes these keyword arguments '
        "(checked at construction: a wrong value is an error naming the valid choices).",
        "",
        "| argument | default | meaning |",
        "|---|---|---|",
    ]
    for field in dataclasses.fields(EnvConfig):
        default = f'`"{task.name}"` (set by the id)' if field.name == "task" else _default(field)
        lines.append(f"| `{field.name}` | {_cell(default)} | {_cell(args[field.name])} |")
    lines += ["", "## Version History", ""]
    lines += [f"* {v}: {text}" for v, texts in VERSION_HISTORY.items() if v == version for text in texts]
    return "\n".join(lines) + "\n"


def write_pages(folder: Path) -> list[Path]:
    """Write ``<folder>/<env_id>.md`` for every env id; returns the paths written."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for env_id in ENV_IDS:
        path = folder / f"{env_id}.md"
        path.write_text(env_page(env_id), encoding="utf-8")
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", metavar="FOLDER", help="write every page into FOLDER")
    parser.add_argument("env_id", nargs="?", help="print this env's page")
    ns = parser.parse_args(argv)
    if ns.write:
        for path in write_pages(Path(ns.write)):
            print(path)
    else:
        print(env_page(ns.env_id or next(iter(ENV_IDS))), end="")


if __name__ == "__main__":
    main()
