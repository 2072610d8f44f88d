"""Live edits: plan new loops outside the streaming loop and hand the streamer ready switches.

A :class:`LivePlanner` owns one planner thread and, by default, one planning *process*
(:mod:`trajgen.drivers.live_worker`; started before the stream starts, so its start-up is not
part of any edit). :meth:`LivePlanner.submit` (from any thread: a file watcher, a GUI, a test)
hands it an :class:`Edit`, a ready trajectory or keyframes to plan; a burst of edits faster
than planning is coalesced to the last one (an edit still waiting is replaced, one being
planned is finished and then superseded). The streamer calls :meth:`LivePlanner.poll` once
per loop tick with where it is; that call never blocks (unless the planner was made
`synchronous`, for virtual-time runs) and never plans:

1. the planner thread does the cheap part here (reads the file, tightens its limits to the
   device) and takes the stream's position from the next ``poll``;
2. the planning process plans the new loop (spline, timing, samples, verification), then the
   transition (:func:`trajgen.timing.switch.plan_switch`) from a switch tick as far ahead
   of *the time the loop is ready* as its last transitions took to plan, `lead` at least
   (planned again from further ahead if it would arrive late), and, for a finite run, the
   final stop of the new loop; and runs the driver's picklable pre-flight
   (``driver.live_check()``) of each. A driver without one has ``driver.check_plan`` called
   from the planner thread;
3. ``poll`` returns the :class:`SwitchOrder` on the tick whose sample it replaces; the
   streamer sends the transition, then the new loop. A switch that arrived late anyway is
   asked again from further ahead (`lead` doubled, up to :data:`MAX_LEAD`).

The streaming process then spends only the cheap part, the pickling of the job and of the
result, and a pre-flight without ``live_check`` on an edit; while a planner is attached the
interpreter's thread switch interval is 0.5 ms at most, so that work hands the streaming
thread the interpreter lock within a fraction of a tick.

A plan that cannot be made, that the driver refuses, or whose planning process died, is
reported (:class:`Refusal`, the `on_event` callback) and the running loop goes on (the next
edit starts a new process). Every switch is recorded (:class:`SwitchRecord`,
:attr:`LivePlanner.switches`).
"""

from __future__ import annotations

import functools
import logging
import math
import pickle
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from scipy.spatial.transform import Rotation
from trajgen.drivers.base import Driver, TrajectoryLike
from trajgen.drivers.live_keys import LIVE_MARGIN, KeyframePlanner, keyframe_planner
from trajgen.drivers.live_worker import (
    WORKER_NICE,
    InlineRunner,
    Outcome,
    PlanningProcess,
    TransitionJob,
    WorkerDied,
    run_edit,
    run_transition,
)

from trajgen.errors import TrajgenError
from trajgen.limits import Limits
from trajgen.timing.switch import PhaseChoice, Switch, from_phase
from trajgen.trajectory import Trajectory

__all__ = [
    "DEFAULT_LEAD",
    "LIVE_MARGIN",
    "STAGES",
    "Edit",
    "KeyframePlanner",
    "LivePlanner",
    "LoopPosition",
    "PlanFunction",
    "Refusal",
    "SwitchOrder",
    "SwitchRecord",
    "keyframe_planner",
    "lead_into_entry",
]

_log = logging.getLogger(__name__)

#: How far ahead of the running sample a switch is asked for at least (s); the planning
#: process adds what planning the transition takes (in real time).
DEFAULT_LEAD = 0.02
#: The longest look-ahead asked for after switches that arrived too late (s).
MAX_LEAD = 5.0
#: The steps of an edit that :attr:`SwitchRecord.stages` times, in order (a transition
#: planned again, after one that would have arrived late, adds its steps as "... (again)").
STAGES = ("edit", "submitted", "read", "job sent", "worker start", "loop planned",
          "loop checked", "transition planned", "transition checked", "result received",
          "order ready", "switch tick due", "first transition sample")

#: ``plan(payload) -> (trajectory, limits)``: how an edit's payload (e.g. keyframes) is planned.
PlanFunction = Callable[[Any], tuple[Trajectory, Limits]]


