"""Randomised conditions: what differs from one episode to the next, and what the controller is not told.

:class:`Conditions` holds one range per condition (``None``: the condition is off, and the env is
exactly as without it). At each ``reset`` the env draws every enabled condition from its seeded
generator, in the order of :data:`CONDITIONS`, puts the values into the physics (or into what the
controller believes), and reports them in the reset ``info["conditions"]``. With no condition on,
nothing is drawn, so the random stream, and every episode, is that of an env without conditions.

A ``split`` picks a part of each range: ``"train"`` draws from its inner part, ``"heldout"`` from
its two outer parts (each ``heldout_fraction / 2`` of the range's width; in log space for the
conditions drawn log-uniformly), ``None`` from the whole range. ``"indist"``, the in-distribution
test split, draws from the training part too, but from a stream of its own (:data:`INDIST_STREAM`,
mixed with the episode's seed), so that no seed of a training, search or selection run on
``"train"`` gives one of its conditions: it scores what the learners saw, the extrapolation split
``"heldout"`` what they did not. For an integer condition the
held-out values are the two ends of its range and the training values those between. The two
splits never share a value, so a policy trained on ``"train"`` is scored on conditions it has not
seen. docs/conditions.md gives each condition's range, its source and what it changes.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np

from dualarm_gym.errors import ConfigError, choice_error, parse_settings
from dualarm_gym.layout import MAX_DELAY_CYCLES
from dualarm_gym.model import ArmIndices
from dualarm_gym.robot import set_joint_friction
from dualarm_gym.tasks import Task

SPLITS = ("train", "indist", "heldout")
# the in-distribution split's own stream: its draws come from a generator seeded with this and a
# number from the episode's generator, never from the episode's generator itself
INDIST_STREAM = 0x1D157
SCALES = ("linear", "log", "integer")
FT_MOMENT_ARM = 0.05  # [m]: a moment axis's F/T bias is this times its draw (as the drift's)


def _condition(
    size: int,
    scale: str,
    unit: str,
    bounds: tuple[float | None, float | None],
    documented: tuple[float, float],
    meaning: str,
) -> Any:
    """A field of :class:`Conditions`: off by default, its description in the field's metadata."""
    meta = {"size": size, "scale": scale, "unit": unit, "bounds": bounds, "documented": documented}
    return dataclasses.field(default=None, metadata={**meta, "meaning": meaning})


