"""Tests for trajgen.sim.dynamixel.head: the pan-tilt servo model (caps, quantised encoders,
multi-turn pan, tilt
faults, streaming lag, stop)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from trajgen.drivers.dynamixel.geometry import XM430_W350, PanTiltModel, pan_tilt_to_rotation
from trajgen.drivers.errors import Unreachable
from trajgen.sim.dynamixel.head import AXIS_NAMES, SimPanTilt, TiltOutOfRange
from trajgen.sim.dynamixel.motion import profile_ramp, profile_step

TICK = 2.0 * math.pi / 4096


def test_home_and_encoder_readings() -> None:
    head = SimPanTilt(home=(0.3, -0.2))
    assert AXIS_NAMES == ("pan", "tilt")
    assert head.rate == 100.0 and head.period == pytest.approx(0.01)
    np.testing.assert_allclose(head.positions, [0.3, -0.2])
    # what the encoders read is on the 4096-per-turn grid, tick 2048 at 0 rad
    pan_ticks, tilt_ticks = head.present_ticks
    assert pan_ticks == 2048 + round(0.3 / TICK) and tilt_ticks == 2048 + round(-0.2 / TICK)
    np.testing.assert_allclose(head.present_position, np.round(np.array([0.3, -0.2]) / TICK) * TICK)
    assert abs(head.pan - 0.3) <= TICK / 2 and abs(head.tilt + 0.2) <= TICK / 2
    expected = pan_tilt_to_rotation(head.pan, head.tilt)
    assert (head.rotation().inv() * expected).magnitude() < 1e-12
    assert SimPanTilt().present_ticks == (2048, 2048)


def test_a_step_goal_is_reached_at_the_servo_caps() -> None:
    head = SimPanTilt()
    head.command(2.0, 1.0)
    for _ in range(200):
        head.step()
    history = head.history
    assert np.max(np.abs(history.velocities)) == pytest.approx(XM430_W350.max_velocity)
    accelerations = np.diff(history.velocities, axis=0) * head.control_rate
    assert np.max(np.abs(accelerations)) <= XM430_W350.max_acceleration * (1 + 1e-9)
    np.testing.assert_allclose(head.goals, np.round(np.array([2.0, 1.0]) / TICK) * TICK)
    assert np.max(np.abs(head.positions - head.goals)) < 1e-9
    assert np.max(np.abs(head.present_position - head.goals)) == 0.0
    assert np.max(history.positions - head.goals) < 2 * TICK  # overshoot under two ticks
    # time-optimal-ish: a 2 rad pan takes about 2 / v + v / a
    v, a = XM430_W350.max_velocity, XM430_W350.max_acceleration
    reached = history.t[np.argmax(np.abs(history.positions[:, 0] - head.goals[0]) < TICK)]
    assert reached == pytest.approx(2.0 / v + v / a, rel=0.05)


def test_goals_are_quantised_to_encoder_ticks() -> None:
    head = SimPanTilt()
    head.command(0.4 * TICK, -0.4 * TICK)
    for _ in range(10):
        head.step()
    np.testing.assert_array_equal(head.goals, [0.0, 0.0])
    assert head.present_ticks == (2048, 2048)


def test_pan_is_multi_turn() -> None:
    head = SimPanTilt()
    goal = 3.0 * 2.0 * math.pi + 0.5
    head.command(goal, 0.0)
    for _ in range(600):
        head.step()
    assert head.pan == pytest.approx(goal, abs=TICK)
    assert head.present_ticks[0] > 4096 * 3  # Extended Position Mode: beyond one turn


def test_a_streamed_goal_is_followed_one_command_period_behind() -> None:
    head = SimPanTilt()
    speed = 1.0
    for k in range(1, 201):
        head.command(speed * k * head.period, 0.1 * math.sin(k * head.period))
    # the head reaches each goal at the end of its command period (within the grid)
    assert abs(head.positions[0] - speed * 200 * head.period) < 2 * TICK
    assert abs(head.velocities[0] - speed) < 0.2  # goal steps are whole ticks: 6 or 7 per period
    assert np.max(np.abs(head.history.velocities[:, 0])) <= XM430_W350.max_velocity


def test_tilt_outside_the_range_is_a_fault_not_clamped() -> None:
    model = PanTiltModel("narrow", -math.pi / 4, math.pi / 4, 4.0, 20.0)
    head = SimPanTilt(model, home=(0.0, 0.2))
    before = head.goals
    with pytest.raises(
        TiltOutOfRange, match=r"tilt goal 0\.9 rad .* outside the tilt range"
    ) as info:
        head.command(0.1, 0.9)
    assert isinstance(info.value, Unreachable)
    assert info.value.tilt == 0.9 and info.value.tilt_max == pytest.approx(math.pi / 4)
    np.testing.assert_array_equal(head.goals, before)  # the goal is refused, not clamped
    assert head.time == 0.0
    head.command(0.1, -math.pi / 4)  # the range is inclusive
    with pytest.raises(TiltOutOfRange):
        SimPanTilt(model, home=(0.0, 1.0))
    copy = pickle.loads(pickle.dumps(info.value))
    assert isinstance(copy, TiltOutOfRange) and str(copy) == str(info.value)


def test_stop_brakes_at_the_acceleration_cap() -> None:
    head = SimPanTilt()
    head.command(10.0, 0.0, dt=1.0)
    speed = head.velocities[0]
    assert speed == pytest.approx(XM430_W350.max_velocity)
    elapsed = head.stop()
    assert elapsed == pytest.approx(speed / XM430_W350.max_acceleration, abs=2e-3)
    np.testing.assert_array_equal(head.velocities, 0.0)
    held = head.present_position
    for _ in range(20):
        head.step()
    np.testing.assert_array_equal(head.present_position, held)


def test_history_length_reset_and_bad_arguments() -> None:
    head = SimPanTilt(history_length=5)
    head.command(0.1, 0.0)  # 10 internal ticks
    assert len(head.history) == 5
    head.reset((1.0, 0.0))
    assert head.time == 0.0 and len(head.history) == 0
    np.testing.assert_allclose(head.positions, [1.0, 0.0])
    with pytest.raises(TypeError):
        SimPanTilt("XM430")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="rate"):
        SimPanTilt(rate=0.0)
    with pytest.raises(ValueError, match="home"):
        SimPanTilt(home=(0.0,))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        head.command(float("nan"), 0.0)
    with pytest.raises(ValueError, match="dt"):
        head.command(0.0, 0.0, dt=-1.0)


@settings(max_examples=100, deadline=None)
@given(
    st.floats(-10.0, 10.0), st.floats(-5.0, 5.0), st.floats(-10.0, 10.0), st.floats(-3.0, 3.0),
    st.floats(-50.0, 50.0), st.integers(1, 20), st.sampled_from([20.0, 2.0, math.inf]),
)
def test_profile_ramp_is_profile_step_repeated(
    x: float, v: float, start: float, delta: float, feedforward: float, n: int, amax: float
) -> None:
    """The head's one-loop ramp gives, float for float, the servo law step after step."""
    h = 1e-3
    xs, vs = profile_ramp(x, v, start, delta, feedforward, n, 4.8, amax, h)
    for i in range(1, n + 1):
        _, v = profile_step(x, v, start + delta * (i / n), feedforward, 4.8, amax, h)
        x = x + v * h
        assert (xs[i - 1], vs[i - 1]) == (x, v)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-40.0, 40.0, allow_nan=False), min_size=1, max_size=50))
def test_vectorised_quantisation_is_the_per_angle_one(angles: list[float]) -> None:
    """The driver quantises the encoder readings of a batch at once: the same floats."""
    from trajgen.sim.dynamixel.head import _quantised, quantised

    angles += [0.0, -0.0, math.pi / 4096, -math.pi / 4096]  # zeros and half ticks
    got = quantised(np.array(angles), 4096)
    want = np.array([_quantised(a, 4096) for a in angles])
    assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))
