"""Peak angular velocity, acceleration and jerk of a timing, and their ratios to limits."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trajgen.limits import QUANTITIES, Limits, Quantity
from trajgen.splines import QuaternionSpline
from trajgen.timing.grid import FloatArray, PathData, magnitude
from trajgen.timing.profiles import Filtered, Pieces, Profile

__all__ = [
    "ORDER",
    "JetTable",
    "Peaks",
    "breakpoints",
    "exact_peaks",
    "raw_peaks",
    "scaled_peaks",
    "worst",
]

ORDER: dict[Quantity, int] = {
    "angular_velocity": 1,
    "angular_acceleration": 2,
    "angular_jerk": 3,
}


@dataclass(frozen=True)
class Peaks:
    """Largest angular velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3).

    Measured on the analytic values of a timing (dense in path parameter and
    time), as norms or largest components according to the limits'
    ``per_axis``. ``angular_jerk`` is ``inf`` for a profile that steps its
    acceleration (the time-optimal profile without a jerk limit).
    """

    angular_velocity: float
    angular_acceleration: float
    angular_jerk: float

    def ratio(self, limits: Limits, quantity: Quantity) -> float | None:
        """Peak divided by the limit on ``quantity``; ``None`` if that is unlimited."""
        lim = limits.limit(quantity)
        return None if lim is None else float(getattr(self, quantity)) / lim


def raw_peaks(
    path: QuaternionSpline, data: PathData, x: FloatArray, per_axis: bool
) -> tuple[float, float]:
    """Analytic peak |omega|, |alpha| of the grid profile: both ends and midpoints."""
    ds = data.ds
    u = (x[1:] - x[:-1]) / (2.0 * ds)
    rx = np.sqrt(x)
    mid = data.s[:-1] + ds / 2
    if not path.closed:
        mid = np.clip(mid, *path.domain)
    _, gm, gpm = path.evaluate(mid, 2)
    xm = (x[:-1] + x[1:]) / 2
    w_all = np.concatenate(
        [data.gR * rx[:-1, None], data.gL * rx[1:, None], gm * np.sqrt(xm)[:, None]]
    )
    a_all = np.concatenate(
        [
            data.gpR * x[:-1, None] + data.gR * u[:, None],
            data.gpL * x[1:, None] + data.gL * u[:, None],
            gpm * xm[:, None] + gm * u[:, None],
        ]
    )
    return float(np.max(magnitude(w_all, per_axis))), float(np.max(magnitude(a_all, per_axis)))


def breakpoints(profile: Profile, breaks: FloatArray) -> FloatArray:
    """The sorted distinct ``breaks`` within the profile's span, its ends included.

    A periodic profile's breakpoints past its end are wrapped back by one period.
    """
    T = profile.duration
    t0 = profile.start
    b = np.asarray(breaks, dtype=np.float64)
    if profile.periodic:
        b = t0 + np.mod(b - t0, T)
    b = np.unique(np.concatenate([b, [t0, t0 + T]]))
    out: FloatArray = b[(b >= t0) & (b <= t0 + T)]
    return out


def _on_path(path: QuaternionSpline, s: FloatArray) -> FloatArray:
    """``s`` within the domain of an open path (a closed one wraps by itself)."""
    if path.closed:
        return s
    lo, hi = path.domain
    return np.clip(s, lo, hi)


def _sides(
    profile: Profile, b: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """``s, sdot, sddot`` at breakpoints ``b`` and ``sdddot`` just after and just before them.

    ``s`` and its first two derivatives are continuous at a breakpoint of a
    filtered profile; only ``sdddot`` jumps (one-sided limits; for other profiles
    the values 1e-9 of the duration either side).
    """
    if isinstance(profile, Filtered):
        return profile.sides(b)
    T = profile.duration
    t0 = profile.start
    eps = 1e-9 * max(T, 1e-9)
    n = len(b)
    s, sd, sdd, sddd = profile.eval(np.clip(np.concatenate([b + eps, b - eps]), t0, t0 + T))
    return s[:n], sd[:n], sdd[:n], sddd[:n], sddd[n:]


def _knot_crossings(
    path: QuaternionSpline, profile: Profile, b: FloatArray, s_b: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Times at which ``s(t)`` passes a knot strictly inside the profile, and those knots.

    ``b`` are the breakpoints, ``s_b`` the (nondecreasing) path parameters there;
    a loop's knots are repeated by whole periods over the span of ``s``.
    """
    knots = np.asarray(path.knots, dtype=np.float64)
    lo, hi = float(s_b[0]), float(s_b[-1])
    if path.closed:
        period = float(path.period)
        k0 = knots[:-1]
        m = np.arange(math.floor((lo - knots[0]) / period), math.ceil((hi - knots[0]) / period) + 1)
        ks = (k0[None, :] + period * m[:, None]).ravel()
    else:
        ks = knots[1:-1]
    ks = np.sort(ks[(ks > lo) & (ks < hi)])
    if len(ks) == 0:
        return ks, ks
    i = np.clip(np.searchsorted(s_b, ks, side="right") - 1, 0, len(b) - 2)
    ta, tb = b[i], b[i + 1]
    sa, sb = s_b[i], s_b[i + 1]
    t = ta + (tb - ta) * np.clip((ks - sa) / np.where(sb > sa, sb - sa, 1.0), 0.0, 1.0)
    for _ in range(3):  # Newton on s(t) = knot inside the piece (s is monotone there)
        sv, sd, _, _ = profile.eval(t)
        step = np.where(sd > 0.0, (sv - ks) / np.where(sd > 0.0, sd, 1.0), 0.0)
        t = np.clip(t - step, ta, tb)
    return t, ks


