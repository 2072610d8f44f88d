"""The live planner's planning process: plans are made outside the streaming process.

A worker thread of the streaming process still shares its interpreter lock: while it plans
(spline, timing, samples, verification, the transition), the streaming thread waits for the
lock at every tick, and at 500 Hz it misses ticks. :class:`PlanningProcess` runs the planning
in one worker process (``forkserver``, or ``spawn``), started (and warmed up: the
planning modules imported) before the stream starts, so neither its start-up nor its compute
is on the streaming loop. The streaming process only pickles the job (keyframes, limits, the
running loop) and unpickles the result (arrays).

:func:`run_edit` is the job: plan the new loop, then, when the stream's position is known,
the transition from a switch tick far enough ahead of *the time the loop is ready* (the job
moves the tick on by the time it took), then the final stop, and the picklable pre-flight
(:meth:`trajgen.drivers.base.Driver.live_check`) of each. Every refusal comes back as text:
the process never raises into the streaming process. A worker that dies (killed, out of
memory) is :class:`WorkerDied` for that edit; the next edit starts a new worker.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import pickle
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection
from multiprocessing.context import ForkServerContext, SpawnContext
from multiprocessing.process import BaseProcess
from typing import Any, TypeVar

from trajgen.drivers.base import TrajectoryLike

from trajgen.errors import TrajgenError
from trajgen.limits import Limits
from trajgen.timing.switch import PhaseChoice, Switch, plan_switch
from trajgen.trajectory import Trajectory

__all__ = [
    "WORKER_NICE",
    "InlineRunner",
    "LoopJob",
    "Outcome",
    "PlanningProcess",
    "TransitionJob",
    "WorkerDied",
    "run_edit",
    "run_transition",
]

#: ``job() -> (trajectory, limits)``: a picklable plan of a new loop.
LoopJob = Callable[[], tuple[Trajectory, Limits]]
#: A picklable pre-flight of a plan (raises a TrajgenError to refuse it).
Check = Callable[[TrajectoryLike], None]

_T = TypeVar("_T")

#: Seconds a planned switch must still be ahead of the stream when the worker is done with
#: it (the streaming process's own checks and the hand-over); else it is planned again from
#: further ahead, at most :data:`RETRIES` times, before the streamer is asked again.
DELIVERY = 0.015
RETRIES = 3
#: The first guess of a transition's compute time, relative to its new loop's.
LOOP_TO_TRANSITION = 1.6


class WorkerDied(RuntimeError):
    """The planning process ended while it planned (the edit is refused, the loop goes on)."""


@dataclass(frozen=True)
class TransitionJob:
    """What the worker needs to plan a switch out of the running loop.

    Attributes
    ----------
    old : Trajectory
        The running loop.
    index : int
        The continued index of the old sample about to be sent at `since`.
    old_limits : Limits
    phase : {"auto", "nearest", "same"}
    loops : int or None
        Passes of the new loop in a finite run (its final stop is planned), None forever.
    since : float or None
        ``time.perf_counter()`` when `index` was about to be sent; the worker moves the switch
        tick on by the time passed since, plus `lead`. None: `index` plus `lead` as is (a
        stream in virtual time, which waits for the planner).
    lead : float
        Seconds ahead the switch is asked for (what planning the transition and delivering
        it take).
    """

    old: Trajectory
    index: int
    old_limits: Limits
    phase: PhaseChoice
    loops: int | None
    since: float | None
    lead: float

    def switch_index(self) -> int:
        """The earliest old sample the transition may start at, seen from now."""
        ahead = self.lead if self.since is None else time.perf_counter() - self.since + self.lead
        return self.index + max(1, math.ceil(ahead * self.old.rate))


@dataclass(frozen=True)
class Outcome:
    """What :func:`run_edit` sends back (plain data; a refusal as text).

    Attributes
    ----------
    trajectory, limits : the new loop and its limits (None when the loop was refused).
    loop_seconds : float
        Compute time of the loop in the worker: plan, samples, verification, pre-flight (s).
    switch : Switch or None
        The transition, when one was asked for and found.
    final_stop : Trajectory or None
        The new loop's final stop, for a finite run.
    transition_seconds : float
        Compute time of the transition, the final stop and their pre-flight (s).
    refused : str or None
        Why the edit was refused (None: it was not).
    stage : {"loop", "transition"}
        What the refusal is about.
    stamps : tuple of (str, float)
        When each step ended in the worker (``time.perf_counter()``, the same clock in every
        process of the host): ``"worker start"``, ``"loop planned"``, ``"loop checked"``,
        ``"transition planned"``, ``"transition checked"`` (the last attempt's) and
        ``"switch tick due"`` (when the switch's first sample is due, for a real-time stream).
    loop_cpu, transition_cpu : float
        CPU time of the worker (``time.process_time()``) for the loop and the transition (s).
    attempts : int
        Transitions planned (more than 1: the first would have arrived too late).
    """

    trajectory: Trajectory | None = None
    limits: Limits | None = None
    loop_seconds: float = 0.0
    switch: Switch | None = None
    final_stop: Trajectory | None = None
    transition_seconds: float = 0.0
    refused: str | None = None
    stage: str = "loop"
    stamps: tuple[tuple[str, float], ...] = ()
    loop_cpu: float = 0.0
    transition_cpu: float = 0.0
    attempts: int = 0


def _reason(exc: BaseException) -> str:
    if isinstance(exc, TrajgenError | ValueError | TypeError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


def run_edit(
    job: LoopJob | None,
    ready: tuple[Trajectory, Limits] | None,
    transition: TransitionJob | None,
    check: Check | None,
) -> Outcome:
    """Plan a new loop (`job`, or take `ready`) and, with `transition`, the switch into it.

    Runs in the planning process (or inline). Never raises: anything that goes wrong is an
    :class:`Outcome` with `refused` set.
    """
    start, cpu = time.perf_counter(), time.process_time()
    stamps = [("worker start", start)]
    try:
        if job is not None:
            traj, limits = job()
        else:
            assert ready is not None
            traj, limits = ready
        stamps.append(("loop planned", time.perf_counter()))
        if check is not None:
            check(traj)
        stamps.append(("loop checked", time.perf_counter()))
    except Exception as exc:  # returned, never raised into the streaming process
        return Outcome(refused=_reason(exc), loop_seconds=time.perf_counter() - start,
                       stamps=tuple(stamps), loop_cpu=time.process_time() - cpu)
    loop_seconds = time.perf_counter() - start
    loop_cpu = time.process_time() - cpu
    if transition is None:
        return Outcome(traj, limits, loop_seconds, stamps=tuple(stamps), loop_cpu=loop_cpu)
    transition = _ahead(transition, LOOP_TO_TRANSITION * loop_seconds)
    return _transition(traj, limits, loop_seconds, transition, check, stamps, loop_cpu)


def run_transition(
    traj: Trajectory, limits: Limits, transition: TransitionJob, check: Check | None
) -> Outcome:
    """The switch into an already planned loop (a switch that arrived late is asked again)."""
    return _transition(traj, limits, 0.0, _ahead(transition, 0.0), check,
                       [("worker start", time.perf_counter())], 0.0)


def _ahead(job: TransitionJob, first_guess: float) -> TransitionJob:
    """`job` asked far enough ahead for the transition to be planned in time the first time
    rather than twice: as long as the slowest of the last transitions planned here took
    (:data:`AHEAD` times), else `first_guess`. (In virtual time the stream waits: the switch
    tick is `lead` ahead, whatever the compute takes.)"""
    if job.since is None:
        return job
    guess = max(_RECENT) if _RECENT else first_guess
    return replace(job, lead=max(job.lead, AHEAD * guess + DELIVERY))


#: Wall times (s) of the last transitions planned in this process (the next lead's guess).
_RECENT: list[float] = []
#: How much longer than the slowest recent transition the switch tick is first asked for.
AHEAD = 1.25


def _transition(traj: Trajectory, limits: Limits, loop_seconds: float, job: TransitionJob,
                check: Check | None, stamps: list[tuple[str, float]],
                loop_cpu: float) -> Outcome:
    start, cpu = time.perf_counter(), time.process_time()
    old = job.old
    lead = job.lead
    attempts = 0
    for _ in range(RETRIES + 1):
        index = replace(job, lead=lead).switch_index()
        if not old.closed and index >= len(old):  # the open trajectory ends first
            return Outcome(traj, limits, loop_seconds, stamps=tuple(stamps), loop_cpu=loop_cpu)
        t0 = time.perf_counter()
        attempts += 1
        try:
            sw = plan_switch(old, index, traj, job.old_limits, limits, phase=job.phase)
            planned = time.perf_counter()
            if check is not None:
                check(sw.transition)
            final_stop = None
            if job.loops is not None and traj.closed:
                final_stop = traj.stop_from(job.loops * len(traj), limits)
                if check is not None:
                    check(final_stop)
        except Exception as exc:
            return Outcome(traj, limits, loop_seconds, refused=_reason(exc), stage="transition",
                           transition_seconds=time.perf_counter() - start, stamps=tuple(stamps),
                           loop_cpu=loop_cpu, transition_cpu=time.process_time() - cpu,
                           attempts=attempts)
        took = time.perf_counter() - t0
        _RECENT[:] = [*_RECENT[-2:], took]
        if job.since is None:
            break
        # where the stream will be when the streaming process has the order
        due = job.since + (sw.index - job.index) / old.rate
        if time.perf_counter() + DELIVERY < due:
            break
        lead = 2.0 * took + DELIVERY  # too late: from further ahead
    done = time.perf_counter()
    marks = [*stamps, ("transition planned", planned), ("transition checked", done)]
    if job.since is not None:
        marks.append(("switch tick due", due))
    return Outcome(traj, limits, loop_seconds, sw, final_stop, done - start, stamps=tuple(marks),
                   loop_cpu=loop_cpu, transition_cpu=time.process_time() - cpu,
                   attempts=attempts)


#: Niceness added to the planning process: on a host with fewer free cores than busy
#: processes, the streaming process gets the CPU before the planning does.
WORKER_NICE = 5


def _init_worker(nice: int = WORKER_NICE) -> None:
    """The worker's initializer: a Ctrl-C reaches the whole process group, and the streaming
    process handles it (a stop on path, then it ends the worker): the worker ignores it; and
    it runs at a lower priority than the stream (`nice` added to its niceness)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(os, "nice") and nice:
        try:
            os.nice(nice)
        except OSError:
            pass


def _warm_up() -> int:
    """Import what planning needs (the first job would pay for it otherwise)."""
    import trajgen.pipeline
    import trajgen.timing.transitions  # noqa: F401

    return os.getpid()


def _context() -> ForkServerContext | SpawnContext:
    # never fork: the streaming process has threads (ur_rtde's, the planner's) and sockets
    if "forkserver" in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("forkserver")
    return multiprocessing.get_context("spawn")


class InlineRunner:
    """Runs jobs in the calling thread (``LivePlanner(process=False)``)."""

    def start(self) -> None:
        """Nothing to start."""

    def run(self, fn: Callable[..., _T], *args: Any) -> _T:
        """``fn(*args)`` here."""
        return fn(*args)

    def close(self) -> None:
        """Nothing to stop."""


def _serve(conn: Connection, nice: int) -> None:
    """The planning process: run each ``(fn, args)`` received, send back ``(True, result)``
    or ``(False, exception)``; ``None`` (or the streaming process gone) ends it."""
    _init_worker(nice)
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        fn, args = job
        try:
            answer: tuple[bool, Any] = (True, fn(*args))
        except Exception as exc:
            answer = (False, exc)
        try:
            conn.send(answer)
        except (pickle.PicklingError, TypeError, AttributeError) as exc:
            conn.send((False, RuntimeError(f"the planning process's answer did not pickle: "
                                           f"{exc}")))


class PlanningProcess:
    """One planning worker process (``forkserver``, else ``spawn``), restarted after a death.

    :meth:`start` starts and warms up the worker (blocking, about a second); :meth:`run`
    sends it a job through a pipe and waits for its answer there: the job is pickled and the
    answer unpickled by the calling thread itself (no executor threads to wake in between),
    which waits holding no lock the streaming thread needs. `nice` is added to the worker's
    niceness (default :data:`WORKER_NICE`).
    """

    def __init__(self, nice: int = WORKER_NICE) -> None:
        self.nice = int(nice)
        self._proc: BaseProcess | None = None
        self._conn: Connection | None = None
        self.pid: int | None = None
        self.starts = 0

    def start(self) -> None:
        """Start the worker, if it is not running, and wait until it is ready."""
        if self._proc is not None:
            return
        ctx = _context()
        mine, theirs = ctx.Pipe()
        proc = ctx.Process(target=_serve, args=(theirs, self.nice), daemon=True,
                           name="trajgen-live-planner")
        proc.start()
        theirs.close()  # the worker's end: its death is then an EOF here
        self._proc, self._conn = proc, mine
        self.starts += 1
        self.pid = self.run(_warm_up)

    def run(self, fn: Callable[..., _T], *args: Any) -> _T:
        """``fn(*args)`` in the worker.

        Raises
        ------
        WorkerDied
            The worker ended before it answered (the next call starts a new one).
        """
        self.start()
        assert self._conn is not None
        try:
            self._conn.send((fn, args))
            ok, value = self._conn.recv()
        except (EOFError, OSError) as exc:
            pid = self.pid
            self._discard()
            reason = str(exc) or type(exc).__name__
            raise WorkerDied(f"the planning process (pid {pid}) died while planning: "
                             f"{reason}") from None
        if not ok:
            raise value
        return value  # type: ignore[no-any-return]

    def _discard(self) -> None:
        if self._conn is not None:
            self._conn.close()
        if self._proc is not None:
            self._proc.join(1.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(1.0)
        self._proc, self._conn, self.pid = None, None, None

    def close(self) -> None:
        """Stop the worker (after the job it is running, if any: the caller waits for it)."""
        if self._conn is not None:
            try:
                self._conn.send(None)
            except OSError:
                pass
        self._discard()
