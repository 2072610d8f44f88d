"""A monitor that queues its checks (``batch=N``) finds what one checking call by call finds:
the same violations in the same order, the same peaks, counts and finite-difference state,
on random streams with jumps, over-limit values, holds and resets between the checks."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from trajgen.sim.monitor import LimitMonitor

from trajgen.limits import Limits


def _monitors(per_axis: bool, jerk: bool, batch: int) -> tuple[LimitMonitor, LimitMonitor]:
    limits = Limits(1.0, 4.0, 60.0 if jerk else None, per_axis=per_axis)
    kwargs: dict[str, Any] = dict(joint_velocity_limits=[1.0, 2.0, 1.5, 3.0, 3.0, 3.0],
                                  joint_acceleration_limits=8.0, axis_velocity_limit=(1.0, 0.8),
                                  axis_acceleration_limit=5.0, rate=100.0, max_recorded=50)
    return LimitMonitor(limits, **kwargs), LimitMonitor(limits, batch=batch, **kwargs)


def _same(a: LimitMonitor, b: LimitMonitor) -> None:
    assert b.violations == a.violations
    assert b.violation_count == a.violation_count
    assert b.violation_counts() == a.violation_counts()
    assert b.peaks() == a.peaks()
    assert b.commands_checked == a.commands_checked
    assert b.summary() == a.summary()


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), per_axis=st.booleans(), jerk=st.booleans(),
       batch=st.sampled_from([1, 7, 64, 4096]), ticks=st.integers(1, 300))
def test_batched_checks_match_call_by_call(seed: int, per_axis: bool, jerk: bool, batch: int,
                                           ticks: int) -> None:
    rng = np.random.default_rng(seed)
    direct, queued = _monitors(per_axis, jerk, batch)
    rotation = Rotation.random(random_state=rng.integers(2**32))
    for m in (direct, queued):
        m.reset(rotation.as_quat(), at_rest=True)
    rate = 100.0
    for k in range(ticks):
        step = rng.normal(size=3) * (0.02 if rng.random() > 0.03 else 1.5)  # now and then a jump
        rotation = Rotation.from_rotvec(step) * rotation
        quat = rotation.as_quat() * (1.0 + 0.01 * rng.random())  # not quite unit
        if rng.random() < 0.5:
            quat = -quat
        w = rng.normal(size=3) * 0.6
        a = rng.normal(size=3) * 2.5
        qd = (rng.normal(size=6) * 1.2).tolist()
        qdd = rng.normal(size=6) * 5.0
        dt = 1.0 / rate if rng.random() > 0.1 else float(rng.uniform(0.005, 0.02))
        event = rng.random()
        for m in (direct, queued):
            m.at_stream(k, k / rate)
            m.check_command(k / rate, quat, w, a, dt=dt, index=k)
            m.check_joints(k / rate, np.zeros(6), qd, qdd, label="demanded", index=k)
            m.check_axes(k / rate, w[0], w[1], pan_acceleration=a[0], tilt_acceleration=a[1],
                         label="demanded", index=k)
            m.check_axes(k / rate, w[2], -w[0], label="actual", index=k)
            m.check_value(k / rate, "head roll residual", "roll", float(w[1] * 0.01), 4e-3,
                          unit="rad", index=k)
            if event < 0.02:
                m.hold(k / rate, 0.2, index=k)
            elif event < 0.03:
                m.reset(rotation.as_quat(), at_rest=bool(event < 0.025))
        if k % 97 == 0:
            _same(direct, queued)
    _same(direct, queued)
    assert direct.violation_count > 0 or ticks < 50  # the streams do break the limits


def test_a_queue_that_cannot_be_vectorised_is_checked_call_by_call() -> None:
    direct, queued = _monitors(False, True, 100)
    for m in (direct, queued):  # no reset: the first differences start with the commands
        m.check_command(0.0, [0, 0, 0, 1], None, [0, 0, 0])
        m.check_command(0.01, [0, 0, 0.1, 1], [0, 0, 0.5], None)
        m.check_command(0.02, [0, 0, 0.2, 1], [0, 0, 5.0], [0, 0, 0])
        m.check_joints(0.02, None, [0, 0, 0, 0, 0, 4.0])
    _same(direct, queued)
    assert direct.violation_count > 0


def test_bad_values_raise_when_the_queue_is_evaluated() -> None:
    monitor = LimitMonitor(Limits(1.0, 4.0), batch=10)
    assert monitor.check_command(0.0, [0, 0, 0, 1], [math.nan, 0, 0], [0, 0, 0]) == []
    with pytest.raises(ValueError, match="angular_velocity"):
        monitor.flush()


def test_batch_is_refused_with_raise_on_first() -> None:
    with pytest.raises(ValueError, match="raise_on_first"):
        LimitMonitor(Limits(1.0, 4.0), raise_on_first=True, batch=10)
    with pytest.raises(ValueError, match="batch"):
        LimitMonitor(Limits(1.0, 4.0), batch=0)
