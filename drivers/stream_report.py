"""What a stream reports: per tick (:class:`TickInfo`), before motion (:class:`Preflight`)
and at its end (:class:`StreamReport`), and the streamer's per-tick bookkeeping."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from trajgen.drivers.base import SampleLike
from trajgen.drivers.live import SwitchRecord
from trajgen.drivers.report import DeviceReport
from trajgen.drivers.stream_plan import PHASES, Phase

__all__ = ["PauseRecord", "Preflight", "StreamReport", "TickInfo"]

#: Ticks whose lateness and CPU time the percentiles are taken over: the last 2**18 (8.7 min
#: at 500 Hz). The buffers are allocated once, before motion; a longer stream overwrites the
#: oldest ticks (the maximum lateness is kept over the whole stream).
STATS_WINDOW = 1 << 18


@dataclass(frozen=True)
class TickInfo:
    """What happened on one tick; passed to the streamer's `on_tick` callback.

    Attributes
    ----------
    tick : int
        Tick number ``k`` of the stream (its deadline is ``base + k / rate``, the base moving
        on by the phase slip of every resume after a host pause).
    phase : {"lead-in", "loop", "resume", "transition", "stop"}
        What the sample belongs to ("transition": from one plan into the next, live edits).
    index : int
        Index of the sample in its trajectory (the lead-in, the loop, a resume run-up, or the
        stop-on-path).
    loop : int
        Loop pass number (0-based) for phase ``"loop"``; the number of passes completed so far
        otherwise.
    deadline : float
        The deadline the streamer slept until, on its clock (s).
    sent_at : float
        Clock reading just before ``driver.send`` (s).
    lateness : float
        ``sent_at - deadline`` (s).
    sample : SampleLike
        The sample sent.
    plan : str
        Label of the plan being streamed (see :mod:`trajgen.drivers.live`).
    """

    tick: int
    phase: Phase
    index: int
    loop: int
    deadline: float
    sent_at: float
    lateness: float
    sample: SampleLike
    plan: str = ""


@dataclass(frozen=True)
class PauseRecord:
    """One host pause after which the stream resumed from rest where the device held.

    Attributes
    ----------
    at : float
        Stream time of the resume (s since the first deadline, on the streamer's clock).
    gap : float
        Time without a setpoint (s): from the last send before the pause to the resume.
    slip : float
        Phase slip of this resume (s): how much later than planned the loop goes on (the gap
        less one period, plus the run-up's extra time).
    phase : str
        What the held sample belonged to (``"loop"``, ``"lead-in"``, ``"resume"``, ...).
    index : int
        The held sample's index (for the loop the continued index ``pass * M + k``).
    ended : bool
        True when the stream ended there instead of resuming (a hold during the stop on path,
        where the device is at rest on the path already, or no run-up could be planned);
        `slip` is then 0.
    """

    at: float
    gap: float
    slip: float
    phase: str
    index: int
    ended: bool = False


#: Pause rows :meth:`StreamReport.format` prints (the report keeps them all).
PAUSE_ROWS = 12


@dataclass(frozen=True)
class Preflight:
    """What :meth:`Streamer.check` planned and the driver accepted (nothing was sent).

    Attributes
    ----------
    lead_in_samples : int
    lead_in_duration : float
        Seconds.
    loop_samples : int
        Samples of one pass (or of the open trajectory).
    loops : int or None
        Passes requested (None: until stopped).
    final_stop_samples : int
        Samples of the stop after the last pass (0 when none is planned).
    rate : float
        Hz.
    """

    lead_in_samples: int
    lead_in_duration: float
    loop_samples: int
    loops: int | None
    final_stop_samples: int
    rate: float

    def format(self) -> str:
        """One line for the CLI."""
        loops = "until stopped" if self.loops is None else f"x {self.loops}"
        return (
            f"pre-flight passed at {self.rate:g} Hz: lead-in {self.lead_in_duration:.3f} s "
            f"({self.lead_in_samples} samples), loop {self.loop_samples} samples {loops}, "
            f"final stop {self.final_stop_samples} samples; nothing was sent"
        )


@dataclass(frozen=True)
class StreamReport:
    """Summary of one :meth:`Streamer.run`.

    Attributes
    ----------
    stop_reason : str
        ``"completed"``, ``"stop-request"``, ``"interrupt"``, ``"fault: <Type>: <message>"``,
        or ``"held: <why>"`` when the host paused and no resume could be planned (the device
        rests where it held, on the path, short of the plan).
    samples_sent : int
        Setpoints sent (one per tick), including the lead-in and the stop-on-path.
    loops_completed : int
        Full passes through the loop.
    lead_in_samples : int
        Lead-in samples sent (a lead-in re-planned after a host pause included).
    lead_in_duration : float
        Duration of the lead-in as streamed (s): one period per lead-in setpoint after the
        first, plus the device's holds during host pauses in the lead-in (a re-planned lead-in
        included; late ticks are in `late_slip`); 0 when none was sent. It differs from
        `lead_in_planned` after a pause in the lead-in or a stop during it.
    stop_samples : int
        Samples sent on the stop-on-path (deceleration to rest).
    missed_deadlines : int
        Ticks that passed without a send during host pauses (nothing is ever dropped: the
        stream resumes from rest where the device held).
    lateness_p50, lateness_p99, lateness_max : float
        Statistics of the tick lateness, send time minus deadline (s): median, 99th percentile
        (linear interpolation between order statistics, as :func:`numpy.percentile`) and
        maximum. NaN when no sample was sent.
    rate : float
        Stream rate (Hz).
    duration : float
        Clock time from the first deadline to the last send (s).
    ended_on_path : bool
        True when the stream ended at rest on the planned path (its last sample, a hold
        during the stop-on-path, or nothing was sent); False when it was cut short and
        ``driver.stop()`` alone brought the device to rest (a fault, a second Ctrl-C, or no
        stop-on-path could be planned).
    resumes : int
        Host pauses after which the stream resumed from rest at the held sample (a pause
        during the stop on path ends the stream there instead; see `pauses`).
    phase_slip : float
        Total time (s) the stream fell behind its plan through those pauses and run-ups.
    resume_samples : int
        Samples sent on the run-ups after pauses.
    tick_cpu_p50, tick_cpu_p99 : float
        The streamer's own CPU time per tick (s, this thread's CPU clock), median and 99th
        percentile: everything between the driver's ``poll`` and the next tick except the
        driver's ``send``, the `on_tick` callback and resume planning. NaN before any tick.
        Lateness and CPU percentiles cover the last :data:`STATS_WINDOW` ticks.
    pauses : tuple of PauseRecord
        Every resume after a host pause, in order: when, the gap, the phase slip.
    late_ticks : int
        Ticks later than half a period (short of a pause) that moved the schedule on by their
        lateness, so that no setpoints were sent in a catch-up burst.
    late_slip : float
        Their total lateness (s): how much later the stream ended than planned because of
        them (in addition to `phase_slip`).
    plan : str
        Label of the plan running at the end (the Streamer's `label`, or the last switch's).
    switches : tuple of SwitchRecord
        Every live switch into a new plan, in order (see :mod:`trajgen.drivers.live`).
    transition_samples : int
        Samples sent on transitions between plans.
    device : DeviceReport or None
        ``driver.report()`` at the end of the stream (None if it failed).
    lead_in_planned : float
        Duration of the lead-in planned before motion (s); 0 when none was needed.
    """

    stop_reason: str
    samples_sent: int
    loops_completed: int
    lead_in_samples: int
    lead_in_duration: float
    stop_samples: int
    missed_deadlines: int
    lateness_p50: float
    lateness_p99: float
    lateness_max: float
    rate: float
    duration: float
    ended_on_path: bool = True
    resumes: int = 0
    phase_slip: float = 0.0
    resume_samples: int = 0
    tick_cpu_p50: float = math.nan
    tick_cpu_p99: float = math.nan
    pauses: tuple[PauseRecord, ...] = ()
    late_ticks: int = 0
    late_slip: float = 0.0
    device: DeviceReport | None = field(default=None, hash=False, compare=False)
    plan: str = ""
    switches: tuple[SwitchRecord, ...] = ()
    transition_samples: int = 0
    lead_in_planned: float = 0.0

    @property
    def interrupted(self) -> bool:
        """Whether the stream ended because of a ``KeyboardInterrupt``."""
        return self.stop_reason == "interrupt"

    @property
    def completed(self) -> bool:
        """Whether every requested loop was streamed."""
        return self.stop_reason == "completed"

    def format(self) -> str:
        """A short multi-line human-readable summary of the stream (the CLI prints it).

        The device's own report is :attr:`device` (see :meth:`DeviceReport.lines`).
        """

        def ms(seconds: float) -> str:
            return "n/a" if math.isnan(seconds) else f"{seconds * 1e3:.3f} ms"

        lines = [
            f"stream {self.stop_reason}: {self.samples_sent} samples at {self.rate:g} Hz "
            f"in {self.duration:.3f} s",
            f"  loops completed: {self.loops_completed}; lead-in: {self._lead_in()}; "
            f"stop on path: {self.stop_samples} samples",
            f"  lateness: p50 {ms(self.lateness_p50)}, p99 {ms(self.lateness_p99)}, "
            f"max {ms(self.lateness_max)}; missed deadlines: {self.missed_deadlines}",
        ]
        if not math.isnan(self.tick_cpu_p50):
            lines.append(
                f"  streamer CPU per tick: p50 {self.tick_cpu_p50 * 1e6:.0f} us, "
                f"p99 {self.tick_cpu_p99 * 1e6:.0f} us"
            )
        if self.late_ticks:
            lines.append(
                f"  late ticks: {self.late_ticks} later than half a period moved the schedule "
                f"on (no catch-up burst): {self.late_slip:.3f} s behind the plan"
            )
        if self.pauses or self.resumes:
            ended = len(self.pauses) - self.resumes
            lines.append(
                f"  host pauses: {len(self.pauses)}; {self.resumes} resumed from rest on the path "
                f"({self.resume_samples} run-up samples), phase slip {self.phase_slip:.3f} s"
                + (f"; the stream ended at rest where the device held after {ended}"
                   if ended > 0 else "")
            )
            lines.extend(self._pause_table())
        lines.extend(SwitchRecord.lines(self.plan, self.switches, self.transition_samples))
        if not self.ended_on_path:
            lines.append("  cut short: the device's own stop() brought it to rest (not on path)")
        return "\n".join(lines)

    def _lead_in(self) -> str:
        """The lead-in as streamed, and as planned where that differs (a pause, a stop)."""
        text = f"{self.lead_in_duration:.3f} s ({self.lead_in_samples} samples"
        if abs(self.lead_in_duration - self.lead_in_planned) > 0.5 / self.rate:
            text += f"; planned {self.lead_in_planned:.3f} s"
            held = [p for p in self.pauses if p.phase == "lead-in" and not p.ended]
            if held:
                text += f", {len(held)} host pause(s) in it"
        return text + ")"

    def _pause_table(self) -> list[str]:
        """One row per resume: when, how long the device held, the phase slip, where."""
        rows = ["    at (s)    gap (ms)  slip (ms)  held sample"]
        for p in self.pauses[:PAUSE_ROWS]:
            slip = "  (ended)" if p.ended else f"{p.slip * 1e3:9.1f}"
            rows.append(f"  {p.at:9.3f}  {p.gap * 1e3:9.1f}  {slip:>9}  {p.phase} {p.index}")
        if len(self.pauses) > PAUSE_ROWS:
            rest = self.pauses[PAUSE_ROWS:]
            rows.append(f"    ... {len(rest)} more, gaps up to "
                        f"{max(p.gap for p in rest) * 1e3:.1f} ms (--json lists them all)")
        return ["  " + r for r in rows]


class Stats:
    """Per-tick bookkeeping in buffers allocated once (nothing grows per tick).

    Lateness and CPU time go to ring buffers of `window` doubles; counters are plain ints.
    """

    def __init__(self, window: int = STATS_WINDOW) -> None:
        self.window = int(window)
        self.lateness = np.zeros(self.window)
        self.cpu = np.zeros(self.window)  # the streamer's own CPU time per tick (s)
        self.cpu_count = 0
        self.late_max = -math.inf
        self.sent = 0
        self.missed = 0
        self.by_phase: dict[Phase, int] = dict.fromkeys(PHASES, 0)
        self.resumes = 0
        self.slip = 0.0
        self.pauses: list[PauseRecord] = []  # one per resume (not per tick)
        self.late_ticks = 0
        self.late_slip = 0.0

    def record(self, lateness: float, phase: Phase) -> None:
        self.lateness[self.sent % self.window] = lateness
        if lateness > self.late_max:
            self.late_max = lateness
        self.sent += 1
        self.by_phase[phase] += 1

    def record_cpu(self, seconds: float) -> None:
        self.cpu[self.cpu_count % self.window] = seconds
        self.cpu_count += 1

    def percentiles(self) -> tuple[float, float, float]:
        if not self.sent:
            return math.nan, math.nan, math.nan
        values = self.lateness[: min(self.sent, self.window)]
        p50, p99 = np.percentile(values, [50.0, 99.0])
        return float(p50), float(p99), float(self.late_max)

    def cpu_percentiles(self) -> tuple[float, float]:
        values = self.cpu[: min(self.cpu_count, self.window)]
        values = values[np.isfinite(values)]
        if not len(values):
            return math.nan, math.nan
        p50, p99 = np.percentile(values, [50.0, 99.0])
        return float(p50), float(p99)

    def report(
        self,
        reason: str,
        *,
        loops_completed: int,
        lead_in_planned: float,
        rate: float,
        duration: float,
        ended_on_path: bool,
        device: DeviceReport | None,
        plan: str,
        switches: tuple[SwitchRecord, ...],
    ) -> StreamReport:
        """The :class:`StreamReport` of these statistics and the given facts of the run."""
        p50, p99, pmax = self.percentiles()
        lead = self.by_phase["lead-in"]
        # as streamed: one period a sample after the first, plus the holds in the lead-in
        streamed = 0.0 if not lead else (lead - 1) / rate + sum(
            p.gap - 1.0 / rate for p in self.pauses if p.phase == "lead-in" and not p.ended)
        cpu50, cpu99 = self.cpu_percentiles()
        return StreamReport(
            stop_reason=reason,
            samples_sent=self.sent,
            loops_completed=loops_completed,
            lead_in_samples=lead,
            lead_in_duration=streamed,
            lead_in_planned=lead_in_planned,
            stop_samples=self.by_phase["stop"],
            missed_deadlines=self.missed,
            lateness_p50=p50,
            lateness_p99=p99,
            lateness_max=pmax,
            rate=rate,
            duration=duration,
            ended_on_path=ended_on_path,
            resumes=self.resumes,
            phase_slip=self.slip,
            resume_samples=self.by_phase["resume"],
            tick_cpu_p50=cpu50,
            tick_cpu_p99=cpu99,
            pauses=tuple(self.pauses),
            late_ticks=self.late_ticks,
            late_slip=self.late_slip,
            device=device,
            plan=plan,
            switches=switches,
            transition_samples=self.by_phase["transition"],
        )
