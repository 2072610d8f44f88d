"""The fixed-rate loop that feeds a trajectory to a driver: :class:`Streamer`.

The streamer owns the clock. It reads where the device is, plans a lead-in from there into the
start of the loop, lets the driver check the plan, then sends one sample per tick at absolute
deadlines ``t0 + k / rate`` (no drift under jitter), polling the device every tick. However
the stream ends it ends at rest: a stop request, a Ctrl-C, or the end of the last loop all
decelerate *along the path* (``trajectory.stop_from``) before the driver's ``stop()`` holds.
A device fault ends the stream at once: nothing more is sent, ``stop()``, the fault propagates.

Policies
--------
Late ticks and host pauses (no setpoint ever jumps)
    Tick ``k`` is due at ``base + k / rate`` and every tick sends the *next* sample of the plan:
    a tick that is a little late sends the sample due, never a later one. A tick later than
    half a period moves the schedule on by its lateness (``late_ticks``, ``late_slip``), so
    the following ticks keep their spacing: setpoints are never sent in a catch-up burst (a
    device that acts on the latest setpoint per cycle would jump). When more than
    ``1 / rate + gap_tolerance`` passed since the previous send (the host paused), the device
    has been holding its last setpoint, so skipping ahead would command a jump. Instead the
    stream resumes *from rest at the held sample*, along the path: for a loop (or an open
    trajectory) a run-up (:func:`trajgen.timing.transitions.resume`) accelerates within the
    limits until it rejoins the trajectory's profile at a later sample; a hold during the
    lead-in plans a new lead-in from the held orientation; a hold during the stop-on-path
    ends the stream there (the device is at rest on the path). The time base then moves on
    by the pause plus the run-up's extra time: the *phase slip*, reported with the number of
    resumes; each pause is a row of the report's ``pauses``. The ticks that passed during a
    pause count as missed deadlines. Planning a resume takes a few to a few hundred
    milliseconds, while the device holds; then ``driver.held(seconds)`` tells the driver (a
    simulator models the hold) before the first setpoint of the resume.
Real-time hygiene (:mod:`trajgen.drivers.hygiene`)
    Garbage collection frozen while streaming; a signal arriving inside ``driver.send`` is
    held back until the send is recorded (every setpoint is sent exactly once).
Ctrl-C (``KeyboardInterrupt``)
    The first interrupt switches to the stop-on-path; once the device is at rest and
    ``driver.stop()`` has returned, it is re-raised (a library does not swallow it), with
    :attr:`Streamer.report` (``stop_reason == "interrupt"``). A second interrupt during the
    stop-on-path abandons it: ``driver.stop()`` at once, re-raised. Use `stop_event` for a
    programmatic stop that returns normally.
Stop-on-path
    Planned when needed, from the first sample not yet sent (``stop_from`` of the segment
    streamed; for a loop the continued index ``pass * M + k``), in the slack before the next
    tick (real time: a little ahead, on a worker thread). A lead-in or a run-up that cannot
    brake along itself streams on into the loop and brakes from the loop sample it joins.
    When no stop-on-path can be planned (a trajectory read from a file has no timing, or no
    stop fits the limits) the stream ends at once and ``driver.stop()``, the device's own
    controlled stop, brings it to rest (``ended_on_path=False``, a warning says why). The stop
    after the last loop is planned (and checked by the driver) before any motion.
Faults
    :class:`~trajgen.drivers.errors.DeviceFault`, :class:`~trajgen.drivers.errors.ConnectionLost`
    and any other exception raised while streaming (by the driver or `on_tick`) end the stream
    without further sends; ``driver.stop()`` is attempted (its own failure is logged) and the
    exception propagates. :attr:`Streamer.report` records ``"fault: <Type>: ..."`` for a
    :class:`~trajgen.drivers.errors.DriverError`, ``"error: <Type>: ..."`` otherwise. Errors
    before the first send (reading the state, planning, ``driver.check_plan``) propagate with
    nothing sent and no report.
"""

from __future__ import annotations

