"""Continuous transitions between two timings: what :mod:`trajgen.timing.switch` samples.

:class:`Crossfade` blends two loops in orientation (any two paths); :class:`PathBlend` blends
two timings of one path in the path parameter (a change of timing only). Both are
:class:`~trajgen.trajectory.TrajectorySource` objects over transition time ``tau`` (s), equal
to the old loop's state at ``tau <= 0`` and to the new loop's at ``tau >= T``; the module notes
of :mod:`trajgen.timing.switch` give the formulas.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from trajgen import quaternion as quat
from trajgen.timing.grid import FloatArray
from trajgen.timing.profiles import combine
from trajgen.timing.timing import Timing

__all__ = ["BUMP_AREA", "STENCIL", "Crossfade", "PathBlend", "s_derivatives"]

#: Stencil step (s) of the numerical derivatives of a crossfade.
STENCIL = 5e-4


def _smoothstep(u: FloatArray) -> FloatArray:
    x = np.clip(u, 0.0, 1.0)
    out: FloatArray = x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
    return out


class _Shifted:
    """A timing evaluated at ``t0 + tau`` (held at rest at its ends when it is not periodic)."""

    def __init__(self, timing: Timing, t0: float | FloatArray) -> None:
        self.timing = timing
        self.t0 = t0

    def _times(self, tau: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        t = self.t0 + tau
        if self.timing.periodic:
            return t, np.ones(len(t), dtype=bool)
        clipped = np.clip(t, 0.0, self.timing.duration)
        return clipped, clipped == t

    def quat_xyzw(self, tau: FloatArray) -> FloatArray:
        t, _ = self._times(tau)
        s = self.timing.derivatives(t)[0]
        path = self.timing.path
        if not path.closed:
            lo, hi = path.domain
            s = np.clip(s, lo, hi)
        q: FloatArray = path.quat_xyzw(s)
        return q

    def evaluate(self, tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        t, inside = self._times(tau)
        q, w, a, j = self.timing.evaluate(t)
        held = np.logical_not(inside)[:, None]
        return q, np.where(held, 0.0, w), np.where(held, 0.0, a), np.where(held, 0.0, j)


#: ``integral of 64 u^3 (1 - u)^3 over [0, 1]``: the time a slow-down bump of depth 1 loses,
#: per second of transition.
BUMP_AREA = 64.0 / 140.0


def _warp(
    tau: FloatArray, duration: float | FloatArray, slow: float | FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Loop time ``u(tau)`` and its derivatives for a slow-down of depth `slow`.

    ``rho = du / dtau = 1 - slow * b(tau / T)`` with the bump ``b(x) = 64 x^3 (1 - x)^3``
    (``b``, ``b'``, ``b''`` vanish at both ends, so the loops' states are unchanged there).
    Returns ``u, rho, rho', rho''``. `duration` and `slow` are scalars or one per `tau`.
    """
    if np.ndim(slow) == 0 and slow == 0.0:
        one = np.ones_like(tau)
        return tau, one, np.zeros_like(tau), np.zeros_like(tau)
    T = duration
    x = np.clip(tau / T, 0.0, 1.0)
    b = 64.0 * x**3 * (1.0 - x) ** 3
    db = 64.0 * (3.0 * x**2 * (1.0 - x) ** 3 - 3.0 * x**3 * (1.0 - x) ** 2)
    d2b = 64.0 * (6.0 * x * (1.0 - x) ** 3 - 18.0 * x**2 * (1.0 - x) ** 2
                  + 6.0 * x**3 * (1.0 - x))
    area = 64.0 * (x**4 / 4.0 - 3.0 * x**5 / 5.0 + x**6 / 2.0 - x**7 / 7.0)
    u = tau - slow * T * area
    return u, 1.0 - slow * b, -slow * db / T, -slow * d2b / (T * T)