@dataclasses.dataclass(frozen=True)
class Conditions:
    """The range ``(low, high)`` of each randomised condition; ``None`` leaves it off.

    Each field's metadata describes it (:data:`CONDITIONS`): how many values one draw has, whether
    it is drawn uniformly, log-uniformly or as an integer, its unit, what is allowed, and the
    range of the ``"all"`` preset (:data:`CONDITION_PRESETS`, docs/conditions.md). Vector
    conditions draw each component from the same range.

    Attributes:
        heldout_fraction: the share of each range that the ``"heldout"`` split draws from: its two
            outer parts, half of it at each end [-].
    """

    surface_friction: tuple[float, float] | None = _condition(
        1, "linear", "-", (0.0, None), (0.1, 0.8),
        "friction coefficient of stylus and surface; takes the place of friction_range's draw",
    )  # fmt: skip
    surface_stiffness: tuple[float, float] | None = _condition(
        1, "log", "-", (0.0, None), (0.25, 4.0),
        "factor on the contact's stiffness (MuJoCo's solref); at the same force the stylus sinks less",
    )  # fmt: skip
    surface_damping: tuple[float, float] | None = _condition(
        1, "log", "-", (0.0, None), (0.5, 2.0),
        "damping ratio of the contact's reference dynamics (MuJoCo's solref dampratio; nominal 1)",
    )  # fmt: skip
    surface_offset: tuple[float, float] | None = _condition(
        1, "linear", "m", (-0.05, 0.05), (-0.005, 0.0008),
        "the surface moved along its outward normal y_R (positive: towards the stylus, the 1 mm "
        "start gap shrinks); the controller is not told",
    )  # fmt: skip
    surface_tilt: tuple[float, float] | None = _condition(
        2, "linear", "rad", (-0.5, 0.5), (-0.035, 0.035),
        "the surface rotated about x_R, then about z_R (a rotation vector, the start's axes) around "
        "the stylus tip; the controller is not told",
    )  # fmt: skip
    tool_mass: tuple[float, float] | None = _condition(
        1, "linear", "kg", (None, None), (-0.3, 0.3),
        "mass added to the tool the F/T sensor weighs; the F/T compensation keeps the nominal mass",
    )  # fmt: skip
    base_offset: tuple[float, float] | None = _condition(
        3, "linear", "m", (-0.1, 0.1), (-0.002, 0.002),
        "calibration error of the tool arm's base position, in its own frame S4: the controller's "
        "relative kinematics place the base there",
    )  # fmt: skip
    base_rotation: tuple[float, float] | None = _condition(
        3, "linear", "rad", (-0.2, 0.2), (-0.005, 0.005),
        "calibration error of the tool arm's base orientation (a rotation vector in S4)",
    )  # fmt: skip
    ft_bias: tuple[float, float] | None = _condition(
        6, "linear", "N", (None, None), (-2.0, 2.0),
        "F/T bias at the start, S2 coordinates, per force axis; the moments are 0.05 m times their "
        "draw; it stays (or drifts with robot.ft_drift)",
    )  # fmt: skip
    delay_cycles: tuple[float, float] | None = _condition(
        1, "integer", "cycles", (0, MAX_DELAY_CYCLES), (0, 3), "RobotConfig.delay_cycles for the episode"
    )
    cartesian_damping: tuple[float, float] | None = _condition(
        1, "linear", "-", (0.0, 2.0), (0.1, 1.0), "RobotConfig.cartesian_damping for the episode"
    )
    ft_cutoff_hz: tuple[float, float] | None = _condition(
        1, "log", "Hz", (0.0, None), (10.0, 100.0), "RobotConfig.ft_cutoff_hz for the episode"
    )
    friction_scale: tuple[float, float] | None = _condition(
        1, "linear", "-", (0.0, None), (0.0, 2.0), "RobotConfig.friction_scale for the episode"
    )
    model_error: tuple[float, float] | None = _condition(
        1, "linear", "-", (0.0, 0.5), (0.0, 0.1),
        "RobotConfig.model_error for the episode (the bound the link-mass errors are drawn within)",
    )  # fmt: skip
    part_offset: tuple[float, float] | None = _condition(
        2, "linear", "m", (-0.02, 0.02), (-0.004, 0.004),
        "the pose error of the part the reference arm holds (a task's first hold, e.g. the "
        "insertion's block): its position in the hand shifted along the part's own x, then z axis "
        "(across its hole's axis); the controller is not told",
    )  # fmt: skip
    part_tilt: tuple[float, float] | None = _condition(
        2, "linear", "rad", (-0.3, 0.3), (-0.035, 0.035),
        "the held part's orientation error: turned about its own x, then z axis (a rotation "
        "vector), tilting its hole's axis; the controller is not told",
    )  # fmt: skip
    clearance: tuple[float, float] | None = _condition(
        1, "linear", "m", (0.0, 0.005), (0.0002, 0.0008),
        "the clearance per side of the task's round tool geom in its hole (Task.clearance is the "
        "scene's): the geom's radius is made the hole's half width less it; its mass and inertia "
        "stay",
    )  # fmt: skip
    heldout_fraction: float = 0.2

    def __post_init__(self):
        for cond in CONDITIONS:
            value = getattr(self, cond.name)
            if value is not None:
                object.__setattr__(self, cond.name, cond.check(value))
        f = self.heldout_fraction
        if isinstance(f, bool) or not isinstance(f, numbers.Real) or not 0.0 < float(f) < 1.0:
            raise ConfigError(f"conditions.heldout_fraction must be a number in (0, 1), got {f!r}")
        object.__setattr__(self, "heldout_fraction", float(f))

    @property
    def enabled(self) -> tuple[str, ...]:
        """The names of the conditions that are on, in draw order."""
        return tuple(c.name for c in CONDITIONS if getattr(self, c.name) is not None)

    def check_split(self, split: str | None) -> None:
        """Raise :class:`ConfigError` unless every enabled range has both parts of ``split``."""
        if split is None:
            return
        if split not in SPLITS:
            raise choice_error("split", split, SPLITS)
        for cond in CONDITIONS:
            value = getattr(self, cond.name)
            if value is not None:
                cond.parts(value, split, self.heldout_fraction)

    def draw(self, split: str | None, rng: np.random.Generator) -> dict[str, Any]:
        """One value of each enabled condition from ``rng``, in the order of :data:`CONDITIONS`:
        a float (an int for an integer condition) or, for a vector condition, an array."""
        drawn: dict[str, Any] = {}
        if split == "indist":  # the training part, from a stream that no "train" episode draws
            rng = np.random.default_rng([INDIST_STREAM, int(rng.integers(2**63))])
            split = "train"
        for cond in CONDITIONS:
            value = getattr(self, cond.name)
            if value is not None:
                drawn[cond.name] = cond.draw(value, split, self.heldout_fraction, rng)
        return drawn

    @property
    def n_features(self) -> int:
        """The size of :meth:`features`: the values of one draw of every enabled condition."""
        return sum(c.size for c in CONDITIONS if getattr(self, c.name) is not None)

    def features(self, drawn: Mapping[str, Any]) -> np.ndarray:
        """One draw (:meth:`draw`'s dict, the reset ``info["conditions"]``) as a vector in
        [-1, 1]: each value's place in its range (in log space for a log-uniform condition),
        -1 at the low end and 1 at the high end, in the order of :data:`CONDITIONS`. A
        privileged input for training in simulation (an asymmetric critic), never an observation."""
        out: list[np.ndarray] = []
        for cond in CONDITIONS:
            value = getattr(self, cond.name)
            if value is None:
                continue
            if cond.name not in drawn:
                raise ConfigError(f"the drawn conditions have no {cond.name!r}, which is enabled")
            out.append(2.0 * np.atleast_1d(cond.position(value, drawn[cond.name])) - 1.0)
        return np.concatenate(out) if out else np.zeros(0)

    @classmethod
    def parse(cls, value: str | Conditions | Mapping[str, Any] | None) -> Conditions:
        """``None`` (all off), a preset name (:data:`CONDITION_PRESETS`), a :class:`Conditions`,
        or a mapping of some of its fields (``{"surface_friction": (0.1, 0.8)}``)."""
        if value is None:
            return cls()
        return parse_settings(cls, value, "conditions", CONDITION_PRESETS, "conditions")