import importlib
import logging
import math
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation
from trajgen.drivers.base import Driver, SampleLike, TrajectoryLike
from trajgen.drivers.clock import Clock, FakeClock, RealClock
from trajgen.drivers.errors import DriverError, NotConnected
from trajgen.drivers.hygiene import SendGuard, frozen_gc
from trajgen.drivers.lead_plan import lead_from, plan_lead_in, position_target
from trajgen.drivers.live import LivePlanner, SwitchOrder, lead_into_entry
from trajgen.drivers.report import DeviceReport
from trajgen.drivers.stream_plan import Phase, PlanCursor, StopPlanner
from trajgen.drivers.stream_report import PauseRecord, Preflight, Stats, StreamReport, TickInfo

from trajgen.errors import LimitError
from trajgen.limits import Limits
from trajgen.linear_limits import LinearLimits

__all__ = [
    "LeadInFunction",
    "Phase",
    "Preflight",
    "ResumeFunction",
    "StreamReport",
    "Streamer",
    "TickInfo",
]

_log = logging.getLogger(__name__)


#: ``lead_in(current_rotation, trajectory, limits) -> Trajectory`` from rest at the current
#: orientation into the first sample of `trajectory` (its last sample one tick before it).
LeadInFunction = Callable[[Rotation, Any, Limits], TrajectoryLike]

#: ``resume(trajectory, index, limits, start=None) -> (run_up, join)``: from rest at sample
#: `index` (or at `start`, a Rotation) along the path back onto the trajectory's profile at the
#: later sample `join`; see :func:`trajgen.timing.transitions.resume`.
ResumeFunction = Callable[..., tuple[TrajectoryLike, int]]

#: Default slack (s) beyond one period between two sends before the device is taken to have
#: held its last setpoint (at least one period). Devices smooth their setpoints (a UR's servoL
#: looks 0.1 s ahead, a Dynamixel follows its velocity profile) and a Dynamixel bus tick alone
#: can take 30 ms on a loaded host; a shorter gap is a late tick.
GAP_TOLERANCE = 0.05

#: A tick later than this fraction of a period moves the schedule on by its lateness.
LATE_REBASE = 0.5

#: Default orientation tolerance (rad) for "the device is already at the start".
START_TOLERANCE = 1e-3


