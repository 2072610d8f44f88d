"""Tests for trajgen.timing.switch: from a moving loop into a new one without a jump."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from trajgen import quaternion as quat
from trajgen.errors import LimitError
from trajgen.limits import Limits
from trajgen.splines import CatmullRom, CumulativeBSpline
from trajgen.timing import retime
from trajgen.timing.switch import Switch, plan_switch, stricter
from trajgen.trajectory import Trajectory

RATE = 200.0
LIM = Limits(1.0, 2.0)
JLIM = Limits(1.0, 2.0, 20.0)


def keys(n: int, seed: int, spread: float = 0.4) -> Rotation:
    rng = np.random.default_rng(seed)
    return Rotation.from_rotvec(rng.normal(size=(n, 3)) * spread)


def moved(k: Rotation, seed: int, by: float = 0.05) -> Rotation:
    """The keys, each turned by about `by` rad (a user nudging keys)."""
    rng = np.random.default_rng(seed)
    return Rotation.from_rotvec(rng.normal(size=(len(k), 3)) * by) * k


def loop(k: Rotation, lim: Limits, *, period: float | None = None, closed: bool = True,
         jerk: bool = False) -> Trajectory:
    path = CumulativeBSpline.interpolate(k, closed=closed) if jerk else CatmullRom(k, closed=closed)
    # live loops are planned with LIVE_MARGIN of room (see trajgen.drivers.live)
    return retime(path, lim, rate=RATE, period=period, margin=0.01).sample(RATE)


def stream(old: Trajectory, sw: Switch, new: Trajectory, after: int = 60) -> Trajectory:
    """What a streamer sends: old samples up to the switch, the transition, then the new loop."""
    m_old, m_new = len(old), len(new)
    before = [i % m_old for i in range(max(0, sw.index - 60), sw.index)]
    nxt = [(sw.entry + i) % m_new if new.closed else min(sw.entry + i, m_new - 1)
           for i in range(after)]
    tr = sw.transition
    q = np.concatenate([old.quat_xyzw[before], tr.quat_xyzw, new.quat_xyzw[nxt]])
    w = np.concatenate([old.angular_velocity[before], tr.angular_velocity,
                        new.angular_velocity[nxt]])
    a = np.concatenate([old.angular_acceleration[before], tr.angular_acceleration,
                        new.angular_acceleration[nxt]])
    t = np.arange(len(q)) / RATE
    return Trajectory(t, quat.align_signs(q), w, a, rate=RATE)


def assert_smooth(s: Trajectory, lim: Limits) -> None:
    """Within `lim` (analytic values and finite differences of the samples): no jump."""
    report = s.verify(lim, oversample=None)
    assert report.ok, str(report)
    step = quat.relative_angle(s.quat_xyzw[1:], s.quat_xyzw[:-1])
    assert float(np.max(step)) <= lim.max_angular_velocity / RATE * (1 + 1e-6)


def test_stricter_takes_the_tighter_of_each() -> None:
    a, b = Limits(1.0, 5.0, None, per_axis=True), Limits(2.0, 3.0, 30.0)
    s = stricter(a, b)
    assert (s.max_angular_velocity, s.max_angular_acceleration, s.max_angular_jerk) == (
        1.0, 3.0, 30.0)
    assert s.per_axis is False  # a norm bound is within the per-axis one too


def fixed_period(k: Rotation, lim: Limits, slack: float = 1.3) -> float:
    """A whole-tick period `slack` times the time-optimal one (a loop with room to spare)."""
    optimal = retime(CatmullRom(k, closed=True), lim).duration
    return round(slack * optimal * RATE) / RATE


@pytest.mark.parametrize("index", [0, 137, 1001, 5 * 400 + 3])
def test_moved_keys_join_directly_without_a_jump(index: int) -> None:
    k = keys(8, 1)
    period = fixed_period(k, LIM)
    old, new = loop(k, LIM, period=period), loop(moved(k, 2), LIM, period=period)
    sw = plan_switch(old, index, new, LIM, LIM)
    assert sw.kind == "direct"
    assert 0.0 < sw.duration < 2.0
    # the first transition sample is the old state at the switch
    i = index % len(old)
    assert quat.relative_angle(sw.transition.quat_xyzw[0], old.quat_xyzw[i]) < 1e-9
    np.testing.assert_allclose(sw.transition.angular_velocity[0], old.angular_velocity[i],
                               atol=1e-6)
    assert 0 <= sw.entry < len(new)
    assert sw.phase == pytest.approx(float(new.t[sw.entry]))
    assert_smooth(stream(old, sw, new), LIM)


def test_jerk_limited_join_keeps_the_jerk_limit() -> None:
    k = keys(6, 3, 0.2)
    old, new = loop(k, JLIM, jerk=True), loop(moved(k, 4, 0.03), JLIM, jerk=True)
    index = len(old) // 3
    sw = plan_switch(old, index, new, JLIM, JLIM)
    assert sw.kind == "direct"
    tr = sw.transition
    assert tr.verify(JLIM).ok
    assert_smooth(stream(old, sw, new), JLIM)


def test_only_the_period_changed_enters_at_the_same_point_of_the_path() -> None:
    k = keys(8, 5)
    old = loop(k, LIM)
    new = loop(k, LIM, period=1.5 * old.duration)
    index = 250
    sw = plan_switch(old, index, new, LIM, LIM, phase="same")
    assert sw.kind == "direct"
    assert old.s is not None and new.s is not None
    # entered at the path parameter the old loop was at, advanced by the transition's length
    start = (sw.entry - len(sw.transition)) % len(new)
    lo, hi = CatmullRom(k, closed=True).domain
    period = hi - lo
    gap = abs((float(new.s[start]) - float(old.s[index]) + period / 2) % period - period / 2)
    assert gap < 0.01 * period
    assert_smooth(stream(old, sw, new), LIM)
    assert plan_switch(old, index, new, LIM, LIM, phase="auto").entry == sw.entry


def test_nearest_phase_is_near_the_current_state() -> None:
    k = keys(8, 6)
    period = fixed_period(k, LIM)
    old = loop(k, LIM, period=period)
    new = loop(moved(k, 7, 0.02), LIM, period=period)
    index = 321
    sw = plan_switch(old, index, new, LIM, LIM, phase="nearest")
    assert sw.kind == "direct"
    start = (sw.entry - len(sw.transition)) % len(new)
    angle = float(quat.relative_angle(new.quat_xyzw[start], old.quat_xyzw[index]))
    assert angle < 0.1


def test_lower_limits_go_through_a_stop_on_the_old_path() -> None:
    k = keys(8, 8)
    old = loop(k, LIM)
    slow = Limits(0.3, 0.6)
    new = loop(moved(k, 9), slow)
    index = 400
    # the old loop moves faster than the new limits allow here: no direct join exists
    assert float(np.linalg.norm(old.angular_velocity[index])) > slow.max_angular_velocity
    sw = plan_switch(old, index, new, LIM, slow)
    assert sw.kind == "via-stop"
    s = stream(old, sw, new)
    assert_smooth(s, LIM)
    speeds = np.linalg.norm(sw.transition.angular_velocity, axis=1)
    assert float(np.min(speeds)) == 0.0  # it came to rest on the way
    # after the stop, everything is within the new (stricter) limits
    rest = int(np.argmin(speeds))
    assert float(np.max(speeds[rest:])) <= slow.max_angular_velocity * (1 + 1e-9)
    with pytest.raises(LimitError, match="no direct join"):
        plan_switch(old, index, new, LIM, slow, allow_stop=False)


def test_closed_to_open_and_open_to_closed() -> None:
    k = keys(5, 10)
    old = loop(k, LIM, period=fixed_period(k, LIM))
    once = loop(moved(k, 11), LIM, closed=False)
    sw = plan_switch(old, 120, once, LIM, LIM)
    # an open trajectory is entered at its start (the transition may cover some of it)
    assert 0 <= sw.entry < len(once)
    assert sw.entry == 0 or sw.kind == "direct"
    assert_smooth(stream(old, sw, once), LIM)
    # from the open one (mid-way) into a loop
    sw2 = plan_switch(once, len(once) // 2, old, LIM, LIM)
    assert_smooth(stream(once, sw2, old), LIM)


def test_bad_arguments_are_named() -> None:
    k = keys(5, 12)
    old = loop(k, LIM)
    with pytest.raises(ValueError, match="rate"):
        other = retime(CatmullRom(k, closed=True), LIM, rate=100.0).sample(100.0)
        plan_switch(old, 0, other, LIM, LIM)
    with pytest.raises(ValueError, match="Timing"):
        plan_switch(old, 0, Trajectory.from_arrays(old.t, old.quat_xyzw, old.angular_velocity,
                                                   old.angular_acceleration, rate=RATE,
                                                   closed=True), LIM, LIM)
    with pytest.raises(ValueError, match="phase"):
        plan_switch(old, 0, old, LIM, LIM, phase="middle")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="out of range"):
        plan_switch(old, -1, old, LIM, LIM)


def test_time_optimal_loops_at_their_limits_still_switch_without_a_jump() -> None:
    # a time-optimal loop rides its acceleration limit: little room for a direct join, so
    # the switch may go through a stop; either way nothing jumps or exceeds the limits
    k = keys(8, 1)
    old, new = loop(k, LIM), loop(moved(k, 2), LIM)
    for index in (0, 600, 3 * len(old) + 11):
        sw = plan_switch(old, index, new, LIM, LIM)
        assert_smooth(stream(old, sw, new), LIM)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**20), where=st.floats(0.0, 3.0), by=st.floats(0.0, 0.15),
       optimal=st.booleans())
def test_random_edits_at_random_samples_never_jump(
    seed: int, where: float, by: float, optimal: bool
) -> None:
    k = keys(6, seed, 0.35)
    period = None if optimal else fixed_period(k, LIM)
    old = loop(k, LIM, period=period)
    new = loop(moved(k, seed + 1, by), LIM, period=period)
    index = int(where * len(old))
    sw = plan_switch(old, index, new, LIM, LIM)
    assert_smooth(stream(old, sw, new), LIM)


@pytest.mark.parametrize("change", ["period", "limits"])
def test_a_same_path_timing_change_joins_directly_from_every_tick(change: str) -> None:
    # only the timing changed (a longer period, or lower limits): the switch blends the two
    # timings along the path; from ticks where the old loop is over the new limits it waits
    # for a later tick rather than stopping, so it never depends on the tick first asked for
    k = keys(8, 13)
    old = loop(k, LIM)
    slow = Limits(0.7 * LIM.max_angular_velocity, LIM.max_angular_acceleration)
    new = loop(k, LIM, period=1.6 * old.duration) if change == "period" else loop(k, slow)
    new_lim = LIM if change == "period" else slow
    path = CatmullRom(k, closed=True)
    for index in np.linspace(0, 2 * len(old), 17).round().astype(int):
        sw = plan_switch(old, int(index), new, LIM, new_lim)
        assert sw.kind == "direct", index
        assert sw.index >= index
        assert_smooth(stream(old, sw, new), LIM)
        assert sw.transition.verify(stricter(LIM, new_lim)).ok
        # the blend stays on the path: every transition orientation is a point of it
        q = sw.transition.quat_xyzw
        s_dense = np.linspace(*path.domain, 4001)
        nearest = quat.relative_angle(q[:, None, :], path.quat_xyzw(s_dense)[None, ::4, :])
        assert float(np.max(np.min(nearest, axis=1))) < 0.02


def test_many_crossfades_evaluated_at_once_are_each_one_evaluated_alone() -> None:
    from trajgen.timing.blends import Crossfade

    k = keys(6, 11)
    old, new = loop(k, LIM), loop(moved(k, 12), LIM)
    assert old.timing is not None and new.timing is not None
    fades = [(0.4, 0.5, 0.0), (1.3, 0.8, 0.2), (2.0, 1.9, 0.4)]
    taus = [np.arange(0.0, f[1], 0.013) for f in fades]
    many = Crossfade.evaluate_many(old.timing, 0.7, new.timing, fades, taus)
    for (t_new, duration, slow), tau, got in zip(fades, taus, many, strict=True):
        alone = Crossfade(old.timing, 0.7, new.timing, t_new, duration, slow).evaluate(tau)
        for x, y in zip(alone, got, strict=True):
            np.testing.assert_array_equal(x, y)
