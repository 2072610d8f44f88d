"""Where a stream is in its plan: the segment cursor of the :class:`~trajgen.drivers.Streamer`.

A plan is a lead-in, loop passes, and a stop-on-path; after a host pause a *resume* run-up
is spliced in (from rest at the held sample back onto the loop's profile at a later sample).
:class:`PlanCursor` names the sample to send on the current tick and what comes after it.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from trajgen.drivers.base import TrajectoryLike
from trajgen.drivers.hygiene import drop_realtime

from trajgen.limits import Limits
from trajgen.trajectory import Sample

if TYPE_CHECKING:
    from trajgen.drivers.live import SwitchOrder

__all__ = ["PHASES", "Held", "Phase", "PlanCursor", "StopPlanner"]

#: What is being streamed on a tick ("transition": into a new plan, see drivers.live).
Phase = Literal["lead-in", "loop", "resume", "transition", "stop"]
PHASES: tuple[Phase, ...] = ("lead-in", "loop", "resume", "transition", "stop")


@dataclass(frozen=True)
class Held:
    """The last sample sent: what the device holds when no further setpoint arrives.

    Attributes
    ----------
    phase : {"lead-in", "loop", "resume", "stop"}
    index : int
        Index in its segment; for the loop the continued index ``pass * M + k``.
    quat_xyzw : ndarray, shape (4,)
        The orientation sent.
    position : ndarray, shape (3,), or None
        The tool position sent by a position lead-in (None: the plan's fixed position).
    """

    phase: Phase
    index: int
    quat_xyzw: np.ndarray
    position: np.ndarray | None = None


class PlanCursor:
    """Position in the plan: lead-in, loop passes, resumes, then (maybe) a stop-on-path.

    ``phase`` / ``segment`` / ``index`` name the sample to send on the current tick. Samples
    follow :class:`~trajgen.trajectory.Trajectory`'s streaming conventions: a loop pass ``n``
    numbers its samples ``n * M + k`` at times ``t[k] + n * period`` (like ``iter_loop``),
    other segments use their own index and time; quaternion signs are flipped per segment where
    needed so the whole stream stays sign-continuous.
    """

    def __init__(
        self,
        lead: TrajectoryLike | None,
        loop: TrajectoryLike,
        loops: int | None,
        final_stop: TrajectoryLike | None,
    ) -> None:
        self.loop = loop
        self.loops = loops
        self.final_stop = final_stop
        self.passes_completed = 0
        self.pass_no = 0
        self.sign = 1.0
        self.phase: Phase
        self.segment: TrajectoryLike
        self.index = 0
        self._sent: tuple[Phase, int, Sample] | None = None  # see held
        #: a stop was asked for during a lead-in or run-up that cannot brake along itself:
        #: brake from the loop sample it leads into
        self.stop_pending = False
        #: a stop has been asked for and is being planned ahead (real time)
        self.stop_wanted = False
        #: the loop index a resume run-up started from, and what follows it
        self.resumed_from = 0
        self.resume_join = 0
        self._after_resume: int | TrajectoryLike = 0
        #: the live switch whose transition is (or was last) being streamed
        self.order: SwitchOrder | None = None
        if lead is not None and len(lead) > 0:
            self.phase, self.segment = "lead-in", lead
        else:
            self.phase, self.segment = "loop", loop

    @property
    def terminal(self) -> bool:
        """Whether the current segment is the last of the plan."""
        if self.phase == "stop":
            return True
        if self.phase == "loop" and self.loops is not None:
            return self.pass_no + 1 >= self.loops and self.final_stop is None
        return False

    @property
    def at_end(self) -> bool:
        """Whether the current sample is the last sample of the plan."""
        return self.terminal and self.index >= len(self.segment) - 1

    @property
    def loop_index(self) -> int:
        """Continued index of the current loop sample (``pass * M + k``)."""
        return self.pass_no * len(self.loop) + self.index

    def sample(self) -> Sample:
        """The sample under the cursor."""
        seg, k = self.segment, self.index
        rows = seg.quat_xyzw
        q = rows[k]
        if (self.sign < 0 or type(rows) is not np.ndarray or rows.dtype != np.float64
                or rows.flags.writeable or not rows.flags.owndata):
            # a copy unless it is a row of a read-only float64 array that owns its data (as a
            # Trajectory's do): nothing can change that row
            q = np.array(q, dtype=np.float64)
            if self.sign < 0:
                q = -q
            q.setflags(write=False)
        if self.phase == "loop":
            index = self.loop_index
            t = float(seg.t[k]) + self.pass_no * len(seg) / float(seg.rate)
        else:
            index, t = k, float(seg.t[k])
        positions = getattr(seg, "position", None)  # a position lead-in (or its stop)
        position = None if positions is None else positions[k]
        return Sample(index, t, q, seg.angular_velocity[k], seg.angular_acceleration[k],
                      position)

    def mark_sent(self, sample: Sample) -> None:
        """Remember `sample` (just sent, under the cursor) as what the device holds."""
        self._sent = (self.phase, self.loop_index if self.phase == "loop" else self.index, sample)

    @property
    def held(self) -> Held | None:
        """The last sample sent (what the device holds), or None before the first."""
        if self._sent is None:
            return None
        phase, index, sample = self._sent
        position = getattr(sample, "position", None)
        return Held(phase, index, np.asarray(sample.quat_xyzw),
                    None if position is None else np.asarray(position))

    def advance(self) -> None:
        """Move one sample on (not past the last one of the plan)."""
        if self.at_end:
            return
        if self.index < len(self.segment) - 1:
            self.index += 1
        else:
            self._next_segment()

    def _enter(self, phase: Phase, segment: TrajectoryLike, index: int = 0) -> None:
        """Switch to `segment`, keeping the quaternion sign continuous with the last sample."""
        last = self.segment.quat_xyzw[self.index] * self.sign
        self.sign = 1.0 if float(np.dot(last, segment.quat_xyzw[index])) >= 0.0 else -1.0
        self.phase, self.segment, self.index = phase, segment, index

    def _next_segment(self) -> None:
        if self.phase == "lead-in":
            self._enter("loop", self.loop)
            return
        if self.phase == "transition":
            order = self.order
            assert order is not None
            self.loop, self.final_stop, self.pass_no = order.trajectory, order.final_stop, 0
            if not order.trajectory.closed:
                self.loops = 1
            self._enter("loop", order.trajectory, order.switch.entry)
            return
        if self.phase == "resume":
            after = self._after_resume
            if isinstance(after, int):
                m = len(self.loop)
                self.pass_no = after // m
                self.passes_completed = self.pass_no
                self._enter("loop", self.loop, after % m)
            else:  # the run-up went past the end of the last pass: every pass is done
                m = len(self.loop)
                done = self.resume_join // m
                self.passes_completed = done if self.loops is None else min(done, self.loops)
                self._enter("stop", after)
            return
        # end of a loop pass (the stop segment is terminal, so it never gets here)
        self.passes_completed += 1
        self.pass_no += 1
        if self.loops is not None and self.pass_no >= self.loops:
            assert self.final_stop is not None
            self._enter("stop", self.final_stop)
        else:
            self._enter("loop", self.loop)  # seamless: a closed loop covers [0, T)

    def finish(self) -> bool:
        """The last sample has been sent; return whether the stream ended at rest on the path.

        It did unless a closed loop ended without a stop-on-path to follow it.
        """
        if self.phase == "loop":
            self.passes_completed += 1
        return self.phase == "stop" or not self.segment.closed

    def stop_index(self) -> int:
        """Index to pass to ``segment.stop_from`` for the sample under the cursor."""
        return self.loop_index if self.phase == "loop" else self.index

    def switch_to_stop(self, stop: TrajectoryLike) -> None:
        """Continue with `stop`, whose first sample is the state under the cursor."""
        self._enter("stop", stop)

    def switch_to_transition(self, order: SwitchOrder) -> None:
        """Live edit: send `order`'s transition instead of the sample under the cursor, then
        its new loop from the entry sample (a new pass count and final stop)."""
        self.order = order
        self._enter("transition", order.switch.transition)

    def replace_transition(self, lead: TrajectoryLike) -> None:
        """After a hold during a transition: `lead` (from rest where the device holds) into
        the same entry sample of the new loop instead of the rest of the transition."""
        self._enter("transition", lead)

    def switch_to_lead_in(self, lead: TrajectoryLike) -> None:
        """Replace the lead-in by `lead` (from rest where the device holds), from its start."""
        self._enter("lead-in", lead)

    def switch_to_resume(
        self, run_up: TrajectoryLike, from_index: int, after: int | TrajectoryLike, join: int
    ) -> None:
        """Continue with `run_up`, then the loop at continued index `after` (or a stop).

        `from_index` is the loop sample the run-up starts from, `join` the one it rejoins.
        """
        self.resumed_from = from_index
        self.resume_join = join
        self._after_resume = after
        self._enter("resume", run_up)


class StopPlanner:
    """``segment.stop_from(index, limits)`` planned on a worker thread.

    In real time the stream cannot pause for the few to hundreds of milliseconds a stop on
    path takes to plan (the device would hold, an abrupt stop); it plans the stop from a
    sample a little ahead while it goes on sending the plan, and switches when it gets there.
    """

    def __init__(
        self, segment: TrajectoryLike, phase: Phase, index: int, limits: Limits
    ) -> None:
        self.segment = segment
        self.phase = phase
        self.index = index
        self.result: TrajectoryLike | None = None
        self.error: BaseException | None = None
        self.elapsed = 0.0
        self._limits = limits
        self._thread = threading.Thread(target=self._run, name="stop-on-path", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        drop_realtime()  # planning is not real-time work (the streaming thread may be)
        start = time.perf_counter()
        try:
            self.result = self.segment.stop_from(self.index, self._limits)
        except BaseException as exc:  # handed to the streaming thread
            self.error = exc
        self.elapsed = time.perf_counter() - start

    def done(self) -> bool:
        """Whether the plan (or its error) is ready."""
        return not self._thread.is_alive()