@dataclasses.dataclass(frozen=True)
class Condition:
    """One condition: a field of :class:`Conditions` and its metadata.

    Attributes:
        name: the field's name.
        size: values per draw.
        scale: ``"linear"`` (uniform), ``"log"`` (log-uniform) or ``"integer"`` (uniform over
            the integers of the range).
        unit: the unit of its values.
        bounds: what a range may span, ``(min, max)``, ``None`` for no bound.
        documented: the range of the ``"all"`` preset (docs/conditions.md).
        meaning: what it changes.
    """

    name: str
    size: int
    scale: str
    unit: str
    bounds: tuple[float | None, float | None]
    documented: tuple[float, float]
    meaning: str

    def check(self, value: Any) -> tuple[float, float]:
        """``value`` as a checked ``(low, high)`` (ints for an integer condition)."""
        where = f"conditions.{self.name}"
        try:
            lo, hi = value
        except (TypeError, ValueError):
            raise ConfigError(f"{where} must be (low, high) or None, got {value!r}") from None
        pair = []
        for x in (lo, hi):
            x = x[()] if isinstance(x, np.ndarray) and x.ndim == 0 else x
            if self.scale == "integer":
                if isinstance(x, bool) or not isinstance(x, numbers.Integral):
                    raise ConfigError(f"{where} must be two integers, got {value!r}")
            elif isinstance(x, bool) or not isinstance(x, numbers.Real) or not math.isfinite(x):
                raise ConfigError(f"{where} must be two finite numbers, got {value!r}")
            pair.append(int(x) if self.scale == "integer" else float(x))
        lo, hi = pair
        low, high = self.bounds
        if lo > hi or (low is not None and lo < low) or (high is not None and hi > high):
            allowed = f"[{'-inf' if low is None else low}, {'inf' if high is None else high}]"
            raise ConfigError(f"{where} must be (low, high) with low <= high within {allowed}, got {value!r}")
        if self.scale == "log" and lo <= 0:
            raise ConfigError(f"{where} is drawn log-uniformly: its range must be positive, got {value!r}")
        return (lo, hi)

    def parts(self, value: tuple[float, float], split: str | None, fraction: float) -> list:
        """Where ``split`` draws from: a list of intervals ``(a, b)`` in the condition's unit, or,
        for an integer condition, the list of its values."""
        lo, hi = value
        if self.scale == "integer":
            values = list(range(int(lo), int(hi) + 1))
            if split is None:
                return values
            if len(values) < 3:
                raise ConfigError(
                    f"conditions.{self.name}: a split holds out the two ends of the range and "
                    f"trains on the values between, so it needs at least 3 values, got {value!r}"
                )
            return values[1:-1] if split in ("train", "indist") else [values[0], values[-1]]
        if split is not None and not hi > lo:
            raise ConfigError(
                f"conditions.{self.name}: a split needs a range of positive width, got {value!r}"
            )
        h = 0.5 * fraction
        unit = (
            [(0.0, 1.0)]
            if split is None
            else [(h, 1.0 - h)]
            if split in ("train", "indist")
            else [(0.0, h), (1.0 - h, 1.0)]
        )
        return [(self._map(lo, hi, a), self._map(lo, hi, b)) for a, b in unit]

    def draw(self, value: tuple[float, float], split: str | None, fraction: float, rng: np.random.Generator):
        """One draw (a scalar, or an array of :attr:`size` values) from ``split``'s part."""
        lo, hi = value
        size = self.size if self.size > 1 else None
        if self.scale == "integer":
            values = np.array(self.parts(value, split, fraction))
            picked = values[rng.integers(0, len(values), size)]
            return int(picked) if size is None else picked
        # v in [0, 1): the position in the range (in log space for "log"), then the split's part
        h = 0.5 * fraction
        if split is None:
            v = rng.uniform(0.0, 1.0, size)
        elif split in ("train", "indist"):
            v = rng.uniform(h, 1.0 - h, size)
        else:  # the outer parts [0, h) and (1 - h, 1]
            u = rng.uniform(0.0, 2.0 * h, size)
            v = np.where(u < h, u, 1.0 - (u - h))
        x = self._map(lo, hi, v)
        return float(x) if size is None else np.asarray(x)

    def position(self, value: tuple[float, float], x) -> np.ndarray:
        """Where ``x`` lies in the range ``value``, in [0, 1] (:meth:`_map`'s inverse); 0.5 for a
        range of zero width."""
        lo, hi = value
        x = np.asarray(x, dtype=float)
        if not hi > lo:
            return np.full(x.shape, 0.5)
        if self.scale == "log":
            return np.log(x / lo) / math.log(hi / lo)
        return (x - lo) / (hi - lo)

    def _map(self, lo: float, hi: float, v):
        """The value at position ``v`` in [0, 1] of ``(lo, hi)``; exactly ``lo`` when ``lo == hi``."""
        if self.scale == "log":
            return lo * (hi / lo) ** v
        return lo + v * (hi - lo)