class Crossfade:
    """``q(tau)`` moving from one timing to another over ``[0, duration]`` (see module notes).

    A :class:`~trajgen.trajectory.TrajectorySource`: ``evaluate(tau)`` gives orientations
    (M, 4) and world-frame angular velocity, acceleration and jerk (M, 3) in rad/s, rad/s^2,
    rad/s^3. ``q = D q_old`` with ``D = exp(sigma log(q_new q_old^-1))``: the old loop's own
    derivatives are exact, those of ``D`` come from a 5-point stencil of step :data:`STENCIL`
    (so at ``tau <= 0``, where ``D = 1``, the values are the old loop's).

    With ``slow > 0`` both loops are played slower during the blend, at ``rho = 1 - slow *
    b(tau / T)`` times their own speed (a smooth dip, back to 1 with zero derivatives at the
    end): that frees acceleration for the blend when the loops run at their limits. The new
    loop then arrives ``slow * T * 64 / 140`` seconds behind; `t_new` is its time at the start.
    """

    def __init__(self, old: Timing, t_old: float, new: Timing, t_new: float, duration: float,
                 slow: float = 0.0) -> None:
        self.old = _Shifted(old, t_old)
        self.new = _Shifted(new, t_new)
        self.duration = float(duration)
        self.slow = float(slow)

    @property
    def lag(self) -> float:
        """Loop time lost to the slow-down over the transition (s)."""
        return self.slow * self.duration * BUMP_AREA

    def _blend(self, u: FloatArray, tt: FloatArray, qa: FloatArray) -> FloatArray:
        """``D`` at transition times `tt` (loop time `u`) given the old orientations `qa`."""
        qb = self.new.quat_xyzw(u)
        flip = np.sum(qa * qb, axis=1) < 0.0
        qb = np.where(flip[:, None], -qb, qb)
        half = quat.log(quat.mul(qb, quat.conj(qa)))  # half rotation vector old -> new
        sigma = _smoothstep(tt / self.duration)
        return quat.exp(sigma[:, None] * half)

    def orientations(self, tau: ArrayLike) -> FloatArray:
        """Orientations (M, 4) at transition times `tau` (s)."""
        tt = np.atleast_1d(np.asarray(tau, dtype=np.float64))
        u = _warp(tt, self.duration, self.slow)[0]
        qa = self.old.quat_xyzw(u)
        return quat.mul(self._blend(u, tt, qa), qa)

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return _fade(self.old, self.new, self.duration, self.slow, tt)

    @staticmethod
    def evaluate_many(
        old: Timing,
        t_old: float,
        new: Timing,
        fades: list[tuple[float, float, float]],
        taus: list[FloatArray],
    ) -> list[tuple[FloatArray, FloatArray, FloatArray, FloatArray]]:
        """``Crossfade(old, t_old, new, t_new, duration, slow).evaluate(tau)`` for every
        ``(t_new, duration, slow)`` in `fades` and its `taus`, in one vectorised evaluation
        (the same values; a search looks at many candidates for the cost of one call)."""
        sizes = [len(x) for x in taus]
        tt = np.concatenate(taus)
        per = [np.repeat(np.array([f[i] for f in fades], dtype=np.float64), sizes)
               for i in range(3)]
        values = _fade(_Shifted(old, t_old), _Shifted(new, per[0]), per[1], per[2], tt)
        cuts = np.cumsum(sizes)[:-1]
        parts = [np.split(v, cuts) for v in values]
        return [(q, w, a, j) for q, w, a, j in zip(*parts, strict=True)]


Param = float | FloatArray


