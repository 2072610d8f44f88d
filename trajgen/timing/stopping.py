"""Stopping on the path: braking to rest from any sample of a timed trajectory.

:func:`brake_to_rest` is what ``Trajectory.stop_from`` runs (through
:meth:`Timing.stop_from <trajgen.timing.timing.Timing.stop_from>`). The result is
verified joined with the samples before it; a jerk-limited stop is retried with
gentler braking until it passes. The helpers here (braking strengths, margin,
sign alignment, joined verification) are shared with the lead-in
(:mod:`trajgen.timing.transitions`).
"""

from __future__ import annotations

import math
import numbers
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from trajgen import quaternion as quat
from trajgen.errors import LimitError
from trajgen.limits import Limits
from trajgen.splines import QuaternionSpline
from trajgen.timing.braking import LoopGrid, stop_profile
from trajgen.timing.grid import FloatArray
from trajgen.timing.profiles import Filtered, Pieces, Profile
from trajgen.timing.rate import whole_ticks
from trajgen.timing.sources import Joined, PathSource
from trajgen.trajectory import Trajectory, TrajectorySource

__all__ = ["StopTiming", "aligned", "brake_to_rest", "margin_for", "stream_ok", "strengths"]


class StopTiming(TrajectorySource, Protocol):
    """What stopping (and the lead-in) read from a timing; :class:`~trajgen.Timing` has it."""

    @property
    def path(self) -> QuaternionSpline:
        """The timed path."""
        ...

    @property
    def margin(self) -> float:
        """Default safety margin (fraction of each limit)."""
        ...

    @property
    def jerk_limited(self) -> bool:
        """Whether the profile is box-filtered (continuous sddot)."""
        ...

    @property
    def time_scale(self) -> float:
        """Uniform slow-down factor applied since the grid solve (1 if none)."""
        ...

    @property
    def filter_width(self) -> float:
        """Box-filter width (s), 0 without a jerk limit."""
        ...

    @property
    def raw_profile(self) -> Pieces:
        """The unfiltered profile."""
        ...

    @property
    def loop_grid(self) -> LoopGrid:
        """Grid data for braking along the path."""
        ...

    def s_of_t(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(s, sdot, sddot)`` at times t."""
        ...


#: Braking strengths (caps on |sddot| as fractions of what the acceleration limit allows,
#: relative to the loop's own) tried in turn until the result verifies.
_GENTLER = (1.0, 0.8, 0.6, 0.45, 0.33, 0.25, 0.18, 0.12)


def strengths(timing: StopTiming) -> list[float]:
    """Braking strengths to try: a jerk-limited loop slowed down by k brakes k^2 gentler."""
    if not timing.jerk_limited:
        return [1.0, 0.6]
    base = min(1.0, 1.0 / timing.time_scale**2)
    return [base * f for f in _GENTLER]


def margin_for(timing: StopTiming, margin: float | None) -> float:
    if margin is None:
        return timing.margin
    if isinstance(margin, (bool, np.bool_)) or not isinstance(margin, numbers.Real):
        raise TypeError(f"margin must be a real number, got {margin!r}")
    if not (0.0 <= float(margin) < 1.0):
        raise ValueError(f"margin must be in [0, 1), got {margin!r}")
    return float(margin)


def aligned(q: FloatArray, reference: FloatArray, at_end: bool) -> FloatArray:
    """Sign-continuous chain whose end (or start) agrees in sign with ``reference``."""
    out = quat.align_signs(q)
    probe = out[-1] if at_end else out[0]
    if float(np.dot(probe, reference)) < 0.0:
        out = -out
    return out


def stream_ok(
    before: Trajectory | None,
    samples: tuple[FloatArray, ...],
    after: tuple[FloatArray, ...] | None,
    rate: float,
    t0: float,
    source: TrajectorySource,
    limits: Limits,
) -> bool:
    """Verify ``samples`` joined with neighbouring samples of the loop."""
    parts = [samples]
    if after is not None:
        parts.append(after)
    q = np.concatenate([p[0] for p in parts])
    w = np.concatenate([p[1] for p in parts])
    a = np.concatenate([p[2] for p in parts])
    j = np.concatenate([p[3] for p in parts])
    t = t0 + np.arange(len(q)) / rate
    if before is not None:
        q = np.concatenate([before.quat_xyzw, q])
        w = np.concatenate([before.angular_velocity, w])
        a = np.concatenate([before.angular_acceleration, a])
        j = np.concatenate([before.angular_jerk, j])
        t = np.concatenate([before.t, t])
    traj = Trajectory(t, quat.align_signs(q), w, a, j, rate, False, source=source)
    if not traj.verify(limits, oversample=None).ok:
        return False  # a subset of the checks fails: the resampled ones need not be made
    return traj.verify(limits).ok


def brake_to_rest(
    timing: StopTiming,
    trajectory: Trajectory,
    index: int,
    limits: Limits,
    *,
    margin: float | None = None,
) -> Trajectory:
    """Brake along the path to rest from sample ``index`` of ``trajectory``.

    Parameters
    ----------
    timing : StopTiming
        The timing ``trajectory`` was sampled from.
    trajectory : Trajectory
        Samples of ``timing`` at a fixed rate.
    index : int
        Validated sample index (``0 <= index``, ``< len(trajectory)`` when open).
    limits : Limits
        Limits to brake within.
    margin : float, optional
        Safety margin; defaults to the timing's.

    Returns
    -------
    Trajectory
        See :meth:`Trajectory.stop_from <trajgen.trajectory.Trajectory.stop_from>`.

    Raises
    ------
    LimitError
        When no stop within the limits is found.
    """
    m = len(trajectory)
    rate = trajectory.rate
    ref = trajectory.quat_xyzw[index % m]
    if trajectory.closed and (index // m) % 2 == 1:
        if float(np.dot(trajectory.quat_xyzw[-1], trajectory.quat_xyzw[0])) < 0.0:
            ref = -ref
    # A loop repeats exactly: plan a late loop's stop in the second pass (so the samples
    # before it still wrap through the seam) and shift it in time afterwards. Evaluating the
    # timing far out (loop 10^6) would lose the precision a jerk-limited stop needs.
    skipped = max(index // m - 1, 0) if trajectory.closed else 0
    stop = _brake_local(timing, trajectory, index - skipped * m, limits, ref, margin)
    if skipped == 0:
        return stop
    shift = skipped * m / rate
    source = Joined([stop.source], [-math.inf], [shift]) if stop.source is not None else None
    return Trajectory(
        stop.t + shift,
        stop.quat_xyzw,
        stop.angular_velocity,
        stop.angular_acceleration,
        stop.angular_jerk,
        rate,
        False,
        source=source,
    )


def _brake_local(
    timing: StopTiming,
    trajectory: Trajectory,
    index: int,
    limits: Limits,
    ref: FloatArray,
    margin: float | None,
) -> Trajectory:
    """:func:`brake_to_rest` from an index of the first two passes; signs agree with ``ref``."""
    lim = limits.with_margin(margin_for(timing, margin))
    m = len(trajectory)
    rate = trajectory.rate
    t_k = float(trajectory.t[0]) + index / rate
    k0 = max(0, index - 3)
    prev_idx = [i % m for i in range(k0, index)] if trajectory.closed else list(range(k0, index))
    before: Trajectory | None = None
    if prev_idx:
        tp = t_k - (index - np.arange(k0, index)) / rate
        qp = trajectory.quat_xyzw[prev_idx]
        before = Trajectory(
            tp,
            qp,
            trajectory.angular_velocity[prev_idx],
            trajectory.angular_acceleration[prev_idx],
            trajectory.angular_jerk[prev_idx],
            rate,
        )
    s_k, sd_k = (float(x[0]) for x in timing.s_of_t(t_k)[:2])
    last_error: LimitError | None = None
    # With a jerk limit the filtered stop's jerk is (sddot(t) - sddot(t - w)) / w of the
    # unfiltered profile: braking where the loop decelerated hard one filter width earlier can
    # exceed it however gently it brakes. The unfiltered profile then keeps following the loop
    # a little longer before it brakes (the samples from `index` on still follow the loop).
    w = timing.filter_width
    delays = [0.0, 0.25 * w, 0.5 * w, w, 1.5 * w] if timing.jerk_limited else [0.0]
    for delay, beta in ((d, b) for d in delays for b in strengths(timing)):
        try:
            if timing.jerk_limited:
                raw = timing.raw_profile
                t_b = t_k + delay
                s_r, sd_r = (float(x[0]) for x in raw.eval(np.array([t_b]))[:2])
                if sd_r <= 0.0:  # the unfiltered profile is at rest: only the filter's tail
                    z = np.zeros(0)
                    brake = Pieces(np.array([t_b]), np.array([s_r]), np.zeros(1), z, z, None)
                else:
                    brake = stop_profile(timing.loop_grid, s_r, sd_r * sd_r, t_b, lim, beta)
                prof: Profile = Filtered(Pieces.concat(raw.window(t_k - w, t_b), brake), w)
                t_end = float(brake.t[-1]) + w
            else:
                if sd_k <= 0.0:
                    prof = Pieces(
                        np.array([t_k, t_k + 1.0]),
                        np.array([s_k, s_k]),
                        np.zeros(2),
                        np.zeros(1),
                        np.zeros(1),
                        None,
                    )
                    t_end = t_k
                else:
                    prof = stop_profile(timing.loop_grid, s_k, sd_k * sd_k, t_k, lim, beta)
                    t_end = float(prof.t[-1])
        except LimitError as exc:
            last_error = exc
            continue
        src = PathSource(timing.path, prof)
        joined = Joined([timing, src], [-math.inf, t_k], [0.0, 0.0])
        n = whole_ticks(t_end - t_k, rate) if t_end > t_k else 0
        t = t_k + np.arange(n + 1) / rate
        q, w_, a_, j_ = src.evaluate(t)
        if n == 0:
            a_ = np.zeros_like(a_)
            j_ = np.zeros_like(j_)
        w_[-1] = 0.0  # at rest (round-off)
        q = aligned(q, ref, at_end=False)
        samples = (q, w_, a_, j_)
        if stream_ok(before, samples, None, rate, t_k, joined, limits):
            return Trajectory(t, q, w_, a_, j_, rate, False, source=joined)
    if not trajectory.closed:
        # an open trajectory ends at rest within the limits: its own rest is a stop on path
        return _rest_of(trajectory, index)
    if last_error is not None:
        raise LimitError(f"cannot stop on the path within the limits: {last_error}")
    raise LimitError("cannot stop on the path within the limits (verification failed)")


def _rest_of(trajectory: Trajectory, index: int) -> Trajectory:
    """Samples ``index:`` of an open trajectory (it ends at rest), with its own source."""
    k = slice(index, None)
    return Trajectory(
        trajectory.t[k],
        trajectory.quat_xyzw[k],
        trajectory.angular_velocity[k],
        trajectory.angular_acceleration[k],
        trajectory.angular_jerk[k],
        trajectory.rate,
        False,
        source=trajectory.source,
    )