def _magnitudes(
    g: FloatArray,
    gp: FloatArray,
    gpp: FloatArray,
    sd: FloatArray,
    sdd: FloatArray,
    sddd: tuple[FloatArray, ...],
    per_axis: bool,
) -> tuple[FloatArray, FloatArray, list[FloatArray]]:
    """|omega|, |alpha| and |jerk| per point from the path's derivatives and ``s(t)``'s.

    ``sddd`` holds one or more values of ``sdddot`` at the same points (both sides of
    a breakpoint); the jerk is returned for each.
    """
    sd_ = sd[:, None]
    sdd_ = sdd[:, None]
    w = magnitude(g * sd_, per_axis)
    a = magnitude(gp * (sd_ * sd_) + g * sdd_, per_axis)
    j0 = gpp * (sd_ * sd_ * sd_) + 3.0 * gp * (sd_ * sdd_)
    return w, a, [magnitude(j0 + g * x[:, None], per_axis) for x in sddd]


def _parabola_max(
    left: FloatArray, mid: FloatArray, right: FloatArray, smooth: NDArray[np.bool_]
) -> FloatArray:
    """Per piece, the largest value on [0, 1] of the parabola through (0, 1/2, 1).

    Where ``smooth`` is False (the path's ``g''`` jumps inside the piece) only the
    three values.
    """
    c = 2.0 * (left + right) - 4.0 * mid
    b = 4.0 * mid - 3.0 * left - right
    with np.errstate(divide="ignore", invalid="ignore"):
        x = -b / (2.0 * c)
        inside = smooth & (c < 0.0) & (x > 0.0) & (x < 1.0)
        top = np.where(inside, left - b * b / (4.0 * c), -np.inf)
    out: FloatArray = np.maximum(np.maximum(left, right), np.maximum(mid, top))
    return out