# One row per condition, in the order the draws are made: the fields of Conditions themselves.
CONDITIONS: tuple[Condition, ...] = tuple(
    Condition(f.name, **f.metadata) for f in dataclasses.fields(Conditions) if "scale" in f.metadata
)

# the conditions of a held part and its hole (the insertion); the other tasks' "all" has none
_PART = ("part_offset", "part_tilt", "clearance")
_DOCUMENTED: dict[str, Any] = {c.name: c.documented for c in CONDITIONS if c.name not in _PART}
_INSERTION: dict[str, Any] = {
    **{k: v for k, v in _DOCUMENTED.items() if k not in ("surface_offset", "surface_tilt")},
    **{c.name: c.documented for c in CONDITIONS if c.name in _PART},
}
# the peg-block contact is already as stiff as MuJoCo allows at the 1 ms step (its time constant
# is 2 ms, two physics steps): it could only be softer, so its nominal value would be an end of
# the range, held out; it stays nominal
for _name in ("surface_stiffness", "surface_damping"):
    del _INSERTION[_name]
CONDITION_PRESETS: dict[str, Conditions] = {
    "none": Conditions(),
    "all": Conditions(**_DOCUMENTED),  # every condition of a surface task over its documented range
    # the insertion's: the held part's pose error in place of the surface's offset and tilt
    # (which would move the hole's walls inside the block) and the peg's clearance, with every
    # other condition of "all"
    "insertion": Conditions(**_INSERTION),
}


_G = mujoco.mjtGeom
_ROUND = (int(_G.mjGEOM_SPHERE), int(_G.mjGEOM_CAPSULE), int(_G.mjGEOM_CYLINDER))  # radius: size[0]


