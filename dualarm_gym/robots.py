"""Other arms on our torso: each shipped arm model mounted twice, as a dual-arm with our names.

The arms (``envs_assets/robots/<arm>/arm.xml``, from robosuite 1.5.2; see
``envs_assets/robots/README.md``) are attached at the two base frames of ``envs_assets/robot.xml``
(the KUKA LWR pair's torso mount) and get the LWR pair's F/T sensor and tool on their flanges, so
that :func:`dualarm_gym.model.arm_index` finds the same names in them:

- bodies ``<side>_base`` (the arm's root, at robot.xml's ``<side>_base`` frame), ``<side>_link1``
  .. ``<side>_linkN``, ``<side>_flange`` (the source's gripper mount) and ``<side>_tool``;
- joints ``<side>_j1`` .. ``<side>_jN`` and motors ``<side>_a1`` .. ``<side>_aN`` (the source's
  torque limits as ctrlrange);
- sites ``<side>_flange``, ``<side>_ft`` (the F/T sensor frame, at the flange) and ``<side>_ee``
  (the stylus tip sphere's centre); sensors ``<side>_ft_force`` and ``<side>_ft_torque``.

Only the two stylus tips collide, as in robot.xml. The models hold the robot alone, no scene.
"""

from __future__ import annotations

import mujoco

from dualarm_gym.envs_assets import ASSETS_DIR
from dualarm_gym.errors import choice_error

ARM_MODELS = ("panda", "iiwa", "ur5e")
ROBOTS_DIR = ASSETS_DIR / "robots"

# The torso and the two base frames of envs_assets/robot.xml (degrees, as there; its eulerseq is
# MJCF's default "xyz"), its simulation options and the geoms' defaults (no contacts, no mass).
# tests/test_robots.py compares the compiled frames with robot.xml's.
_MOUNT_XML = """
<mujoco model="dualarm_{arm}">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="5" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0" density="0" group="1"/>
  </default>
  <worldbody>
    <body name="torso" pos="0 0 1.2">
      <geom type="box" size="0.08 0.1 0.25" pos="0 0 -0.3" rgba="0.3 0.3 0.35 1"/>
      <geom type="box" size="0.16 0.08 0.05" pos="0 0 -0.03" rgba="0.3 0.3 0.35 1"/>
      <frame name="left_mount" pos="0.11 0 0" euler="0 60 30"/>
      <frame name="right_mount" pos="-0.11 0 0" euler="0 -60 150"/>
    </body>
  </worldbody>
</mujoco>
"""

# robot.xml's <side>_tool with its classes: the F/T sensor's site and the tool it weighs (sensor
# housing, gripper jaws, stylus, tip); attached at each flange with the prefix "<side>_".
_TOOL_XML = """
<mujoco model="tool">
  <default>
    <geom contype="0" conaffinity="0" density="0" group="1"/>
    <default class="ft_sensor">
      <geom rgba="0.25 0.25 0.3 1"/>
    </default>
    <default class="gripper">
      <geom rgba="0.5 0.5 0.55 1"/>
    </default>
    <default class="stylus">
      <geom type="capsule" rgba="0.8 0.8 0.8 1"/>
    </default>
    <default class="tip">
      <geom type="sphere" contype="2" conaffinity="1" condim="3" friction="0.3 0.005 0.0001"
            solref="0.01 1" solimp="0 0.9 0.005" rgba="0.1 0.1 0.1 1" group="0"/>
    </default>
  </default>
  <worldbody>
    <body name="tool">
      <site name="ft" size="0.01" rgba="0.2 0.2 0.9 1"/>
      <inertial pos="0 0 0.06" mass="0.45" diaginertia="0.0008 0.0008 0.0003"/>
      <geom class="ft_sensor" size="0.04 0.0175" pos="0 0 0.0175" type="cylinder"/>
      <geom class="gripper" size="0.035 0.012 0.015" pos="0 0 0.05" type="box"/>
      <geom class="gripper" size="0.006 0.01 0.025" pos="0.03 0 0.09" type="box"/>
      <geom class="gripper" size="0.006 0.01 0.025" pos="-0.03 0 0.09" type="box"/>
      <geom class="stylus" size="0.008" fromto="0 0 0.065 0 0 0.13"/>
      <geom name="tip" class="tip" size="0.015" pos="0 0 0.13"/>
      <site name="ee" pos="0 0 0.13" size="0.012" rgba="0.9 0.1 0.1 0.6"/>
    </body>
  </worldbody>
  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
  </sensor>
</mujoco>
"""


def arm_spec(arm: str) -> mujoco.MjSpec:
    """The single arm ``arm`` as shipped: ``envs_assets/robots/<arm>/arm.xml``.

    Args:
        arm: one of :data:`ARM_MODELS`.

    Returns:
        A fresh ``mujoco.MjSpec`` whose mesh files are absolute paths (it compiles from any
        directory and after being attached to another spec).

    Raises:
        ConfigError: ``arm`` is not one of :data:`ARM_MODELS`.
    """
    if arm not in ARM_MODELS:
        raise choice_error("arm model", arm, ARM_MODELS)
    path = ROBOTS_DIR / arm / "arm.xml"
    spec = mujoco.MjSpec.from_file(str(path))
    mesh_dir = path.parent / spec.meshdir
    for mesh in spec.meshes:
        mesh.file = str(mesh_dir / mesh.file)
    spec.meshdir = ""
    return spec


def dual_arm_spec(arm: str) -> mujoco.MjSpec:
    """Two ``arm`` arms on our torso, with our names, F/T sensors and tools (module docstring).

    Args:
        arm: one of :data:`ARM_MODELS`.

    Returns:
        The uncompiled ``mujoco.MjSpec`` (add a scene to it, or compile it with ``.compile()``).

    Raises:
        ConfigError: ``arm`` is not one of :data:`ARM_MODELS`.
    """
    if arm not in ARM_MODELS:
        raise choice_error("arm model", arm, ARM_MODELS)
    spec = mujoco.MjSpec.from_string(_MOUNT_XML.format(arm=arm))
    for side in ("left", "right"):
        # each side gets its own copy: attaching moves the child's elements into the parent
        spec.attach(arm_spec(arm), prefix=f"{side}_", frame=spec.frame(f"{side}_mount"))
        flange = spec.body(f"{side}_flange")
        spec.attach(mujoco.MjSpec.from_string(_TOOL_XML), prefix=f"{side}_", frame=flange.add_frame())
    return spec


def dual_arm_model(arm: str) -> mujoco.MjModel:
    """The compiled :func:`dual_arm_spec` of ``arm``.

    Args:
        arm: one of :data:`ARM_MODELS`.

    Returns:
        The ``mujoco.MjModel``: 2 N joints (N = 7 for ``"panda"`` and ``"iiwa"``, 6 for
        ``"ur5e"``), 2 N motors, 4 sensors.

    Raises:
        ConfigError: ``arm`` is not one of :data:`ARM_MODELS`.
    """
    return dual_arm_spec(arm).compile()
