"""Host pauses never make the commanded motion jump (issue 11, item 3).

The fake clock injects pauses of 5-500 ms at random ticks into streams of the real planner to
the simulated arm and pan-tilt head. A short pause is a late tick and sends the next sample; a
long one means the device held its last setpoint, and the stream must resume from rest there
along the path. Checked: no commanded step is larger than one tick of the plan's fastest
motion, the first setpoint after a hold is the held one, and the simulated device sees no
limit violation at all: the streamer tells it of each hold (``Driver.held``), the model holds
the last setpoint through the pause, and the monitor records the hold as a hold (when, how
long), never as a commanded violation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from trajgen.drivers import FakeClock, Streamer, TickInfo

from trajgen import drivers
from trajgen.limits import Limits
from trajgen.splines import CatmullRom, CumulativeBSpline
from trajgen.timing import resume, retime
from trajgen.trajectory import Trajectory

pytest.importorskip("trajgen.sim.ur.driver")

RATE = 50.0
PERIOD = 1.0 / RATE
KEYS = Rotation.from_euler(
    "zyx", [[0, 0, 0], [30, 10, 0], [50, -10, 5], [20, -15, 0]], degrees=True
)


def plan(home: Rotation, limits: Limits) -> Trajectory:
    keys = home * KEYS
    path = CatmullRom(keys, closed=True)
    if limits.max_angular_jerk is not None:
        path = CumulativeBSpline.interpolate(keys, closed=True)
    return retime(path, limits, rate=RATE).sample(RATE)


def stream_with_pauses(
    name: str, limits: Limits, pauses: dict[int, float], loops: int = 2
) -> tuple[list[TickInfo], list[int], Any]:
    """Stream `loops` loops (lead-in from an offset start) with `pauses` (tick -> seconds)."""
    clock = FakeClock(lateness=lambda tick: pauses.get(tick, 0.0))
    with drivers.open(name, limits=limits) as device:
        traj = plan(device.read_orientation() * Rotation.from_rotvec([0.05, 0.0, 0.1]), limits)
        ticks: list[TickInfo] = []
        counts: list[int] = []

        def on_tick(info: TickInfo) -> None:
            ticks.append(info)
            counts.append(device.monitor.violation_count)

        report = Streamer(device, traj, limits, clock=clock, loops=loops, on_tick=on_tick).run()
        holds = device.monitor.holds
    assert len(holds) == len(report.pauses)  # every pause was a hold, the device was told
    for hold, pause in zip(holds, report.pauses, strict=True):
        assert hold.duration == pytest.approx(pause.gap - PERIOD, abs=1e-9)
    return ticks, counts, report


def hold_starts(ticks: list[TickInfo]) -> list[int]:
    """Ticks where the stream went on from rest at a held sample (a resume or new lead-in)."""
    return [
        i
        for i, t in enumerate(ticks)
        if t.index == 0 and i > 0 and t.phase in ("resume", "lead-in")
    ]


def check(ticks: list[TickInfo], counts: list[int], limits: Limits, report: Any) -> None:
    q = np.array([t.sample.quat_xyzw for t in ticks])
    assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0.0)  # sign-continuous
    steps = (Rotation.from_quat(q[1:]) * Rotation.from_quat(q[:-1]).inv()).magnitude()
    # never more than one tick of the plan's fastest motion (its speed limit)
    assert steps.max() <= limits.max_angular_velocity * PERIOD * (1 + 1e-9)
    starts = hold_starts(ticks)
    for s in starts:
        assert steps[s - 1] < 1e-9  # the first setpoint after a hold is the held one
        assert np.linalg.norm(ticks[s].sample.angular_velocity) < 1e-12  # at rest
    # the plan's and the device's limits hold on every tick, the ticks after a hold included
    new = np.diff([0, *counts])
    bad = list(np.flatnonzero(new))
    assert not bad, [(i, ticks[i].phase, ticks[i].index) for i in bad]
    assert report.device.violations == 0 and report.device.holds == len(report.pauses)
    assert report.ended_on_path
    resumed = [p for p in report.pauses if not p.ended]
    assert report.resumes == len(starts) == len(resumed)
    # a pause during the stop on path ends the stream there, at rest on the path
    assert all(p.phase == "stop" for p in report.pauses if p.ended)
    assert len(resumed) >= len(report.pauses) - 1
    # the pause table: when, the gap, the slip (a resume slips by at least the gap's excess)
    for start, pause in zip(starts, resumed, strict=True):
        assert pause.at == pytest.approx(ticks[start].sent_at, abs=1e-9)
        assert pause.gap > PERIOD and pause.slip >= pause.gap - PERIOD - 1e-9
    assert sum(p.slip for p in resumed) == pytest.approx(report.phase_slip)


@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
@given(
    name=st.sampled_from(["sim-arm", "sim-pan-tilt"]),
    pauses=st.dictionaries(
        st.integers(1, 260), st.floats(0.005, 0.5), min_size=1, max_size=4
    ),
)
def test_random_pauses_never_make_the_commands_jump(name: str, pauses: dict[int, float]) -> None:
    limits = Limits(1.0, 3.0)
    ticks, counts, report = stream_with_pauses(name, limits, pauses)
    check(ticks, counts, limits, report)
    assert report.stop_reason == "completed"
    # a pause longer than the tolerance (one period) is a hold; a shorter one a late tick
    long = [k for k, v in pauses.items() if v > PERIOD + 1e-9 and k < len(ticks)]
    assert report.resumes <= len(long)
    if report.resumes:
        assert report.phase_slip > 0.0


def test_pauses_with_a_jerk_limit_resume_within_the_jerk_limit() -> None:
    limits = Limits(1.0, 3.0, 10.0)
    pauses = {3: 0.2, 90: 0.05, 160: 0.5, 161: 0.1}
    ticks, counts, report = stream_with_pauses("sim-arm", limits, pauses)
    check(ticks, counts, limits, report)
    assert report.resumes >= 3


def test_a_short_late_tick_is_not_a_hold() -> None:
    limits = Limits(1.0, 3.0)
    ticks, counts, report = stream_with_pauses("sim-pan-tilt", limits, {40: 0.9 * PERIOD})
    check(ticks, counts, limits, report)
    assert report.resumes == 0 and report.missed_deadlines == 0
    assert counts[-1] == 0


@pytest.mark.parametrize("loops", [1, 2])
def test_a_resume_that_runs_past_the_end_of_the_last_pass_counts_every_pass(loops: int) -> None:
    """A pause a few samples before the end of the last pass: the run-up rejoins past its end
    and goes straight into the final stop; the passes it finished count as completed."""
    limits = Limits(1.0, 3.0)
    ticks, _, plain = stream_with_pauses("sim-arm", limits, {}, loops)
    first_stop = next(i for i, t in enumerate(ticks) if t.phase == "stop")
    ticks, counts, report = stream_with_pauses("sim-arm", limits, {first_stop - 3: 0.3}, loops)
    check(ticks, counts, limits, report)
    phases = [t.phase for t in ticks]
    last_resume = len(phases) - 1 - phases[::-1].index("resume")
    assert phases[last_resume + 1] == "stop"  # the run-up went past the last pass's end
    assert report.resumes == 1 and report.pauses[0].phase == "loop"
    assert report.loops_completed == plain.loops_completed == loops
    assert all(t.loop == loops for t in ticks if t.phase == "stop")
    assert f"loops completed: {loops};" in report.format()


def test_the_report_gives_the_lead_in_as_streamed_after_a_pause_in_it() -> None:
    """A hold in the lead-in re-plans it from where the device held: the report's lead-in is
    what was streamed (first to last lead-in setpoint, the hold included), next to the plan."""
    limits = Limits(1.0, 3.0)
    ticks, _, plain = stream_with_pauses("sim-pan-tilt", limits, {}, 1)
    ticks, counts, report = stream_with_pauses("sim-pan-tilt", limits, {10: 0.3}, 1)
    check(ticks, counts, limits, report)
    lead = [t for t in ticks if t.phase == "lead-in"]
    assert report.pauses[0].phase == "lead-in" and len(lead) == report.lead_in_samples
    assert report.lead_in_duration == pytest.approx(lead[-1].sent_at - lead[0].sent_at)
    assert report.lead_in_duration > plain.lead_in_duration + 0.3 - PERIOD
    assert report.lead_in_planned == pytest.approx(plain.lead_in_duration)
    assert plain.lead_in_planned == pytest.approx(plain.lead_in_duration)
    assert (f"lead-in: {report.lead_in_duration:.3f} s ({len(lead)} samples; planned "
            f"{plain.lead_in_duration:.3f} s, 1 host pause(s) in it)") in report.format()
    assert f"lead-in: {plain.lead_in_duration:.3f} s ({plain.lead_in_samples} samples);" in (
        plain.format())


def test_resume_starts_at_rest_at_the_held_sample_of_any_loop() -> None:
    limits = Limits(1.0, 3.0)
    traj = plan(Rotation.identity(), limits)
    m = len(traj)
    for index in (0, m // 3, m - 1, 7 * m + 5, 10**6 * m + m // 2):
        run_up, join = resume(traj, index, limits)
        k = index % m
        angle = (Rotation.from_quat(run_up.quat_xyzw[0]) * traj.rotations[k].inv()).magnitude()
        assert angle < 1e-9 and np.linalg.norm(run_up.angular_velocity[0]) == 0.0
        assert join > index
        # run-up then the loop from `join`: within the limits (velocity by finite differences)
        j = join % m
        nxt = Rotation.from_quat(traj.quat_xyzw[j]) * Rotation.from_quat(run_up.quat_xyzw[-1]).inv()
        assert nxt.magnitude() <= limits.max_angular_velocity * PERIOD * (1 + 1e-9)