def _rotation(vector: np.ndarray) -> np.ndarray:
    """The rotation matrix of a rotation vector (axis times angle [rad])."""
    angle = float(np.linalg.norm(vector))
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    if angle > 0:
        mujoco.mju_axisAngle2Quat(quat, vector / angle, angle)
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def _quat(mat: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat).ravel())
    return quat


class Randomizer:
    """Puts an episode's drawn conditions into the env's models; holds the nominal values.

    Every setter starts from the nominal value it kept at construction, so no episode's value
    carries over into the next. What each condition changes, and why it is faithful, is in
    docs/conditions.md.

    Args:
        model: the env's (physics) model, as compiled (before any joint friction is added).
        cols: its :class:`~dualarm_gym.model.ArmIndices`.
        task: the :class:`~dualarm_gym.tasks.Task`.
        conditions: the :class:`Conditions`.
        split: ``"train"``, ``"heldout"`` or ``None``.
    """

    def __init__(
        self, model: mujoco.MjModel, cols: ArmIndices, task: Task, conditions: Conditions, split: str | None
    ):
        conditions.check_split(split)
        self.conditions, self.split, self.cols = conditions, split, cols
        c = conditions
        self.tip = task.contact_geom(model)
        self.surfaces = np.array([model.geom(name).id for name in task.surfaces])
        self.contact_geoms = np.concatenate([[self.tip], self.surfaces])
        self.solref0 = model.geom_solref[self.contact_geoms].copy()
        if c.surface_stiffness is not None or c.surface_damping is not None:
            # MuJoCo mixes the two geoms' solref (solmix); both carry the condition's value
            if np.any(self.solref0 != self.solref0[0]) or np.any(self.solref0[0] <= 0):
                raise ConfigError(
                    f"the stylus and its surfaces must share one positive solref, got {self.solref0}"
                )
            s_max = 1.0 if c.surface_stiffness is None else c.surface_stiffness[1]
            z_max = self.solref0[0, 1] if c.surface_damping is None else c.surface_damping[1]
            shortest = self._solref(s_max, z_max)[0]
            if shortest < 2.0 * model.opt.timestep:  # MuJoCo would silently clamp it there
                raise ConfigError(
                    f"conditions surface_stiffness {c.surface_stiffness} and surface_damping "
                    f"{c.surface_damping} ask for a contact time constant of {shortest:.4g} s, below "
                    f"two physics steps ({2 * model.opt.timestep:g} s), the least MuJoCo allows"
                )
        self.tool_body = cols.tool.tool_body
        self.mass0 = float(model.body_mass[self.tool_body])
        self.inertia0 = model.body_inertia[self.tool_body].copy()
        self.subtreemass0 = model.body_subtreemass.copy()
        chain, b = [], self.tool_body
        while b != 0:
            chain.append(b)
            b = int(model.body_parentid[b])
        self.tool_chain = np.array(chain + [0])  # the tool body and every body that carries it
        if c.tool_mass is not None and self.mass0 + c.tool_mass[0] <= 0:
            raise ConfigError(
                f"conditions.tool_mass {c.tool_mass} would leave the {self.mass0} kg tool without mass"
            )
        self.geom_pos0 = model.geom_pos[self.surfaces].copy()
        self.geom_quat0 = model.geom_quat[self.surfaces].copy()
        if c.surface_tilt is not None:
            # the compiler marks a geom whose quat is the identity to take its body's rotation
            # as is (geom_sameframe), which would ignore a quat set later
            model.geom_sameframe[self.surfaces] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
        if c.surface_offset is not None:
            gap = self._start_gap(model, task)
            if c.surface_offset[1] >= gap:
                raise ConfigError(
                    f"conditions.surface_offset {c.surface_offset} must stay below the start gap of "
                    f"{gap * 1e3:.3f} mm, or the stylus would start inside the surface"
                )
        self.damping0 = model.dof_damping.copy()
        self.hold = -1  # the weld of the part the reference arm holds (part_offset, part_tilt)
        if c.part_offset is not None or c.part_tilt is not None:
            if not task.holds:
                raise ConfigError(
                    f"conditions part_offset and part_tilt move a held part; task {task.name!r} holds none"
                )
            self.hold = model.equality(task.holds[0]).id
        self.hold_data0 = model.eq_data[self.hold].copy() if self.hold >= 0 else None
        self.round_geom = -1  # the tool geom that the clearance resizes
        if c.clearance is not None:
            self._check_clearance(model, task, c.clearance)
        self.base_body = cols.tool.base_body
        self.base_pos0 = model.body_pos[self.base_body].copy()
        self.base_quat0 = model.body_quat[self.base_body].copy()

    def _check_clearance(self, model: mujoco.MjModel, task: Task, clearance: tuple[float, float]) -> None:
        if task.clearance is None or task.tool_geom is None:
            raise ConfigError(
                f"conditions.clearance resizes the task's tool geom in its hole; task {task.name!r} "
                "declares no hole (Task.clearance and Task.tool_geom)"
            )
        g = task.contact_geom(model)
        body = int(model.geom_bodyid[g])  # its one geom: the body's bounding volume is the geom's
        alone = model.body_geomnum[body] == 1 and model.body_bvhnum[body] == 1
        if int(model.geom_type[g]) not in _ROUND or not alone:
            raise ConfigError(
                f"conditions.clearance resizes a round tool geom (a sphere, capsule or cylinder), its "
                f"body's only geom; geom {task.tool_geom!r} of task {task.name!r} is a "
                f"{_G(model.geom_type[g]).name} of a body with {int(model.body_geomnum[body])} geoms"
            )
        self.round_geom, self.round_bvh, self.clearance0 = g, int(model.body_bvhadr[body]), task.clearance
        self.size0 = model.geom_size[g].copy()
        if self.size0[0] + task.clearance - clearance[1] <= 0:
            raise ConfigError(
                f"conditions.clearance {clearance} would leave geom {task.tool_geom!r} (radius "
                f"{self.size0[0]:g} m at the clearance {task.clearance:g} m) without a radius"
            )

    def _resize(self, model: mujoco.MjModel, clearance: float) -> None:
        """The round tool geom's radius, and the bounds MuJoCo's collision filter reads, for a
        clearance per side of ``clearance`` [m]."""
        g, (r0, h) = self.round_geom, self.size0[:2]
        r = r0 + self.clearance0 - clearance
        model.geom_size[g, 0] = r
        kind = int(model.geom_type[g])  # a sphere's extent along z is r, a capsule's r + h, a cylinder's h
        top = r if kind == _G.mjGEOM_SPHERE else r + h if kind == _G.mjGEOM_CAPSULE else h
        model.geom_rbound[g], half = (top if kind != _G.mjGEOM_CYLINDER else math.hypot(r, h)), (r, r, top)
        model.geom_aabb[g, 3:] = half
        # the body's bounding volume (its one node), in the body's frame: the midphase reads it
        r_g = _rotation_of_quat(model.geom_quat[g])
        model.bvh_aabb[self.round_bvh, :3] = model.geom_pos[g] + r_g @ model.geom_aabb[g, :3]
        model.bvh_aabb[self.round_bvh, 3:] = np.abs(r_g) @ np.asarray(half)

    @property
    def calibrates(self) -> bool:
        """Whether the controller gets its own kinematic model (a base calibration error)."""
        return self.conditions.base_offset is not None or self.conditions.base_rotation is not None

    @property
    def needs_dynamics_model(self) -> bool:
        """Whether the robot side needs its own dynamics model (a drawn model error)."""
        return self.conditions.model_error is not None

    def draw(self, rng: np.random.Generator) -> dict[str, Any]:
        """This episode's values (what the reset ``info`` reports; ``ft_bias`` as applied, its
        moments in Nm)."""
        drawn = self.conditions.draw(self.split, rng)
        if "ft_bias" in drawn:
            drawn["ft_bias"][3:] *= FT_MOMENT_ARM
        return drawn

    def _solref(self, stiffness: float, damping: float) -> tuple[float, float]:
        """MuJoCo's ``(timeconst, dampratio)`` for ``stiffness`` times the nominal stiffness and
        the damping ratio ``damping``: its reference dynamics have ``k = 1 / (d_max T ζ)²`` and
        ``b = 2 / (d_max T)``, so ``T = T₀ ζ₀ / (ζ √s)`` and ``ζ`` give ``k = s k₀``,
        ``b / (2 √k) = ζ``."""
        t0, z0 = self.solref0[0]
        return t0 * z0 / (damping * math.sqrt(stiffness)), damping

    def _start_gap(self, model: mujoco.MjModel, task: Task) -> float:
        data = mujoco.MjData(model)
        task.initialize_episode(model, data)
        return min(mujoco.mj_geomDistance(model, data, self.tip, int(g), 0.05, None) for g in self.surfaces)

    def apply_model(self, model: mujoco.MjModel, drawn: dict[str, Any]) -> None:
        """Before the start state is made: the contact's solref, the tool's mass, joint friction,
        the held part's pose in the hand, the round tool geom's radius."""
        if "surface_stiffness" in drawn or "surface_damping" in drawn:
            model.geom_solref[self.contact_geoms] = self._solref(
                drawn.get("surface_stiffness", 1.0), drawn.get("surface_damping", self.solref0[0, 1])
            )
        if "tool_mass" in drawn:
            b, dm = self.tool_body, drawn["tool_mass"]
            # the same shape, heavier or lighter: the inertia scales with the mass
            model.body_mass[b] = self.mass0 + dm
            model.body_inertia[b] = self.inertia0 * ((self.mass0 + dm) / self.mass0)
            model.body_subtreemass[:] = self.subtreemass0
            model.body_subtreemass[self.tool_chain] += dm
        if "friction_scale" in drawn:
            set_joint_friction(model, self.cols, drawn["friction_scale"], self.damping0)
        if self.hold_data0 is not None:
            # the weld's relpose: the part's pose in the hand, before Task.initialize_episode
            # places the part there
            data0, (dx, dz), (tx, tz) = (
                self.hold_data0,
                drawn.get("part_offset", (0.0, 0.0)),
                drawn.get("part_tilt", (0.0, 0.0)),
            )
            rel = _rotation_of_quat(data0[6:10])
            model.eq_data[self.hold, 3:6] = data0[3:6] + rel @ np.array([dx, 0.0, dz])
            quat = np.empty(4)
            mujoco.mju_mulQuat(quat, data0[6:10], _quat(_rotation(np.array([tx, 0.0, tz]))))
            model.eq_data[self.hold, 6:10] = quat
        if "clearance" in drawn:
            self._resize(model, drawn["clearance"])

    def apply_surface(self, model: mujoco.MjModel, data: mujoco.MjData, drawn: dict[str, Any]) -> None:
        """At the start state (kinematics current): tilt the surfaces about the stylus tip's
        centre, then move them along their tilted outward normal. Rotating about the tip keeps its
        distance to a plane, so the start gap changes by the offset alone."""
        if "surface_offset" not in drawn and "surface_tilt" not in drawn:
            return
        r_2 = data.site_xmat[self.cols.ref.ee_site].reshape(3, 3)  # x_R, y_R, z_R at the start
        tilt = drawn.get("surface_tilt", np.zeros(2))
        rot = _rotation(tilt[0] * r_2[:, 0] + tilt[1] * r_2[:, 2])
        shift = drawn.get("surface_offset", 0.0) * (rot @ r_2[:, 1])
        centre = data.geom_xpos[self.tip]
        for k, g in enumerate(self.surfaces):
            b = model.geom_bodyid[g]
            r_b, p_b = data.xmat[b].reshape(3, 3), data.xpos[b]
            r_g = r_b @ _rotation_of_quat(self.geom_quat0[k])
            p_g = p_b + r_b @ self.geom_pos0[k]
            p_new = centre + rot @ (p_g - centre) + shift
            model.geom_pos[g] = r_b.T @ (p_new - p_b)
            model.geom_quat[g] = _quat(r_b.T @ rot @ r_g)

    def apply_calibration(self, model_kin: mujoco.MjModel, drawn: dict[str, Any]) -> None:
        """The controller's kinematic model: the tool arm's base at the true pose times the error
        ``E = (exp(rotation), offset)``, both in the base's own frame S4."""
        offset = drawn.get("base_offset", np.zeros(3))
        rotation = drawn.get("base_rotation", np.zeros(3))
        r_local = _rotation_of_quat(self.base_quat0)
        model_kin.body_pos[self.base_body] = self.base_pos0 + r_local @ offset
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, self.base_quat0, _quat(_rotation(rotation)))
        model_kin.body_quat[self.base_body] = quat


def _rotation_of_quat(quat: np.ndarray) -> np.ndarray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)
