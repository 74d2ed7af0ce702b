"""The environment's data layout, defined once: observation entries, step outputs, status codes.

Everything that the compiled step (:mod:`dualarm_gym.native`) and the Python side must agree on
lives here. The compiled step does not hard-code any of it: :func:`c_header` turns these tables
into the C header that ``dualarm_step.c`` includes (built into the cache key, so a changed table
rebuilds the library), and the observation offsets, which depend on the number of controlled
columns, reach the C context at construction (:meth:`ObservationLayout.offsets`).

To add a scalar observation entry: add a row to :data:`OBSERVATION` and compute it in the two
places that fill the observation by name (``observe`` in ``dualarm_step.c`` and
:meth:`dualarm_gym.envs.dual_arm_env.DualArmEnv._observation_numpy`, the reference); the sizes,
offsets, bounds, ``observation_structure`` and the C constants follow from the table.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict

import numpy as np

MAX_COLUMNS = 20  # controlled columns: 14 for the LWR pair, or 20 with mobile bases
MAX_ARM_JOINTS = 7  # joints per arm that the compiled step holds (a dual-arm description's limit)
MAX_SURFACES = 16  # surfaces a task's stylus (or held tool) may touch
# columns of the random block a sensor reading draws from: force/torque noise (6), F/T bias
# random-walk steps (6), command jitter in physics steps (1)
NOISE_COLUMNS = 13
MAX_DELAY_CYCLES = 4  # robot.delay_cycles: the length of the compiled step's command queue
# The laws along the force axis (``Gains.force_law``; both backends dispatch on it): the PI law,
# the adaptive impedance of Jung, Hsia & Bonitz 2004, the indirect adaptive law of Seraji &
# Colbaugh 1997 (:mod:`dualarm_gym.force_adaptation`).
FORCE_LAWS: tuple[str, ...] = ("pi", "adaptive", "indirect")
# The force the reward's force term scores (``reward_force``): the F/T reading, what a robot senses,
# or MuJoCo's contact force, a privileged signal for training in simulation.
REWARD_FORCES: tuple[str, ...] = ("reading", "contact")
# a step is in contact where the stylus's normal contact force (MuJoCo's, along y_R) is below
# this [N]: a press of more than 0.1 N (``info["in_contact"]``)
IN_CONTACT_FORCE = -0.1


@dataclasses.dataclass(frozen=True)
class Entry:
    """One named block of the observation.

    Attributes:
        name: the key in ``observation_structure`` (and ``OBS_<NAME>`` in C).
        size: number of values, or ``"n"``: one per controlled column (14, or 20 with bases).
        high: bound of every value; observations are clipped into ``[low, high]``.
        low: lower bound, ``-high`` if ``None``.
        doc: meaning, frame and unit.
    """

    name: str
    size: int | str
    high: float
    low: float | None = None
    doc: str = ""

    def length(self, n_columns: int) -> int:
        return n_columns if self.size == "n" else int(self.size)


# The observation, in order. Bounds lie far outside anything a run that has not diverged reaches.
OBSERVATION: tuple[Entry, ...] = (
    Entry("rel_pos_error", 3, 10.0, doc="desired minus actual ²p₃, S2 coordinates [m]"),
    Entry("rel_rot_error", 3, math.pi, doc="orientation error taking ²R₃ to its target, S2 [rad]"),
    Entry("rel_twist", 6, 100.0, doc="relative twist J_R q̇, S2 [m/s, rad/s]"),
    Entry("wrench", 6, 1e4, doc="measured tool wrench about the tool point, S2 [N, Nm]"),
    Entry("desired_force", 1, 1e4, doc="desired force along y_R [N]"),
    Entry("phase", 2, 1.0, doc="sin and cos of the trajectory phase ω t [-]"),
    Entry("episode_fraction", 1, 1.0, low=0.0, doc="step count / episode length [-]"),
    Entry("joint_pos", "n", 10.0, doc="controlled joint positions [rad] (base slides [m])"),
    Entry("joint_vel", "n", 100.0, doc="controlled joint velocities [rad/s] ([m/s])"),
)

# What an action changes in the controller for one update (its "effects"), in order: (name, size).
# The compiled step and the numpy reference apply them the same way (control.Residual):
#   log2_kp: log2 of the factor on the motion stiffness per relative axis (the damping follows
#       with the square root of that factor, keeping the damping ratio);
#   log2_kd: log2 of a further factor on the motion damping per relative axis;
#   log2_kf, log2_kf_i, log2_kd_force: log2 of the factors on the force law's gains;
#   pose_offset: a shift of the relative target pose, S2 coordinates [m ×3, rad ×3] (the rotation
#       part is added to the orientation error: a small-angle rotation of the target);
#   force_offset: a shift of the force set-point along y_R [N].
# The reward and the observation keep the task's own target: the shifts act on the controller only.
EFFECTS: tuple[tuple[str, int], ...] = (
    ("log2_kp", 6),
    ("log2_kd", 6),
    ("log2_kf", 1),
    ("log2_kf_i", 1),
    ("log2_kd_force", 1),
    ("pose_offset", 6),
    ("force_offset", 1),
)

# The relative axes of motion (the force axis y_R, index 1, is force-controlled in every task).
MOTION_AXES = (0, 2, 3, 4, 5)
_AXIS_NAMES = ("x", "y", "z", "rx", "ry", "rz")

# An action entry: its name, the effects it drives as (effect, index) pairs, and the kind of scale
# that turns a ∈ [-1, 1] into the effect's value: "gain" (residual_scale: factors 2 ** (k a)),
# "position" / "rotation" (target_scale [m] / [rad]) or "force" (force_target_scale × |F_des|).
ActionEntry = tuple[str, tuple[tuple[str, int], ...], str]

_STIFFNESS = tuple((f"stiffness_{_AXIS_NAMES[i]}", (("log2_kp", i),), "gain") for i in MOTION_AXES)
_DAMPING = tuple((f"damping_{_AXIS_NAMES[i]}", (("log2_kd", i),), "gain") for i in MOTION_AXES)
_TARGET = tuple(
    (f"target_{_AXIS_NAMES[i]}", (("pose_offset", i),), "position" if i < 3 else "rotation")
    for i in MOTION_AXES
)
_FORCE_TARGET: ActionEntry = ("force_target", (("force_offset", 0),), "force")

# The action spaces (the env's ``action_mode``); every entry of an action lies in [-1, 1], and the
# all-zero action is the analytic controller in each of them.
ACTION_MODES: dict[str, tuple[ActionEntry, ...]] = {
    # a residual on the analytic gains: stiffness per motion axis, one factor on kf and kf_i
    "gains": (*_STIFFNESS, ("force_gains", (("log2_kf", 0), ("log2_kf_i", 0)), "gain")),
    # VICES-style variable impedance (Martín-Martín et al. 2019) in the hybrid law: stiffness and
    # damping on each motion axis, the force axis's own impedance (kf, kf_i, kd_force), and the
    # target pose and force set-point that the impedance acts on
    "impedance": (
        *_STIFFNESS,
        *_DAMPING,
        ("force_p", (("log2_kf", 0),), "gain"),
        ("force_i", (("log2_kf_i", 0),), "gain"),
        ("force_damping", (("log2_kd_force", 0),), "gain"),
        *_TARGET,
        _FORCE_TARGET,
    ),
    # the usual RL baseline (robosuite's OSC_POSE): shift the relative target pose and the force
    # set-point, gains fixed
    "delta_pose": (*_TARGET, _FORCE_TARGET),
}
ACTION_MODE_NAMES = tuple(ACTION_MODES)
MAX_ACTION = max(len(v) for v in ACTION_MODES.values())
# The default action (``action_mode="gains"``): (name, relative axis whose stiffness it scales;
# None: the force gains kf and kf_i).
ACTION: tuple[tuple[str, int | None], ...] = tuple(
    (name, effects[0][1] if effects[0][0] == "log2_kp" else None)
    for name, effects, _ in ACTION_MODES["gains"]
)


def action_map(
    mode: str, residual_scale: float, target_scale: tuple[float, float], force_target_scale: float
) -> np.ndarray:
    """The (N_EFFECTS, n_action) matrix that turns a clipped action into its effects (``M a``).

    Args:
        mode: a key of :data:`ACTION_MODES`.
        residual_scale: k of the gain factors ``2 ** (k a)``.
        target_scale: (position [m], rotation [rad]) shift of the target at ``a = ±1``.
        force_target_scale: force set-point shift at ``a = ±1`` [N].
    """
    entries = ACTION_MODES[mode]
    scale = {
        "gain": residual_scale,
        "position": target_scale[0],
        "rotation": target_scale[1],
        "force": force_target_scale,
    }
    out = np.zeros((N_EFFECTS, len(entries)))
    for j, (_, effects, kind) in enumerate(entries):
        for name, index in effects:
            out[EFFECT[name].start + index, j] = scale[kind]
    return out


# What one compiled step returns besides the observation, in order: (name, size).
STEP_OUTPUTS: tuple[tuple[str, int], ...] = (
    ("reward", 1),
    ("reward_force", 1),
    ("reward_motion", 1),
    ("reward_action", 1),
    ("reward_time", 1),
    ("reward_overforce", 1),
    ("normal_force", 1),  # the F/T reading along y_R [N]
    ("desired_force", 1),
    ("contact_normal_force", 1),  # MuJoCo's contact force along y_R [N]
    ("rel_pos_error", 3),
    # the objective's ending (tasks.Objective): the penalty of the steps an ended episode no
    # longer has, and 1 at the step that ends it by a loss of contact
    ("reward_end", 1),
    ("contact_lost", 1),
    # 1 at the step that reaches the task's success (tasks.Success): the episode ends there
    ("success", 1),
)

# The columns of a task's target table (:meth:`dualarm_gym.tasks.Task.target_table`): what the
# controller tracks at each control step, sampled once per episode. Both backends read the same
# rows, so the compiled step holds no task's formula: the relative position and velocity targets
# (S2 coordinates) [m], [m/s], the desired force along y_R [N], the reference end-effector's
# null-space position target (world) [m], the sine and cosine of the observed phase [-], and the
# null-space orientation target (world, a rotation matrix by rows).
TARGET_COLUMNS: tuple[tuple[str, int], ...] = (
    ("p_rel", 3),
    ("v_rel", 3),
    ("force", 1),
    ("p_null", 3),
    ("phase", 2),
    ("r_null", 9),
)

# The reward's weighted terms, in the order of the weights vector handed to C.
REWARD_TERMS: tuple[str, ...] = ("force", "motion", "action", "time", "overforce")

# Status codes of one compiled step.
STATUS: tuple[str, ...] = (
    "OK",
    "BAD_ACTION",  # a non-finite action entry; nothing was changed
    "DIVERGED",  # the simulation diverged; the observation keeps the last good one
    "NEED_NOISE",  # the sensor-noise block is used up: refill it and call again
)
OK, BAD_ACTION, DIVERGED, NEED_NOISE = range(len(STATUS))


def _offsets(table) -> dict[str, slice]:
    out, k = {}, 0
    for name, size in table:
        out[name] = slice(k, k + size)
        k += size
    return out


OUT = _offsets(STEP_OUTPUTS)
TARGET = _offsets(TARGET_COLUMNS)
N_TARGET = sum(size for _, size in TARGET_COLUMNS)
N_OUT = sum(size for _, size in STEP_OUTPUTS)
EFFECT = _offsets(EFFECTS)
N_EFFECTS = sum(size for _, size in EFFECTS)


class ObservationLayout:
    """The observation of an env with ``n_columns`` controlled columns.

    Attributes:
        structure: ordered ``name -> size`` (Gymnasium v5's ``observation_structure``).
        slices: ``name -> slice`` into the observation vector.
        size: total length.
        low, high: (size,) float32 bounds.
    """

    def __init__(self, n_columns: int):
        self.n_columns = n_columns
        self.structure = OrderedDict((e.name, e.length(n_columns)) for e in OBSERVATION)
        self.slices = _offsets(self.structure.items())
        self.size = sum(self.structure.values())
        high = np.concatenate([np.full(e.length(n_columns), e.high) for e in OBSERVATION])
        low = np.concatenate(
            [np.full(e.length(n_columns), -e.high if e.low is None else e.low) for e in OBSERVATION]
        )
        self.low, self.high = low.astype(np.float32), high.astype(np.float32)

    def offsets(self) -> list[int]:
        """Start index of each entry, in :data:`OBSERVATION` order (for the C context)."""
        return [self.slices[e.name].start for e in OBSERVATION]


def max_observation_size() -> int:
    return ObservationLayout(MAX_COLUMNS).size


def c_header() -> str:
    """The C header ``dualarm_layout.h`` that ``dualarm_step.c`` includes, made from the tables."""
    lines = [
        "/* Generated by dualarm_gym/layout.py: do not edit (edit the tables there). */",
        "#ifndef DUALARM_LAYOUT_H",
        "#define DUALARM_LAYOUT_H",
        f"#define DAG_MAXN {MAX_COLUMNS}",
        f"#define DAG_MAXARM {MAX_ARM_JOINTS}",
        f"#define DAG_MAXSURF {MAX_SURFACES}",
        f"#define DAG_MAXOBS {max_observation_size()}",
        f"#define DAG_NOBS_ENTRIES {len(OBSERVATION)}",
        f"#define DAG_NOISE_COLUMNS {NOISE_COLUMNS}",
        f"#define DAG_MAXDELAY {MAX_DELAY_CYCLES}",
        f"#define DAG_NOUT {N_OUT}",
        f"#define DAG_NREWARD {len(REWARD_TERMS)}",
        f"#define DAG_MAXACTION {MAX_ACTION}",
        f"#define DAG_NEFFECT {N_EFFECTS}",
        f"#define DAG_IN_CONTACT_FORCE ({IN_CONTACT_FORCE!r})",
    ]
    lines += [f"#define DAG_{name} {i}" for i, name in enumerate(STATUS)]
    lines.append(f"#define DAG_NTARGET {N_TARGET}")
    lines += [f"#define TGT_{name.upper()} {TARGET[name].start}" for name, _ in TARGET_COLUMNS]
    lines += [f"#define FORCE_LAW_{name.upper()} {i}" for i, name in enumerate(FORCE_LAWS)]
    lines += [f"#define OBS_{e.name.upper()} {i} /* {e.doc} */" for i, e in enumerate(OBSERVATION)]
    lines += [f"#define OUT_{name.upper()} {OUT[name].start}" for name, _ in STEP_OUTPUTS]
    lines += [f"#define W_{name.upper()} {i}" for i, name in enumerate(REWARD_TERMS)]
    lines += [f"#define EFF_{name.upper()} {EFFECT[name].start}" for name, _ in EFFECTS]
    lines.append("#endif")
    return "\n".join(lines) + "\n"
