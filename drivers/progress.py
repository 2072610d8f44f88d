"""The progress line of ``trajgen run``: :class:`RunProgress`, a :class:`Streamer` ``on_tick``.

On a terminal one line is redrawn in place (at most ten times a second of wall time, also in
virtual time); anywhere else (a pipe, a log file) one line is written per completed loop, so a
``--forever`` run in a log shows that it is alive. Each line says the loop, the stream's clock
time since the first setpoint, the peak ratios of the commanded angular velocity and
acceleration to the plan's limits so far, and the tick lateness so far.

This is command-line presentation: it writes to the stream it is given and nothing else.
"""

from __future__ import annotations

import math
import time
from typing import TextIO

import numpy as np
import numpy.typing as npt
from trajgen.drivers.streamer import TickInfo

from trajgen.limits import Limits

__all__ = ["RunProgress"]

#: Least wall time (s) between two redraws of the line on a terminal.
REDRAW_INTERVAL = 0.1


class RunProgress:
    """Progress of a stream, written to `stream` (call it from ``on_tick``; :meth:`close` after).

    Parameters
    ----------
    stream : TextIO
        Where the lines go.
    limits : Limits
        The plan's limits (the ratios are against these).
    loops : int or None
        Loops requested; None for ``--forever``.
    tty : bool, optional
        Redraw one line in place; default ``stream.isatty()``.
    """

    def __init__(self, stream: TextIO, limits: Limits, loops: int | None, *,
                 tty: bool | None = None) -> None:
        self._out = stream
        self._limits = limits
        self._loops = loops
        self._tty = stream.isatty() if tty is None else bool(tty)
        self._vmax = limits.limit("angular_velocity")
        self._amax = limits.limit("angular_acceleration")
        self._peak_v = 0.0
        self._peak_a = 0.0
        self._late_max = 0.0
        self._start: float | None = None
        self._elapsed = 0.0
        self._phase = "lead-in"
        self._loop = 0
        self._reported = 0  # loops already given their own line (not a TTY)
        self._drawn = 0.0
        self._width = 0
        self._plan = ""
        self.lines_written = 0

    # ------------------------------------------------------------------ hook
    def __call__(self, info: TickInfo) -> None:
        """The ``on_tick`` callback."""
        if self._start is None:
            self._start = info.deadline
        self._elapsed = info.sent_at - self._start
        if info.lateness > self._late_max:
            self._late_max = info.lateness
        sample = info.sample
        mag_v = self._magnitude(sample.angular_velocity)
        if mag_v > self._peak_v:
            self._peak_v = mag_v
        mag_a = self._magnitude(sample.angular_acceleration)
        if mag_a > self._peak_a:
            self._peak_a = mag_a
        done_before = self._loop  # self._completed(), as the last tick told
        self._phase, self._loop = info.phase, info.loop
        self._plan = info.plan
        if self._tty:
            now = time.monotonic()
            if now - self._drawn >= REDRAW_INTERVAL:
                self._drawn = now
                self._draw(self.text())
            return
        while self._reported < max(done_before, self._completed()):
            self._reported += 1
            self._line(self.text(loop_done=self._reported))

    def _magnitude(self, vector: npt.ArrayLike) -> float:
        """What :meth:`Limits.magnitude` gives for one (3,) vector, in plain floats (per tick:
        numpy's per-call overhead was most of the hook's cost)."""
        values = vector if type(vector) is np.ndarray else np.asarray(vector, dtype=float)
        x, y, z = values.tolist()
        if self._limits.per_axis:
            return float(max(abs(x), abs(y), abs(z)))
        return math.sqrt(x * x + y * y + z * z)

    def close(self, loops_completed: int | None = None) -> None:
        """End the display: the final state on its own line (call once, after the stream)."""
        done = self._completed() if loops_completed is None else loops_completed
        if self._tty:
            if self._start is not None:
                self._draw(self.text())
                self._out.write("\n")
                self._out.flush()
            return
        while self._reported < done:
            self._reported += 1
            self._line(self.text(loop_done=self._reported))

    # ------------------------------------------------------------------ text
    def _completed(self) -> int:
        """Loops completed so far, as the last tick tells (``TickInfo.loop`` is the pass
        number in a loop, the passes completed in the lead-in and the stop)."""
        return self._loop

    def text(self, *, loop_done: int | None = None) -> str:
        """The progress line for the state so far."""
        total = "forever" if self._loops is None else str(self._loops)
        if loop_done is not None:
            where = f"loop {loop_done}/{total} done"
        elif self._phase == "loop":
            where = f"loop {self._loop + 1}/{total}"
        else:
            where = {"lead-in": "lead-in", "stop": "stopping on path"}.get(self._phase,
                                                                           self._phase)
        running = f"[{self._plan}] " if self._plan else ""  # live edits: the plan running
        peak_v = _ratio(self._peak_v, self._vmax)
        return (f"{running}{where}: {self._elapsed:.2f} s; peak velocity {peak_v}"
                f", acceleration {_ratio(self._peak_a, self._amax)} of the limits; lateness max "
                f"{self._late_max * 1e3:.2f} ms")

    def _draw(self, text: str) -> None:
        pad = max(0, self._width - len(text))
        self._width = len(text)
        self._out.write("\r" + text + " " * pad)
        self._out.flush()

    def _line(self, text: str) -> None:
        self._out.write(text + "\n")
        self._out.flush()
        self.lines_written += 1


def _ratio(peak: float, limit: float | None) -> str:
    if limit is None or not math.isfinite(limit):
        return f"{peak:.4g} (no limit)"
    return f"{100.0 * peak / limit:.1f}%"
