"""A path re-parametrised by (very nearly) its rotation angle, for jerk-limited timing.

:func:`~trajgen.timing.retime` with a jerk limit box-filters the time-optimal
``sddot(t)`` and time-scales the result. Filtering in the path parameter ``s``
is only as good as ``s`` is uniform: where the angular speed per unit ``s``
varies, the filtered profile is not the optimal S-curve even on a path that
turns about one fixed axis (1-48% longer than ruckig's exact rest-to-rest
optimum, measured in ``bench/bench_jerk.py``). Timing the same path in its
rotation angle ``sigma`` (``|omega| = sigma_dot``) makes the filter act on the
tangential acceleration itself: on a single-axis path the filtered trapezoid is
then exactly the time-optimal seven-phase S-curve.

:class:`ArcLengthPath` is that re-parametrisation. ``s(sigma)`` is a quintic
Hermite spline (C3) through nodes where ``sigma`` is integrated by
Gauss-Legendre quadrature, matching ``ds/dsigma = 1/|g|`` and its first two derivatives (degree 7),
so the angular speed per unit ``sigma`` is 1 to about 1e-9, the composite path
is C2 wherever the base path is, and every derivative is exact for the curve
actually evaluated (chain rule with the spline's own derivatives).

Pure math, no I/O.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import PPoly

from trajgen.spline_base import Frame, QuaternionSpline, Side

__all__ = ["ArcLengthPath", "arc_length_path", "fixed_axis"]

FloatArray = NDArray[np.float64]

#: Sub-spans per base segment (quadrature and Hermite nodes).
SUBSPANS = 16
#: Gauss-Legendre nodes per sub-span.
_GAUSS = 6
#: Paths whose angular speed per unit s drops below this fraction of its peak
#: (near-stops) are not re-parametrised.
MIN_SPEED_RATIO = 1e-3


class ArcLengthPath(QuaternionSpline):
    """``q(sigma) = base(s(sigma))`` with ``|omega| = 1`` per unit ``sigma`` (immutable).

    Build with :func:`arc_length_path`. :attr:`knots` are the base knots'
    rotation angles from the start, :attr:`keys` the base keys, :attr:`base`
    the original path; ``s_of(sigma)`` maps back.
    """

    __slots__ = ("_base", "_map", "_period_s")

    _base: QuaternionSpline
    _map: PPoly
    _period_s: float

    @property
    def base(self) -> QuaternionSpline:
        """The path this one re-parametrises."""
        return self._base

    def s_of(self, sigma: NDArray[np.float64]) -> FloatArray:
        """Base path parameter at rotation angles ``sigma`` (unwrapped for loops)."""
        s, _ = self._map_derivs(np.asarray(sigma, dtype=np.float64).reshape(-1), 0, "right")
        return s

    def map_derivatives(self, sigma: NDArray[np.float64]) -> tuple[FloatArray, list[FloatArray]]:
        """``s(sigma)`` and its first three derivatives (of the map actually used)."""
        return self._map_derivs(np.asarray(sigma, dtype=np.float64).reshape(-1), 3, "right")

    def _map_derivs(
        self, sigma: FloatArray, order: int, side: Side
    ) -> tuple[FloatArray, list[FloatArray]]:
        """The map and its derivatives; ``side="left"`` takes the left-hand pieces at nodes.

        (The map's derivatives jump at the base knots, where it matches the base
        path's one-sided derivatives.)
        """
        if not np.all(np.isfinite(sigma)):
            bad = sigma[~np.isfinite(sigma)][0]
            raise ValueError(f"s = {bad} is not finite")
        lo, hi = float(self._knots[0]), float(self._knots[-1])
        turns = np.zeros_like(sigma)
        if self._closed:
            turns = np.floor((sigma - lo) / (hi - lo))
            sigma = sigma - turns * (hi - lo)
            if side == "left":  # the seam from the end of the previous turn
                seam = sigma <= lo
                turns = np.where(seam, turns - 1.0, turns)
                sigma = np.where(seam, hi, sigma)
        else:
            out = (sigma < lo - 1e-12 * (hi - lo)) | (sigma > hi + 1e-12 * (hi - lo))
            if np.any(out):
                raise ValueError(
                    f"s = {sigma[out][0]} is outside the domain [{lo}, {hi}] of an open curve"
                )
            sigma = np.clip(sigma, lo, hi)
        # at a knot, the base knot itself (the map's rounding could land past it, on the
        # other side of a jump of the base's derivatives)
        pos = np.clip(np.searchsorted(self._knots, sigma), 0, len(self._knots) - 1)
        hit = self._knots[pos] == sigma
        if side == "left":  # PPoly takes the right-hand piece at a node: step one ulp back
            sigma = np.where(sigma > lo, np.nextafter(sigma, -np.inf), sigma)
        s = np.asarray(self._map(sigma), dtype=np.float64)
        b0, b1 = self._base.domain
        s = np.where(hit, np.asarray(self._base.knots)[pos], np.clip(s, b0, b1))
        s = s + turns * self._period_s
        derivs = [np.asarray(self._map(sigma, nu=k), dtype=np.float64) for k in range(1, order + 1)]
        return s, derivs

    def _evaluate(
        self, s: object, max_order: int, frame: Frame, side: Side
    ) -> tuple[FloatArray, list[FloatArray]]:
        sigma = np.asarray(s, dtype=np.float64).reshape(-1)
        u, m = self._map_derivs(sigma, max_order, side)
        q, d = self._base._evaluate(u, max_order, frame, side)
        if max_order == 0:
            return q, []
        s1 = m[0][:, None]
        out = [d[0] * s1]
        if max_order >= 2:
            s2 = m[1][:, None]
            out.append(d[1] * s1**2 + d[0] * s2)
            if max_order >= 3:
                s3 = m[2][:, None]
                out.append(d[2] * s1**3 + 3.0 * d[1] * (s1 * s2) + d[0] * s3)
        return q, out

    def __repr__(self) -> str:
        return f"ArcLengthPath({self._base!r}, angle={self.period:.6g} rad)"


def _hermite7() -> FloatArray:
    """Inverse of the map from monomial coefficients to the first 4 derivatives at 0 and 1."""
    m = np.zeros((8, 8))
    for k in range(4):
        for n in range(k, 8):
            fall = float(np.prod(np.arange(n - k + 1, n + 1)))
            if n == k:
                m[k, n] = fall
            m[4 + k, n] = fall
    out: FloatArray = np.asarray(np.linalg.inv(m), dtype=np.float64)
    return out


_HERMITE7 = _hermite7()


def _map_derivatives(path: QuaternionSpline, s: FloatArray, side: Side) -> list[FloatArray]:
    """ds/dsigma and its next two derivatives at ``s`` (one-sided), where ``|g| > 0``."""
    _, w, a, jk = path.evaluate(s, 3, side=side)
    g = np.linalg.norm(w, axis=1)
    g = np.where(g > 0.0, g, np.inf)
    g1 = np.einsum("ij,ij->i", w, a) / g  # d|g|/ds
    g2 = (np.einsum("ij,ij->i", a, a) + np.einsum("ij,ij->i", w, jk) - g1 * g1) / g
    return [1.0 / g, -g1 / g**3, (3.0 * g1 * g1 - g * g2) / g**5]


def arc_length_path(path: QuaternionSpline) -> ArcLengthPath | None:
    """``path`` re-parametrised by its rotation angle, or None where that is ill-posed.

    Parameters
    ----------
    path : QuaternionSpline

    Returns
    -------
    ArcLengthPath or None
        None when the angular speed per unit ``s`` comes within
        :data:`MIN_SPEED_RATIO` of zero somewhere (the path all but stops, so
        ``ds/dsigma`` would blow up), or the path does not rotate.
    """
    if isinstance(path, ArcLengthPath):
        return path
    k = path.knots
    frac = np.linspace(0.0, 1.0, SUBSPANS + 1)[:-1]
    edges = np.append((k[:-1, None] + frac[None, :] * np.diff(k)[:, None]).ravel(), k[-1])
    h = np.diff(edges)
    nodes, weights = np.polynomial.legendre.leggauss(_GAUSS)
    mid = 0.5 * (edges[:-1] + edges[1:])
    pts = (mid[:, None] + 0.5 * h[:, None] * nodes[None, :]).ravel()
    g_pts = np.linalg.norm(path(pts, 1), axis=1)
    right = _map_derivatives(path, edges, "right")
    left = _map_derivatives(path, edges, "left")
    g = 1.0 / right[0]
    peak = float(max(np.max(g_pts), np.max(g)))
    if peak <= 0.0 or min(float(np.min(g_pts)), float(np.min(g))) < MIN_SPEED_RATIO * peak:
        return None
    sigma = np.concatenate([[0.0], np.cumsum(0.5 * h * (g_pts.reshape(-1, _GAUSS) @ weights))])
    # Two-point Hermite of degree 7 on every sub-span: s and its first three
    # derivatives match the one-sided values at both ends (the base spline's jerk
    # may jump at a knot, so the end of a span takes the left-hand values).
    hs = np.diff(sigma)
    ya = np.stack([edges[:-1], *(right[k][:-1] * hs ** (k + 1) for k in range(3))])
    yb = np.stack([edges[1:], *(left[k][1:] * hs ** (k + 1) for k in range(3))])
    mono = _HERMITE7 @ np.concatenate([ya, yb])  # (8, n): coefficients of tau^0..tau^7
    # the product leaves each span's end ~1e-14 off the next span's start (its round-off
    # against s ~ 1): a step in s(sigma) that third differences of 5 kHz samples read as a
    # jerk spike of ~1e-3 of the limit; the top coefficient takes the residual (it moves the
    # end's derivatives by ~1e-14 relative), so the map is continuous to round-off
    mono[7] += yb[0] - mono.sum(axis=0)
    powers = hs[None, :] ** np.arange(8)[:, None]
    mapping = PPoly((mono / powers)[::-1], sigma)
    out = ArcLengthPath.__new__(ArcLengthPath)
    knots_sigma = sigma[::SUBSPANS].copy()
    knots_sigma.setflags(write=False)
    dt = np.diff(knots_sigma)
    dt.setflags(write=False)
    t0 = knots_sigma[:-1].copy()
    t0.setflags(write=False)
    object.__setattr__(out, "_base", path)
    object.__setattr__(out, "_map", mapping)
    object.__setattr__(out, "_period_s", float(path.period))
    object.__setattr__(out, "_knots", knots_sigma)
    object.__setattr__(out, "_dt", dt)
    object.__setattr__(out, "_T0", t0)
    object.__setattr__(out, "_closed", path.closed)
    object.__setattr__(out, "_uniform", False)
    object.__setattr__(out, "_keys", path.keys)
    return out


def fixed_axis(path: QuaternionSpline, tolerance: float = 1e-9) -> FloatArray | None:
    """The world axis ``u`` the path rotates about, or None if it has no single axis.

    The path qualifies when, on a dense sample, every angular velocity,
    acceleration and jerk (per unit of ``s``) is parallel to one unit vector
    within ``tolerance`` (relative).
    ``u`` is signed so that the net rotation along it is positive.
    """
    s = _dense(path)
    # a few of the dense points first: most paths turn about more than one axis, which
    # these show (the test below on a subset of the points it is made on)
    few = s[:: max(1, len(s) // 16)]
    _, w0 = path.evaluate(few, 1)
    n0 = np.linalg.norm(w0, axis=1)
    if float(np.max(n0)) > 0.0:
        u0 = w0[int(np.argmax(n0))] / float(np.max(n0))
        # 1e-6: far above what a path passing the test below shows here (~1e-9, unless its
        # speed on these points is below 1e-3 of its peak: not re-parametrised anyway)
        if float(np.max(np.linalg.norm(np.cross(w0, u0), axis=1))) > 1e-6 * float(np.max(n0)):
            return None
    _, w, a, jk = path.evaluate(s, 3)
    scale = float(np.max(np.linalg.norm(w, axis=1)))
    if scale == 0.0:
        return None
    u = w[int(np.argmax(np.linalg.norm(w, axis=1)))]
    u = u / np.linalg.norm(u)
    span = float(np.min(np.diff(path.knots)))
    for order, vec in enumerate((w, a, jk)):
        # relative to the quantity, or to the speed's scale where it all but vanishes
        mag = max(float(np.max(np.linalg.norm(vec, axis=1))), scale / span**order)
        if float(np.max(np.linalg.norm(np.cross(vec, u), axis=1))) > tolerance * mag:
            return None
    out: FloatArray = -u if float(np.sum(w @ u)) < 0.0 else u
    return out


def _dense(path: QuaternionSpline) -> FloatArray:
    k = path.knots
    frac = np.linspace(0.0, 1.0, 9)
    return np.unique((k[:-1, None] + frac[None] * np.diff(k)[:, None]).ravel())
