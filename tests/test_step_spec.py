"""One description of a step: the spec and the robot side fill every setting of the C context by
name, and the numpy reference reads the same spec."""

import dataclasses

import numpy as np
import pytest

from dualarm_gym import native
from dualarm_gym.envs import DualArmEnv
from dualarm_gym.step_spec import StepSpec

# set by NativeStep with the pointers they go with (the noise block's length)
WITH_POINTERS = {"noise_len"}
# the task's relative start orientation and the target table's length, set at each reset
# (NativeStep.set_task_state)
TASK_STATE = {"n_targets", "r_rel0"}


def _settings():
    """The context's settings: its fields before the episode state (``step_count`` onwards), but
    the pointers."""
    kinds = native.load().Context._kinds_
    names = [name for name, _ in kinds]
    return {name for name, kind in kinds[: names.index("step_count")] if kind != "P"}


@pytest.mark.parametrize("task", ["table", "cabinet", "mobile_table"])
def test_the_spec_and_the_robot_side_fill_every_setting_of_the_context_by_name(task):
    env = DualArmEnv(task=task, robot="fri", conditions="all", split="train")
    spec_fields = set(env.step_spec.context_fields())
    robot_fields = set(env.robot.context_fields())
    assert not spec_fields & robot_fields, "one owner per field"
    assert spec_fields | robot_fields | WITH_POINTERS | TASK_STATE == _settings()
    env.close()


def test_the_context_holds_the_spec_values():
    env = DualArmEnv(task="cabinet", gains="tuned", jacobian="JR_prime")
    ctx = env.native.ctx
    for name, value in env.step_spec.context_fields().items():
        value = np.ravel(value)
        np.testing.assert_array_equal(getattr(ctx, name)[: len(value)], value, err_msg=name)
    env.close()


def test_an_unknown_or_oversized_field_is_an_error():
    env = DualArmEnv(task="table")
    with pytest.raises(ValueError, match="no field 'kf_typo'"):
        env.native.set_fields({"kf_typo": 1.0})
    with pytest.raises(ValueError, match="'kp' holds 6 values"):
        env.native.set_fields({"kp": np.zeros(7)})
    env.close()


def test_the_spec_is_frozen_and_both_backends_read_it():
    env = DualArmEnv(task="table", gains="tuned", backend="numpy")
    spec = env.step_spec
    assert isinstance(spec, StepSpec)
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.gains = None  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        spec.action_map[0, 0] = 1.0
    assert env.controller.gains is spec.gains and env.task is spec.task and env.dt == spec.dt
    env.close()
