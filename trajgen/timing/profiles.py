"""Piecewise profiles ``s(t)`` of the path parameter over time.

:class:`Pieces` is piecewise cubic (the time-optimal grid profile has constant
``sddot`` per interval); :class:`Filtered` is a box-filtered one (continuous
``sddot``, bounded jerk). :func:`combine` turns ``s(t)`` and a path into
orientations and world-frame angular derivatives.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from trajgen.errors import LimitError
from trajgen.splines import QuaternionSpline
from trajgen.timing.grid import FloatArray

__all__ = ["Filtered", "Pieces", "Profile", "combine", "orientations_on"]


class Pieces:
    """``s(t)`` piecewise cubic in time: ``s = p_i + v_i d + a_i d^2/2 + j_i d^3/6``.

    ``d = t - t_i`` on ``[t_i, t_{i+1})``; ``p``, ``v`` (n + 1 entries) are the
    position and velocity at every breakpoint, the last one being the exact end
    state. Outside ``[t_0, t_n]`` a non-periodic profile continues with its end
    velocity (at rest for rest-to-rest profiles); a periodic one repeats with
    ``s(t + T) = s(t) + shift``.
    """

    __slots__ = ("S", "S_lo", "_table", "a", "j", "p", "shift", "t", "v")

    def __init__(
        self,
        t: FloatArray,
        p: FloatArray,
        v: FloatArray,
        a: FloatArray,
        j: FloatArray,
        shift: float | None,
    ) -> None:
        self.t = np.asarray(t, dtype=np.float64)
        n = len(self.t) - 1
        self.p = np.asarray(p, dtype=np.float64)[: n + 1]
        self.v = np.asarray(v, dtype=np.float64)[: n + 1]
        self.a = np.asarray(a, dtype=np.float64)[:n]
        self.j = np.asarray(j, dtype=np.float64)[:n]
        self.shift = shift
        d = np.diff(self.t)
        pieces = self.p[:n] * d + self.v[:n] * d**2 / 2 + self.a * d**3 / 6 + self.j * d**4 / 24
        self.S, self.S_lo = _exact_prefix_sums(pieces)
        # per piece, as rows: running integral at its start (hi, lo), p, v, a, j, its start
        # time; a non-periodic profile's extensions before and after are pieces too
        rows = [self.S[:n], self.S_lo[:n], self.p[:n], self.v[:n], self.a, self.j, self.t[:n]]
        if shift is None:
            first = [0.0, 0.0, self.p[0], self.v[0], 0.0, 0.0, self.t[0]]
            last = [self.S[-1], self.S_lo[-1], self.p[-1], self.v[-1], 0.0, 0.0, self.t[-1]]
            rows = [np.concatenate([[f], r, [la]]) for f, r, la in zip(first, rows, last,
                                                                        strict=True)]
        self._table = np.ascontiguousarray(np.stack(rows))

    @classmethod
    def from_grid(cls, s: FloatArray, x: FloatArray, t0: float, shift: float | None) -> Pieces:
        """Constant ``sddot`` on each grid interval from ``x = sdot^2`` at the grid points."""
        x = np.maximum(x, 0.0)
        ds = np.diff(s)
        rt = np.sqrt(x)
        den = rt[:-1] + rt[1:]
        if np.any(den <= 0.0):
            i = int(np.flatnonzero(den <= 0.0)[0])
            raise LimitError(
                f"the path cannot be traversed within the limits near s = {s[i]:.6g} "
                f"(the speed is forced to zero on a whole interval)"
            )
        dt = 2.0 * ds / den
        t = t0 + np.concatenate([[0.0], np.cumsum(dt)])
        u = (x[1:] - x[:-1]) / (2.0 * ds)
        return cls(t, s, rt, u, np.zeros(len(u)), shift)

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def periodic(self) -> bool:
        return self.shift is not None

    def _locate(self, t: FloatArray) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
        """Piece index, local time and the periodic shift count for each t."""
        n = len(self.t) - 1
        if self.shift is not None:
            period = self.duration
            m = np.floor((t - self.t[0]) / period)
            tt = t - m * period
            # guard against round-off at the period boundary
            over = tt >= self.t[-1]
            m = np.where(over, m + 1, m)
            tt = np.where(over, tt - period, tt)
            idx = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, n - 1)
            return idx, tt - self.t[idx], m
        idx = np.searchsorted(self.t, t, side="right") - 1
        return idx.astype(np.intp), t - self.t[np.clip(idx, 0, n)], np.zeros(len(t))

    def eval(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(s, sdot, sddot, sdddot)`` at times t, each shape (M,)."""
        p, v, a, j, d, off = self._terms(t)
        s = p + d * (v + d * (a / 2 + d * j / 6)) + off
        sd = v + d * (a + d * j / 2)
        sdd = a + d * j
        return s, sd, sdd, np.asarray(j, dtype=np.float64)

    def position(self, t: ArrayLike) -> FloatArray:
        """``s`` at times t, shape (M,): what :meth:`eval` gives first, alone (cheaper)."""
        p, v, a, j, d, off = self._terms(t)
        s: FloatArray = p + d * (v + d * (a / 2 + d * j / 6)) + off
        return s

    def _terms(self, t: ArrayLike) -> tuple[FloatArray, ...]:
        """Per t: the piece's ``p, v, a, j``, the local time ``d`` and the periodic offset."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        n = len(self.t) - 1
        idx, d, m = self._locate(t)
        if self.shift is None:
            before = idx < 0
            after = idx >= n
            inside = ~(before | after)
            ii = np.clip(idx, 0, n - 1)
            p, v, a, j = self.p[ii], self.v[ii], self.a[ii], self.j[ii]
            p = np.where(before, self.p[0], np.where(after, self.p[-1], p))
            v = np.where(before, self.v[0], np.where(after, self.v[-1], v))
            a = np.where(inside, a, 0.0)
            j = np.where(inside, j, 0.0)
            d = np.where(before, t - self.t[0], np.where(after, t - self.t[-1], d))
            off = np.zeros(len(t))
        else:
            p, v, a, j = self.p[idx], self.v[idx], self.a[idx], self.j[idx]
            off = m * self.shift
        return p, v, a, j, d, off

    def _parts(self, t: FloatArray) -> tuple[FloatArray, ...]:
        """Per time: ``p, v, a, j`` of its piece, the local time ``d``, the loop count ``m``
        (periodic; else 0), the time within the base period minus ``t_0``, the running
        integral at the piece's start as ``(hi, lo)`` (:attr:`S`, :attr:`S_lo`) and the
        round-off of the reduction to the base period (the values are those at ``t - err``).

        Before ``t_0`` / after ``t_n`` a non-periodic profile's "piece" is its extension
        (``a = j = 0``, the end state, ``d`` from that end).
        """
        idx, d, m = self._locate(t)
        if self.shift is None:
            # the table's piece 0 is the extension before t_0, piece n + 1 the one after t_n
            hi, lo, p, v, a, j, ts = np.take(self._table, idx + 1, axis=1)
            d = t - ts
            rel = t - self.t[0]
            err = np.zeros(len(t))
        else:
            hi, lo, p, v, a, j, ts = np.take(self._table, idx, axis=1)
            # the time within the base period and its round-off (TwoSum): t - m T = tt + err
            err = np.zeros(len(t))
            nz = np.flatnonzero(m)
            if len(nz):
                x = t[nz]
                y = -(m[nz] * self.duration)
                tt = x + y
                bb = tt - x
                err[nz] = (x - (tt - bb)) + (y - bb)
                d[nz] = tt - ts[nz]
            rel = (ts - self.t[0]) + d
        return p, v, a, j, d, m, rel, hi, lo, err

    def box(self, t: FloatArray, w: float, derivatives: bool = True) -> tuple[FloatArray, ...]:
        """The box filter of width ``w``: ``(1/w) * integral of s over [t - w, t]``, and
        with ``derivatives`` its first three derivatives (``(s(t) - s(t - w)) / w`` and so
        on), each shape (M,).

        The integral is not the difference of two running integrals (each as large as
        ``s`` times the time from ``t_0``, whose round-off would make the filtered
        position jitter by ~1e-14): the running integrals at piece starts are exact
        (:func:`_exact_prefix_sums`), so their difference is exact, and only the two
        within-piece parts and the loop terms are rounded.
        """
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        n = len(t)
        tb = t - w
        p, v, a, j, d, m, rel, hi, lo, err = self._parts(np.concatenate([t, tb]))
        local = d * (p + d * (v / 2 + d * (a / 6 + d * j / 24)))
        # the values are those at t - err_a and at t - w + (tb - (t - w)) - err_b: first-order
        # corrections to the ends of the window (1e-15 s: what makes the 5 kHz jerk jitter;
        # each end's coefficient is the derivative of the terms below in its local time, to
        # ~1e-2 relative here: the piece's start value)
        e_a = err[:n]
        e_b = err[n:] - ((tb - t) + w)
        big = (hi[:n] - hi[n:]) + ((lo[:n] - lo[n:]) + (local[:n] - local[n:])
                                   + (p[:n] * e_a - p[n:] * e_b))
        base: FloatArray | float = 0.0
        dm = None
        if self.shift is not None:
            # S(t) = S0(t') + m S_T + shift (m rel + T m (m - 1) / 2) for t in loop m; with
            # dm = m_a - m_b, S(t) - S(t - w) = S0(t'_a) - S0(t'_b) + dm S_T
            # + shift (m_b w + dm rel_a + T dm (dm - 1) / 2): the m_b w term is m_b shift
            # once divided by w, added last; the dm terms only where dm != 0 (near the seam)
            ma, mb = m[:n], m[n:]
            dm = ma - mb
            shift = float(self.shift)
            k = np.flatnonzero(dm)
            if len(k):
                dk = dm[k]
                big[k] = ((hi[k] - hi[n + k]) + dk * self.S[-1]) + (
                    (lo[k] - lo[n + k]) + dk * self.S_lo[-1] + (local[k] - local[n + k])
                    + shift * (dk * rel[k] + self.duration * dk * (dk - 1) / 2)
                    + ((p[k] + dk * shift) * e_a[k] - p[n + k] * e_b[k]))
            base = mb * shift
        pos_f: FloatArray = base + big / w
        if not derivatives:
            return (pos_f,)
        pos = p + d * (v + d * (a / 2 + d * j / 6))
        vel = v + d * (a + d * j / 2)
        acc = a + d * j
        dpos = (pos[:n] - pos[n:]) + (vel[:n] * e_a - vel[n:] * e_b)
        if dm is not None:
            dpos = dpos + dm * float(self.shift)  # type: ignore[arg-type]
        dvel = (vel[:n] - vel[n:]) + (acc[:n] * e_a - acc[n:] * e_b)
        dacc = (acc[:n] - acc[n:]) + (j[:n] * e_a - j[n:] * e_b)
        return pos_f, dpos / w, dvel / w, dacc / w

    def accel_side(self, t: FloatArray, side: str) -> FloatArray:
        """``sddot`` at times ``t``, from the piece starting (``"right"``) or ending
        (``"left"``) at a breakpoint."""
        n = len(self.t) - 1
        if self.shift is not None:
            period = self.duration
            tt = self.t[0] + np.mod(t - self.t[0], period)
            idx = np.searchsorted(self.t, tt, side=side) - 1  # type: ignore[call-overload]
            wrap = idx < 0
            idx = np.where(wrap, n - 1, np.minimum(idx, n - 1))
            d = tt - self.t[idx] + np.where(wrap, period, 0.0)
            out: FloatArray = self.a[idx] + d * self.j[idx]
            return out
        idx = np.searchsorted(self.t, t, side=side) - 1  # type: ignore[call-overload]
        inside = (idx >= 0) & (idx < n)
        ii = np.clip(idx, 0, n - 1)
        res: FloatArray = np.where(inside, self.a[ii] + (t - self.t[ii]) * self.j[ii], 0.0)
        return res

    def scaled(self, k: float, duration: float | None = None) -> Pieces:
        """Uniform time scaling: ``s_k(t) = s(t0 + (t - t0) / k)`` (k > 1 is slower).

        With ``duration`` the last breakpoint is set to exactly ``t0 + duration``.
        """
        t0 = self.t[0]
        t = t0 + (self.t - t0) * k
        if duration is not None:
            t[-1] = t0 + duration
        return Pieces(t, self.p, self.v / k, self.a / k**2, self.j / k**3, self.shift)

    def shifted(self, dt: float) -> Pieces:
        """The same profile ``dt`` seconds later."""
        return Pieces(self.t + dt, self.p, self.v, self.a, self.j, self.shift)

    def window(self, ta: float, tb: float) -> Pieces:
        """The part on ``[ta, tb]`` as a non-periodic profile (positions unwrapped)."""
        if self.shift is not None:
            period = self.duration
            m0 = math.floor((ta - self.t[0]) / period) - 1
            m1 = math.ceil((tb - self.t[0]) / period) + 1
            br = (self.t[:-1][None, :] + period * np.arange(m0, m1 + 1)[:, None]).ravel()
        else:
            br = self.t
        br = np.sort(br[(br > ta) & (br < tb)])
        t = np.concatenate([[ta], br, [tb]])
        p, v, _, _ = self.eval(t)
        # each piece's acceleration and jerk are read at its midpoint: a breakpoint shifted by
        # one loop period carries round-off and may fall just inside the previous piece
        mid = (t[:-1] + t[1:]) / 2.0
        _, _, a_mid, j = self.eval(mid)
        a = a_mid - j * (mid - t[:-1])
        return Pieces(t, p, v, a, j, None)

    @staticmethod
    def concat(first: Pieces, second: Pieces) -> Pieces:
        """``first`` followed by ``second`` (which must start where ``first`` ends)."""
        t = np.concatenate([first.t, second.t[1:] - second.t[0] + first.t[-1]])
        return Pieces(
            t,
            np.concatenate([first.p[:-1], second.p]),
            np.concatenate([first.v[:-1], second.v]),
            np.concatenate([first.a, second.a]),
            np.concatenate([first.j, second.j]),
            None,
        )


def _exact_prefix_sums(x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Running sums ``[0, x_0, x_0 + x_1, ...]`` as ``hi + lo`` with ``hi`` exact.

    Each term is split into a multiple of a power of two ``Q`` (``hi``) and the rest
    (``|lo| <= Q/2``, exact); ``Q`` is chosen so that every partial sum of the ``hi``
    parts is a multiple of ``Q`` below ``2^52 Q``, so their running sum is exact, and the
    ``lo`` parts are ~1e-16 of the total, their round-off negligible. Differences of the
    running sums are then exact but for ~1e-32 of the total (``np.cumsum`` alone leaves
    ~1e-16 of the total in each, which a difference of two nearby ones keeps).
    """
    total = float(np.sum(np.abs(x))) if len(x) else 0.0
    if not (total > 0.0 and math.isfinite(total)):
        zero = np.zeros(len(x) + 1)
        return np.concatenate([[0.0], np.cumsum(x)]), zero
    q = math.ldexp(1.0, math.frexp(total)[1] - 52)
    hi = np.rint(x / q) * q
    lo = x - hi
    return np.concatenate([[0.0], np.cumsum(hi)]), np.concatenate([[0.0], np.cumsum(lo)])