def _fade(old: _Shifted, new: _Shifted, duration: Param, slow: Param,
          tt: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """A crossfade's values at transition times `tt`; `duration`, `slow` and the new loop's
    start (``new.t0``) are scalars or one value per time."""
    m = len(tt)
    h = STENCIL
    offsets = np.array([-2.0, -1.0, 0.0, 1.0, 2.0]) * h
    ts = (tt[:, None] + offsets[None, :]).reshape(-1)

    def five(x: Param) -> Param:  # a per-time parameter at the stencil's 5 points
        return np.repeat(x, 5) if np.ndim(x) else x

    us = _warp(ts, five(duration), five(slow))[0]
    shifted = _Shifted(new.timing, five(new.t0))
    qa5 = old.quat_xyzw(us)
    qb = shifted.quat_xyzw(us)
    flip = np.sum(qa5 * qb, axis=1) < 0.0
    qb = np.where(flip[:, None], -qb, qb)
    half = quat.log(quat.mul(qb, quat.conj(qa5)))  # half rotation vector old -> new
    sigma = _smoothstep(ts / five(duration))
    d = quat.exp(sigma[:, None] * half).reshape(m, 5, 4)
    d0 = d[:, 2, :]
    r = 2.0 * quat.log(quat.mul(d, quat.conj(d0)[:, None, :]))  # (M, 5, 3), r[:, 2] = 0
    rm2, rm1, rp1, rp2 = r[:, 0], r[:, 1], r[:, 3], r[:, 4]
    w_d = (rm2 - 8.0 * rm1 + 8.0 * rp1 - rp2) / (12.0 * h)
    a_d = (-rm2 + 16.0 * rm1 + 16.0 * rp1 - rp2) / (12.0 * h * h)
    j_d = (-rm2 + 2.0 * rm1 - 2.0 * rp1 + rp2) / (2.0 * h**3) + 0.5 * np.cross(w_d, a_d)
    u, rho, drho, d2rho = (x[:, None] for x in _warp(tt, duration, slow))
    qa, wa, aa, ja = old.evaluate(u[:, 0])
    # the old loop played at rate rho: chain rule in time
    ja = rho**3 * ja + 3.0 * rho * drho * aa + d2rho * wa
    aa = rho**2 * aa + drho * wa
    wa = rho * wa
    v = quat.rotate(d0, wa)  # the old loop's velocity, carried by D
    ra = quat.rotate(d0, aa)
    w = w_d + v
    a = a_d + np.cross(w_d, v) + ra
    j = (j_d + np.cross(a_d, v) + np.cross(w_d, np.cross(w_d, v)) + 2.0 * np.cross(w_d, ra)
         + quat.rotate(d0, ja))
    return quat.mul(d0, qa), w, a, j


def s_derivatives(timing: Timing, t: FloatArray) -> tuple[FloatArray, ...]:
    """``s, sdot, sddot, sdddot`` of `timing` at `t` (at rest beyond the ends of an open one)."""
    if timing.periodic:
        return timing.derivatives(t)
    clipped = np.clip(t, 0.0, timing.duration)
    s, sd, sdd, sddd = timing.derivatives(clipped)
    inside = clipped == t
    return s, np.where(inside, sd, 0.0), np.where(inside, sdd, 0.0), np.where(inside, sddd, 0.0)


class PathBlend:
    """Two timings of one path, blended in the path parameter over ``[0, duration]``.

    ``s(tau) = (1 - sigma) s_old(t_old + tau) + sigma (s_new(t_new + tau) + shift)`` with the
    quintic smoothstep ``sigma(tau / T)``, and ``q = path(s)``: the orientation never leaves
    the path, so a change of timing alone (period, limits) is joined without a detour. At
    ``tau <= 0`` it is the old loop's state, at ``tau >= T`` the new one's; the derivatives of
    ``s`` are exact (product rule), the angular ones follow by the chain rule
    (:func:`~trajgen.timing.profiles.combine`). `shift` (whole path periods) puts the new
    loop's path parameter on the old one's lap.

    A :class:`~trajgen.trajectory.TrajectorySource`: ``evaluate(tau)`` gives orientations
    (M, 4) and world-frame angular velocity, acceleration and jerk (M, 3).
    """

    def __init__(self, old: Timing, t_old: float, new: Timing, t_new: float, duration: float,
                 shift: float = 0.0) -> None:
        self.old, self.new = old, new
        self.t_old, self.t_new = float(t_old), float(t_new)
        self.duration = float(duration)
        self.shift = float(shift)

    def path_parameter(self, tau: FloatArray) -> tuple[FloatArray, ...]:
        """``s, sdot, sddot, sdddot`` of the blend at transition times `tau` (s)."""
        T = self.duration
        so = s_derivatives(self.old, self.t_old + tau)
        sn = s_derivatives(self.new, self.t_new + tau)
        x = np.clip(tau / T, 0.0, 1.0)
        inside = (tau > 0.0) & (tau < T)
        g0 = x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
        g1 = np.where(inside, 30.0 * x * x * (1.0 - x) ** 2 / T, 0.0)
        g2 = np.where(inside, (60.0 * x - 180.0 * x * x + 120.0 * x**3) / T**2, 0.0)
        g3 = np.where(inside, (60.0 - 360.0 * x + 360.0 * x * x) / T**3, 0.0)
        d0 = sn[0] + self.shift - so[0]
        d1, d2, d3 = sn[1] - so[1], sn[2] - so[2], sn[3] - so[3]
        s = so[0] + g0 * d0
        sd = so[1] + g0 * d1 + g1 * d0
        sdd = so[2] + g0 * d2 + 2.0 * g1 * d1 + g2 * d0
        sddd = so[3] + g0 * d3 + 3.0 * g1 * d2 + 3.0 * g2 * d1 + g3 * d0
        return s, sd, sdd, sddd

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        tau = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return combine(self.old.path, *self.path_parameter(tau))

    def orientations(self, tau: ArrayLike) -> FloatArray:
        """Orientations (M, 4) at transition times `tau` (s)."""
        return self.evaluate(tau)[0]
