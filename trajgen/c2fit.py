"""Control orientations of a C2 cumulative B-spline through given keys.

The curve of :class:`trajgen.splines.CumulativeBSpline` is, on segment ``k``,
``q(u) = c_{k-1} exp(v_{k-1} Bt_1(u)) exp(v_k Bt_2(u)) exp(v_{k+1} Bt_3(u))``
with controls ``c`` and *control increments* ``v_k`` (half-angle rotation
vectors, ``c_k exp(v_k) = +-c_{k+1}``). Nothing in that form needs the
increments to be short arcs: any branch gives a C2 curve, and an interpolant
through keys that are far apart needs controls that overshoot, so its
increments can exceed a half turn (even a full one). This module finds ``c``
and ``v`` with ``q(t_k) = key_k`` at every knot:

1. an initial guess from the linear problem (the cumulative form is exactly a
   Euclidean cubic B-spline of the rotation angle on a single-axis path): a
   tridiagonal (cyclic for loops) system for the increments, from the key
   increments;
2. Newton on the knot residuals ``r_k = 2 log(q(t_k)^-1 key_k)`` *and* the
   consistency ``g_k = 2 log((c_k exp(v_k))^-1 c_{k+1})``, with controls and
   increments both unknown (the increments are free vectors; eliminating them
   through the controls would be singular at a full-turn increment). Equation
   pair ``k`` involves unknowns ``k - 1, k, k + 1`` only: interleaved, the
   Jacobian is banded (block tridiagonal, cyclic for loops). Its 3x3 blocks
   are closed form (:mod:`trajgen.c2system`); the whole chain's is factored
   by LAPACK's banded LU (a loop's corners through a 6x6 Schur complement),
   so time and memory are O(N); the factor is reused while it keeps
   converging fast;
3. Newton straight from the linear guess when it is close (smooth keys),
   else globalised as a Newton homotopy ``r(x) = (1 - lam) r(x0)``, lam from
   0 to 1 with an adaptive step, first from the keys themselves (short-arc
   increments), then from the linear guess: on random keys the linear guess
   is far off (residuals near 3 rad) and its path meets folds more often. A
   start whose step in lam falls below 1e-2 is given up at first and only
   retried patiently (to 1e-4) when both starts failed.

Pure math, no I/O.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from trajgen import quaternion as quat
from trajgen.c2system import BandedFactor, BlockSystem

__all__ = ["NotConverged", "fit_controls", "unwrap_increments"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Newton iterations per homotopy step before the step in lambda is shortened.
_ATTEMPT = 12
#: Smallest step in lambda of a first try from a start (a fold is likely below it).
_GIVE_UP = 1e-2
#: Newton iterations after which a residual not yet halved ends the attempt.
_PATIENCE = 3
#: Residual (rad) of the linear guess beyond which Newton straight from it is not tried.
_FAR = 1.0


class NotConverged(ValueError):
    """The iteration failed; ``increment`` is the largest increment angle (rad) it needed."""

    def __init__(self, residual: float, increment: float, where: int) -> None:
        super().__init__(residual, increment, where)
        self.residual = residual
        self.increment = increment
        self.where = where


def unwrap_increments(d: FloatArray, ref: FloatArray) -> FloatArray:
    """Half-angle vectors ``v`` with ``exp(v) = +-d``, each the branch nearest ``ref``.

    Parameters
    ----------
    d : ndarray, shape (M, 4)
        Unit quaternions ``(x, y, z, w)``.
    ref : ndarray, shape (M, 3)
        Reference half-angle vectors (the previous increments).

    Returns
    -------
    ndarray, shape (M, 3)
        ``(theta + m pi) n`` for the short-arc ``theta n = log(d)`` and the
        integer ``m`` that brings it nearest to ``ref`` along ``n``.
    """
    a = quat.log(d)
    theta = np.linalg.norm(a, axis=1)
    rn = np.linalg.norm(ref, axis=1)
    tiny = theta < 1e-12
    axis = np.where(
        tiny[:, None],
        np.divide(ref, rn[:, None], out=np.zeros_like(ref), where=rn[:, None] > 0),
        np.divide(a, theta[:, None], out=np.zeros_like(a), where=~tiny[:, None]),
    )
    p = np.einsum("ij,ij->i", ref, axis)
    m = np.round((p - theta) / np.pi)
    out: FloatArray = (theta + m * np.pi)[:, None] * axis
    return out


def _initial(system: BlockSystem, beta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Controls (N, 4) and increments (N, 3) of the linear (single-axis exact) problem."""
    target, n, m, closed = system.target, system.n, system.m, system.closed
    nxt = np.roll(target, -1, axis=0) if closed else target[1:]
    e = quat.log(quat.mul(quat.conj(target[:m]), nxt))  # key increments (m, 3)
    # e_k = (1 - b1_k) v_{k-1} + (b1_{k+1} - b2_k) v_k + b2_{k+1} v_{k+1}; open curves
    # mirror the end increments (v_{-1} = v_0, v_{n-1} = v_{n-2}).
    k = np.arange(m)
    k1 = (k + 1) % n
    b1, b2 = beta[:, 0], beta[:, 1]
    cols = [k - 1, k, k + 1]
    vals = [1.0 - b1[k], b1[k1] - b2[k], b2[k1]]
    cols = [c % m for c in cols] if closed else [np.clip(c, 0, m - 1) for c in cols]
    mat = sp.csc_matrix(
        (np.concatenate(vals), (np.tile(k, 3), np.concatenate(cols))), shape=(m, m)
    )
    v = np.asarray(spla.spsolve(mat, e), dtype=np.float64).reshape(m, 3)
    # c_k = key_k exp(-delta_k), delta_k = (b1_k - 1) v_{k-1} + b2_k v_k
    kk = np.arange(n)
    vp = v[(kk - 1) % m] if closed else v[np.clip(kk - 1, 0, m - 1)]
    vc = v[kk % m] if closed else v[np.clip(kk, 0, m - 1)]
    delta = (b1[kk] - 1.0)[:, None] * vp + b2[kk][:, None] * vc
    if not closed:
        delta[[0, -1]] = 0.0
    c = quat.mul(target, quat.exp(-delta))
    return c, _increments(system, c, v)


