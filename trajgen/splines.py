"""Unit-quaternion splines in the cumulative form of Kim, Kim and Shin (1995).

Every curve here is a chain of cubic segments. Segment ``k`` runs between keys
``k`` and ``k + 1`` and uses the four local orientations
``(q_{k-1}, q_k, q_{k+1}, q_{k+2})``::

    q(u) = q_{k-1} * exp(w_1 Bt_1(u)) * exp(w_2 Bt_2(u)) * exp(w_3 Bt_3(u))
    w_j  = log(q_{k+j-2}^-1 * q_{k+j-1})          (half-angle log, short arc)

(:meth:`CumulativeBSpline.interpolate` uses free increments ``w_j`` instead:
any branch of the log, so a control step may exceed a half turn.)

where ``Bt_j`` are the cumulative sums of a cubic basis (see
``shared/SEED_MATH.md``). The families differ only in their basis:
:class:`KochanekBartels` (and its special case :class:`CatmullRom`, the
cardinal spline) interpolate their keys and are C1; :class:`CumulativeBSpline`
approximates its control orientations and is C2.

Quaternions are scalar-last ``(x, y, z, w)`` like scipy. Angles are radians;
derivatives are per unit of the curve parameter ``s``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from trajgen import quaternion as quat
from trajgen.c2fit import NotConverged, fit_controls
from trajgen.errors import KeyValueError
from trajgen.spline_base import (
    QuaternionSpline,
    as_quat_xyzw,
    check_antipodal,
    check_count,
    extended,
    frozen,
    knot_vector,
    per_key,
    spans,
)

__all__ = ["CatmullRom", "CumulativeBSpline", "KochanekBartels", "QuaternionSpline"]

FloatArray = NDArray[np.float64]

# Hermite basis as polynomial coefficients (u^0, u^1, u^2, u^3).
_H01 = np.array([0.0, 0.0, 3.0, -2.0])
_H10 = np.array([0.0, 1.0, -2.0, 1.0])
_H11 = np.array([0.0, 0.0, -1.0, 1.0])
#: The polynomial 1 in the cubic basis (coefficients of 1, u, u^2, u^3).
_POLY_ONE = np.array([1.0, 0.0, 0.0, 0.0])


class KochanekBartels(QuaternionSpline):
    """Kochanek-Bartels (TCB) quaternion spline through keys, in cumulative form.

    Parameters
    ----------
    rotations : Rotation or array_like, shape (N, 4)
        Keys; arrays are scalar-last quaternions ``(x, y, z, w)`` and are
        normalised like scipy does. At least 2 keys.
    times : array_like, shape (N,) or (N + 1,), optional
        Strictly increasing parameter values of the keys (an open curve needs N,
        a closed one N + 1: the last is where it returns to key 0). Default: key
        k at ``s = k``. Tangents are scaled for uneven spacing (Kochanek and
        Bartels' adjustment) so angular speed is continuous at keys.
    tension, bias, continuity : float or array_like, shape (N,)
        In ``[-1, 1]``, one value for all keys or one per key. The outgoing
        tangent at key k uses key k's values, and so does the incoming tangent at key k
        (the segment ending there uses key k's values for its end).
        ``continuity != 0`` makes a deliberate corner (the angular velocity
        jumps at the key).
    closed : bool
        Closed loop through all keys (N segments) instead of an open curve
        (N - 1 segments).

    Raises
    ------
    ValueError
        Fewer than 2 keys; a NaN, infinite or zero quaternion (names the key);
        parameters outside ``[-1, 1]`` or of the wrong length; two consecutive
        keys 180 degrees apart; times not strictly increasing.

    Notes
    -----
    Open curves extend the key list with phantom keys mirrored along the
    first and last arcs, ``q_{-1} = q_0 (q_1^-1 q_0)``.
    """

    __slots__ = ("_bias", "_continuity", "_tension")

    def __init__(
        self,
        rotations: Rotation | ArrayLike,
        times: ArrayLike | None = None,
        *,
        tension: float | ArrayLike = 0.0,
        bias: float | ArrayLike = 0.0,
        continuity: float | ArrayLike = 0.0,
        closed: bool = False,
    ) -> None:
        if not isinstance(closed, (bool, np.bool_)):
            raise TypeError(f"closed must be True or False, got {closed!r}")
        closed = bool(closed)
        q = as_quat_xyzw(rotations)
        check_count(q, "key")
        n = len(q)
        t = per_key(tension, n, "tension")
        b = per_key(bias, n, "bias")
        c = per_key(continuity, n, "continuity")
        check_antipodal(q, closed, "key")
        knots, uniform = knot_vector(times, n, closed)
        ext = extended(q, closed)
        n_seg = n if closed else n - 1
        local = np.stack([ext[k : k + 4] for k in range(n_seg)])  # (S, 4, 4)
        k0 = np.arange(n_seg)
        k1 = (k0 + 1) % n
        # Outgoing tangent at key k (a1, a2), incoming at key k + 1 (a3, a4).
        a1 = (1 - t[k0]) * (1 + b[k0]) * (1 + c[k0]) / 2
        a2 = (1 - t[k0]) * (1 - b[k0]) * (1 - c[k0]) / 2
        a3 = (1 - t[k1]) * (1 + b[k1]) * (1 - c[k1]) / 2
        a4 = (1 - t[k1]) * (1 - b[k1]) * (1 + c[k1]) / 2
        widths = spans(knots, closed)  # (S + 2,): d_{k-1}, d_k, d_{k+1}
        d_prev, d_cur, d_next = widths[:-2], widths[1:-1], widths[2:]
        f0 = 2.0 * d_cur / (d_prev + d_cur)
        f1 = 2.0 * d_cur / (d_cur + d_next)
        a1, a2, a3, a4 = a1 * f0, a2 * f0, a3 * f1, a4 * f1
        coeffs = np.empty((n_seg, 3, 4))
        coeffs[:, 0] = _POLY_ONE + a1[:, None] * _H10
        coeffs[:, 1] = _H01 + a2[:, None] * _H10 + a3[:, None] * _H11
        coeffs[:, 2] = a4[:, None] * _H11
        self._tension = frozen(t)
        self._bias = frozen(b)
        self._continuity = frozen(c)
        self._setup(local, coeffs, knots, uniform, closed, Rotation.from_quat(q))

    @property
    def tension(self) -> FloatArray:
        """Per-key tension, shape (N,)."""
        return self._tension

    @property
    def bias(self) -> FloatArray:
        """Per-key bias, shape (N,)."""
        return self._bias

    @property
    def continuity(self) -> FloatArray:
        """Per-key continuity, shape (N,)."""
        return self._continuity


class CatmullRom(KochanekBartels):
    """Cardinal quaternion spline (Catmull-Rom for ``tension=0``), in cumulative form.

    The paper's "fundamental spline": a :class:`KochanekBartels` spline with
    ``bias = continuity = 0``. ``tension=1`` gives zero tangents, so each segment
    is the slerp arc between its keys, eased in and out; ``tension=-1`` doubles
    the tangents.

    Parameters
    ----------
    rotations : Rotation or array_like, shape (N, 4)
        Keys (scalar-last quaternions ``(x, y, z, w)`` when an array).
    times : array_like, shape (N,) or (N + 1,), optional
        See :class:`KochanekBartels`.
    tension : float or array_like, shape (N,)
        In ``[-1, 1]``.
    closed : bool
        Closed loop through the keys.
    """

    __slots__ = ()

    def __init__(
        self,
        rotations: Rotation | ArrayLike,
        times: ArrayLike | None = None,
        *,
        tension: float | ArrayLike = 0.0,
        closed: bool = False,
    ) -> None:
        super().__init__(rotations, times, tension=tension, closed=closed)


# ------------------------------------------------------------- cumulative B-spline


def _extended_knots(knots: FloatArray, closed: bool, pad: int) -> FloatArray:
    """Knot vector with ``pad`` extra knots on each side (periodic or mirrored)."""
    if closed:
        n = len(knots) - 1
        period = knots[-1] - knots[0]
        i = np.arange(-pad, n + 1 + pad)
        out: FloatArray = knots[np.mod(i, n)] + np.floor_divide(i, n) * period
        return out

    # Mirror about each end; where the curve has fewer than ``pad`` spans,
    # continue with its end span first so that short curves mirror too.
    def grown(k: FloatArray) -> FloatArray:
        if len(k) > pad:
            return k
        step = k[-1] - k[-2]
        return np.concatenate([k, k[-1] + step * np.arange(1, pad + 2 - len(k))])

    fwd = grown(knots)
    bwd = grown(knots[::-1])
    left = 2.0 * knots[0] - fwd[pad:0:-1]
    right = 2.0 * knots[-1] - bwd[1 : pad + 1]
    return np.concatenate([left, knots, right])


def _cubic_basis(knots8: FloatArray, x: FloatArray) -> FloatArray:
    """Cubic B-spline basis values on the spans [knots8[:, 3], knots8[:, 4]] (Cox-de Boor).

    Parameters
    ----------
    knots8 : ndarray, shape (S, 8)
        The eight knots around each span.
    x : ndarray, shape (S, P)
        Points in each span.

    Returns
    -------
    ndarray, shape (S, P, 4)
        The weights of controls ``k-1, k, k+1, k+2`` at each point.
    """
    shape = (*x.shape, 4)
    out = np.zeros(shape)
    out[..., 0] = 1.0
    left = np.zeros(shape)
    right = np.zeros(shape)
    span = 3
    for j in range(1, 4):
        left[..., j] = x - knots8[:, span + 1 - j, None]
        right[..., j] = knots8[:, span + j, None] - x
        saved = np.zeros(x.shape)
        for r in range(j):
            temp = out[..., r] / (right[..., r + 1] + left[..., j - r])
            out[..., r] = saved + right[..., r + 1] * temp
            saved = left[..., j - r] * temp
        out[..., j] = saved
    return out


_U4 = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
_VANDER_INV = np.linalg.inv(np.vander(_U4, 4, increasing=True))


def _bspline_coeffs(knots: FloatArray, closed: bool) -> FloatArray:
    """Cumulative basis polynomials per segment, shape (S, 3, 4)."""
    ext = _extended_knots(knots, closed, 3)
    n_seg = len(knots) - 1
    k8 = np.lib.stride_tricks.sliding_window_view(ext, 8)[:n_seg]  # (S, 8)
    x = k8[:, 3, None] + _U4[None, :] * (k8[:, 4] - k8[:, 3])[:, None]
    basis = _cubic_basis(k8, x)  # (S, 4 points, 4 controls)
    cum = np.cumsum(basis[..., ::-1], axis=2)[..., ::-1]  # Bt_0..Bt_3 at the points
    out: FloatArray = np.einsum("pq,sqj->sjp", _VANDER_INV, cum[..., 1:])
    return out


def _knot_betas(coeffs: FloatArray, closed: bool) -> FloatArray:
    """``Bt_1`` and ``Bt_2`` at each knot (start of its segment), shape (N, 2).

    An open curve's last knot ends the last segment; there ``Bt_1 = 1`` and the
    values are those of the mirrored segment after it (``Bt_2(1), Bt_3(1)``).
    """
    beta = coeffs[:, :2, 0]
    if closed:
        return np.ascontiguousarray(beta)
    end = coeffs[-1, 1:3].sum(axis=1)  # Bt_2(1), Bt_3(1) of the last segment
    return np.concatenate([beta, end[None]], axis=0)


class CumulativeBSpline(QuaternionSpline):
    """Cumulative cubic B-spline on the unit quaternions (Kim, Kim and Shin), C2.

    Approximates its control orientations: the angular velocity *and*
    acceleration are continuous everywhere, including at the seam of a closed
    loop. Use :meth:`interpolate` for a C2 curve through given keys.

    Parameters
    ----------
    control_rotations : Rotation or array_like, shape (N, 4)
        Control orientations (scalar-last quaternions ``(x, y, z, w)`` for
        arrays). Control k is centred on knot k.
    times : array_like, shape (N,) or (N + 1,), optional
        Strictly increasing knots (non-uniform B-spline basis). Default: knot k
        at ``s = k``.
    closed : bool
        Periodic curve with N segments; otherwise N - 1 segments that start at
        control 0 and end at control N - 1 exactly.
    """

    __slots__ = ("_controls", "_increments")

    def __init__(
        self,
        control_rotations: Rotation | ArrayLike,
        times: ArrayLike | None = None,
        *,
        closed: bool = False,
    ) -> None:
        if not isinstance(closed, (bool, np.bool_)):
            raise TypeError(f"closed must be True or False, got {closed!r}")
        closed = bool(closed)
        q = as_quat_xyzw(control_rotations, "control")
        check_count(q, "control")
        check_antipodal(q, closed, "control")
        knots, uniform = knot_vector(times, len(q), closed)
        self._build(q, knots, uniform, closed, Rotation.from_quat(q))

    def _build(
        self, q: FloatArray, knots: FloatArray, uniform: bool, closed: bool, keys: Rotation
    ) -> None:
        ext = extended(q, closed)
        n_seg = len(q) if closed else len(q) - 1
        local = np.stack([ext[k : k + 4] for k in range(n_seg)])
        self._controls = Rotation.from_quat(q)
        w = quat.log(quat.mul(quat.conj(ext[:-1]), ext[1:]))  # short arcs
        self._increments = frozen(2.0 * w[1 : len(w) - 1 if not closed else n_seg + 1])
        self._setup(local, _bspline_coeffs(knots, closed), knots, uniform, closed, keys)

    def _build_free(
        self,
        c: FloatArray,
        v: FloatArray,
        coeffs: FloatArray,
        knots: FloatArray,
        uniform: bool,
        closed: bool,
        keys: Rotation,
    ) -> None:
        """Build from controls ``c`` (N, 4) and free half-angle increments ``v``."""
        if closed:
            ext_v = np.concatenate([v[-1:], v, v[:1]])  # v_{-1} .. v_N
            p0 = np.concatenate([c[-1:], c[:-1]])
        else:  # mirrored phantoms: v_{-1} = v_0, v_{N-1} = v_{N-2}
            ext_v = np.concatenate([v[:1], v, v[-1:]])
            p0 = np.concatenate([quat.mul(c[0], quat.exp(-v[0]))[None], c[:-2]])
        w = np.lib.stride_tricks.sliding_window_view(ext_v, 3, axis=0).transpose(0, 2, 1)
        self._controls = Rotation.from_quat(c)
        self._increments = frozen(2.0 * v)
        self._setup_increments(p0, np.ascontiguousarray(w), coeffs, knots, uniform, closed, keys)

    @property
    def controls(self) -> Rotation:
        """The control orientations (equal to :attr:`keys` unless interpolated)."""
        return self._controls

    @property
    def control_increments(self) -> FloatArray:
        """Rotation vectors from each control to the next along the curve (rad).

        Shape (N, 3) for a loop (the last one returns to control 0), (N - 1, 3)
        open; body frame of the first control, ``controls[k] * exp(inc[k]) =
        controls[k + 1]``. For a curve built from controls these are the short
        arcs; :meth:`interpolate` may need longer ones (up to a full turn), so
        ``CumulativeBSpline(spline.controls)`` is the same curve only when every
        increment is shorter than 180 degrees.
        """
        return self._increments

    @classmethod
    def interpolate(
        cls,
        keys: Rotation | ArrayLike,
        times: ArrayLike | None = None,
        *,
        closed: bool = False,
        tolerance: float = 1e-13,
        max_iterations: int = 200,
    ) -> CumulativeBSpline:
        """C2 B-spline that passes through ``keys`` at their knots.

        Solves for control orientations ``c`` and control increments ``v``
        (free rotation vectors: ``c_k exp(v_k) = c_{k+1}`` along any branch, so
        a control step may exceed a half turn) with ``q(t_k) = key_k``. The
        initial guess solves the linear problem (exact on a single-axis path);
        Newton steps on the knot residuals ``r_k = 2 log(q(t_k)^-1 key_k)``
        (a homotopy when the guess is far off) then solve the block-tridiagonal
        (cyclic for loops) closed-form Jacobian by a banded LU, with
        backtracking so the residual always shrinks: O(N) time and memory.
        Any keys whose neighbours are less than 180 degrees apart work, unless
        the interpolant would need a control step of a full turn or more
        (where the cumulative form is singular), as a zig-zag of large steps
        does.

        Parameters
        ----------
        keys : Rotation or array_like, shape (N, 4)
            Orientations to pass through (scalar-last quaternions for arrays).
        times : array_like, shape (N,) or (N + 1,), optional
            Knots, as for the constructor.
        closed : bool
            Closed C2 loop through the keys.
        tolerance : float
            Largest residual angle accepted (rad).
        max_iterations : int
            Iterations before giving up.

        Raises
        ------
        ValueError
            For bad keys (as the constructor), or when the iteration does not
            reach ``tolerance`` within ``max_iterations``, or a control step
            would reach a full turn (insert keys between the largest steps).
        """
        if not isinstance(closed, (bool, np.bool_)):
            raise TypeError(f"closed must be True or False, got {closed!r}")
        closed = bool(closed)
        if not (np.isfinite(tolerance) and tolerance > 0):
            raise ValueError(f"tolerance must be > 0, got {tolerance!r}")
        if isinstance(max_iterations, bool) or int(max_iterations) < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations!r}")
        target = as_quat_xyzw(keys, "key")
        check_count(target, "key")
        check_antipodal(target, closed, "key")
        knots, uniform = knot_vector(times, len(target), closed)
        n = len(target)
        coeffs = _bspline_coeffs(knots, closed)
        key_rot = Rotation.from_quat(target)
        failure: NotConverged | None = None
        try:
            ctrl, incr = fit_controls(
                target, _knot_betas(coeffs, closed), closed, tolerance, int(max_iterations)
            )
        except NotConverged as exc:
            failure = exc
        else:
            curve = cls.__new__(cls)
            curve._build_free(ctrl, incr, coeffs, knots, uniform, closed, key_rot)
            eval_at = knots if not closed else knots[:n]
            got = curve._evaluate(eval_at, 0, "world", "right")[0]
            r = 2.0 * quat.log(quat.mul(quat.conj(got), target))
            residual = float(np.max(np.linalg.norm(r, axis=1)))
            if residual <= tolerance:
                return curve
            failure = NotConverged(residual, float("nan"), 0)
        nxt = np.roll(target, -1, axis=0) if closed else target[1:]
        steps = quat.relative_angle(target[: len(nxt)], nxt)
        worst = int(np.argmax(steps))
        raise KeyValueError(
            f"CumulativeBSpline.interpolate did not converge: residual {failure.residual:.3g} "
            f"rad (tolerance {tolerance:g}). The largest key step is "
            f"{np.degrees(steps[worst]):.1f} deg, between keys {worst} and {(worst + 1) % n}: "
            f"insert keys between the largest steps", index=worst
        )
