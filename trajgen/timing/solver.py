"""Reachability passes of the one-dimensional TOPP-RA solve on a grid.

In the variables ``x_i = sdot^2`` each grid interval's acceleration constraint is
a pair of origin-centred ellipses (per axis: strips); :func:`backward` computes
the controllable sets ``[0, k_i]``, :func:`forward` takes the largest feasible
``x`` in them, both run around a closed loop to a fixed point. :func:`solve` runs
them on a path's grid data (see :mod:`trajgen.timing.retime` for the method).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trajgen.limits import Limits
from trajgen.splines import QuaternionSpline
from trajgen.timing.grid import FloatArray, PathData, value_scale

__all__ = [
    "Solved",
    "Stages",
    "backward",
    "reversed_stages",
    "solve",
    "stages",
    "velocity_caps",
    "x_range",
    "y_range",
    "ystar",
]

_MAX_LOOPS = 100  # fixed-point passes around a closed loop


@dataclass(frozen=True)
class Stages:
    """Acceleration constraints of each grid interval as sets in ``(x, y) = (x_i, x_{i+1})``.

    Norm limits: two ellipses per interval (rows 0 = start, 1 = end), stored as
    ``x in [px y -+ sqrt(ex - dx y^2)]`` and ``y in [py x -+ sqrt(ey - dy x^2)]``.
    Per-axis limits: six strips (start x, y, z then end x, y, z) stored as
    ``x in [-ax - bx y, ax - bx y]`` and ``y in [-ay - by x, ay - by x]``.
    """

    per_axis: bool
    c: tuple[FloatArray, ...]  # norm: px, ex, dx, py, ey, dy; axis: ax, bx, ay, by
    q: tuple[FloatArray, ...]  # norm: q11, q12, q22, det (for y*); axis: mx, my rows


def stages(data: PathData, amax: float, per_axis: bool) -> Stages:
    c = 0.5 / data.ds
    cx = np.stack([data.gpR - data.gR * c[:, None], -data.gL * c[:, None]])  # (2, N, 3)
    cy = np.stack([data.gR * c[:, None], data.gpL + data.gL * c[:, None]])
    if per_axis:
        mx = np.concatenate([cx[0].T, cx[1].T])  # (6, N)
        my = np.concatenate([cy[0].T, cy[1].T])
        eps = 1e-13 * max(value_scale(mx), value_scale(my))
        mxr = np.where(np.abs(mx) < eps, eps, mx)
        myr = np.where(np.abs(my) < eps, eps, my)
        ax = amax / np.abs(mxr)
        bx = my / mxr
        ay = amax / np.abs(myr)
        by = mx / myr
        return Stages(True, (ax, bx, ay, by), (mxr, myr))
    q11 = np.einsum("knj,knj->kn", cx, cx)
    q12 = np.einsum("knj,knj->kn", cx, cy)
    q22 = np.einsum("knj,knj->kn", cy, cy)
    cr = np.cross(cx, cy)
    det = np.einsum("knj,knj->kn", cr, cr)
    eps = 1e-24 * float(np.max(q11 + q22))
    eps = eps if eps > 0.0 else 1e-300
    det = det + eps * (q11 + q22) + eps * eps
    q11 = q11 + eps
    q22 = q22 + eps
    a2 = amax * amax
    px, ex, dx = -q12 / q11, a2 / q11, det / (q11 * q11)
    py, ey, dy = -q12 / q22, a2 / q22, det / (q22 * q22)
    return Stages(False, (px, ex, dx, py, ey, dy), (q11, q12, q22, det))


def reversed_stages(st: Stages) -> Stages:
    """The same constraints for the path traversed backwards (roles of x and y swapped)."""
    if st.per_axis:
        ax, bx, ay, by = st.c
        mx, my = st.q
        return Stages(True, tuple(a[:, ::-1] for a in (ay, by, ax, bx)), (my[:, ::-1], mx[:, ::-1]))
    px, ex, dx, py, ey, dy = st.c
    q11, q12, q22, det = st.q
    return Stages(
        False,
        tuple(a[:, ::-1] for a in (py, ey, dy, px, ex, dx)),
        tuple(a[:, ::-1] for a in (q22, q12, q11, det)),
    )


def _h(st: Stages, y: FloatArray) -> FloatArray:
    """Largest feasible ``x`` for ``x_{i+1} = y`` per interval; -inf where y is infeasible.

    ``y`` has shape (N,) or (C, N) (candidates per interval).
    """
    y = np.asarray(y, dtype=np.float64)
    if st.per_axis:
        ax, bx = st.c[0], st.c[1]
        hi = np.min(ax - bx * y[..., None, :], axis=-2)
        lo = np.max(-ax - bx * y[..., None, :], axis=-2)
        ok = lo <= hi + 1e-9 * np.maximum(np.abs(hi), np.abs(lo))
        return np.where(ok, hi, -np.inf)
    px, ex, dx = st.c[0], st.c[1], st.c[2]
    yy = y[..., None, :]
    disc = ex - dx * yy * yy
    sq = np.sqrt(np.maximum(disc, 0.0))
    hi_k = px * yy + sq
    lo_k = px * yy - sq
    hi = np.min(hi_k, axis=-2)
    lo = np.max(lo_k, axis=-2)
    tol = 1e-9 * np.maximum(np.abs(hi), np.abs(lo))
    ok = np.all(disc >= -1e-12 * ex, axis=-2) & (lo <= hi + tol)
    return np.where(ok, hi, -np.inf)


def ystar(st: Stages, v: FloatArray) -> FloatArray:
    """Per interval, an ``x_{i+1} >= 0`` at which the feasible ``x_i`` is largest."""
    n = len(v) - 1
    cands: list[FloatArray] = [np.zeros(n), v[:-1], v[1:]]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if st.per_axis:
            mx, my = st.q
            amax_row = st.c[0] * np.abs(mx)  # = amax
            # LP duality: rightmost vertex from the cheapest pair of active strips.
            j, l_ = np.triu_indices(6, 1)
            a_j, b_j, a_l, b_l = mx[j], my[j], mx[l_], my[l_]
            det = a_j * b_l - a_l * b_j
            cost = (np.abs(b_j) + np.abs(b_l)) / np.abs(det)
            cost = np.where(np.isfinite(cost), cost, np.inf)
            best = np.argmin(cost, axis=0)
            cols = np.arange(n)
            sj = np.sign(b_l / det)[best, cols]
            sl = np.sign(-b_j / det)[best, cols]
            a = amax_row[0]
            yv = (a_j[best, cols] * sl - a_l[best, cols] * sj) * a / det[best, cols]
            cands.append(np.where(np.isfinite(yv), yv, 0.0))
        else:
            q11, q12, q22, det = st.q
            a = np.sqrt(st.c[1] * q11)  # = amax
            for k in range(2):  # rightmost point of each ellipse
                yk = -q12[k] * a[k] / np.sqrt(q22[k] * det[k])
                cands.append(np.where(np.isfinite(yk), yk, 0.0))
            d11, d12, d22 = q11[0] - q11[1], q12[0] - q12[1], q22[0] - q22[1]
            disc = d12 * d12 - d11 * d22
            sq = np.sqrt(np.maximum(disc, 0.0))
            qq = -(d12 + np.where(d12 >= 0, sq, -sq))
            for r in (qq / d22, d11 / qq):  # directions y = r x of the boundary crossings
                xr = a[0] / np.sqrt(q11[0] + 2.0 * q12[0] * r + q22[0] * r * r)
                yr = r * xr
                cands.append(np.where(np.isfinite(yr) & (disc >= 0), yr, 0.0))
    cand = np.maximum(np.stack(cands), 0.0)  # argmax over y >= 0 (h is concave)
    hv = _h(st, cand)
    hv = np.minimum(hv, v[:-1])
    pick = np.argmax(hv, axis=0)
    out: FloatArray = cand[pick, np.arange(n)]
    return out


def velocity_caps(data: PathData, wmax: float, per_axis: bool) -> FloatArray:
    """Largest ``x = sdot^2`` at each grid point from the velocity limit (both sides)."""
    n = len(data.s) - 1

    def cap(g: FloatArray) -> FloatArray:
        m = np.max(g * g, axis=1) if per_axis else np.einsum("ij,ij->i", g, g)
        return np.asarray(wmax * wmax / np.maximum(m, 1e-300), dtype=np.float64)

    v = np.empty(n + 1)
    v[:n] = cap(data.gR)
    v[n] = np.inf
    v[1:] = np.minimum(v[1:], cap(data.gL))
    if data.closed:
        v[0] = v[n] = min(v[0], v[n])
    gscale = value_scale(np.concatenate([data.gR, data.gL]))
    big = 1e12 * wmax * wmax / (gscale * gscale)
    return np.asarray(np.minimum(v, big), dtype=np.float64)


def _rows(st: Stages, side: int) -> list[tuple[float, ...]]:
    """Per interval, the coefficients bounding one end of it as plain floats (for the passes).

    ``side`` 0: bounds of ``x_i`` given ``x_{i+1}`` (``ax, bx`` or ``px, ex, dx``); 1: bounds of
    ``x_{i+1}`` given ``x_i`` (``ay, by`` or ``py, ey, dy``). Per axis a row is ``a0..a5,
    b0..b5``; for the norm ``p0, e0, d0, p1, e1, d1`` (the two sides' ellipses).
    """
    if st.per_axis:
        a, b = st.c[2 * side], st.c[2 * side + 1]
        return list(zip(*(a.tolist()), *(b.tolist()), strict=True))
    p, e, d = st.c[3 * side : 3 * side + 3]
    return list(
        zip(
            p[0].tolist(),
            e[0].tolist(),
            d[0].tolist(),
            p[1].tolist(),
            e[1].tolist(),
            d[1].tolist(),
            strict=True,
        )
    )


def backward(st: Stages, v: FloatArray, ys: FloatArray, k_end: float, periodic: bool) -> FloatArray:
    """Controllable sets ``[0, k_i]`` (``k_N = k_end``; periodic: fixed point)."""
    n = len(v) - 1
    caps = np.minimum(v[:-1], _h(st, ys))
    caps = np.maximum(caps, 0.0)
    vl, yl, cl = v.tolist(), ys.tolist(), caps.tolist()
    k = [0.0] * (n + 1)
    k[n] = k_end
    sqrt = math.sqrt
    if st.per_axis:
        rows = _rows(st, 0)

        def run(lo_stop: bool) -> bool:
            kn = k[n]
            for i in range(n - 1, -1, -1):
                y = kn
                if y >= yl[i]:
                    kn = cl[i]
                else:
                    a0, a1, a2, a3, a4, a5, b0, b1, b2, b3, b4, b5 = rows[i]
                    kn = min(
                        vl[i],
                        a0 - b0 * y,
                        a1 - b1 * y,
                        a2 - b2 * y,
                        a3 - b3 * y,
                        a4 - b4 * y,
                        a5 - b5 * y,
                    )
                    if kn < 0.0:
                        kn = 0.0
                if lo_stop and kn == k[i]:
                    return True
                k[i] = kn
            return False
    else:
        rows = _rows(st, 0)

        def run(lo_stop: bool) -> bool:
            kn = k[n]
            for i in range(n - 1, -1, -1):
                y = kn
                if y >= yl[i]:
                    kn = cl[i]
                else:
                    p0, e0, d0, p1, e1, d1 = rows[i]
                    r0 = e0 - d0 * y * y
                    r1 = e1 - d1 * y * y
                    kn = min(
                        vl[i],
                        p0 * y + (sqrt(r0) if r0 > 0.0 else 0.0),
                        p1 * y + (sqrt(r1) if r1 > 0.0 else 0.0),
                    )
                    if kn < 0.0:
                        kn = 0.0
                if lo_stop and kn == k[i]:
                    return True
                k[i] = kn
            return False

    run(False)
    if periodic:
        for _ in range(_MAX_LOOPS):
            if k[0] >= k[n] or abs(k[0] - k[n]) <= 1e-15 * k[n]:
                k[n] = k[0]
                break
            k[n] = k[0]
            if run(True):
                break
        k[n] = k[0]
    return np.asarray(k)


def _forward(st: Stages, k: FloatArray, x0: float, periodic: bool) -> FloatArray:
    """Greedy forward pass: largest ``x_{i+1} <= k_{i+1}`` feasible from ``x_i``."""
    n = len(k) - 1
    kl = k.tolist()
    x = [0.0] * (n + 1)
    x[0] = x0
    sqrt = math.sqrt
    if st.per_axis:
        rows = _rows(st, 1)

        def run(merge: bool) -> bool:
            xc = x[0]
            for i in range(n):
                a0, a1, a2, a3, a4, a5, b0, b1, b2, b3, b4, b5 = rows[i]
                xn = min(
                    kl[i + 1],
                    a0 - b0 * xc,
                    a1 - b1 * xc,
                    a2 - b2 * xc,
                    a3 - b3 * xc,
                    a4 - b4 * xc,
                    a5 - b5 * xc,
                )
                if xn < 0.0:
                    xn = 0.0
                if merge and xn == x[i + 1]:
                    return True
                x[i + 1] = xn
                xc = xn
            return False
    else:
        rows = _rows(st, 1)

        def run(merge: bool) -> bool:
            xc = x[0]
            for i in range(n):
                p0, e0, d0, p1, e1, d1 = rows[i]
                r0 = e0 - d0 * xc * xc
                r1 = e1 - d1 * xc * xc
                xn = min(
                    kl[i + 1],
                    p0 * xc + (sqrt(r0) if r0 > 0.0 else 0.0),
                    p1 * xc + (sqrt(r1) if r1 > 0.0 else 0.0),
                )
                if xn < 0.0:
                    xn = 0.0
                if merge and xn == x[i + 1]:
                    return True
                x[i + 1] = xn
                xc = xn
            return False

    run(False)
    if periodic:
        for _ in range(_MAX_LOOPS):
            if x[n] >= x[0] or abs(x[n] - x[0]) <= 1e-15 * x[0]:
                break
            x[0] = x[n]
            if run(True):
                break
        x[n] = x[0]
    return np.asarray(x)


def _range(st: Stages, side: int, i: int, z: float) -> tuple[float, float]:
    """Feasible interval of one end of interval ``i`` given the other end ``z`` (may be empty).

    ``side`` 0: ``x_i`` for ``x_{i+1} = z``; 1: ``x_{i+1}`` for ``x_i = z`` (as :func:`_rows`).
    """
    # In Python floats (one interval's few numbers; numpy's per-call overhead was most of a
    # braking pass): the same operations, and numpy's max/min choice (the last of equals).
    if st.per_axis:
        lo, hi = -math.inf, math.inf
        for a, b in zip(st.c[2 * side][:, i].tolist(), st.c[2 * side + 1][:, i].tolist(),
                        strict=True):
            low, high = -a - b * z, a - b * z
            lo = low if low >= lo else lo
            hi = high if high <= hi else hi
        return lo, hi
    p0, p1 = st.c[3 * side][:, i].tolist()
    e0, e1 = st.c[3 * side + 1][:, i].tolist()
    d0, d1 = st.c[3 * side + 2][:, i].tolist()
    disc0, disc1 = e0 - d0 * z * z, e1 - d1 * z * z
    if disc0 < -1e-12 * e0 or disc1 < -1e-12 * e1:
        return math.inf, -math.inf
    sq0 = math.sqrt(disc0 if disc0 > 0.0 else 0.0)
    sq1 = math.sqrt(disc1 if disc1 > 0.0 else 0.0)
    low0, low1, high0, high1 = p0 * z - sq0, p1 * z - sq1, p0 * z + sq0, p1 * z + sq1
    return (low0 if low0 > low1 else low1), (high0 if high0 < high1 else high1)


def y_range(st: Stages, i: int, x: float) -> tuple[float, float]:
    """Feasible ``x_{i+1}`` interval for ``x_i = x`` on interval ``i`` (may be empty)."""
    return _range(st, 1, i, x)


def x_range(st: Stages, i: int, y: float) -> tuple[float, float]:
    """Feasible ``x_i`` interval for ``x_{i+1} = y`` on interval ``i`` (may be empty)."""
    return _range(st, 0, i, y)


@dataclass(frozen=True)
class Solved:
    """Intermediate result of the grid solve (used by lead-in / stop too)."""

    data: PathData
    x: FloatArray
    stages: Stages
    v: FloatArray


def solve(
    path: QuaternionSpline, data: PathData, lim: Limits, corners: NDArray[np.int64]
) -> Solved:
    st = stages(data, lim.max_angular_acceleration, lim.per_axis)
    v = velocity_caps(data, lim.max_angular_velocity, lim.per_axis)
    if len(corners):
        v[corners] = 0.0
        if path.closed and 0 in corners:
            v[-1] = 0.0
    ys = ystar(st, v)
    periodic = path.closed
    if periodic:
        k = backward(st, v, ys, float(v[0]), True)
        x = _forward(st, k, float(k[0]), True)
    else:
        v[0] = v[-1] = 0.0
        k = backward(st, v, ys, 0.0, False)
        x = _forward(st, k, 0.0, False)
    return Solved(data, x, st, v)