def _increments(system: BlockSystem, c: FloatArray, ref: FloatArray) -> FloatArray:
    """Increments (N, 3) consistent with the controls ``c``, nearest ``ref`` (M, 3)."""
    m = system.m
    out = np.zeros((system.n, 3))
    out[:m] = unwrap_increments(quat.mul(quat.conj(c[:m]), c[system.next[:m]]), ref)
    return out


def _norms(eqs: FloatArray) -> FloatArray:
    """Largest residual angle of each block's two equations, (K, 6) -> (K,)."""
    out: FloatArray = np.maximum(
        np.linalg.norm(eqs[:, :3], axis=1), np.linalg.norm(eqs[:, 3:], axis=1)
    )
    return out


def fit_controls(
    target: FloatArray,
    beta: FloatArray,
    closed: bool,
    tolerance: float,
    max_iterations: int,
) -> tuple[FloatArray, FloatArray]:
    """Controls and free increments of the C2 B-spline through ``target``.

    Parameters
    ----------
    target : ndarray, shape (N, 4)
        Keys, unit quaternions ``(x, y, z, w)``; neighbours less than 180 degrees apart.
    beta : ndarray, shape (N, 2)
        ``Bt_1`` and ``Bt_2`` of the segment starting at knot k, at that knot
        (for an open curve the last row belongs to the mirrored segment after it).
    closed : bool
        Closed loop (N increments, cyclic) or open curve (N - 1 increments, end
        controls equal to the end keys).
    tolerance : float
        Largest residual angle accepted (rad), for the knots and the consistency.
    max_iterations : int
        Newton iterations before giving up.

    Returns
    -------
    controls : ndarray, shape (N, 4)
    increments : ndarray, shape (N, 3) closed or (N - 1, 3) open
        Half-angle vectors, ``exp(increments[k]) = +-controls[k]^-1 controls[k+1]``.

    Raises
    ------
    NotConverged
        The residual did not reach ``tolerance`` within ``max_iterations``.
    """
    system = BlockSystem(target, beta, closed)
    m = system.m
    c, v = _initial(system, beta)
    if len(system.rows) == 0:
        return c, v[:m]
    budget = int(max_iterations)
    # The homotopy can meet a fold (a singular Jacobian on its path); then it
    # starts again from the keys themselves with short-arc increments.
    nxt = np.roll(target, -1, axis=0) if closed else target[1:]
    plain_v = np.zeros((system.n, 3))
    plain_v[:m] = quat.log(quat.mul(quat.conj(target[:m]), nxt))
    plain = (target.copy(), plain_v)
    everything = np.arange(system.n)
    failure = NotConverged(float("inf"), 0.0, 0)
    # Newton straight from the linear guess (smooth keys), else homotopies. A
    # fold shows as lambda's step shrinking: give up on a start early at first
    # (the other often has none), patiently only if both meet one. On random
    # keys the plain start meets fewer folds.
    tries = [((c, v), 1.0), (plain, _GIVE_UP), ((c, v), _GIVE_UP), (plain, 1e-4), ((c, v), 1e-4)]
    if float(np.max(_norms(system.equations(c, v)))) > _FAR:
        tries = tries[1:]  # the linear guess is far off: Newton from it would not converge
    for start, least in tries:
        first = 0.25 if start is plain else 1.0  # far from the keys' curve: short steps
        if budget <= 0:
            break
        try:
            cs, vs = _homotopy(
                system, everything, start[0], start[1], tolerance, budget, least, first
            )
            return cs, vs[:m]
        except NotConverged as exc:
            budget = exc.where  # iterations left
            failure = exc if exc.residual < failure.residual else failure
    ang = np.linalg.norm(v[:m], axis=1)
    j = int(np.argmax(ang))
    raise NotConverged(failure.residual, 2.0 * float(ang[j]), j)