class _Cursor(Protocol):
    """What :meth:`LivePlanner.poll_cursor` uses of the streamer's plan cursor."""

    @property
    def loop(self) -> TrajectoryLike: ...
    @property
    def loop_index(self) -> int: ...
    def switch_to_transition(self, order: SwitchOrder) -> None: ...


def lead_into_entry(
    order: SwitchOrder,
    at: Rotation,
    lead_in: Callable[[Rotation, Any, Limits], TrajectoryLike],
    limits: Limits,
) -> TrajectoryLike:
    """After a host pause during `order`'s transition: from rest at `at` into the new loop at
    the same entry sample (``lead_in(at, new loop from the entry, limits)``)."""
    return lead_in(at, from_phase(order.trajectory, order.switch.entry), limits)


@dataclass(frozen=True)
class Edit:
    """A new plan for a running stream.

    Attributes
    ----------
    label : str
        What the plan is called in progress lines and reports (e.g. ``"sweep.yaml #2"``).
    trajectory : Trajectory, optional
        A ready trajectory (sampled from a Timing at the stream's rate), with `limits`.
    limits : Limits, optional
        The limits `trajectory` was planned for.
    payload : object, optional
        Anything the planner's `plan` function turns into ``(trajectory, limits)`` (keyframes).
    phase : {"auto", "nearest", "same"}
        How the entry phase is chosen (:mod:`trajgen.timing.switch`).
    edited : float, optional
        When the edit was made (``time.perf_counter()``; e.g. a file's modification time),
        if before it was submitted: the edit's latency is measured from there.
    """

    label: str
    trajectory: Trajectory | None = None
    limits: Limits | None = None
    payload: Any = None
    phase: PhaseChoice = "auto"
    edited: float | None = None

    def __post_init__(self) -> None:
        if (self.trajectory is None) == (self.payload is None):
            raise ValueError("an Edit needs either a trajectory (with limits) or a payload")
        if self.trajectory is not None and not isinstance(self.limits, Limits):
            raise TypeError("an Edit with a trajectory needs its Limits")


@dataclass(frozen=True)
class LoopPosition:
    """Where the streamer is, passed to :meth:`LivePlanner.poll` on every loop tick.

    Attributes
    ----------
    trajectory : Trajectory
        The loop (or open trajectory) being streamed.
    index : int
        The continued index (``pass * M + k``) of the sample about to be sent.
    limits : Limits
        The limits the running plan keeps.
    """

    trajectory: Trajectory
    index: int
    limits: Limits


@dataclass(frozen=True)
class SwitchOrder:
    """A switch ready to run: stream `switch.transition` instead of sample `switch.index`."""

    label: str
    old_label: str
    old: Trajectory
    switch: Switch
    trajectory: Trajectory
    limits: Limits
    final_stop: Trajectory | None
    submitted: float
    planning: float
    transition_planning: float
    stamps: tuple[tuple[str, float], ...] = ()
    cpu: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class SwitchRecord:
    """One switch as it happened (a row of the run report).

    Attributes
    ----------
    time : float
        Stream time of the first transition sample (s since the stream's first deadline).
    old, new : str
        Labels of the plans switched from and to.
    kind : {"direct", "via-stop"}
    transition_duration : float
        Seconds.
    phase : float
        Entry phase in the new loop (s).
    edit_to_transition : float
        Wall time from the edit's submission to the first transition sample (s).
    planning : float
        Compute time of the new loop: spline, timing, samples, verification, pre-flight (s).
    transition_planning : float
        Compute time of the transition and its pre-flight (s).
    stages : tuple of (str, float)
        When each step of the edit ended, in seconds after the edit (:data:`STAGES`).
    cpu : tuple of float
        CPU time (s) of the new loop and of the transition (with their pre-flight) where they
        were planned.
    """

    time: float
    old: str
    new: str
    kind: str
    transition_duration: float
    phase: float
    edit_to_transition: float
    planning: float
    transition_planning: float
    stages: tuple[tuple[str, float], ...] = ()
    cpu: tuple[float, float] = (0.0, 0.0)

    @staticmethod
    def lines(plan: str, switches: tuple[SwitchRecord, ...], samples: int) -> list[str]:
        """The run report's lines about live switches (none without switches)."""
        if not switches:
            return []
        head = (f"  plan at the end: {plan}; {len(switches)} live switch(es), {samples} "
                "transition samples:")
        return [head, *(f"    {record.format()}" for record in switches)]

    def format(self) -> str:
        """One line for the run report."""
        return (
            f"t={self.time:.3f} s: {self.old} -> {self.new}, {self.kind}, transition "
            f"{self.transition_duration:.3f} s, entry phase {self.phase:.3f} s; edit to "
            f"transition {self.edit_to_transition * 1e3:.1f} ms (planning "
            f"{self.planning * 1e3:.1f} ms + transition {self.transition_planning * 1e3:.1f} ms)"
        )


