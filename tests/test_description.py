"""The dual-arm description: what makes each arm of a model, and the check that names every part a
model lacks or has wrong."""

import dataclasses

import pytest

from dualarm_gym import robots
from dualarm_gym.description import ArmDescription, DescriptionError, DualArmDescription, by_convention
from dualarm_gym.model import load_model


@pytest.mark.parametrize(
    "make, sizes",
    [
        (lambda: load_model("table"), (7, 7)),
        (lambda: load_model("cabinet"), (7, 7)),
        (lambda: load_model("mobile_table"), (7, 7)),
        (lambda: robots.dual_arm_model("panda"), (7, 7)),
        (lambda: robots.dual_arm_model("iiwa"), (7, 7)),
        (lambda: robots.dual_arm_model("ur5e"), (6, 6)),
    ],
)
def test_our_models_are_described_by_their_names(make, sizes):
    description = by_convention(make())
    assert (description.left.n_joints, description.right.n_joints) == sizes
    assert description.arm("right").joints[0] == "right_j1"


def _lwr():
    model = load_model("table")
    return model, by_convention(model)


def test_arms_of_different_sizes_are_allowed():
    model, lwr = _lwr()
    six = dataclasses.replace(lwr.right, joints=lwr.right.joints[:6], actuators=lwr.right.actuators[:6])
    DualArmDescription(lwr.left, six).check(model)  # 7 + 6: the F/T site and tip are below j6 too


def test_every_problem_is_named_at_once():
    model, lwr = _lwr()
    left = dataclasses.replace(
        lwr.left,
        joints=("left_j1", "left_j3", "left_j2", "left_j4", "left_j5", "left_j6", "left_wrist"),
        actuators=("left_a2", *lwr.left.actuators[1:]),
        force_sensor="left_ft_torque",
        tool_body="left_flange",
    )
    right = dataclasses.replace(lwr.right, ee_site="left_ee", actuators=lwr.right.actuators[:5])
    with pytest.raises(DescriptionError) as e:
        DualArmDescription(left, right).check(model)
    text = str(e.value)
    for expected in (
        "left arm: joint 'left_wrist' does not exist in the model",
        "left arm: joint 'left_j2' is not below joint 'left_j3': list the joints from the base to the flange",
        "left arm: actuator 'left_a2' does not drive joint 'left_j1'",
        "left arm: actuator 'left_a2' does not drive joint 'left_j3'",  # j2 and j3 swapped
        "left arm: actuator 'left_a3' does not drive joint 'left_j2'",
        "left arm: sensor 'left_ft_torque' is a mjSENS_TORQUE, not a mjSENS_FORCE",
        "left arm: F/T site 'left_ft' is not on the tool body 'left_flange', which it weighs",
        "right arm: 5 actuators for 7 joints; give one motor per joint",
        "right arm: end-effector site 'left_ee' is not below the last joint 'right_j7'",
    ):
        assert expected in text, expected
    assert text.count("\n- ") == 9  # and nothing else


def test_too_few_joints_and_shared_joints_are_refused():
    model, lwr = _lwr()
    two = dataclasses.replace(lwr.left, joints=lwr.left.joints[:2], actuators=lwr.left.actuators[:2])
    with pytest.raises(DescriptionError, match=r"2 joints; an arm needs 3 at least[\s\S]*2 \+ 2 joints"):
        DualArmDescription(two, two).check(model)
    with pytest.raises(DescriptionError, match="joint 'left_j1' is in both arms"):
        DualArmDescription(
            lwr.left, dataclasses.replace(lwr.right, joints=("left_j1", *lwr.right.joints[1:]))
        ).check(model)
    with pytest.raises(DescriptionError, match="joints must be a list of names"):
        ArmDescription("left_j1", (), "b", "e", "f", "fs", "ts", "t")
    with pytest.raises(ValueError, match="unknown side 'middle'"):
        lwr.arm("middle")