class Streamer:
    """Stream a trajectory to a driver at a fixed rate, ending at rest however it ends.

    Parameters
    ----------
    driver : Driver
        A connected driver.
    trajectory : Trajectory
        What to stream; a closed trajectory can be looped. Streamed at ``trajectory.rate``.
    limits : trajgen.limits.Limits
        Angular limits for the lead-in and the stop-on-path.
    clock : Clock, optional
        Time source; default :class:`~trajgen.drivers.clock.RealClock`. A
        :class:`~trajgen.drivers.clock.FakeClock` runs the stream in virtual time.
    loops : int or None, optional
        Passes through the loop (``>= 1``), or None to loop until stopped. Default 1. An open
        trajectory can only be streamed once.
    lead_in : bool or callable, optional
        Plan a lead-in from the device's current orientation into the first sample (default
        True), using :func:`trajgen.timing.transitions.lead_in` or the given callable
        ``lead_in(current_rotation, trajectory, limits) -> Trajectory``. None is planned when the
        device already rests within `start_tolerance` of a first sample that is at rest. With
        False the device must already be within `start_tolerance` of the first sample.
    stop_event : threading.Event, optional
        Set it (from any thread) to stop on path; :meth:`run` then returns normally.
    on_tick : callable, optional
        ``on_tick(info: TickInfo)`` after every send (progress display, logging). An exception
        raised by it ends the stream like a fault.
    start_tolerance : float, optional
        Orientation tolerance (rad) for "already at the start". Default 1e-3.
    gap_tolerance : float, optional
        Slack (s) beyond one period between two sends before the device is taken to have held
        its last setpoint and the stream resumes from rest there (see the module notes).
        Default :data:`GAP_TOLERANCE` (50 ms), at least one period; ``math.inf`` never
        resumes (for a device that does not hold, or a stand-in trajectory that cannot plan a
        resume).
    resume : callable, optional
        ``resume(trajectory, index, limits, start=None) -> (run_up, join)``; default
        :func:`trajgen.timing.transitions.resume`.
    plan_stop_ahead : bool or None, optional
        Plan a requested stop on a worker thread from a sample a little ahead while the plan
        goes on streaming (the device never waits for the planner). Default: on for a real
        clock, off for a :class:`~trajgen.drivers.clock.FakeClock` (in virtual time planning
        takes no time; the stop starts at the next sample, deterministically).
    position_lead_in : bool, optional
        An arm whose TCP is not at its ``tool_position`` leads in along a straight tool move
        too (:func:`trajgen.timing.pose.pose_lead_in`; default True); with False the
        driver's pre-flight refuses the jump. `linear_limits` (default ``LinearLimits()``)
        bound that move.
    live : LivePlanner, optional
        Live edits: plans submitted to it while the stream runs are switched to at a future
        loop tick, along transitions the driver has checked (see :mod:`trajgen.drivers.live`).
        A stop during a transition brakes from the new loop's first sample.
    label : str, optional
        Name of the plan in progress lines and the report. Default ``"plan"``.

    Notes
    -----
    See the module docstring for the missed-deadline, interrupt and fault policies.
    """

    def __init__(
        self,
        driver: Driver,
        trajectory: TrajectoryLike,
        limits: Limits,
        *,
        clock: Clock | None = None,
        loops: int | None = 1,
        lead_in: bool | LeadInFunction = True,
        stop_event: threading.Event | None = None,
        on_tick: Callable[[TickInfo], None] | None = None,
        start_tolerance: float = START_TOLERANCE,
        gap_tolerance: float | None = None,
        resume: ResumeFunction | None = None,
        plan_stop_ahead: bool | None = None,
        live: LivePlanner | None = None,
        label: str = "plan",
        position_lead_in: bool = True,
        linear_limits: LinearLimits | None = None,
    ) -> None:
        if not isinstance(driver, Driver):
            raise TypeError(f"driver must be a drivers.Driver, got {type(driver).__name__}")
        if loops is not None:
            if isinstance(loops, bool) or not isinstance(loops, (int, np.integer)):
                raise TypeError(f"loops must be an int or None, got {type(loops).__name__}")
            if loops < 1:
                raise ValueError(f"loops must be >= 1 (or None for forever), got {loops}")
            loops = int(loops)
        if not trajectory.closed and loops != 1:
            raise ValueError(
                f"an open trajectory can be streamed only once (loops=1), got loops={loops}; "
                "close the trajectory to loop it"
            )
        if len(trajectory) < 1:
            raise ValueError("the trajectory has no samples")
        rate = float(trajectory.rate)
        if not math.isfinite(rate) or rate <= 0.0:
            raise ValueError(f"trajectory rate must be a positive number of Hz, got {rate!r}")
        if not (callable(lead_in) or isinstance(lead_in, bool)):
            raise TypeError(f"lead_in must be a bool or a callable, got {type(lead_in).__name__}")
        if not math.isfinite(start_tolerance) or start_tolerance < 0.0:
            raise ValueError(f"start_tolerance must be >= 0 rad, got {start_tolerance!r}")
        if not isinstance(limits, Limits):
            raise TypeError(f"limits must be a trajgen.limits.Limits, got {type(limits).__name__}")
        if on_tick is not None and not callable(on_tick):
            raise TypeError("on_tick must be callable")
        if resume is not None and not callable(resume):
            raise TypeError("resume must be callable")
        gap = max(GAP_TOLERANCE, 1.0 / rate) if gap_tolerance is None else float(gap_tolerance)
        if math.isnan(gap) or gap < 0.0:
            raise ValueError(f"gap_tolerance must be >= 0 s, got {gap_tolerance!r}")
        self._driver = driver
        self._trajectory = trajectory
        self._limits = limits
        self._clock: Clock = RealClock() if clock is None else clock
        self._loops = loops
        self._lead_in = lead_in
        self._position_lead_in = bool(position_lead_in)
        self._linear_limits = linear_limits
        self._stop_event = stop_event
        self._on_tick = on_tick
        self._start_tolerance = float(start_tolerance)
        self._rate = rate
        self._gap_tolerance = gap
        self._resume = resume
        if plan_stop_ahead is None:
            plan_stop_ahead = not isinstance(self._clock, FakeClock)
        self._plan_ahead = bool(plan_stop_ahead)
        self._planner: StopPlanner | None = None
        self._switch_interval: float | None = None
        self._stop_ahead = math.ceil(0.05 * rate) + 2  # ticks; grows with the planning time
        self._report: StreamReport | None = None
        if live is not None and not isinstance(live, LivePlanner):
            raise TypeError(f"live must be a LivePlanner, got {type(live).__name__}")
        self._live = live
        self._label = str(label)
        self._first: tuple[TrajectoryLike, Limits, int | None] = (trajectory, limits, loops)

    @property
    def rate(self) -> float:
        """Stream rate (Hz), the trajectory's sample rate."""
        return self._rate

    @property
    def report(self) -> StreamReport | None:
        """Report of the last :meth:`run` that started streaming, also when it raised.

        None before the first run, and after a run that failed before its first tick.
        """
        return self._report

    # ------------------------------------------------------------------ planning

    def _lead_from(self, current: Rotation, position: Any, target: Any) -> TrajectoryLike:
        function = self._lead_in if callable(self._lead_in) else _default_lead_in()
        return lead_from(function, current, position, target, self._trajectory, self._limits,
                         self._linear_limits)

    def _plan_lead_in(self, current: Rotation, position: Any = None) -> TrajectoryLike | None:
        target = position_target(self._driver, self._position_lead_in, position)
        return plan_lead_in(self._trajectory, current, position, target, self._lead_from,
                            allowed=self._lead_in is not False, tolerance=self._start_tolerance)

    # ------------------------------------------------------------------ running

    def run(self) -> StreamReport:
        """Plan, check and stream; return the report once the device is at rest.

        Returns
        -------
        StreamReport
            Also stored as :attr:`report`.

        Raises
        ------
        NotConnected
            The driver is not connected.
        LimitError
            The lead-in cannot be planned, or ``lead_in=False`` and the device is not at the
            start.
        DriverError
            From ``driver.check_plan`` (nothing is sent) or while streaming (after
            ``driver.stop()``).
        KeyboardInterrupt
            Re-raised after the stop-on-path; see the module notes.
        """
        self._trajectory, self._limits, self._loops = self._first  # undo an earlier run's switches
        if self._live is not None:
            self._live.attach(self._label, self._loops)
        driver, traj = self._driver, self._trajectory
        self._report = None
        lead, final_stop = self._preflight()
        lead_samples = 0 if lead is None else len(lead)
        _log.info(
            "%s: streaming %d samples at %g Hz, loops=%s, lead-in %d samples",
            driver.name,
            len(traj),
            self._rate,
            self._loops,
            lead_samples,
        )
        with frozen_gc(), SendGuard() as guard:
            return self._stream(PlanCursor(lead, traj, self._loops, final_stop), lead, guard)

    def check(self) -> Preflight:
        """Run the whole pre-flight of :meth:`run` and stream nothing.

        Reads the device's state, plans the lead-in from it and the stop after the last loop,
        and lets the driver check every part (``driver.check_plan``). Nothing is sent.

        Returns
        -------
        Preflight
            What :meth:`run` would stream.

        Raises
        ------
        NotConnected, LimitError, DriverError
            As :meth:`run` before its first send.
        """
        lead, final_stop = self._preflight()
        return Preflight(
            lead_in_samples=0 if lead is None else len(lead),
            lead_in_duration=0.0 if lead is None else float(lead.duration),
            loop_samples=len(self._trajectory),
            loops=self._loops,
            final_stop_samples=0 if final_stop is None else len(final_stop),
            rate=self._rate,
        )

    def _preflight(self) -> tuple[TrajectoryLike | None, TrajectoryLike | None]:
        """Plan the lead-in and the final stop, have the driver check all; nothing moves."""
        driver, traj = self._driver, self._trajectory
        if not driver.connected:
            raise NotConnected(f"{driver.name}: connect the driver before streaming")
        current = driver.read_orientation()
        lead = self._plan_lead_in(current, driver.read_position())
        final_stop = None
        if traj.closed and self._loops is not None:
            # after the last pass, brake from the state at the (continued) next loop sample
            try:
                final_stop = traj.stop_from(self._loops * len(traj), self._limits)
            except (ValueError, LimitError) as exc:
                _log.warning(
                    "%s: cannot plan the stop on the path after the last loop (%s); the "
                    "device's own stop will end the stream",
                    driver.name,
                    exc,
                )
        driver.check_stream(lead, traj, final_stop, self._loops)
        return lead, final_stop

    def _stream(
        self, cursor: PlanCursor, lead: TrajectoryLike | None, guard: SendGuard
    ) -> StreamReport:
        driver, clock, rate = self._driver, self._clock, self._rate
        period = 1.0 / rate
        stats = Stats()
        reason = "completed"
        interrupted = False
        tick = 0
        on_path = False  # whether the stream ended at rest on the path
        t0 = clock.now()
        base = t0  # tick k is due at base + k * period; moves on by each resume's slip
        sent_at = t0
        live = self._live
        try:
            while True:
                sent = False  # whether the sample under the cursor reached driver.send
                switched: SwitchOrder | None = None
                try:
                    stopping = cursor.stop_pending or cursor.stop_wanted
                    if cursor.phase != "stop" and not stopping and self._stop_requested():
                        reason = "stop-request"
                        if stats.sent == 0:
                            on_path = True  # nothing has moved
                            break
                        if not self._request_stop(cursor):
                            break
                    if cursor.stop_pending and cursor.phase == "loop":
                        cursor.stop_pending = False  # the lead-in (or run-up) is over: brake
                        if not self._request_stop(cursor):
                            break
                    if self._planner is not None and not self._poll_planner(cursor):
                        break
                    deadline = base + tick * period
                    clock.sleep_until(deadline)
                    driver.poll()
                    cpu = time.thread_time()  # the streamer's own work on this tick, from here
                    now = clock.now()
                    lateness = now - deadline
                    held_on = stats.sent and now - sent_at > period + self._gap_tolerance
                    if lateness > LATE_REBASE * period and not held_on:
                        base += lateness  # no catch-up burst: the next tick a period from now
                        stats.late_ticks += 1
                        stats.late_slip += lateness
                    if held_on:
                        # the device has held its last setpoint: go on from rest there
                        stats.missed += max(1, math.floor((now - sent_at) * rate + 1e-9) - 1)
                        held = cursor.held
                        assert held is not None
                        try:
                            extra = self._resume_after_gap(cursor, now - sent_at)
                        except _CannotResume as exc:
                            reason, extra = f"held: {exc}", None
                        resumed_at = clock.now()
                        driver.held(resumed_at - sent_at - period)  # a simulator models it
                        if extra is None:  # at rest, holding a sample of the stop (or no run-up)
                            stats.pauses.append(PauseRecord(resumed_at - t0, resumed_at - sent_at,
                                                            0.0, held.phase, held.index, True))
                            on_path = True
                            break
                        new_base = resumed_at - tick * period
                        slip = new_base - base + extra * period
                        stats.resumes += 1
                        stats.slip += slip
                        stats.pauses.append(PauseRecord(resumed_at - t0, resumed_at - sent_at,
                                                        slip, held.phase, held.index))
                        base, deadline = new_base, resumed_at
                        now = resumed_at
                        cpu = math.nan  # a resume tick: planning, not the loop's own cost
                    sent_at = now
                    if live is not None and live.pending and cursor.phase == "loop" and not (
                            interrupted or cursor.stop_pending or cursor.stop_wanted
                            or self._stop_requested()):
                        switched = live.poll_cursor(cursor, self._limits)
                    sample = cursor.sample()
                    before_send = time.thread_time()
                    guard.active = True  # a Ctrl-C now waits until the send is recorded
                    try:
                        driver.send(sample)
                        if self._on_tick is None:  # (with a hook, the CPU is counted to here)
                            after_send = time.thread_time()
                        sent = True
                        cursor.mark_sent(sample)
                        if switched is not None and live is not None:
                            self._adopt(switched)
                            live.switched(switched, sent_at - t0)
                        stats.record(lateness, cursor.phase)
                    finally:
                        guard.active = False
                    guard.release()  # raises a Ctrl-C held back during the send
                    if self._on_tick is not None:
                        self._on_tick(self._tick_info(cursor, tick, deadline, sent_at, sample))
                    if cursor.at_end:
                        on_path = cursor.finish()
                        break
                    cursor.advance()
                    tick += 1
                    if self._on_tick is None:
                        stats.record_cpu(before_send - cpu + time.thread_time() - after_send)
                    else:
                        stats.record_cpu(before_send - cpu)
                except KeyboardInterrupt:
                    if interrupted:
                        raise  # a second Ctrl-C abandons the stop-on-path
                    interrupted, reason = True, "interrupt"
                    _log.info("%s: interrupted; stopping on path", driver.name)
                    if stats.sent == 0:
                        on_path = True  # nothing has moved
                        break
                    if sent:
                        # the interrupt came after this tick's send: go on from the next sample
                        if cursor.at_end:
                            on_path = cursor.finish()
                            break
                        cursor.advance()
                        tick += 1
                    if cursor.phase != "stop" and not (cursor.stop_pending or cursor.stop_wanted):
                        if not self._request_stop(cursor):
                            break
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                reason = "interrupt"
            elif isinstance(exc, DriverError):
                reason = f"fault: {type(exc).__name__}: {exc}"
            else:
                reason = f"error: {type(exc).__name__}: {exc}"
            # info: the exception propagates (its caller reports it; a warning would say it twice)
            _log.info("%s: stream ended by %s", driver.name, reason)
            self._restore_switch_interval()
            self._safe_stop()
            self._report = self._make_report(reason, stats, cursor, lead, t0, sent_at, False)
            raise
        self._restore_switch_interval()
        try:
            driver.stop()
        finally:
            self._report = self._make_report(reason, stats, cursor, lead, t0, sent_at, on_path)
        _log.info("%s: stream %s after %d samples", driver.name, reason, stats.sent)
        if interrupted:
            raise KeyboardInterrupt
        return self._report

    def _resume_after_gap(self, cursor: PlanCursor, gap: float) -> int | None:
        """Replan from rest at the held sample after a host pause of `gap` seconds.

        Returns
        -------
        int or None
            The ticks the new plan adds (samples inserted minus the planned samples they stand
            in for; part of the phase slip). None after a hold during (or on the way to) the
            stop-on-path: the stream ends there, at rest on the path.

        Raises
        ------
        _CannotResume
            No run-up can be planned (e.g. a trajectory read from a file has no timing): the
            stream ends where the device holds, at rest on the path but short of the plan.
        """
        held = cursor.held
        assert held is not None
        name = self._driver.name
        _log.info(
            "%s: %.1f ms without a setpoint (%s sample %d): resuming from rest there",
            name,
            gap * 1e3,
            held.phase,
            held.index,
        )
        stopping = cursor.phase == "stop" or cursor.stop_pending or cursor.stop_wanted
        if held.phase == "stop" or stopping:
            return None  # stopping anyway: the device rests where it holds, on the path
        # planned samples after the held one that the new plan replaces
        same = held.phase == cursor.phase and held.phase != "loop"
        left = len(cursor.segment) - 1 - held.index if same else 0
        if held.phase == "lead-in":
            at = Rotation.from_quat(held.quat_xyzw)
            lead = self._lead_from(at, held.position, position_target(
                self._driver, self._position_lead_in, held.position))
            cursor.switch_to_lead_in(lead)
            return len(lead) - left
        if held.phase == "transition":  # lead in from the held orientation to the same entry
            function = self._lead_in if callable(self._lead_in) else _default_lead_in()
            try:
                at = Rotation.from_quat(held.quat_xyzw)
                lead = lead_into_entry(cursor.order, at, function, self._limits)  # type: ignore[arg-type]
            except (ValueError, LimitError) as exc:
                raise _CannotResume(f"the host paused {gap * 1e3:.0f} ms during a transition; no "
                                    f"lead-in into the new loop could be planned ({exc})") from exc
            cursor.replace_transition(lead)
            return len(lead) - left
        traj = self._trajectory
        resume = self._resume if self._resume is not None else _default_resume()
        try:
            if held.phase == "loop":
                from_index = held.index
                run_up, join = resume(traj, from_index, self._limits)
                join = int(join)
                replaced = join - held.index - 1
            else:  # held during an earlier run-up: rejoin after where that one started
                from_index = cursor.resumed_from
                at = Rotation.from_quat(held.quat_xyzw)
                old_join = cursor.resume_join
                run_up, join = resume(traj, from_index, self._limits, start=at)
                replaced = left + join - old_join
            after: int | TrajectoryLike = join
            m = len(traj)
            if traj.closed and self._loops is not None and join >= self._loops * m:
                after = traj.stop_from(join, self._limits)  # the last pass ends in the run-up
            elif not traj.closed and join >= m:
                raise LimitError("the run-up would end past the end of the trajectory")
        except (ValueError, LimitError) as exc:
            _log.info(  # the reason is the report's stop_reason ("held: ..."), which the CLI shows
                "%s: cannot resume along the path from the %s sample %d (%s); the stream "
                "ends where the device holds",
                name,
                held.phase,
                held.index,
                exc,
            )
            raise _CannotResume(
                f"the host paused {gap * 1e3:.0f} ms and no resume from the {held.phase} "
                f"sample {held.index} could be planned ({exc})"
            ) from exc
        cursor.switch_to_resume(run_up, from_index, after, join)
        return len(run_up) - int(replaced)

    def _adopt(self, order: SwitchOrder) -> None:
        """A live switch has started: the stream now runs the new plan (stops, resumes)."""
        self._trajectory, self._limits = order.trajectory, order.limits
        if not order.trajectory.closed:
            self._loops = 1

    def _stop_requested(self) -> bool:
        return self._stop_event is not None and self._stop_event.is_set()

    def _restore_switch_interval(self) -> None:
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None

    def _request_stop(self, cursor: PlanCursor) -> bool:
        """Stop on path: at the next sample (virtual time), or planned ahead (real time).

        Returns False when the stream must end at once (no stop on path can be planned).
        """
        if not self._plan_ahead:
            return self._switch_to_stop(cursor)
        cursor.stop_wanted = True
        if self._planner is None:
            self._start_planner(cursor)
        return True

    def _start_planner(self, cursor: PlanCursor) -> None:
        """Plan the stop from a sample far enough ahead that it is ready before it is due."""
        here = cursor.stop_index()
        if cursor.phase == "loop":
            target = here + self._stop_ahead
            if not cursor.segment.closed:
                target = min(target, len(cursor.segment) - 1)
        else:  # a lead-in or run-up: the stop must start on it, or brake from the loop
            target = here + self._stop_ahead
            if target > len(cursor.segment) - 1:
                cursor.stop_wanted, cursor.stop_pending = False, True
                return
        if self._switch_interval is None:
            # the planner holds the GIL in pure-Python passes; let the streaming thread in
            # every fifth of a period (restored when the stop is planned)
            self._switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(min(self._switch_interval, 0.2 / self._rate))
        self._planner = StopPlanner(cursor.segment, cursor.phase, target, self._limits)

    def _poll_planner(self, cursor: PlanCursor) -> bool:
        """Switch to the planned stop when the cursor is at its first sample.

        Returns False when the stream must end at once (no stop on path can be planned).
        """
        planner = self._planner
        assert planner is not None
        same = planner.segment is cursor.segment and planner.phase == cursor.phase
        here = cursor.stop_index()
        if not planner.done():
            return True  # keep streaming the plan meanwhile
        self._planner = None
        self._restore_switch_interval()
        self._stop_ahead = max(self._stop_ahead, math.ceil(planner.elapsed * self._rate * 1.5) + 2)
        if planner.error is not None:
            if not isinstance(planner.error, (ValueError, LimitError)):
                raise planner.error
            if cursor.phase in ("lead-in", "resume", "transition") and same:
                cursor.stop_wanted, cursor.stop_pending = False, True
                return True
            _log.warning(
                "%s: cannot stop on the path from the %s sample %d (%s); using the device's stop",
                self._driver.name,
                planner.phase,
                planner.index,
                planner.error,
            )
            return False
        assert planner.result is not None
        if same and here == planner.index:
            cursor.stop_wanted = False
            cursor.switch_to_stop(planner.result)
        elif same and here < planner.index:
            self._planner = planner  # ready early: switch when the cursor gets there
        elif cursor.phase != "stop":
            self._stop_ahead *= 2  # the cursor passed it: plan again, further ahead
            self._start_planner(cursor)
        return True

    def _switch_to_stop(self, cursor: PlanCursor) -> bool:
        """Replace the rest of the plan by the stop-on-path from the sample under the cursor.

        That sample has not been sent; ``segment.stop_from(index)`` starts with its state, so the
        samples sent so far followed by the result are one continuous stream ending at rest.

        Returns
        -------
        bool
            False when no stop-on-path can be planned from here (e.g. a trajectory read from
            a file has no timing to brake along): the stream then ends at once and
            ``driver.stop()`` brings the device to rest with its own controlled stop. A lead-in
            or a run-up that cannot brake along itself goes on into the loop and the stop is
            planned from the loop sample it joins (``cursor.stop_pending``).
        """
        try:
            stop = cursor.segment.stop_from(cursor.stop_index(), self._limits)
        except (ValueError, LimitError) as exc:
            if cursor.phase in ("lead-in", "resume", "transition"):
                # it ends in the loop's own state: brake along the loop from its first sample
                _log.info(
                    "%s: no stop along the %s from its sample %d (%s); braking from the "
                    "loop sample it leads into",
                    self._driver.name,
                    cursor.phase,
                    cursor.index,
                    exc,
                )
                cursor.stop_pending = True
                return True
            _log.warning(
                "%s: cannot stop on the path from the %s sample %d (%s); using the device's stop",
                self._driver.name,
                cursor.phase,
                cursor.index,
                exc,
            )
            return False
        if len(stop) == 0:
            return False
        cursor.switch_to_stop(stop)
        return True

    def _tick_info(
        self, cursor: PlanCursor, tick: int, deadline: float, sent_at: float, sample: SampleLike
    ) -> TickInfo:
        return TickInfo(
            plan=self._label if self._live is None else self._live.label,
            tick=tick,
            phase=cursor.phase,
            index=cursor.index,
            loop=cursor.pass_no if cursor.phase == "loop" else cursor.passes_completed,
            deadline=deadline,
            sent_at=sent_at,
            lateness=sent_at - deadline,
            sample=sample,
        )

    def _safe_stop(self) -> None:
        try:
            self._driver.stop()
        except Exception:
            _log.exception(
                "%s: driver.stop() failed after the stream was aborted", self._driver.name
            )

    def _make_report(
        self,
        reason: str,
        stats: Stats,
        cursor: PlanCursor,
        lead: TrajectoryLike | None,
        t0: float,
        last_send: float,
        on_path: bool,
    ) -> StreamReport:
        device: DeviceReport | None
        try:
            device = self._driver.report()
        except Exception:
            _log.exception("%s: driver.report() failed", self._driver.name)
            device = None
        return stats.report(
            reason,
            loops_completed=cursor.passes_completed,
            lead_in_planned=0.0 if lead is None else float(lead.duration),
            rate=self._rate,
            duration=(last_send - t0) if stats.sent else 0.0,
            ended_on_path=on_path,
            device=device,
            plan=self._label if self._live is None else self._live.label,
            switches=() if self._live is None else self._live.switches,
        )


class _CannotResume(Exception):
    """No run-up from where the device holds could be planned after a host pause."""


def _default_lead_in() -> LeadInFunction:
    """:func:`trajgen.timing.transitions.lead_in`, imported on first use."""
    module = importlib.import_module("trajgen.timing.transitions")
    function: LeadInFunction = module.lead_in
    return function


def _default_resume() -> ResumeFunction:
    """:func:`trajgen.timing.transitions.resume`, imported on first use."""
    module = importlib.import_module("trajgen.timing.transitions")
    function: ResumeFunction = module.resume
    return function
