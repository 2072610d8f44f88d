"""Time-optimal retiming of a quaternion path under angular limits.

Given a path ``q(s)`` (a :class:`~trajgen.splines.QuaternionSpline`) and
:class:`~trajgen.limits.Limits`, :func:`retime` finds the fastest timing
``s(t)`` with

    |omega| = |g(s) sdot|                 <= w
    |alpha| = |g'(s) sdot^2 + g(s) sddot|  <= a
    |jerk|  = |g'' sdot^3 + 3 g' sdot sddot + g sdddot| <= j     (optional)

where ``g = path(s, order=1)``, ``g' = path(s, order=2)``, ``g'' = path(s, order=3)``
(world frame, per unit ``s``). Norms, or per-axis components with
``Limits(per_axis=True)``.

Method (reachability / TOPP-RA in one dimension)
-------------------------------------------------
On a grid ``s_0 < ... < s_N`` that contains every knot, ``x_i = sdot^2`` at
``s_i`` and ``sddot = u_i`` is constant on each interval, so
``x_{i+1} = x_i + 2 u_i ds_i``. Each interval's acceleration constraint is
enforced at *both* of its ends (at ``s_i`` with the right-hand derivative and
at ``s_{i+1}`` with the left-hand one, so the C1 splines' jumps of ``g'`` at
knots are honoured on both sides). In the variables ``(x_i, x_{i+1})`` each
end is an origin-centred ellipse ``|c_x x_i + c_y x_{i+1}| <= a`` (per axis: a
strip per component), so every interval's feasible set is convex and:

* a backward pass computes the controllable sets ``[0, k_i]`` in closed form:
  ``k_i = min(v_i, h_i(min(k_{i+1}, y*_i)))`` where ``h_i(y)`` is the largest
  ``x_i`` feasible with ``x_{i+1} = y`` and ``y*_i`` (computed vectorised) is
  where ``h_i`` peaks;
* a forward pass takes the largest feasible ``x_{i+1} <= k_{i+1}``.

Closed paths are periodic: both passes are run around the loop until they reach
a fixed point, so ``sdot`` is the same at the seam and the loop repeats without
a bump. Open paths go from rest to rest.

The limits used are reduced by ``margin`` (0.1% by default); a verification
pass (analytic values between the grid points, and finite differences of the
sampled orientations when ``rate`` is given) time-scales the result if anything
still exceeds the true limits.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from numpy.typing import ArrayLike

from trajgen.errors import LimitError
from trajgen.limits import Limits
from trajgen.splines import QuaternionSpline
from trajgen.timing.arclength import arc_length_path, fixed_axis
from trajgen.timing.grid import PathData, jumps, make_grid, path_data
from trajgen.timing.peaks import (
    ORDER,
    JetTable,
    Peaks,
    exact_peaks,
    raw_peaks,
    scaled_peaks,
    worst,
)
from trajgen.timing.profiles import Filtered, Pieces, Profile
from trajgen.timing.rate import (
    MAX_SAMPLES,
    check_samples,
    period_value,
    rate_value,
    whole_ticks,
)
from trajgen.timing.solver import solve
from trajgen.timing.timing import Timing

__all__ = ["AUTO_MARGIN", "retime"]

#: The margin when none is given: enough room for a lead-in or a stop to join the
#: loop (they are solved within the same margin and verified joined to it), a
#: tenth of what a fixed 1% gave away; the verification pass does the rest.
AUTO_MARGIN = 0.001


def _check_jerk_feasible(path: QuaternionSpline, data: PathData) -> None:
    corners, c1 = jumps(data)
    bad = np.union1d(corners, c1)
    if len(bad):
        keys = sorted({int(data.knot_of[i]) for i in bad})
        kind = type(path).__name__
        raise LimitError(
            f"a finite angular jerk limit is impossible on this {kind}: its angular "
            f"acceleration{' and velocity' if len(corners) else ''} jumps at keys "
            f"(knot indices) {keys}, where the path is traversed with nonzero speed. "
            f"Use a C2 path, e.g. CumulativeBSpline.interpolate(keys"
            f"{', closed=True' if path.closed else ''}), or drop max_angular_jerk"
        )


def _jerk_profile(
    path: QuaternionSpline, raw: Pieces, data: PathData, limits: Limits, target: Limits
) -> tuple[Filtered, Peaks, float]:
    """Box-filter the raw profile; pick the filter width giving the shortest result.

    The width is searched over multiples of ``a / j``; each candidate is
    uniformly time-scaled so that its largest peak ratio against ``target``
    (the margin-reduced limits) is one.
    """
    jmax = target.max_angular_jerk
    assert jmax is not None
    base = target.max_angular_acceleration / jmax
    per_axis = limits.per_axis
    # The search ranks candidates on the path's derivatives tabulated on the
    # grid (interpolated, within ~1e-4 of the analytic peaks) on both sides of
    # every breakpoint (between them the filtered jerk is smooth); the chosen
    # one is measured analytically there and in the middle of every piece
    # before the final scaling.
    table = JetTable(path, data)

    def trial(c: float) -> tuple[float, Filtered]:
        f = Filtered(raw, c * base)
        peaks = Peaks(*table.trial_peaks(raw, f.w, per_axis))
        _, _, k = worst(peaks, target)
        return k * f.duration, f

    # coarse scan over powers of two, extended while the best is at its edge (from 1 and 2:
    # a best at 1 brings 0.5 in, so the scan is the one from 0.5, 1, 2 less a trial when
    # the best is at 2 or beyond)
    results = {c: trial(c) for c in (1.0, 2.0)}
    best_c = min(results, key=lambda c: results[c][0])
    while best_c in (min(results), max(results)) and 1.0 / 16.0 < best_c < 16.0:
        c = best_c / 2.0 if best_c == min(results) else best_c * 2.0
        results[c] = trial(c)
        if results[c][0] >= results[best_c][0]:
            break
        best_c = c
    # golden-section refinement in log(c) around the best candidate
    lo, hi = math.log(best_c / 2.0), math.log(best_c * 2.0)
    gr = (math.sqrt(5.0) - 1.0) / 2.0
    a_, b_ = hi - gr * (hi - lo), lo + gr * (hi - lo)
    fa, fb = trial(math.exp(a_)), trial(math.exp(b_))
    for _ in range(4):
        if fa[0] < fb[0]:
            hi, b_, fb = b_, a_, fa
            a_ = hi - gr * (hi - lo)
            fa = trial(math.exp(a_))
        else:
            lo, a_, fa = a_, b_, fb
            b_ = lo + gr * (hi - lo)
            fb = trial(math.exp(b_))
    f = min([*results.values(), fa, fb], key=lambda r: r[0])[1]
    peaks = Peaks(*exact_peaks(path, f, per_axis, np.concatenate([raw.t, raw.t + f.w]), table))
    _, _, k = worst(peaks, target)
    k *= 1.0 + 1e-12  # strictly within (the peaks' ratios are cube roots)
    return f.scaled(k), scaled_peaks(peaks, k), k


def retime(
    path: QuaternionSpline,
    limits: Limits,
    *,
    period: float | None = None,
    rate: float | None = None,
    margin: float | None = None,
    grid: int | ArrayLike | None = None,
    max_samples: int | None = MAX_SAMPLES,
) -> Timing:
    """Fastest timing of ``path`` within ``limits``.

    Parameters
    ----------
    path : QuaternionSpline
        A closed path gives a periodic loop (same speed at the seam); an open one
        a rest-to-rest motion.
    limits : Limits
        Angular velocity / acceleration (/ jerk) limits, world frame.
    period : float, optional
        Seconds. Make a closed loop last exactly this long (an open path: its
        duration). The time-optimal profile is uniformly time-scaled by
        ``T_opt / period``: velocities scale by that ratio, accelerations by its
        square and jerks by its cube, so the shape of the speed profile is kept
        and any period not shorter than the optimum is feasible. With ``rate``,
        ``period`` must be a whole number of control periods.
    rate : float, optional
        Control rate in Hz. The duration is rounded up to a whole number of
        control periods (so a loop repeats exactly on the tick grid) and the
        samples at this rate are verified by finite differences.
    margin : float, optional
        Fraction in ``[0, 1)`` the limits are reduced by for the solve. Default
        (None): :data:`AUTO_MARGIN` (0.1%), the room a lead-in or a stop needs
        to join the loop; the verification pass then finds whatever else is
        needed (the analytic peaks between grid points, and with ``rate`` the
        finite differences of the samples at that rate, time-scale the result
        until nothing exceeds a limit).
    grid : int or array_like, optional
        Number of grid points (default ``max(1000, 50 per segment)``) or the grid
        itself (path parameters); every knot is always added.
    max_samples : int or None
        With ``rate``: refuse, before sampling, a timing of more samples than this at
        ``rate`` (default :data:`trajgen.timing.rate.MAX_SAMPLES`; ``None``: no cap).

    Returns
    -------
    Timing
        Its duration is always finite and > 0.

    Raises
    ------
    LimitError
        ``period`` shorter than the shortest feasible period (names the limit,
        the peak ratio and the shortest period); a jerk limit on a path whose
        angular acceleration jumps at keys (C1 splines: names the keys); a path
        that cannot be traversed within the limits.
    trajgen.timing.rate.TooManySamples
        A ``ValueError``: more samples at ``rate`` than ``max_samples``.
    TypeError, ValueError
        Bad arguments: ``rate`` outside 0.1 Hz to 100 kHz, ``period`` outside 1 ms to
        10^6 s (:data:`trajgen.validate.RATE_RANGE`, ``PERIOD_RANGE``).

    Notes
    -----
    Jerk limit: the time-optimal profile (piecewise-constant ``sddot``) is
    box-filtered in time (``sddot`` becomes continuous and piecewise linear),
    the filter width is searched around ``a / j`` and the result uniformly
    time-scaled until its analytic peaks meet the margin-reduced limits. This is
    a heuristic, not a jerk-optimal solution. A path with corners (the angular
    velocity jumps at a key) stops at each corner (without a jerk limit).
    """
    if not isinstance(path, QuaternionSpline):
        raise TypeError(f"path must be a QuaternionSpline, got {type(path).__name__}")
    if not isinstance(limits, Limits):
        raise TypeError(f"limits must be a Limits, got {type(limits).__name__}")
    if margin is None:
        margin = AUTO_MARGIN
    limits.require_bounded("retiming")
    if isinstance(margin, (bool, np.bool_)) or not isinstance(margin, numbers.Real):
        raise TypeError(f"margin must be a real number, got {margin!r}")
    if not (0.0 <= float(margin) < 1.0):
        raise ValueError(f"margin must be in [0, 1), got {margin!r}")
    rate_f = None if rate is None else rate_value("rate", rate)
    period_f = None if period is None else period_value("period", period)
    if rate_f is not None:
        check_samples(1.0, 1.0, True, max_samples)  # the cap itself is valid
    if period_f is not None and rate_f is not None:
        check_samples(period_f, rate_f, path.closed, max_samples)
        ticks = period_f * rate_f
        if abs(ticks - round(ticks)) > 1e-9 * max(1.0, ticks):
            raise ValueError(
                f"period {period_f} s is not a whole number of control periods at "
                f"{rate_f:g} Hz ({ticks:.6g} ticks); use e.g. {math.ceil(ticks) / rate_f:.9g} s"
            )
    jerk = limits.max_angular_jerk is not None
    if jerk and (grid is None or np.ndim(grid) == 0) and fixed_axis(path) is not None:
        # one fixed axis: time the path in its rotation angle, where the filtered
        # time-optimal trapezoid is the optimal S-curve (see timing.arclength)
        path = arc_length_path(path) or path
    s_grid = make_grid(path, grid)
    target = limits.with_margin(float(margin))
    data0 = path_data(path, s_grid, third=jerk)
    if not np.any(data0.gR) and not np.any(data0.gL):
        raise ValueError(
            f"the path does not rotate (all its {len(path.keys)} keys are the same orientation); "
            f"there is nothing to retime"
        )
    corners, _ = jumps(data0)
    if jerk:
        _check_jerk_feasible(path, data0)
    sol = solve(path, data0, target, corners)
    shift = path.period if path.closed else None
    raw = Pieces.from_grid(sol.data.s, sol.x, 0.0, shift)
    profile: Profile
    scale = 1.0
    if jerk:
        profile, peaks, scale = _jerk_profile(path, raw, sol.data, limits, target)
    else:
        pv, pa = raw_peaks(path, sol.data, sol.x, limits.per_axis)
        profile, peaks = raw, Peaks(pv, pa, math.inf)
    # verification against the true limits: time-scale if anything still exceeds
    _, _, f = worst(peaks, limits)
    if f > 1.0:
        k = f * (1.0 + 1e-12)
        profile = profile.scaled(k)
        peaks = scaled_peaks(peaks, k)
        scale *= k
    timing = Timing(
        path,
        limits,
        float(margin),
        profile,
        s_grid,
        peaks,
        profile.duration,
        rate_f,
        sol.data,
        corners,
        scale,
    )
    if not (math.isfinite(timing.duration) and timing.duration > 0.0):
        raise ValueError(  # pragma: no cover - the limits' valid ranges keep it finite
            f"retiming gave a duration of {timing.duration!r} s: the limits "
            f"({limits}) are out of proportion to the path")
    if rate_f is not None:  # before anything is sampled
        check_samples(timing.duration, rate_f, timing.periodic, max_samples)
    if period_f is not None:
        timing = _fit_period(timing, period_f, rate_f)
    elif rate_f is not None:
        timing = timing.stretched(whole_ticks(timing.duration, rate_f) / rate_f)
    if rate_f is not None:
        timing = _verify_at_rate(timing, rate_f, fixed=period_f is not None,
                                 max_samples=max_samples)
    return timing


def _fit_period(timing: Timing, period: float, rate: float | None) -> Timing:
    """Uniformly scale to ``period``; LimitError if that is faster than feasible.

    Feasible: not faster than the time-optimal profile, or faster only as far as
    the peaks stay within the margin-reduced limits.
    """
    k = period / timing.duration
    scaled = scaled_peaks(timing.peaks, k)
    target = timing.limits.with_margin(timing.margin)
    q, _, _ = worst(scaled, target)
    _, _, f_opt = worst(timing.peaks, target)
    shortest = timing.duration * min(1.0, f_opt)
    if period < shortest * (1.0 - 1e-12):
        if rate is not None:
            shortest = whole_ticks(shortest, rate) / rate
        ratio = scaled.ratio(timing.limits, q)
        lim = timing.limits.limit(q)
        raise LimitError(
            f"period {period:.6g} s is too short: the {q.replace('_', ' ')} would peak at "
            f"{ratio:.4g} x its limit {lim:g} (must stay below {1.0 - timing.margin:g} x with "
            f"margin {timing.margin:g}); the shortest feasible period is {shortest:.6g} s"
        )
    return timing.stretched(period)


def _verify_at_rate(timing: Timing, rate: float, fixed: bool,
                    max_samples: int | None) -> Timing:
    """The samples' own check at ``rate`` (as :meth:`Trajectory.verify` makes it, oversampled
    included, so a plan never fails its own check afterwards); slow down if needed."""
    for _ in range(6):
        samples = timing.sample(rate, max_samples=max_samples)
        report = samples.verify(timing.limits)
        del samples
        if report.ok:
            return timing
        worst = 1.0
        for c in report.checks:
            if c.ratio > 1.0:
                worst = max(worst, c.ratio ** (1.0 / ORDER[c.quantity]))
        if fixed:
            bad = max(report.checks, key=lambda c: c.ratio)
            raise LimitError(
                f"period {timing.duration:.6g} s is too short at {rate:g} Hz: the sampled "
                f"{bad.quantity.replace('_', ' ')} peaks at {bad.ratio:.4g} x its limit "
                f"({bad.method}); the shortest feasible period is about "
                f"{whole_ticks(timing.duration * worst, rate) / rate:.6g} s"
            )
        timing = timing.stretched(whole_ticks(timing.duration * worst * (1 + 1e-9), rate) / rate)
    raise LimitError(  # pragma: no cover - the scaling above converges in one or two steps
        f"could not meet the limits at {rate:g} Hz after repeated slow-downs"
    )