@dataclass(frozen=True)
class Refusal:
    """An edit that was not switched to; the running loop went on."""

    label: str
    reason: str

    def format(self) -> str:
        return f"{self.label}: refused, the running loop goes on: {self.reason}"


@dataclass
class _Ready:
    seq: int
    label: str
    trajectory: Trajectory
    limits: Limits
    phase: PhaseChoice
    submitted: float
    planning: float
    stamps: list[tuple[str, float]]
    cpu: float


@dataclass
class _Request:
    ready: _Ready
    position: LoopPosition
    old_label: str
    index: int
    loops: int | None
    since: float


@dataclass
class _State:
    edit: tuple[int, Edit, float] | None = None  # waiting to be planned
    request: _Request | None = None  # waiting for a transition
    ready: _Ready | None = None  # planned loop, no switch yet
    asked: int = -1  # seq of the ready plan a request was posted for
    order: SwitchOrder | None = None
    order_seq: int = -1
    busy: bool = False
    closed: bool = False


class LivePlanner:
    """Plan edits in a planning process and hand a streamer switches into them.

    Parameters
    ----------
    driver : Driver
        The device the stream goes to. Its ``live_check()`` pre-flight runs in the planning
        process; a driver without one has its ``check_plan`` called from the planner's thread.
        Either checks every new loop, transition and final stop.
    plan : callable, optional
        ``plan(payload) -> (trajectory, limits)`` for edits that carry a payload (keyframes);
        with a ``prepare(payload)`` method (:class:`KeyframePlanner`) the returned job is what
        runs in the planning process; else ``plan`` and the payload are sent there as they
        are (they must pickle; otherwise they are planned in the planner's thread).
    lead : float, optional
        Seconds ahead (of the time a transition is planned) a switch is asked for at least;
        in real time the planning process adds what its transitions take. Default
        :data:`DEFAULT_LEAD`.
    synchronous : bool, optional
        Let :meth:`poll` wait for the planner (for virtual-time streams, where waiting costs no
        stream time; never with a real clock). Default False.
    on_event : callable, optional
        ``on_event(record_or_refusal)``, called from the planner's thread for a refusal and
        from the streamer's thread for a switch.
    process : bool, optional
        Plan in a worker process (default True): planning then never holds the streaming
        process's interpreter lock. It is started here and :meth:`attach` waits until it is
        ready, so its start-up is not part of any edit. False plans in the planner's thread.
    nice : int, optional
        Added to the planning process's niceness (default
        :data:`~trajgen.drivers.live_worker.WORKER_NICE`: the stream gets the CPU first).
    """

    def __init__(
        self,
        driver: Driver,
        plan: PlanFunction | None = None,
        *,
        lead: float = DEFAULT_LEAD,
        synchronous: bool = False,
        on_event: Callable[[SwitchRecord | Refusal], None] | None = None,
        process: bool = True,
        nice: int = WORKER_NICE,
    ) -> None:
        if not isinstance(driver, Driver):
            raise TypeError(f"driver must be a drivers.Driver, got {type(driver).__name__}")
        if not math.isfinite(lead) or lead <= 0.0:
            raise ValueError(f"lead must be a positive number of seconds, got {lead!r}")
        self._driver = driver
        self._plan = plan
        self._lead = self._lead0 = float(lead)
        self._synchronous = bool(synchronous)
        self._on_event = on_event
        self._cond = threading.Condition()
        self._state = _State()
        self._seq = 0
        self._label = ""
        self._loops: int | None = None
        self._switches: list[SwitchRecord] = []
        self._refusals: list[Refusal] = []
        self._pending = False  # fast path for poll(): anything to look at?
        self._submitted = math.nan  # when the last edit was submitted
        self._position: tuple[LoopPosition, float, int] | None = None  # (where, when, seq seen)
        self._switch_interval: float | None = None
        self._runner: PlanningProcess | InlineRunner = PlanningProcess(nice) if process else \
            InlineRunner()
        self._ship_plan = process and plan is not None and not hasattr(plan, "prepare") and \
            _pickles(plan)
        self._started = threading.Event()
        self._start_error: str | None = None
        self._thread = threading.Thread(target=self._work, name="trajgen-live-planner",
                                        daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ any thread

    def submit(self, edit: Edit) -> int:
        """Hand the planner a new plan; returns its sequence number. Never blocks on planning.

        An edit still waiting to be planned is replaced (a burst ends on its last edit).
        """
        if not isinstance(edit, Edit):
            raise TypeError(f"submit takes an Edit, got {type(edit).__name__}")
        if edit.payload is not None and self._plan is None:
            raise ValueError("this planner has no plan function for an edit's payload")
        with self._cond:
            if self._state.closed:
                raise RuntimeError("the live planner is closed")
            self._seq += 1
            if self._state.edit is not None:
                _log.info("edit %s superseded by %s before planning", self._state.edit[1].label,
                          edit.label)
            now = time.perf_counter()
            self._state.edit = (self._seq, edit, now if edit.edited is None else edit.edited)
            self._submitted = now
            self._pending = True  # poll() now records where the stream is
            self._cond.notify_all()
            return self._seq

    @property
    def label(self) -> str:
        """Label of the plan the stream is running (or switching to)."""
        return self._label

    @property
    def switches(self) -> tuple[SwitchRecord, ...]:
        """Every switch so far, in order."""
        return tuple(self._switches)

    @property
    def refusals(self) -> tuple[Refusal, ...]:
        """Every refused edit so far, in order."""
        with self._cond:
            return tuple(self._refusals)

    @property
    def worker_pid(self) -> int | None:
        """The planning process's pid (None when planning inline or before it started)."""
        return self._runner.pid if isinstance(self._runner, PlanningProcess) else None

    @property
    def idle(self) -> bool:
        """Whether no edit is waiting, being planned, or ready to switch to."""
        with self._cond:
            s = self._state
            return (s.edit is None and s.request is None and s.ready is None
                    and s.order is None and not s.busy)

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until :attr:`idle` or the planner can do no more without the streamer."""
        with self._cond:
            return self._cond.wait_for(
                lambda: (self._state.edit is None and not self._state.busy
                         and self._state.request is None), timeout)

    def wait_ready(self, timeout: float | None = None) -> bool:
        """Block until the planning process is up (True), or `timeout` s passed (False)."""
        return self._started.wait(timeout)

    def close(self) -> None:
        """Stop the planner and its process (an edit being planned is finished first)."""
        with self._cond:
            self._state.closed = True
            self._cond.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join()
        self._runner.close()
        self._restore_switch_interval()

    def __enter__(self) -> LivePlanner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- streamer side

    def attach(self, label: str, loops: int | None) -> None:
        """The streamer starts: name the running plan, and how many passes a plan runs.

        Waits (at most 60 s) for the planning process to be up, so that its start-up is not
        part of the first edit. The switches recorded so far are forgotten (:attr:`switches`
        is then this run's). The interpreter's thread switch interval is shortened until
        :meth:`close` (0.5 ms at most), so the planner's own short work in this process (read
        the file, unpickle results, pre-flight without a ``live_check``) hands the streaming
        thread the lock within a fraction of a tick.
        """
        if not self._started.wait(60.0):
            _log.warning("the planning process is not up after 60 s; edits wait for it")
        self._label = label
        self._loops = loops
        self._switches = []
        if self._switch_interval is None:
            self._switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(min(self._switch_interval, 5e-4))

    def _restore_switch_interval(self) -> None:
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None

    def poll(self, position: LoopPosition) -> SwitchOrder | None:
        """Called by the streamer before each loop sample; the order to run now, or None.

        Cheap when nothing is pending (one attribute read); otherwise takes a lock for a few
        microseconds (and records `position` for the planner). Never plans. Blocks only when
        the planner is `synchronous`.
        """
        if not self._pending:
            return None
        with self._cond:
            s = self._state
            self._position = (position, time.perf_counter(), self._seq)
            if s.edit is not None or s.busy:
                self._cond.notify_all()  # the planner may be waiting for where the stream is
            if self._synchronous:
                self._cond.wait_for(lambda: s.edit is None and not s.busy and s.request is None)
            order = s.order
            if order is not None:
                if s.ready is not None and s.ready.seq > s.order_seq:
                    s.order = None  # superseded by a newer plan: ask again for that one
                    order = None
                elif order.switch.index == position.index and position.trajectory is order.old:
                    s.order = None
                    s.ready = None
                    self._pending = self._anything(s)
                    # the planning process adds what its transitions take to the lead itself
                    self._lead = self._lead0
                    return order
                elif position.trajectory is not order.old or order.switch.index < position.index:
                    s.order = None  # too late (or the loop changed): ask again further ahead
                    order = None
                    self._lead = min(MAX_LEAD, 2.0 * self._lead)
                    s.asked = -1
                    _log.info("switch arrived late; asking %.3f s ahead", self._lead)
                else:
                    return None  # wait for its sample
            ready = s.ready
            if ready is not None and s.asked != ready.seq and s.request is None:
                if not position.trajectory.closed and position.index >= len(
                        position.trajectory) - 1:
                    return None  # the open trajectory ends first; it can not be switched from
                s.request = _Request(ready, position, self._label, position.index, self._loops,
                                     time.perf_counter())
                s.asked = ready.seq
                self._cond.notify_all()
                if self._synchronous:
                    self._cond.wait_for(lambda: s.request is None and not s.busy)
            self._pending = self._anything(s)
        return None

    def poll_cursor(self, cursor: _Cursor, limits: Limits) -> SwitchOrder | None:
        """:meth:`poll` for the streamer's cursor on a loop sample; a returned order has been
        spliced in (the cursor is on the transition's first sample)."""
        order = self.poll(LoopPosition(cursor.loop, cursor.loop_index, limits))  # type: ignore[arg-type]
        if order is not None:
            cursor.switch_to_transition(order)
        return order

    def switched(self, order: SwitchOrder, at: float) -> SwitchRecord:
        """The streamer sent the first transition sample of `order` at stream time `at`."""
        sw = order.switch
        now = time.perf_counter()
        stages = sorted([*order.stamps, ("first transition sample", now)], key=lambda x: x[1])
        record = SwitchRecord(
            time=at,
            old=order.old_label,
            new=order.label,
            kind=sw.kind,
            transition_duration=sw.duration,
            phase=sw.phase,
            edit_to_transition=now - order.submitted,
            planning=order.planning,
            transition_planning=order.transition_planning,
            stages=tuple((name, t - order.submitted) for name, t in stages),
            cpu=order.cpu,
        )
        self._label = order.label
        self._switches.append(record)
        _log.info("switched: %s", record.format())
        _log.debug("%s: ms after the edit: %s", order.label,
                   ", ".join(f"{name} {t * 1e3:.1f}" for name, t in record.stages))
        if self._on_event is not None:
            self._on_event(record)
        return record

    # ---------------------------------------------------------------------- worker

    @staticmethod
    def _anything(s: _State) -> bool:
        return (s.edit is not None or s.busy or s.ready is not None or s.order is not None
                or s.request is not None)

    def _has_work(self) -> bool:
        s = self._state
        return s.closed or s.edit is not None or s.request is not None

    @property
    def busy(self) -> bool:
        """Whether the planner is planning right now (a plain attribute read)."""
        return self._state.busy

    @property
    def pending(self) -> bool:
        """Whether :meth:`poll` has anything to look at (a plain attribute read)."""
        return self._pending

    def _work(self) -> None:
        try:
            self._runner.start()
        except Exception as exc:  # planning then fails edit by edit, with this reason
            self._start_error = f"the planning process did not start: {exc}"
            _log.warning("%s", self._start_error)
        self._started.set()
        while True:
            with self._cond:
                s = self._state
                self._cond.wait_for(self._has_work)
                if s.closed:
                    return
                # the newest edit first: a request for an older plan is then obsolete
                job: tuple[int, Edit, float] | _Request
                if s.edit is not None:
                    job, s.edit = s.edit, None
                else:
                    assert s.request is not None
                    job = s.request
                s.busy = True
                self._pending = True
            label = job[1].label if isinstance(job, tuple) else job.ready.label
            try:
                if isinstance(job, _Request):
                    self._plan_transition(job)
                else:
                    self._plan_edit(*job)
            except WorkerDied as exc:
                self._refuse(label, str(exc))
            except Exception as exc:  # never let the planner die silently
                _log.exception("live planner: unexpected error")
                self._refuse(label, f"{type(exc).__name__}: {exc}")
            finally:
                with self._cond:
                    s.busy = False
                    if isinstance(job, _Request) and s.request is job:
                        s.request = None
                    self._pending = self._anything(s)
                    self._cond.notify_all()

    def _refuse(self, label: str, reason: str) -> None:
        refusal = Refusal(label, reason)
        _log.info("%s", refusal.format())  # reported through on_event and refusals
        with self._cond:
            self._refusals.append(refusal)
        if self._on_event is not None:
            self._on_event(refusal)

    def _loop_job(self, edit: Edit) -> tuple[Any, tuple[Trajectory, Limits] | None]:
        """(job for the planning process, or None; a plan already made, or None)."""
        if edit.trajectory is not None:
            assert edit.limits is not None
            return None, (edit.trajectory, edit.limits)
        assert self._plan is not None
        prepare = getattr(self._plan, "prepare", None)
        if prepare is not None:
            return prepare(edit.payload), None  # the cheap part here (read the file)
        if self._ship_plan or isinstance(self._runner, InlineRunner):
            return functools.partial(self._plan, edit.payload), None
        return None, self._plan(edit.payload)  # a plan function that does not pickle

    def _where(self, seq: int) -> tuple[LoopPosition, float] | None:
        """Where the stream is, seen by poll() since edit `seq` (waits up to 50 ms for it)."""
        with self._cond:
            self._cond.wait_for(lambda: (self._position is not None and self._position[2] >= seq)
                                or self._state.closed, 0.05)
            pos = self._position
        if pos is None or pos[2] < seq:
            return None
        return pos[0], pos[1]

    def _check_here(self, *plans: TrajectoryLike | None) -> None:
        for plan in plans:
            if plan is not None:
                self._driver.check_plan(plan)

    def _plan_edit(self, seq: int, edit: Edit, submitted: float) -> None:
        if self._start_error is not None:
            raise WorkerDied(self._start_error)
        start = time.perf_counter()
        stamps = [("edit", submitted), ("submitted", self._submitted)]
        try:
            job, ready = self._loop_job(edit)
            stamps.append(("read", time.perf_counter()))
            where = self._where(seq)
            check = self._driver.live_check()
        except (TrajgenError, ValueError, TypeError) as exc:
            self._refuse(edit.label, str(exc))
            return
        transition = None
        if where is not None:
            transition = TransitionJob(where[0].trajectory, where[0].index, where[0].limits,
                                       edit.phase, self._loops,
                                       None if self._synchronous else where[1], self._lead)
        here = time.perf_counter() - start
        stamps.append(("job sent", time.perf_counter()))
        out: Outcome = self._runner.run(run_edit, job, ready, transition, check)
        start = time.perf_counter()
        stamps += [*out.stamps, ("result received", start)]
        _log.debug("%s: planned in %.1f ms here + %.1f ms (loop) + %.1f ms (switch at %s) "
                   "there, %.1f ms after the edit", edit.label, here * 1e3, out.loop_seconds * 1e3,
                   out.transition_seconds * 1e3, out.switch and out.switch.index,
                   (start - submitted) * 1e3)
        if out.refused is not None and out.stage == "loop":
            self._refuse(edit.label, out.refused)
            return
        assert out.trajectory is not None and out.limits is not None
        try:
            if check is None:
                self._check_here(out.trajectory)
        except (TrajgenError, ValueError) as exc:
            self._refuse(edit.label, str(exc))
            return
        planning = out.loop_seconds + here + time.perf_counter() - start
        ready_plan = _Ready(seq, edit.label, out.trajectory, out.limits, edit.phase, submitted,
                            planning, stamps, out.loop_cpu)
        with self._cond:
            if self._state.edit is not None:
                return  # superseded while planning: the newer edit is next
            self._state.ready = ready_plan
            if where is not None:
                self._state.asked = seq  # its transition is planned already: poll() waits
        if where is not None:
            self._order(ready_plan, out, where[0], self._label, check, stamps)

    def _order(self, ready: _Ready, out: Outcome, pos: LoopPosition, old_label: str,
               check: Any, stamps: list[tuple[str, float]]) -> None:
        """Turn a planned transition into the order poll() hands the streamer."""
        start = time.perf_counter()
        if out.refused is not None:
            with self._cond:
                if self._state.ready is ready:
                    self._state.ready = None
            self._refuse(ready.label, f"no transition the device can follow: {out.refused}")
            return
        if out.switch is None:
            return  # the running (open) trajectory ends first: poll() asks when it can
        try:
            if check is None:
                self._check_here(out.switch.transition, out.final_stop)
        except (TrajgenError, ValueError) as exc:
            with self._cond:
                if self._state.ready is ready:
                    self._state.ready = None
            self._refuse(ready.label, f"no transition the device can follow: {exc}")
            return
        order = SwitchOrder(
            label=ready.label,
            old_label=old_label,
            old=pos.trajectory,
            switch=out.switch,
            trajectory=ready.trajectory,
            limits=ready.limits,
            final_stop=out.final_stop,
            submitted=ready.submitted,
            planning=ready.planning,
            transition_planning=out.transition_seconds + time.perf_counter() - start,
            stamps=(*stamps, ("order ready", time.perf_counter())),
            cpu=(ready.cpu, out.transition_cpu),
        )
        with self._cond:
            if self._state.ready is ready and self._state.edit is None:
                self._state.order = order
                self._state.order_seq = ready.seq
                self._state.asked = ready.seq

    def _plan_transition(self, req: _Request) -> None:
        with self._cond:
            if self._state.edit is not None or self._state.ready is not req.ready:
                return  # obsolete: a newer edit is waiting
        ready, pos = req.ready, req.position
        check = self._driver.live_check()
        # the planning process asks far enough ahead for the transition to be planned in time
        # (in virtual time the stream waits for it: `lead` as is)
        job = TransitionJob(pos.trajectory, req.index, pos.limits, ready.phase,
                            req.loops, None if self._synchronous else req.since, self._lead)
        sent = time.perf_counter()
        out: Outcome = self._runner.run(run_transition, ready.trajectory, ready.limits, job,
                                        check)
        again = [("transition asked", req.since), ("job sent", sent), *out.stamps,
                 ("result received", time.perf_counter())]
        stamps = [*ready.stamps, *((f"{name} (again)", t) for name, t in again)]
        self._order(ready, out, pos, req.old_label, check, stamps)


def _pickles(obj: object) -> bool:
    try:
        pickle.dumps(obj)
    except Exception:
        return False
    return True
