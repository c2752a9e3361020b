"""YuMi kinematics and the motion gate: FK matches the reference pose, IK rejects what the arm cannot do."""

import numpy as np
import pytest

from server.robot.faults import JointLimit, NearSingularity, RobotFault, Unreachable
from server.robot.yumi.kinematics import (
    L_NICE_STATE,
    R_NICE_STATE,
    ArmKinematics,
    KinematicsConfig,
    down_orientation,
)


def test_fk_of_the_nice_state_is_the_reference_pose():
    flange = ArmKinematics("left", KinematicsConfig(tcp_offset_m=0.0))
    p, r = flange.fk(L_NICE_STATE)
    np.testing.assert_allclose(p, [0.5, 0.2, 0.256], atol=2e-3)
    np.testing.assert_allclose(r, down_orientation(0.0), atol=1e-2)
    tcp, _ = ArmKinematics("left").fk(L_NICE_STATE)
    assert tcp[2] == pytest.approx(0.256 - 0.1325, abs=2e-3)


def test_right_arm_nice_state_mirrors_the_left():
    pl, _ = ArmKinematics("left").fk(L_NICE_STATE)
    pr, _ = ArmKinematics("right").fk(R_NICE_STATE)
    np.testing.assert_allclose(pr, pl * [1, -1, 1], atol=0.01)


def test_jacobian_matches_finite_differences_and_zero_pose_is_singular():
    arm = ArmKinematics("left")
    q = L_NICE_STATE
    jac = arm.jacobian(q)
    eps = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        dp = (arm.fk(q + dq)[0] - arm.fk(q - dq)[0]) / (2 * eps)
        np.testing.assert_allclose(jac[:3, i], dp, atol=1e-5)
    assert arm.sigma_min(np.zeros(7)) < 1e-9
    assert arm.manipulability(q) > 0.01


@pytest.mark.parametrize("side", ["left", "right"])
def test_reachable_targets_give_valid_solutions(side):
    arm = ArmKinematics(side)
    sign = 1 if side == "left" else -1
    for x, y, z in [(0.4, 0.2, 0.1), (0.3, 0.3, 0.05), (0.45, 0.0, 0.3), (0.55, 0.1, 0.05)]:
        target = np.array([x, sign * y, z])
        q = arm.check_target(target, yaw=0.3)
        p, _ = arm.fk(q)
        np.testing.assert_allclose(p, target, atol=2e-3)
        assert ((q >= arm.lower) & (q <= arm.upper)).all()


@pytest.mark.parametrize(
    "target",
    [(0.75, 0.0, 0.05), (0.68, 0.1, 0.05), (0.62, -0.3, 0.05), (0.2, -0.55, 0.05), (0.45, 0.55, 0.05)],
)
def test_unreachable_targets_raise_a_typed_fault(target):
    with pytest.raises(Unreachable) as err:
        ArmKinematics("left").check_target(np.array(target))
    assert isinstance(err.value, RobotFault) and err.value.failure_mode == "F"
    assert "left arm cannot reach" in str(err.value)


def test_solutions_at_a_joint_limit_are_refused():
    wary = ArmKinematics("left", KinematicsConfig(joint_margin_rad=np.radians(100)))  # wider than joint 2 allows
    with pytest.raises(JointLimit) as err:
        wary.check_target(np.array([0.4, 0.2, 0.1]))
    assert err.value.joint.startswith("joint_")


def test_targets_above_the_reach_are_refused():
    with pytest.raises(Unreachable):
        ArmKinematics("left").check_target(np.array([0.3, 0.1, 0.79]))


def test_near_singular_solutions_are_refused():
    strict = ArmKinematics("left", KinematicsConfig(sigma_min_limit=0.5))
    with pytest.raises(NearSingularity) as err:
        strict.check_target(np.array([0.4, 0.2, 0.1]))
    assert 0 < err.value.sigma_min < 0.5
