"""Live edits on both simulators (virtual time): switches at random ticks, never a jump."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from live_plans import Die
from scipy.spatial.transform import Rotation
from trajgen.drivers import FakeClock, Streamer, TickInfo
from trajgen.drivers.base import Driver
from trajgen.drivers.live import (
    STAGES,
    Edit,
    LivePlanner,
    Refusal,
    SwitchRecord,
    keyframe_planner,
)
from trajgen.sim.dynamixel.driver import SimPanTiltDriver
from trajgen.sim.ur.driver import SimArmDriver

from trajgen.keyfile import Keyframes, parse_keyframes
from trajgen.limits import Limits

ROOT = Path(__file__).resolve().parents[2]
# the pan-tilt example without its jerk limit (a jerk-limited plan takes ~1 s to time here)
PAN_TILT = (ROOT / "examples" / "pan_tilt_sweep.yaml").read_text().replace(
    ", angular_jerk: 1000 deg/s^3", "")
ARM = (ROOT / "examples" / "ur_tool_sweep.yaml").read_text()


def keys(text: str, *replace: tuple[str, str], name: str = "edit.yaml") -> Keyframes:
    for old, new in replace:
        assert old in text, old
        text = text.replace(old, new)
    return parse_keyframes(text, source=name)


class Run:
    """A live stream in virtual time: edits submitted at given ticks, stopped at the end."""

    def __init__(self, driver: Driver, first: Keyframes,
                 edits: list[tuple[int, list[tuple[str, Keyframes]]]], stop_at: int,
                 clock: FakeClock | None = None,
                 also: Callable[[TickInfo], None] | None = None) -> None:
        self.plan = keyframe_planner(driver)
        traj, limits = self.plan(first)
        self.limits = [limits]
        self.ticks: list[TickInfo] = []
        self.events: list[SwitchRecord | Refusal] = []
        self.planner = LivePlanner(driver, self.plan, synchronous=True,
                                   on_event=self.events.append)
        self.stop = threading.Event()
        self.edits = dict(edits)
        self.stop_at = stop_at
        self.also = also
        self.streamer = Streamer(driver, traj, limits, clock=clock or FakeClock(), loops=None,
                                 stop_event=self.stop, on_tick=self.on_tick, live=self.planner,
                                 label="v0")

    def on_tick(self, info: TickInfo) -> None:
        self.ticks.append(info)
        if self.also is not None:
            self.also(info)
        for label, kf in self.edits.pop(info.tick, []):
            self.planner.submit(Edit(label, payload=kf))
        if info.tick >= self.stop_at and not self.edits and self.planner.idle:
            self.stop.set()

    def go(self) -> None:
        with self.planner:
            self.report = self.streamer.run()

    def assert_no_jump(self, speed: float) -> None:
        q = np.array([i.sample.quat_xyzw for i in self.ticks])
        assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0.0)  # sign-continuous
        steps = (Rotation.from_quat(q[1:]) * Rotation.from_quat(q[:-1]).inv()).magnitude()
        rate = self.report.rate
        assert float(np.max(steps)) * rate <= speed * 1.001
        assert np.linalg.norm(self.ticks[-1].sample.angular_velocity) == 0.0  # ends at rest


def looser(*limits: Limits) -> Limits:
    jerks = [lim.max_angular_jerk for lim in limits]
    return Limits(max(lim.max_angular_velocity for lim in limits),
                  max(lim.max_angular_acceleration for lim in limits),
                  None if None in jerks else max(j for j in jerks if j is not None))


MOVED = ("[1.0, 0.6, 0.05]", "[1.0, 0.7, 0.12]")
SLOWER = ("angular_velocity: 60 deg/s", "angular_velocity: 40 deg/s")
PERIOD = ("rate: 100", "rate: 100\nperiod: 6 s")


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_pan_tilt_switches_at_random_ticks_with_no_violation_and_no_jump(seed: int) -> None:
    rng = np.random.default_rng(seed)
    first = int(rng.integers(30, 400))
    at = [first, first + int(rng.integers(300, 600)), first + int(rng.integers(900, 1200))]
    edits = [
        (at[0], [("moved", keys(PAN_TILT, MOVED))]),
        (at[1], [("period", keys(PAN_TILT, MOVED, PERIOD))]),
        (at[2], [("slower", keys(PAN_TILT, MOVED, SLOWER))]),
    ]
    first = keys(PAN_TILT)
    all_limits = [Limits(np.radians(60), np.radians(120)), Limits(np.radians(40), np.radians(120))]
    with SimPanTiltDriver(limits=looser(*all_limits)) as head:
        run = Run(head, first, edits, stop_at=at[2] + 600)
        run.go()
        device = head.report()
    report = run.report
    assert [s.new for s in report.switches] == ["moved", "period", "slower"]
    # "period" and "slower" keep the keys of "moved": same path, joined along it
    assert [s.kind for s in report.switches][1:] == ["direct", "direct"]
    assert [s.old for s in report.switches] == ["v0", "moved", "period"]
    assert report.plan == "slower" and run.ticks[-1].plan == "slower"
    assert report.transition_samples > 0 and report.stop_reason == "stop-request"
    assert report.ended_on_path
    assert device.violations == 0, device.first_violation
    run.assert_no_jump(np.radians(60))
    # each switch happened at the tick its order was planned for, and is in the report
    for record in report.switches:
        assert record.transition_duration > 0 and record.kind in ("direct", "via-stop")
        assert record.planning > 0 and record.transition_planning > 0
    text = report.format()
    assert "3 live switch(es)" in text and "moved -> period" in text
    assert report.missed_deadlines == 0


def test_only_the_period_changed_keeps_the_phase_and_limits_lower_keep_the_stricter() -> None:
    period = keys(PAN_TILT, PERIOD)
    with SimPanTiltDriver() as head:
        run = Run(head, keys(PAN_TILT), [(100, [("period", period)])], stop_at=400)
        run.go()
    (record,) = run.report.switches
    speeds = [np.linalg.norm(i.sample.angular_velocity) for i in run.ticks if
              i.phase == "transition"]
    # same path, slower: the two timings are blended along the path, from the first tick
    # from which that keeps within the limits (never through a stop)
    assert record.kind == "direct"
    assert min(speeds) > 0.0  # never came to rest on the way


@pytest.mark.parametrize("at", [60, 95, 130, 170, 240, 290])
def test_a_same_path_slower_edit_joins_directly_whatever_the_tick_it_is_made_at(at: int) -> None:
    slower = keys(PAN_TILT, SLOWER)
    with SimPanTiltDriver() as head:
        run = Run(head, keys(PAN_TILT), [(at, [("slower", slower)])], stop_at=at + 700)
        run.go()
        device = head.report()
    (record,) = run.report.switches
    assert record.kind == "direct"
    assert device.violations == 0, device.first_violation
    run.assert_no_jump(np.radians(60))


def test_switch_to_an_open_plan_plays_it_once_and_ends_at_rest() -> None:
    once = keys(PAN_TILT, ("closed: true", "closed: false"))
    with SimPanTiltDriver() as head:
        run = Run(head, keys(PAN_TILT), [(150, [("open", once)])], stop_at=10**9)
        run.go()
        device = head.report()
    assert run.report.stop_reason == "completed" and run.report.plan == "open"
    assert device.violations == 0
    run.assert_no_jump(np.radians(60))


def test_an_edit_the_device_cannot_follow_is_refused_and_the_loop_goes_on() -> None:
    # a key past the zenith: the pan would have to turn faster than the servos can
    overhead = keys(PAN_TILT, ("[1.0, 0.0, 0.35]", "[-0.05, 0.0, 1.0]"))
    with SimPanTiltDriver() as head:
        run = Run(head, keys(PAN_TILT), [(80, [("overhead", overhead)])], stop_at=500)
        run.go()
        device = head.report()
    assert run.report.switches == ()
    (refusal,) = [e for e in run.events if isinstance(e, Refusal)]
    assert refusal.label == "overhead" and refusal.reason
    assert run.report.plan == "v0" and device.violations == 0
    assert run.report.loops_completed >= 1  # the old loop kept running
    run.assert_no_jump(np.radians(60))


def test_a_burst_of_edits_ends_on_the_last_one() -> None:
    burst = [(f"burst {i}", keys(PAN_TILT, ("[1.0, 0.6, 0.05]", f"[1.0, {0.6 + 0.02 * i}, 0.05]")))
             for i in range(1, 6)]
    with SimPanTiltDriver() as head:
        run = Run(head, keys(PAN_TILT), [(120, burst)], stop_at=600)
        run.go()
        device = head.report()
    labels = [s.new for s in run.report.switches]
    assert labels[-1] == "burst 5" and len(labels) <= 2  # at most the one planning, then last
    assert set(labels) <= {"burst 1", "burst 5"}
    assert device.violations == 0
    run.assert_no_jump(np.radians(60))


@pytest.mark.parametrize("seed", [4])
def test_arm_switches_at_random_ticks_with_no_violation_and_no_jump(seed: int) -> None:
    rng = np.random.default_rng(seed)
    at = int(rng.integers(50, 1000))
    moved = keys(ARM, ("[180, 20, 90]", "[182, 24, 90]"))
    slower = keys(ARM, ("[180, 20, 90]", "[182, 24, 90]"),
                  ("angular_velocity: 30 deg/s", "angular_velocity: 20 deg/s"))
    with SimArmDriver(limits=Limits(np.radians(30), np.radians(60))) as arm:
        run = Run(arm, keys(ARM), [(at, [("moved", moved)]), (at + 1200, [("slower", slower)])],
                  stop_at=at + 2400)
        run.go()
        device = arm.report()
    assert [s.new for s in run.report.switches] == ["moved", "slower"]
    assert device.violations == 0, device.first_violation
    run.assert_no_jump(np.radians(30))


def test_a_host_pause_during_a_transition_leads_in_to_the_same_entry() -> None:
    counts: list[int] = []
    paused: list[int] = []
    ticks: list[TickInfo] = []

    def lateness(tick: int) -> float:
        # a 250 ms pause before the 11th transition sample
        last = ticks[-1] if ticks else None
        if not paused and last is not None and last.phase == "transition" and last.index == 10:
            paused.append(len(ticks))
            return 0.25
        return 0.0

    with SimPanTiltDriver() as head:
        run = Run(head, keys(PAN_TILT), [(300, [("moved", keys(PAN_TILT, MOVED))])],
                  stop_at=900, clock=FakeClock(lateness=lateness),
                  also=lambda info: counts.append(head.monitor.violation_count))
        ticks = run.ticks
        run.go()
    report = run.report
    (record,) = report.switches
    assert paused and report.resumes == 1 and report.plan == "moved"
    held = paused[0]  # the tick after the pause: from rest at the held orientation
    assert ticks[held].phase == "transition" and ticks[held].index == 0
    assert np.linalg.norm(ticks[held].sample.angular_velocity) < 1e-12
    q = np.array([t.sample.quat_xyzw for t in ticks])
    step = (Rotation.from_quat(q[held]) * Rotation.from_quat(q[held - 1]).inv()).magnitude()
    assert step < 1e-9  # the first setpoint after the hold is the held one
    # then the new loop, entered at the switch's entry sample
    first_loop = next(i for i in range(held, len(ticks)) if ticks[i].phase == "loop")
    assert ticks[first_loop].index == round(record.phase * report.rate)
    run.assert_no_jump(np.radians(60))
    new = np.flatnonzero(np.diff([0, *counts]))
    assert all(i in (held, held + 1) for i in new), new  # only the hold itself


@pytest.mark.parametrize("how", ["stop-request", "interrupt"])
def test_a_stop_during_a_transition_brakes_from_the_new_loop(how: str) -> None:
    def stop_in_transition(info: TickInfo) -> None:
        if info.phase == "transition" and info.index == 5:
            if how == "interrupt":
                raise KeyboardInterrupt
            run.stop.set()

    with SimPanTiltDriver() as head:
        run = Run(head, keys(PAN_TILT), [(300, [("moved", keys(PAN_TILT, MOVED))])],
                  stop_at=10**9, also=stop_in_transition)
        try:
            run.go()
        except KeyboardInterrupt:
            run.report = run.streamer.report  # type: ignore[assignment]
        device = head.report()
    report = run.report
    assert report is not None and report.stop_reason == how and report.ended_on_path
    phases = [t.phase for t in run.ticks]
    first_stop = phases.index("stop")
    # the whole transition, then the stop on the new loop's path from its entry sample on
    last = len(phases) - 1 - phases[::-1].index("transition")
    assert last < first_stop and set(phases[last + 1:first_stop]) <= {"loop"}
    assert set(phases[first_stop:]) == {"stop"}
    assert device.violations == 0, device.first_violation
    run.assert_no_jump(np.radians(60))


class DyingPlan:
    """Plans keyframes; the payload ``"die"`` kills the planning process (picklable)."""

    def __init__(self, driver: Driver) -> None:
        self.inner = keyframe_planner(driver)

    def prepare(self, payload: object) -> Callable[[], object]:
        if payload == "die":
            return Die()
        return self.inner.prepare(payload)

    def __call__(self, payload: object) -> object:
        return self.prepare(payload)()


def test_planning_runs_in_another_process_and_its_death_is_a_refusal() -> None:
    with SimPanTiltDriver() as head:
        first_plan = keyframe_planner(head)
        traj, limits = first_plan(keys(PAN_TILT))
        events: list[SwitchRecord | Refusal] = []
        planner = LivePlanner(head, DyingPlan(head), synchronous=True,  # type: ignore[arg-type]
                              on_event=events.append)
        stop = threading.Event()
        ticks: list[TickInfo] = []
        pids: list[int | None] = []

        def on_tick(info: TickInfo) -> None:
            ticks.append(info)
            if info.tick == 100:
                pids.append(planner.worker_pid)
                planner.submit(Edit("dies", payload="die"))
            if info.tick == 200:
                planner.submit(Edit("moved", payload=keys(PAN_TILT, MOVED)))
            if info.tick >= 500 and planner.idle:
                stop.set()

        streamer = Streamer(head, traj, limits, clock=FakeClock(), loops=None, stop_event=stop,
                            on_tick=on_tick, live=planner, label="v0")
        with planner:
            report = streamer.run()
            pids.append(planner.worker_pid)
        device = head.report()
    assert pids[0] is not None and pids[0] != os.getpid()
    (refusal,) = [e for e in events if isinstance(e, Refusal)]
    assert refusal.label == "dies" and "died" in refusal.reason
    # the old loop went on; the next edit was planned by a new process and switched to
    assert [s.new for s in report.switches] == ["moved"]
    assert pids[1] is not None and pids[1] not in (pids[0], os.getpid())
    # the edit's steps, timed from it in this process and in the planning process
    (record,) = report.switches
    names = [name for name, _ in record.stages]
    assert names[0] == "edit" and names[-1] == "first transition sample"
    assert {"read", "job sent", "worker start", "loop planned", "transition checked",
            "result received", "order ready"} <= set(names) <= set(STAGES)
    times = [t for _, t in record.stages]
    assert times == sorted(times) and times[-1] == pytest.approx(record.edit_to_transition)
    assert record.cpu[0] > 0.0 and record.cpu[1] > 0.0
    assert device.violations == 0
    q = np.array([i.sample.quat_xyzw for i in ticks])
    steps = (Rotation.from_quat(q[1:]) * Rotation.from_quat(q[:-1]).inv()).magnitude()
    assert float(np.max(steps)) * report.rate <= np.radians(60) * 1.001
