"""Loading the MuJoCo model and looking up the names the code relies on, once per model."""

from __future__ import annotations

import dataclasses
import weakref
from pathlib import Path

import mujoco
import numpy as np

from dualarm_gym import description as _description
from dualarm_gym.envs_assets import ASSETS_DIR
from dualarm_gym.errors import DualArmError, choice_error

ARMS = ("left", "right")
LWR_ARM_JOINTS = 7  # the KUKA LWR 4+'s; other arms take theirs from the model's description
# a mobile base's joints under each arm, in their dof order: <arm>_base_x, _y (slides along world
# x, y) and _yaw (a hinge about world z)
BASE_JOINT_SUFFIXES = ("x", "y", "yaw")
_MOBILE_BASE_SCENE = "mobile_table"


def scene_path(scene: str) -> Path:
    """The MJCF file of ``scene``: ``envs_assets/scene_<scene>.xml`` for a name, or the path itself
    for a path ending in ``.xml``."""
    if not isinstance(scene, str) or not scene:
        raise DualArmError(f"a scene is a name or an .xml path, got {scene!r}")
    if scene.endswith(".xml"):
        path = Path(scene).expanduser()
        if not path.is_file():
            raise DualArmError(f"no scene file at {str(path)!r}")
        return path
    path = ASSETS_DIR / f"scene_{scene}.xml"
    if not path.is_file():
        shipped = sorted(p.stem.removeprefix("scene_") for p in ASSETS_DIR.glob("scene_*.xml"))
        raise choice_error("scene", scene, shipped)
    return path


def load_model(scene: str = "table") -> mujoco.MjModel:
    """Compile the dual-arm robot in one of its scenes.

    Args:
        scene: ``"table"`` (experiment I), ``"cabinet"`` (experiment II), ``"mobile_table"``
            (experiment I's table with each arm's base on a holonomic mobile platform, eq. 4), any
            other ``envs_assets/scene_<name>.xml``, or a path to an MJCF file.

    Returns:
        The compiled ``mujoco.MjModel``.
    """
    return mujoco.MjModel.from_xml_path(str(scene_path(scene)))


@dataclasses.dataclass(frozen=True)
class ArmIndex:
    """Ids and addresses of one arm in a compiled model."""

    side: str
    joint_names: tuple[str, ...]
    qpos_adr: np.ndarray  # (n_joints,) int
    dof_adr: np.ndarray  # (n_joints,) int
    actuator_ids: np.ndarray  # (n_joints,) int
    base_body: int
    ee_site: int
    ft_site: int
    tool_body: int
    force_adr: int  # sensordata address of the 3-D force reading
    torque_adr: int  # sensordata address of the 3-D torque reading
    tip_geom: int = -1  # the geom that touches the task's surfaces (-1: none)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)


def _lookup(model: mujoco.MjModel, objtype: mujoco.mjtObj, name: str) -> int:
    idx = mujoco.mj_name2id(model, objtype, name)
    if idx < 0:
        kind = objtype.name.removeprefix("mjOBJ_").lower()
        raise DualArmError(f"{kind} {name!r} does not exist in the model; is it a dualarm_gym model?")
    return idx


_INDEX_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_BASE_DOF_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def arm_index(model: mujoco.MjModel, side: str) -> ArmIndex:
    """The :class:`ArmIndex` of ``side`` (``"left"`` or ``"right"``), computed once per model from
    its description (:func:`dualarm_gym.description.of`: a registered one, else our names)."""
    if side not in ARMS:
        raise choice_error("arm", side, ARMS)
    per_model = _INDEX_CACHE.setdefault(model, {})
    if side in per_model:
        return per_model[side]
    obj = mujoco.mjtObj
    arm = _description.of(model).arm(side)
    jids = [_lookup(model, obj.mjOBJ_JOINT, n) for n in arm.joints]
    aids = [_lookup(model, obj.mjOBJ_ACTUATOR, n) for n in arm.actuators]
    force_id = _lookup(model, obj.mjOBJ_SENSOR, arm.force_sensor)
    torque_id = _lookup(model, obj.mjOBJ_SENSOR, arm.torque_sensor)
    index = ArmIndex(
        side=side,
        joint_names=arm.joints,
        qpos_adr=np.array([model.jnt_qposadr[j] for j in jids]),
        dof_adr=np.array([model.jnt_dofadr[j] for j in jids]),
        actuator_ids=np.array(aids),
        base_body=_lookup(model, obj.mjOBJ_BODY, arm.base_body),
        ee_site=_lookup(model, obj.mjOBJ_SITE, arm.ee_site),
        ft_site=_lookup(model, obj.mjOBJ_SITE, arm.ft_site),
        tool_body=_lookup(model, obj.mjOBJ_BODY, arm.tool_body),
        force_adr=int(model.sensor_adr[force_id]),
        torque_adr=int(model.sensor_adr[torque_id]),
        tip_geom=_lookup(model, obj.mjOBJ_GEOM, arm.tip_geom) if arm.tip_geom else -1,
    )
    per_model[side] = index
    return index