def _piece_peaks(
    at_b: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    at_m: tuple[FloatArray, FloatArray, FloatArray],
    lo: NDArray[np.intp],
    hi: NDArray[np.intp],
    mid: NDArray[np.intp],
    smooth: NDArray[np.bool_],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per piece the parabolic peaks of |omega|, |alpha|, |jerk| from its ends and middle.

    ``at_b`` holds |omega|, |alpha| and the jerk after and before each breakpoint;
    a piece starts at breakpoint ``lo``, ends at ``hi`` and has middle ``mid``.
    """
    w, a, j_after, j_before = at_b
    wm, am, jm = at_m
    return (
        _parabola_max(w[lo], wm[mid], w[hi], smooth),
        _parabola_max(a[lo], am[mid], a[hi], smooth),
        _parabola_max(j_after[lo], jm[mid], j_before[hi], smooth),
    )


def exact_peaks(
    path: QuaternionSpline,
    profile: Profile,
    per_axis: bool,
    breaks: FloatArray,
    table: JetTable | None = None,
) -> tuple[float, float, float]:
    """Analytic peaks over every piece between breakpoints, and at the knot crossings.

    Between breakpoints a (filtered) profile is smooth, the path's derivatives
    are smooth between knots, and the pieces are short (at most a grid
    interval's time): each quantity's largest value on a piece is taken from the
    parabola through its values at both ends (one-sided: ``sdddot`` jumps at a
    breakpoint) and the middle; where ``s(t)`` crosses a knot (the path's
    ``g''`` jumps there) both sides are evaluated. With a ``table`` of the
    path's derivatives, the pieces are screened on it and only those that may
    reach a peak within the table's measured error (doubled) are evaluated on
    the path (the knot crossings always).
    """
    b = breakpoints(profile, breaks)
    s, sd, sdd, sddd_r, sddd_l = _sides(profile, b)
    tm = 0.5 * (b[:-1] + b[1:])
    tk, ks = _knot_crossings(path, profile, b, s)
    sm, sdm, sddm, sdddm = profile.eval(np.concatenate([tm, tk]))
    nm = len(tm)
    pieces = np.arange(nm)
    smooth = np.ones(nm, dtype=bool)  # no knot crossed inside
    smooth[np.clip(np.searchsorted(b, tk, side="right") - 1, 0, nm - 1)] = False
    if table is not None:
        g, gp, gpp, i = table.jet(s)
        gm, gpm, gppm, im = table.jet(sm[:nm])
        wb, ab, (jr, jl) = _magnitudes(g, gp, gpp, sd, sdd, (sddd_r, sddd_l), per_axis)
        wm, am, (jm,) = _magnitudes(gm, gpm, gppm, sdm[:nm], sddm[:nm], (sdddm[:nm],), per_axis)
        est = _piece_peaks((wb, ab, jr, jl), (wm, am, jm), pieces, pieces + 1, pieces, smooth)
        bound_b = _bounds(table, i, sd, sdd, np.maximum(np.abs(sddd_r), np.abs(sddd_l)))
        bound_m = _bounds(table, im, sdm[:nm], sddm[:nm], np.abs(sdddm[:nm]))
        keep = np.zeros(nm, dtype=bool)
        for q in range(3):
            eb, em = bound_b[q], bound_m[q]
            # the parabola's top is at most 1.125x its points' spread off them
            e = 1.5 * np.maximum(np.maximum(eb[:-1], eb[1:]), em)
            keep |= est[q] + e >= float(np.max(est[q] - e))
        pieces = np.flatnonzero(keep)
    bi = np.union1d(pieces, pieces + 1)
    _, g, gp, gpp = path.evaluate(_on_path(path, np.concatenate([s[bi], sm[pieces]])), 3)
    nb = len(bi)
    wb, ab, (jr, jl) = _magnitudes(
        g[:nb], gp[:nb], gpp[:nb], sd[bi], sdd[bi], (sddd_r[bi], sddd_l[bi]), per_axis
    )
    wm, am, (jm,) = _magnitudes(
        g[nb:], gp[nb:], gpp[nb:], sdm[pieces], sddm[pieces], (sdddm[pieces],), per_axis
    )
    lo = np.searchsorted(bi, pieces)
    found = list(
        _piece_peaks(
            (wb, ab, jr, jl), (wm, am, jm), lo, lo + 1, np.arange(len(pieces)), smooth[pieces]
        )
    )
    if len(ks):
        for side in ("left", "right"):
            _, gk, gpk, gppk = path.evaluate(ks, 3, side=side)
            wk, ak, (jk,) = _magnitudes(
                gk, gpk, gppk, sdm[nm:], sddm[nm:], (sdddm[nm:],), per_axis
            )
            found = [np.concatenate([f, x]) for f, x in zip(found, (wk, ak, jk), strict=True)]
    return float(np.max(found[0])), float(np.max(found[1])), float(np.max(found[2]))


def _bounds(
    table: JetTable, i: NDArray[np.intp], sd: FloatArray, sdd: FloatArray, asddd: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Bounds on the error of the table's |omega|, |alpha|, |jerk| (its error doubled)."""
    eg, egp, egpp = (2.0 * e[i] for e in table.error)
    asd, asdd = np.abs(sd), np.abs(sdd)
    return (
        eg * asd,
        egp * asd * asd + eg * asdd,
        egpp * asd**3 + 3.0 * egp * asd * asdd + eg * asddd,
    )


class JetTable:
    """The path's ``g, g', g''`` on the solve's grid, linearly interpolated (for ranking).

    Evaluating the path is most of the cost of measuring a candidate timing;
    interpolating its derivatives between the grid points (50 per segment or
    more; one-sided at knots, so a jump of ``g''`` there is not smeared) is
    about 3x cheaper and within ~1e-4 of the analytic peaks on a default grid,
    enough to rank candidates and to screen where the exact peaks are
    (:func:`exact_peaks`). :attr:`error` is the interpolation error measured
    at the middle of every grid interval (where it is largest for a smooth
    function), per interval.

    Parameters
    ----------
    path : QuaternionSpline
    data : PathData
        Of ``path``, with the third derivatives (``path_data(..., third=True)``).
    """

    def __init__(self, path: QuaternionSpline, data: PathData) -> None:
        if data.gppR is None or data.gppL is None:
            raise ValueError("the table needs the path's third derivatives (third=True)")
        self._s = data.s
        right = np.concatenate([data.gR, data.gpR, data.gppR], axis=1)
        left = np.concatenate([data.gL, data.gpL, data.gppL], axis=1)
        self._jet = right
        self._step = (left - right) / data.ds[:, None]
        # the same, one row per component (jet, then step): what trial_peaks gathers
        self._rows = np.ascontiguousarray(np.concatenate([self._jet, self._step], axis=1).T)
        self._period = float(path.period) if path.closed else None
        _, g, gp, gpp = path.evaluate(data.s[:-1] + 0.5 * data.ds, 3)
        mid = 0.5 * (left + right)
        self.error: tuple[FloatArray, ...] = tuple(
            np.linalg.norm(exact - mid[:, 3 * k : 3 * k + 3], axis=1)
            for k, exact in enumerate((g, gp, gpp))
        )

    def jet(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.intp]]:
        """Interpolated ``g, g', g''`` at ``s``, each shape (M, 3), and the grid intervals."""
        grid = self._s
        if self._period is not None:
            x = grid[0] + np.mod(s - grid[0], self._period)
        else:
            x = np.clip(s, grid[0], grid[-1])
        i = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, len(grid) - 2)
        jet = self._jet[i] + (x - grid[i])[:, None] * self._step[i]
        return jet[:, 0:3], jet[:, 3:6], jet[:, 6:9], i

    def peaks(
        self, profile: Profile, breaks: FloatArray, per_axis: bool
    ) -> tuple[float, float, float]:
        """Peak |omega|, |alpha|, |jerk| (interpolated) on both sides of every breakpoint."""
        s, sd, sdd, sddd_r, sddd_l = _sides(profile, breakpoints(profile, breaks))
        g, gp, gpp, _ = self.jet(s)
        w, a, (jr, jl) = _magnitudes(g, gp, gpp, sd, sdd, (sddd_r, sddd_l), per_axis)
        return float(np.max(w)), float(np.max(a)), max(float(np.max(jr)), float(np.max(jl)))


    def trial_peaks(self, raw: Pieces, w: float, per_axis: bool) -> tuple[float, float, float]:
        """:meth:`peaks` of ``Filtered(raw, w)`` from one evaluation of ``raw`` (for ranking).

        The filtered profile's breakpoints are ``raw``'s (``t_i``) and the same moved by
        ``w``; its values there are differences of ``raw``'s at ``t_i - w``, ``t_i`` and
        ``t_i + w``, and ``raw`` at its own breakpoints is its stored state. So only the
        ``2 N`` shifted times are located (the general evaluation locates ``4 N`` and
        resolves both sides of each by two more searches). The running integral is the
        plain sum of its parts here (~1e-14 s of jitter: nothing at ranking precision).
        """
        periodic = raw.shift is not None
        n = len(raw.t) - 1
        k = n if periodic else n + 1
        tb = raw.t[:k]
        p, v, a, j, d, m, rel, hi, lo, _ = raw._parts(np.concatenate([tb - w, tb + w]))
        local = d * (p + d * (v / 2 + d * (a / 6 + d * j / 24)))
        pos = p + d * (v + d * (a / 2 + d * j / 6))
        vel = v + d * (a + d * j / 2)
        acc = a + d * j
        big = hi + lo + local
        if raw.shift is not None:
            shift = float(raw.shift)
            big = big + m * (raw.S[-1] + raw.S_lo[-1]) + shift * (
                m * rel + raw.duration * m * (m - 1) / 2)
            pos = pos + m * shift
        end = raw.a + np.diff(raw.t) * raw.j  # each piece's acceleration at its end
        if periodic:
            a_r, a_l = raw.a, np.roll(end, 1)
        else:
            a_r = np.concatenate([raw.a, [0.0]])
            a_l = np.concatenate([[0.0], end])
        s0 = raw.S[:k] + raw.S_lo[:k]
        p0, v0 = raw.p[:k], raw.v[:k]
        # at t_i (the window [t_i - w, t_i]), then at t_i + w (the window [t_i, t_i + w])
        s = np.concatenate([s0 - big[:k], big[k:] - s0]) / w
        sd = np.concatenate([p0 - pos[:k], pos[k:] - p0]) / w
        sdd = np.concatenate([v0 - vel[:k], vel[k:] - v0]) / w
        jr = np.concatenate([a_r - acc[:k], acc[k:] - a_r]) / w
        jl = np.concatenate([a_l - acc[:k], acc[k:] - a_l]) / w
        grid = self._s
        if self._period is not None:
            x = grid[0] + np.mod(s - grid[0], self._period)
        else:
            x = np.clip(s, grid[0], grid[-1])
        i = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, len(grid) - 2)
        rows = np.take(self._rows, i, axis=1)  # (18, M): component rows, contiguous
        jet = rows[:9] + (x - grid[i]) * rows[9:]
        sd2 = sd * sd
        sd3 = sd2 * sd
        c = 3.0 * sd * sdd
        om = [jet[q] * sd for q in range(3)]
        al = [jet[3 + q] * sd2 + jet[q] * sdd for q in range(3)]
        j0 = [jet[6 + q] * sd3 + jet[3 + q] * c for q in range(3)]
        jer = [[j0[q] + jet[q] * x3 for q in range(3)] for x3 in (jr, jl)]
        if per_axis:
            def size(v: list[FloatArray]) -> float:
                return float(max(np.max(np.abs(x)) for x in v))
        else:
            def size(v: list[FloatArray]) -> float:
                return math.sqrt(float(np.max(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])))
        return size(om), size(al), max(size(jer[0]), size(jer[1]))


def scaled_peaks(p: Peaks, k: float) -> Peaks:
    return Peaks(p.angular_velocity / k, p.angular_acceleration / k**2, p.angular_jerk / k**3)


def worst(peaks: Peaks, limits: Limits) -> tuple[Quantity, float, float]:
    """The quantity needing the largest time scale, its ratio and that scale factor."""
    best: tuple[Quantity, float, float] = ("angular_velocity", 0.0, 0.0)
    for q in QUANTITIES:
        r = peaks.ratio(limits, q)
        if r is None:
            continue
        f = r ** (1.0 / ORDER[q])
        if f > best[2]:
            best = (q, r, f)
    return best
