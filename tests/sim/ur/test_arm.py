"""Tests for trajgen.sim.ur.arm: the servoL-following model of a UR arm (convergence, lag, hard
caps, IK
errors, stop, history)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from trajgen.drivers.errors import Singularity, Unreachable
from trajgen.drivers.ur.kinematics import UR5E, UR10E, forward, matrix_to_pose, singularity_measures
from trajgen.sim.ur.arm import HOME_JOINTS, JOINT_NAMES, SimArm


def test_home_is_documented_and_far_from_singularities() -> None:
    arm = SimArm()
    np.testing.assert_allclose(arm.joints, HOME_JOINTS)
    measures = singularity_measures(UR5E, arm.joints)
    assert float(measures.wrist) == pytest.approx(1.0)
    assert float(measures.elbow) == pytest.approx(1.0)
    assert float(measures.shoulder) > 0.4  # metres
    np.testing.assert_allclose(arm.tcp_pose(), matrix_to_pose(forward(UR5E, HOME_JOINTS)))
    np.testing.assert_allclose(arm.tool_rotation().apply([0, 0, 1]), [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(arm.tool_position(), arm.start_position)
    assert arm.time == 0.0 and len(arm.history) == 0
    assert len(JOINT_NAMES) == 6 and JOINT_NAMES[1] == "joint 2 (shoulder)"


def test_servo_follow_converges_to_a_fixed_target() -> None:
    arm = SimArm()
    q_goal = np.array(HOME_JOINTS) + np.array([0.2, -0.15, 0.1, 0.3, -0.25, 0.5])
    pose = matrix_to_pose(forward(UR5E, q_goal))
    for _ in range(1000):  # 2 s at 500 Hz
        q_target = arm.servo_l(pose)
    np.testing.assert_allclose(q_target, q_goal, atol=1e-9)
    np.testing.assert_allclose(arm.joints, q_goal, atol=1e-8)
    np.testing.assert_allclose(arm.joint_velocities, 0.0, atol=1e-6)
    np.testing.assert_allclose(arm.tcp_pose(), pose, atol=1e-8)
    assert arm.time == pytest.approx(2.0)
    history = arm.history
    assert len(history) == 1000
    # hard caps of the model: never faster or harder than the joint limits
    assert np.all(np.abs(history.joint_velocities) <= np.asarray(UR5E.joint_velocity_limits))
    assert np.all(np.abs(history.joint_accelerations) <= UR5E.joint_acceleration_limit * (1 + 1e-9))
    # little overshoot (under 5 mrad) despite the acceleration cap
    sign = np.sign(q_goal - np.array(HOME_JOINTS))
    assert np.max((history.joints - q_goal) * sign) < 5e-3


def test_large_step_is_followed_at_the_caps() -> None:
    arm = SimArm()
    goal = np.array(HOME_JOINTS) + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 3.0])
    for _ in range(1500):
        arm.servo_j(goal)
    history = arm.history
    assert np.max(np.abs(history.joint_velocities[:, 5])) == pytest.approx(math.pi)  # 180 deg/s
    assert np.max(np.abs(history.joint_accelerations)) == pytest.approx(
        UR5E.joint_acceleration_limit
    )
    np.testing.assert_allclose(arm.joints, goal, atol=1e-9)


def test_a_moving_target_is_followed_one_lookahead_time_behind() -> None:
    arm = SimArm(lookahead_time=0.05)
    speed = 0.5
    q0 = arm.joints
    for k in range(1, 751):
        arm.servo_j(q0 + np.array([0, 0, 0, 0, 0, speed * k / 500.0]))
    lag = (q0[5] + speed * 1.5) - arm.joints[5]
    assert lag == pytest.approx(speed * 0.05, rel=0.1)  # about speed * lookahead_time
    assert arm.joint_velocities[5] == pytest.approx(speed, rel=1e-6)
    np.testing.assert_allclose(arm.demanded_joint_velocities, [0, 0, 0, 0, 0, speed], atol=1e-9)


def test_tool_orientation_commands_keep_the_start_position() -> None:
    arm = SimArm()
    start = arm.tool_rotation()
    for k in range(1, 301):
        arm.servo_orientation(start * Rotation.from_rotvec([0.0, 0.0, 0.4 * k / 500.0]))
    np.testing.assert_allclose(arm.tool_position(), arm.start_position, atol=1e-12)
    # a rotation about the tool z axis is a pure wrist-3 motion
    np.testing.assert_allclose(arm.joints[:5], np.array(HOME_JOINTS)[:5], atol=1e-12)
    elsewhere = [0.3, -0.2, 0.4]
    pose = arm.pose_for(start, elsewhere)
    np.testing.assert_allclose(pose[:3], elsewhere)
    np.testing.assert_allclose(pose[3:], start.as_rotvec())


def test_long_commands_run_several_controller_ticks() -> None:
    arm = SimArm(rate=500.0)
    arm.servo_j(np.array(HOME_JOINTS) + 0.01, dt=0.008)
    assert arm.ticks == 4 and arm.time == pytest.approx(0.008)
    arm.step(0.004)
    assert arm.ticks == 6
    np.testing.assert_allclose(arm.demanded_joint_velocities, 0.0)


def test_ik_errors_propagate_and_the_arm_does_not_move() -> None:
    arm = SimArm()
    before = arm.joints
    far = np.array([2.0, 0.0, 0.5, 0.0, math.pi, 0.0])
    with pytest.raises(Unreachable, match="unreachable"):
        arm.servo_l(far)
    # tool z along -x at the position where wrist 2 (q5) = 0: a wrist singularity
    q_sing = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0, 0.0])
    singular_pose = matrix_to_pose(forward(UR5E, q_sing))
    with pytest.raises(Singularity) as info:
        arm.servo_l(singular_pose)
    assert info.value.kind == "wrist"
    np.testing.assert_array_equal(arm.joints, before)
    assert arm.ticks == 0


def test_stop_decelerates_at_the_limit_and_holds() -> None:
    arm = SimArm()
    goal = np.array(HOME_JOINTS) + np.array([1.0, 0, 0, 0, 0, 0])
    for _ in range(150):
        arm.servo_j(goal)
    speed = abs(arm.joint_velocities[0])
    assert speed > 1.0
    elapsed = arm.stop()
    assert elapsed == pytest.approx(speed / UR5E.joint_acceleration_limit, abs=2 * arm.period)
    np.testing.assert_array_equal(arm.joint_velocities, 0.0)
    held = arm.joints
    for _ in range(50):
        arm.step()
    np.testing.assert_allclose(arm.joints, held, atol=1e-15)
    np.testing.assert_array_equal(arm.target_joints, held)


def test_model_by_name_history_length_and_reset() -> None:
    arm = SimArm("UR10e", history_length=3)
    assert arm.model is UR10E
    for _ in range(5):
        arm.step()
    assert len(arm.history) == 3
    arm.reset()
    assert arm.time == 0.0 and len(arm.history) == 0


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="unknown UR model"):
        SimArm("ur7")
    with pytest.raises(TypeError):
        SimArm(3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="lookahead_time"):
        SimArm(lookahead_time=0.0)
    with pytest.raises(ValueError, match="gain"):
        SimArm(gain=-1.0)
    with pytest.raises(ValueError, match="rate"):
        SimArm(rate=float("nan"))
    with pytest.raises(ValueError, match="home_joints"):
        SimArm(home_joints=[0.0] * 5)
    with pytest.raises(ValueError, match="singularity"):
        SimArm(home_joints=[0.0, -1.0, 1.0, 0.0, 0.0, 0.0])  # q5 = 0
    with pytest.raises(ValueError, match="history_length"):
        SimArm(history_length=0)
    arm = SimArm()
    with pytest.raises(ValueError, match="dt"):
        arm.servo_j(arm.joints, dt=0.0)
    with pytest.raises(ValueError, match="q_target"):
        arm.servo_j([0.0, 1.0])
    with pytest.raises(TypeError):
        arm.pose_for(Rotation.identity(2))
    with pytest.raises(ValueError, match="position"):
        arm.pose_for(Rotation.identity(), [0.0, 0.0])


def test_history_keeps_the_last_ticks_across_blocks() -> None:
    """The history is kept in blocks of ticks: a bounded one is the tail of an unbounded one."""
    bounded, full = SimArm(history_length=300), SimArm()
    for k in range(1000):
        target = np.asarray(HOME_JOINTS) + 0.05 * np.sin(0.01 * k)
        bounded.servo_j(target, 0.002)
        full.servo_j(target, 0.002)
    short, long = bounded.history, full.history
    assert len(short) == 300 and len(long) == 1000
    for name in ("t", "joints", "joint_velocities", "joint_accelerations", "target_joints"):
        assert np.array_equal(getattr(short, name), getattr(long, name)[-300:])
    assert long.t[-1] == full.time