def _homotopy(
    system: BlockSystem,
    blocks: IntArray,
    c: FloatArray,
    v: FloatArray,
    tolerance: float,
    budget: int,
    least: float = 1e-4,
    first: float = 1.0,
) -> tuple[FloatArray, FloatArray]:
    """Newton homotopy on ``blocks`` from ``(c, v)``: ``r(x) = (1 - lam) r(x0)``, lam 0 to 1.

    The unknowns of other blocks are held fixed. The step in lam starts at
    ``first``, is quartered when Newton stalls and doubled when it succeeds;
    the homotopy gives up when it falls below ``least`` (``least >= 1``: one
    try of the full step, plain Newton). Raises :class:`NotConverged` with
    ``where`` = iterations left.
    """
    r0 = system.equations(c, v, blocks)
    lam, dlam = 0.0, first
    worst = float(np.max(_norms(r0)))
    while budget > 0:
        nxt = min(1.0, lam + dlam)
        final = nxt >= 1.0
        # the last step goes below the tolerance so the built curve meets it too
        tol = 0.25 * tolerance if final else max(1e-6, tolerance)
        out = _newton(system, blocks, c, v, (1.0 - nxt) * r0, tol, min(budget, _ATTEMPT))
        budget -= out[3]
        if out[2] <= tol:
            c, v = out[0], out[1]
            if final:
                return c, v
            lam, dlam = nxt, 2.0 * dlam
        else:
            worst = out[2]
            dlam *= 0.25
            if dlam < least or least >= 1.0:
                break
    raise NotConverged(worst, 0.0, budget)


def _newton(
    system: BlockSystem,
    blocks: IntArray,
    c: FloatArray,
    v: FloatArray,
    shift: FloatArray,
    tolerance: float,
    iterations: int,
) -> tuple[FloatArray, FloatArray, float, int]:
    """Newton on the equations of ``blocks`` minus ``shift`` (K, 6), with backtracking.

    Returns the controls, increments, largest remaining residual (rad) and the
    iterations used.
    """

    def shifted(c: FloatArray, v: FloatArray) -> FloatArray:
        out: FloatArray = system.equations(c, v, blocks) - shift
        return out

    def size(eqs: FloatArray) -> tuple[float, float]:
        return float(np.max(_norms(eqs))), float(np.sum(eqs * eqs))

    eqs = shifted(c, v)
    worst, sumsq = size(eqs)
    ones = np.ones(len(blocks))
    lu: spla.SuperLU | BandedFactor | None = None  # reused while it converges fast (chord)
    first = worst
    for used in range(iterations):
        if worst <= tolerance:
            return c, v, worst, used
        if used >= _PATIENCE and worst > 0.5 * first:
            return c, v, worst, used  # not converging: shorter steps in lambda will do better
        fresh = lu is None
        if lu is None:
            try:
                lu = _factor(system, blocks, c, v, eqs + shift)
            except RuntimeError:  # exactly singular
                return c, v, worst, used + 1
        delta = np.asarray(lu.solve(-eqs.reshape(-1)), dtype=np.float64).reshape(-1, 6)
        if not np.all(np.isfinite(delta)):
            return c, v, worst, used + 1
        scale = 1.0
        for _halving in range(12):  # backtracking: accept only a smaller residual
            t_c, t_v = system.step(c, v, blocks, delta, scale * ones)
            t_eqs = shifted(t_c, t_v)
            t_worst, t_sumsq = size(t_eqs)
            if t_sumsq < sumsq:
                break
            scale *= 0.5
        else:
            if not fresh:
                lu = None  # a stale factor: measure the Jacobian again
                continue
            return c, v, worst, used + 1
        fresh = False
        if scale < 1.0 or t_worst > 0.1 * worst:
            lu = None
        c, v, eqs, worst, sumsq = t_c, t_v, t_eqs, t_worst, t_sumsq
    return c, v, worst, iterations


def _factor(
    system: BlockSystem, blocks: IntArray, c: FloatArray, v: FloatArray, eqs: FloatArray
) -> spla.SuperLU | BandedFactor:
    """LU factor of the Jacobian on ``blocks``: banded LAPACK for the whole chain, else SuperLU.

    Both are O(N): the interleaved matrix is banded (plus the corners of a
    loop, which the banded factor folds in and SuperLU's natural order keeps).
    """
    if len(blocks) == system.n and system.n >= 8:
        return system.factor(c, v, eqs)
    return spla.splu(system.jacobian(c, v, blocks, eqs), permc_spec="NATURAL")