class Filtered:
    """Box-filtered profile: ``s_f(t) = (1/w) * integral of s over [t - w, t]``.

    Its ``sddot`` is continuous and ``sdddot = (sddot(t) - sddot(t - w)) / w`` is
    bounded. An open profile becomes ``w`` longer; a periodic one keeps its period.
    """

    __slots__ = ("raw", "w")

    def __init__(self, raw: Pieces, w: float) -> None:
        self.raw = raw
        self.w = float(w)

    @property
    def start(self) -> float:
        return self.raw.start

    @property
    def duration(self) -> float:
        return self.raw.duration + (0.0 if self.raw.periodic else self.w)

    @property
    def periodic(self) -> bool:
        return self.raw.periodic

    def eval(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        s, sd, sdd, sddd = self.raw.box(np.atleast_1d(np.asarray(t, dtype=np.float64)), self.w)
        return s, sd, sdd, sddd

    def sides(
        self, t: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``s, sdot, sddot`` at ``t`` and ``sdddot`` just after and just before ``t``."""
        w = self.w
        n = len(t)
        s, sd, sdd, _ = self.raw.box(t, w)
        tt = np.concatenate([t, t - w])
        # the sides of a raw breakpoint at t - w are resolved a little away from it (t - w
        # rounds to either side of a breakpoint that t was built from)
        eps = 1e-9 * max(self.duration, 1e-9)
        a_right = self.raw.accel_side(tt + eps, "right")
        a_left = self.raw.accel_side(tt - eps, "left")
        return (
            s,
            sd,
            sdd,
            (a_right[:n] - a_right[n:]) / w,
            (a_left[:n] - a_left[n:]) / w,
        )

    def position(self, t: ArrayLike) -> FloatArray:
        """``s`` at times t, shape (M,): what :meth:`eval` gives first, alone (cheaper)."""
        return self.raw.box(np.atleast_1d(np.asarray(t, dtype=np.float64)), self.w, False)[0]

    def scaled(self, k: float, duration: float | None = None) -> Filtered:
        """Uniform time scaling (see :meth:`Pieces.scaled`)."""
        if duration is not None and not self.raw.periodic:
            duration = duration - self.w * k
        return Filtered(self.raw.scaled(k, duration), self.w * k)


Profile = Pieces | Filtered


def orientations_on(path: QuaternionSpline, s: FloatArray) -> FloatArray:
    """The orientations at path parameters ``s`` (what :func:`combine` gives first)."""
    if path.closed:
        s_eval = s
    else:
        lo, hi = path.domain
        s_eval = np.clip(s, lo, hi)
    q: FloatArray = path.evaluate(s_eval, 0)[0]
    return q


def combine(
    path: QuaternionSpline, s: FloatArray, sd: FloatArray, sdd: FloatArray, sddd: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Chain rule: orientation, omega, alpha, jerk from s(t) and the path."""
    if path.closed:
        s_eval = s
    else:
        lo, hi = path.domain
        s_eval = np.clip(s, lo, hi)
    q, g, gp, gpp = path.evaluate(s_eval, 3)
    sd_ = sd[:, None]
    sdd_ = sdd[:, None]
    omega = g * sd_
    alpha = gp * sd_**2 + g * sdd_
    jerk = gpp * sd_**3 + 3.0 * gp * (sd_ * sdd_) + g * sddd[:, None]
    return q, omega, alpha, jerk