def tip_geom(model: mujoco.MjModel, side: str) -> int:
    """The geom id of ``side``'s tip, the geom that touches a task's surfaces.

    Raises:
        DualArmError: the arm's description names no tip geom.
    """
    geom = arm_index(model, side).tip_geom
    if geom < 0:
        raise DualArmError(
            f"the {side} arm has no tip geom (ArmDescription.tip_geom): the arm that presses needs one"
        )
    return geom


def check_data(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Raise if ``data`` was not made from ``model``."""
    if not isinstance(model, mujoco.MjModel):
        raise DualArmError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
    if not isinstance(data, mujoco.MjData):
        raise DualArmError(f"data must be a mujoco.MjData, got {type(data).__name__}")
    if data.model is not model:
        raise DualArmError(
            f"data belongs to another model (nq={data.qpos.shape[0]}, nv={data.qvel.shape[0]}) "
            f"than the one given (nq={model.nq}, nv={model.nv}); make it with mujoco.MjData(model)"
        )


def other_arm(side: str) -> str:
    """The arm that is not ``side``."""
    if side not in ARMS:
        raise choice_error("arm", side, ARMS)
    return "right" if side == "left" else "left"


def mobile_base_dofs(model: mujoco.MjModel, arm: str) -> np.ndarray:
    """(3,) dof addresses of the mobile base joints under ``arm``: x, y, yaw; computed once per model.

    Raises:
        DualArmError: unknown ``arm``, or a model without mobile bases (such as ``"table"``).
    """
    idx = arm_index(model, arm)
    per_model = _BASE_DOF_CACHE.setdefault(model, {})
    if arm in per_model:
        return per_model[arm]
    names = tuple(f"{arm}_base_{s}" for s in BASE_JOINT_SUFFIXES)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    missing = [n for n, j in zip(names, ids, strict=True) if j < 0]
    if missing:
        raise DualArmError(
            f"the model has no mobile base joints {missing}; a mobile-base Jacobian needs joints "
            f"{list(names)} under {arm}_base, as in load_model({_MOBILE_BASE_SCENE!r})"
        )
    expected = (mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE)
    for name, j, kind in zip(names, ids, expected, strict=True):
        if model.jnt_type[j] != kind or not _is_ancestor(model, model.jnt_bodyid[j], idx.base_body):
            raise DualArmError(
                f"joint {name!r} must be a {kind.name.removeprefix('mjJNT_').lower()} joint that "
                f"carries body {arm}_base; got a {mujoco.mjtJoint(model.jnt_type[j]).name} joint on "
                f"body {model.body(model.jnt_bodyid[j]).name!r}"
            )
    dofs = np.array([model.jnt_dofadr[j] for j in ids])
    dofs.setflags(write=False)  # shared by every caller through the cache
    per_model[arm] = dofs
    return dofs


def _is_ancestor(model: mujoco.MjModel, ancestor: int, body: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return ancestor == body


class ArmIndices:
    """Which model dofs, actuators, sites and sensors of each arm the controller and the robot side
    use (the controlled columns), and the tool's weight: indices only.

    The controlled columns are the reference side's, then the tool side's. On a model with mobile
    bases (``load_model("mobile_table")``) each side's columns are its base (x, y, yaw) then its arm
    (j1..jN), as in :func:`dualarm_gym.kinematics.relative_jacobian_mobile`, and the controller uses
    ``J_RT`` (eq. 4).

    Attributes:
        reference: the reference arm (``"left"`` or ``"right"``); its end-effector is S2.
        ref, tool: the two arms' :class:`~dualarm_gym.model.ArmIndex`.
        force_axis: the relative axis that is force-controlled (1: ``y_R``).
        mobile: whether the arms ride on mobile bases.
        n: controlled columns (the two arms' joints: 14 on the LWR pair, or 20 with mobile bases).
        dofs, actuators, qpos: (n,) model dof, actuator and qpos address of each column.
        ref_dofs: slice of the model dofs of the reference side (contiguous).
        tool_base_dofs: model dofs of the tool side's base (empty without mobile bases).
        base_dofs, base_qpos: both bases' dofs and qpos addresses (empty without mobile bases).
        base_home: (len(base_dofs),) the bases' null-space home pose.
        weight: (3,) the tool's weight ``m g`` [N], world frame.
    """

    def __init__(self, model: mujoco.MjModel, reference: str = "left", force_axis: int = 1):
        self.reference = reference
        self.force_axis = force_axis
        self.ref = ref = arm_index(model, reference)
        self.tool = tool = arm_index(model, other_arm(reference))
        self.mobile = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{reference}_base_x") >= 0
        dofs, actuators, base_dofs = [], [], []
        for idx in (ref, tool):
            if self.mobile:
                base = mobile_base_dofs(model, idx.side)
                motors = [
                    mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{idx.side}_base_{s}_motor")
                    for s in ("x", "y", "yaw")
                ]
                if min(motors) < 0:
                    raise DualArmError(f"mobile base of {idx.side} arm has no motors {idx.side}_base_*_motor")
                dofs += list(base)
                actuators += motors
                base_dofs.append(np.asarray(base))
            dofs += list(idx.dof_adr)
            actuators += list(idx.actuator_ids)
        self.dofs = np.array(dofs, dtype=int)
        self.actuators = np.array(actuators, dtype=int)
        self.n = len(self.dofs)
        self.qpos = model.jnt_qposadr[model.dof_jntid[self.dofs]]
        n_ref = len(ref.dof_adr) + (3 if self.mobile else 0)
        ref_dofs = self.dofs[:n_ref]
        if not np.array_equal(ref_dofs, np.arange(ref_dofs[0], ref_dofs[0] + len(ref_dofs))):
            raise DualArmError(f"the reference side's dofs must be contiguous, got {ref_dofs}")
        self.ref_dofs = slice(int(ref_dofs[0]), int(ref_dofs[-1]) + 1)
        self.tool_base_dofs = base_dofs[1] if self.mobile else np.zeros(0, int)
        self.base_dofs = np.concatenate(base_dofs) if self.mobile else np.zeros(0, int)
        self.base_qpos = model.jnt_qposadr[model.dof_jntid[self.base_dofs]]
        self.base_home = np.zeros(len(self.base_dofs))
        self.weight = float(model.body_subtreemass[tool.tool_body]) * model.opt.gravity
        # each arm's joints (7 for the LWR; any number up to description.MAX_JOINTS): their model
        # dofs and their places among the columns, reference arm first
        self.arm_dofs = (np.asarray(ref.dof_adr), np.asarray(tool.dof_adr))
        self.arm_cols = tuple(np.array([list(self.dofs).index(d) for d in arm]) for arm in self.arm_dofs)


def place_held(model: mujoco.MjModel, data: mujoco.MjData, welds: tuple[str, ...]) -> None:
    """Put each weld's body2 (a free body) at body1's pose times the weld's relpose, at rest,
    switch the weld on, and forward ``data``."""
    for name in welds:
        eq = model.equality(name).id
        b1, b2 = model.eq_obj1id[eq], model.eq_obj2id[eq]
        joint = model.body_jntadr[b2]
        if joint < 0 or model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE:
            raise DualArmError(f"weld {name!r} holds body {model.body(b2).name!r}, which has no free joint")
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, data.xquat[b1], model.eq_data[eq, 6:10])
        adr, dof = model.jnt_qposadr[joint], model.jnt_dofadr[joint]
        data.qpos[adr : adr + 3] = data.xpos[b1] + data.xmat[b1].reshape(3, 3) @ model.eq_data[eq, 3:6]
        data.qpos[adr + 3 : adr + 7] = quat / np.linalg.norm(quat)
        data.qvel[dof : dof + 6] = 0.0
        data.eq_active[eq] = 1
    mujoco.mj_forward(model, data)


def rotation_matrices(vectors: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of (n, 3) rotation vectors [rad] (Rodrigues); exactly the
    identity for a zero vector."""
    angle = np.linalg.norm(vectors, axis=1)
    out = np.tile(np.eye(3), (len(vectors), 1, 1))
    moving = angle > 0
    if moving.any():
        k = vectors[moving] / angle[moving, None]
        cross = np.zeros((len(k), 3, 3))
        cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
        cross = cross - cross.transpose(0, 2, 1)
        s, c = np.sin(angle[moving])[:, None, None], np.cos(angle[moving])[:, None, None]
        out[moving] = np.eye(3) + s * cross + (1.0 - c) * (cross @ cross)
    return out
