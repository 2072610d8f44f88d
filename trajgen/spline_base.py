"""The cumulative-form spline machinery every family shares: :class:`QuaternionSpline`.

Key validation, knot vectors, segment lookup and the closed-form evaluation kernel
(orientation, angular velocity, acceleration and jerk) of the cumulative form of Kim, Kim and
Shin; the families in :mod:`trajgen.splines` supply the basis. Formulas in
``shared/SEED_MATH.md``.
"""

from __future__ import annotations

import itertools
from typing import Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from trajgen import quaternion as quat
from trajgen.errors import KeyValueError
from trajgen.validate import real_array

__all__ = [
    "ANTIPODAL_TOLERANCE",
    "MIN_TIME_STEP",
    "Frame",
    "QuaternionSpline",
    "Side",
    "as_quat_xyzw",
    "check_antipodal",
    "check_count",
    "cross",
    "extended",
    "frozen",
    "knot_vector",
    "per_key",
    "spans",
]

FloatArray = NDArray[np.float64]
Frame = Literal["world", "body"]
Side = Literal["right", "left"]

#: Consecutive keys closer than this to 180 degrees (rad) are refused.
ANTIPODAL_TOLERANCE = 1e-6

#: Shortest step between key times: this many seconds, and this fraction of the mean step
#: (a segment squeezed into nothing has derivatives beyond any float).
MIN_TIME_STEP = 1e-6

#: Samples evaluated per block (keeps temporaries in cache).
_CHUNK = 16384
#: Samples per segment (on average) from which a sorted evaluation goes segment by segment.
_RUN_MIN = 1024


# --------------------------------------------------------------------------- input


def as_quat_xyzw(rotations: Rotation | ArrayLike, what: str = "key") -> FloatArray:
    """Validated ``(N, 4)`` unit quaternions (scalar-last) from a Rotation or array."""
    if isinstance(rotations, Rotation):
        if rotations.single:
            raise ValueError(f"need at least 2 {what}s, got a single Rotation")
        return np.asarray(rotations.as_quat(), dtype=np.float64)
    try:
        arr = real_array(rotations, f"{what}s")
    except TypeError as exc:
        raise TypeError(
            f"{what}s must be a scipy Rotation or an (N, 4) array of (x, y, z, w) "
            f"quaternions, got {type(rotations).__name__} ({exc})"
        ) from None
    return quat.normalize_xyzw(arr, name=what)


def _is_order(order: object) -> bool:
    """An integer (not bool, not float) derivative order 0..3."""
    return (isinstance(order, (int, np.integer)) and not isinstance(order, (bool, np.bool_))
            and 0 <= int(order) <= 3)


def _not_int(order: object) -> str:
    return "" if isinstance(order, (int, np.integer)) else f" ({type(order).__name__}, not int)"


def check_count(q: FloatArray, what: str) -> None:
    if len(q) < 2:
        raise ValueError(f"need at least 2 {what}s, got {len(q)}")


def check_antipodal(q: FloatArray, closed: bool, what: str) -> None:
    """Refuse consecutive orientations 180 degrees apart (ambiguous short arc)."""
    nxt = np.roll(q, -1, axis=0) if closed else q[1:]
    cur = q if closed else q[:-1]
    dots = np.abs(np.einsum("ij,ij->i", cur, nxt))
    # angle = 2 acos(|dot|); pi - angle < tol  <=>  |dot| < sin(tol / 2)
    bad = np.flatnonzero(dots < np.sin(ANTIPODAL_TOLERANCE / 2.0))
    if len(bad):
        i = int(bad[0])
        j = (i + 1) % len(q)
        angle = 2.0 * np.arccos(min(1.0, float(dots[i])))
        raise KeyValueError(
            f"{what}s {i} and {j} are 180 degrees apart (angle {angle:.9f} rad): the short "
            f"arc between them is ambiguous; insert a {what} between them", index=i
        )


def knot_vector(times: ArrayLike | None, n_keys: int, closed: bool) -> tuple[FloatArray, bool]:
    """Knot times (N open, N + 1 closed) and whether they are the default integers."""
    count = n_keys + 1 if closed else n_keys
    if times is None:
        return np.arange(count, dtype=np.float64), True
    try:
        t = real_array(times, "times")
    except TypeError as exc:
        raise TypeError(f"times must be a sequence of numbers: {exc}") from None
    if t.ndim != 1 or len(t) != count:
        kind = "closed" if closed else "open"
        raise ValueError(
            f"times must have {count} values for a {kind} curve of {n_keys} keys "
            f"({'N + 1' if closed else 'N'}), got shape {t.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(t))
    if len(bad):
        raise KeyValueError(f"times[{int(bad[0])}] = {t[bad[0]]} is not finite",
                            index=int(bad[0]), field="time")
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0.0)
    if len(bad):
        i = int(bad[0])
        raise KeyValueError(
            f"times must be strictly increasing: times[{i}] = {t[i]} and "
            f"times[{i + 1}] = {t[i + 1]}", index=i + 1, field="time"
        )
    mean = float(t[-1] - t[0]) / len(steps)
    shortest = max(MIN_TIME_STEP * mean, MIN_TIME_STEP)
    bad = np.flatnonzero(steps < shortest)
    if len(bad):
        i = int(bad[0])
        raise KeyValueError(
            f"times[{i + 1}] - times[{i}] = {steps[i]:.3g} is too short: each step must be at "
            f"least {MIN_TIME_STEP:g} (s) and {MIN_TIME_STEP:g} of the mean step ({mean:.3g})",
            index=i + 1, field="time")
    return t, False


def per_key(value: float | ArrayLike, n_keys: int, name: str) -> FloatArray:
    """A scalar or per-key parameter in [-1, 1], as an array of length ``n_keys``."""
    if isinstance(value, bool):
        raise TypeError(f"{name} must be a number or a sequence of numbers, got {value!r}")
    try:
        arr = real_array(value, name)
    except TypeError as exc:
        raise TypeError(f"{name} must be a number or a sequence of numbers: {exc}") from None
    if arr.ndim == 0:
        if not np.isfinite(arr) or abs(float(arr)) > 1.0:
            raise ValueError(f"{name} = {float(arr)} is outside [-1, 1]")
        return np.full(n_keys, float(arr))
    if arr.shape != (n_keys,):
        raise ValueError(
            f"{name} must be a scalar or have one value per key ({n_keys}), got shape {arr.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(arr) | (np.abs(arr) > 1.0))
    if len(bad):
        i = int(bad[0])
        raise KeyValueError(f"{name}[{i}] = {arr[i]} is outside [-1, 1]", index=i, field=name)
    return arr


# ------------------------------------------------------------------ neighbourhoods


def extended(q: FloatArray, closed: bool) -> FloatArray:
    """Keys with one neighbour added at each end: shape (N + 3, 4) closed, (N + 2, 4) open.

    Closed curves wrap. Open curves get phantom keys mirrored along the end arcs,
    ``q_{-1} = q_0 (q_1^-1 q_0)``, so the first and last segments keep their
    tangent along the end arcs and the B-spline passes through its end controls.
    """
    if closed:
        return np.concatenate([q[-1:], q, q[:2]], axis=0)
    first = quat.mul(q[0], quat.mul(quat.conj(q[1]), q[0]))
    last = quat.mul(q[-1], quat.mul(quat.conj(q[-2]), q[-1]))
    return np.concatenate([first[None], q, last[None]], axis=0)


def spans(knots: FloatArray, closed: bool) -> FloatArray:
    """Segment durations with one neighbour each side: (S + 2,)."""
    d = np.diff(knots)
    if closed:
        return np.concatenate([d[-1:], d, d[:1]])
    return np.concatenate([d[:1], d, d[-1:]])


# ------------------------------------------------------------------------- the curve


class QuaternionSpline:
    """A unit-quaternion curve in cumulative form (base class).

    Subclasses supply, per segment, the cumulative basis ``Bt_1..Bt_3`` as cubic
    polynomials in the local parameter ``u in [0, 1]``. Objects are immutable.

    Evaluation follows scipy's ``RotationSpline``: ``spline(s)`` returns a
    :class:`~scipy.spatial.transform.Rotation`, ``spline(s, order=1)`` the angular
    velocity (rad per unit of ``s``), ``spline(s, order=2)`` the angular
    acceleration and ``order=3`` the angular jerk, all in closed form.
    """

    __slots__ = (
        "_T0",
        "_closed",
        "_dt",
        "_keys",
        "_knots",
        "_tab0",
        "_tab1",
        "_uniform",
    )

    _keys: Rotation
    _knots: FloatArray
    _closed: bool
    _uniform: bool

    def _setup(
        self,
        local: FloatArray,
        coeffs: FloatArray,
        knots: FloatArray,
        uniform: bool,
        closed: bool,
        keys: Rotation,
    ) -> None:
        """Precompute per-segment tables.

        Parameters
        ----------
        local : ndarray, shape (S, 4, 4)
            The four local quaternions ``q_{k-1}..q_{k+2}`` of each segment.
        coeffs : ndarray, shape (S, 3, 4)
            ``coeffs[k, j, p]``: coefficient of ``u**p`` in ``Bt_{j+1}`` on segment k.

        Notes
        -----
        With ``E_j = exp(w_j Bt_j) = (sin(phi_j) n_j, cos(phi_j))``,
        ``phi_j = |w_j| Bt_j``, the evaluation works in the frame of
        ``P0 = q_{k-1}``: ``E1 E2`` has the closed form
        ``(c1 s2 n2 + s1 c2 n1 + s1 s2 n1 x n2, c1 c2 - s1 s2 n1.n2)``, so only
        per-segment constants and per-sample sines and cosines are needed. The
        tables are stored row-major (quantity, segment) so that one ``np.take``
        gathers contiguous rows.
        """
        w = quat.log(quat.mul(quat.conj(local[:, :3]), local[:, 1:]))  # (S, 3, 3)
        self._setup_increments(local[:, 0], w, coeffs, knots, uniform, closed, keys)

    def _setup_increments(
        self,
        p0: FloatArray,
        w: FloatArray,
        coeffs: FloatArray,
        knots: FloatArray,
        uniform: bool,
        closed: bool,
        keys: Rotation,
    ) -> None:
        """Precompute per-segment tables from base orientations and increments.

        Parameters
        ----------
        p0 : ndarray, shape (S, 4)
            ``q_{k-1}`` of each segment.
        w : ndarray, shape (S, 3, 3)
            The segment's three increments (half-angle rotation vectors, any
            length: the cumulative form needs no short arc).
        """
        half = np.linalg.norm(w, axis=-1)  # (S, 3)
        axes = np.divide(w, half[..., None], out=np.zeros_like(w), where=half[..., None] > 0)
        n1, n2, n3 = axes[:, 0], axes[:, 1], axes[:, 2]
        x12 = np.cross(n1, n2)
        d12 = np.einsum("ij,ij->i", n1, n2)
        # Order-0 table: n1 n2 n3 (0:9), n1 x n2 (9:12), n1.n2 (12), P0 (13:17),
        # |w_j| (17:20), basis coefficients (20:32).
        tab0 = np.concatenate(
            [n1, n2, n3, x12, d12[:, None], p0, half, coeffs.reshape(-1, 12)], axis=1
        )
        # Derivative table: 2|w1| n1 (0:3); 2|w2| n2, 2|w2| n1 x n2, 2|w2| (n1.n2) n1
        # (3:12); 2|w3| (12); R(P0) row-major (13:22).
        tw = 2.0 * half
        tab1 = np.concatenate(
            [
                tw[:, 0, None] * n1,
                tw[:, 1, None] * n2,
                tw[:, 1, None] * x12,
                (tw[:, 1] * d12)[:, None] * n1,
                tw[:, 2, None],
                Rotation.from_quat(p0).as_matrix().reshape(-1, 9),
            ],
            axis=1,
        )
        self._tab0 = frozen(tab0.T)
        self._tab1 = frozen(tab1.T)
        self._T0 = frozen(knots[:-1].copy())
        self._dt = frozen(np.diff(knots))
        self._knots = frozen(knots)
        self._uniform = uniform
        self._closed = closed
        self._keys = keys

    # ----------------------------------------------------------------- properties
    @property
    def closed(self) -> bool:
        """Whether the curve is a closed loop (``s`` wraps with the period)."""
        return self._closed

    @property
    def domain(self) -> tuple[float, float]:
        """``(s_start, s_end)``; a closed curve returns to its start at ``s_end``."""
        return float(self._knots[0]), float(self._knots[-1])

    @property
    def period(self) -> float:
        """Length of the domain, ``s_end - s_start``."""
        return float(self._knots[-1] - self._knots[0])

    @property
    def knots(self) -> FloatArray:
        """Parameter values of the segment boundaries, shape (S + 1,) (read-only)."""
        return self._knots

    @property
    def n_segments(self) -> int:
        """Number of cubic segments (N closed, N - 1 open)."""
        return len(self._dt)

    @property
    def keys(self) -> Rotation:
        """The orientations the curve was built from (a Rotation stack)."""
        return self._keys

    # ----------------------------------------------------------------- evaluation
    def _locate(self, s: ArrayLike, side: Side) -> tuple[NDArray[np.intp], FloatArray]:
        """Segment index and local parameter u in [0, 1] for each s."""
        x = real_array(s, "s").reshape(-1)
        if not np.all(np.isfinite(x)):
            bad = x[~np.isfinite(x)][0]
            raise ValueError(f"s = {bad} is not finite")
        t0, t1 = self._knots[0], self._knots[-1]
        n = len(self._dt)
        if self._closed:
            period = t1 - t0
            x = t0 + np.mod(x - t0, period)
            if side == "left":
                x = np.where(x == t0, t1, x)
        else:
            out = (x < t0) | (x > t1)
            if np.any(out):
                bad = x[out][0]
                raise ValueError(f"s = {bad} is outside the domain [{t0}, {t1}] of an open curve")
        if self._uniform:
            f = x - t0
            idx = (np.ceil(f) - 1.0) if side == "left" else np.floor(f)
            idx = np.clip(idx, 0, n - 1).astype(np.intp)
            return idx, f - idx
        idx = np.searchsorted(self._knots, x, side=side) - 1
        idx = np.clip(idx, 0, n - 1)
        return idx, (x - self._T0[idx]) / self._dt[idx]

    def _evaluate(
        self, s: ArrayLike, max_order: int, frame: Frame, side: Side
    ) -> tuple[FloatArray, list[FloatArray]]:
        """Quaternions (M, 4) and derivatives [omega, alpha, jerk][:max_order] (M, 3)."""
        if frame not in ("world", "body"):
            raise ValueError(f"frame must be 'world' or 'body', got {frame!r}")
        if side not in ("right", "left"):
            raise ValueError(f"side must be 'right' or 'left', got {side!r}")
        idx, u = self._locate(s, side)
        if len(u) >= _RUN_MIN:
            # many samples in few runs of one segment (a dense sampling in order): run by run
            # with each segment's table broadcast, not gathered per sample (~1.3x faster)
            cuts = np.flatnonzero(idx[1:] != idx[:-1]) + 1
            if len(cuts) * _RUN_MIN <= len(u):
                bounds = [0, *cuts.tolist(), len(u)]
                parts = []
                for a, b in itertools.pairwise(bounds):
                    for lo in range(a, b, _CHUNK):
                        hi = min(lo + _CHUNK, b)
                        parts.append(self._kernel(idx[lo:lo + 1], u[lo:hi], max_order, frame))
                q = np.concatenate([p[0] for p in parts])
                return q, [np.concatenate([p[1][k] for p in parts]) for k in range(max_order)]
        if len(u) <= _CHUNK:
            return self._kernel(idx, u, max_order, frame)
        # Blocks keep the temporaries in cache (measured ~1.2-1.7x faster at M = 1e5).
        parts = [
            self._kernel(idx[i : i + _CHUNK], u[i : i + _CHUNK], max_order, frame)
            for i in range(0, len(u), _CHUNK)
        ]
        q = np.concatenate([p[0] for p in parts])
        return q, [np.concatenate([p[1][k] for p in parts]) for k in range(max_order)]

    def _kernel(
        self, idx: NDArray[np.intp], u: FloatArray, max_order: int, frame: Frame
    ) -> tuple[FloatArray, list[FloatArray]]:
        """The evaluation proper, for one block of located samples."""
        t = np.take(self._tab0, idx, axis=1)  # (32, M), contiguous rows
        c = t[20:32]
        bt = np.stack(
            [
                c[4 * j] + u * (c[4 * j + 1] + u * (c[4 * j + 2] + u * c[4 * j + 3]))
                for j in range(3)
            ]
        )
        phi = bt * t[17:20]
        sn = np.sin(phi)
        cs = np.cos(phi)
        s1, s2, s3 = sn
        c1, c2, c3 = cs
        n1, n2, n3 = t[0:3], t[3:6], t[6:9]
        ss12 = s1 * s2
        # E12 = E1 E2 in the frame of P0
        v12 = (c1 * s2) * n2 + (s1 * c2) * n1 + ss12 * t[9:12]
        w12 = c1 * c2 - ss12 * t[12]
        # E = E12 E3
        ws3 = w12 * s3
        cr = cross(v12, n3)
        ev = ws3 * n3 + c3 * v12 + s3 * cr
        ew = w12 * c3 - s3 * (v12[0] * n3[0] + v12[1] * n3[1] + v12[2] * n3[2])
        px, py, pz, pw = t[13], t[14], t[15], t[16]
        vx, vy, vz = ev
        q = np.empty((len(u), 4))
        q[:, 0] = pw * vx + px * ew + py * vz - pz * vy
        q[:, 1] = pw * vy - px * vz + py * ew + pz * vx
        q[:, 2] = pw * vz + px * vy - py * vx + pz * ew
        q[:, 3] = pw * ew - px * vx - py * vy - pz * vz
        derivs: list[FloatArray] = []
        if max_order == 0:
            return q, derivs
        # Derivatives in the frame of P0, then rotated to world or body.
        g = np.take(self._tab1, idx, axis=1)  # (22, M)
        d1 = np.stack(
            [c[4 * j + 1] + u * (2.0 * c[4 * j + 2] + 3.0 * u * c[4 * j + 3]) for j in range(3)]
        )  # Bt'
        b1 = g[0:3]
        cos2 = c1 * c1 - s1 * s1
        sin2 = 2.0 * s1 * c1
        b2 = cos2 * g[3:6] + sin2 * g[6:9] + (1.0 - cos2) * g[9:12]  # R(E1) (2|w2| n2)
        tt = 2.0 * cross(v12, n3)  # rotate n3 by E12: n3 + w t + v x t
        b3 = g[12] * (n3 + w12 * tt + cross(v12, tt))
        om1 = d1[0] * b1
        om2 = om1 + d1[1] * b2
        omega = om2 + d1[2] * b3
        inv_dt = 1.0 / self._dt[idx]
        out = [omega * inv_dt]
        if max_order >= 2:
            d2 = np.stack([2.0 * c[4 * j + 2] + 6.0 * u * c[4 * j + 3] for j in range(3)])
            x2 = cross(om1, b2)
            x3 = cross(om2, b3)
            al1 = d2[0] * b1
            al2 = al1 + d2[1] * b2 + d1[1] * x2
            alpha = al2 + d2[2] * b3 + d1[2] * x3
            out.append(alpha * inv_dt**2)
            if max_order >= 3:
                d3 = 6.0 * c[3::4]
                jerk = (
                    d3[0] * b1
                    + d3[1] * b2
                    + d3[2] * b3
                    + 2.0 * (d2[1] * x2 + d2[2] * x3)
                    + d1[1] * (cross(al1, b2) + cross(om1, x2))
                    + d1[2] * (cross(al2, b3) + cross(om2, x3))
                )
                out.append(jerk * inv_dt**3)
        if frame == "world":
            m = g[13:22]
            for vec in out:
                derivs.append(
                    np.stack(
                        [
                            m[3 * i] * vec[0] + m[3 * i + 1] * vec[1] + m[3 * i + 2] * vec[2]
                            for i in range(3)
                        ],
                        axis=1,
                    )
                )
        else:
            # body = R(E)^T local, E = (ev, ew) the local rotation after P0
            neg = -ev
            for vec in out:
                tt = 2.0 * cross(neg, vec)
                derivs.append((vec + ew * tt + cross(neg, tt)).T.copy())
            if max_order >= 3:
                # d/dt (R^T alpha_w) = R^T jerk_w - omega_b x alpha_b
                derivs[2] = derivs[2] - np.cross(derivs[0], derivs[1])
        return q, derivs

    @overload
    def __call__(
        self, s: float, order: Literal[0] = 0, *, frame: Frame = "world", side: Side = "right"
    ) -> Rotation: ...

    @overload
    def __call__(
        self,
        s: ArrayLike,
        order: int = 0,
        *,
        frame: Frame = "world",
        side: Side = "right",
    ) -> Rotation | FloatArray: ...

    def __call__(
        self,
        s: ArrayLike,
        order: int = 0,
        *,
        frame: Frame = "world",
        side: Side = "right",
    ) -> Rotation | FloatArray:
        """Evaluate the curve or one of its derivatives.

        Parameters
        ----------
        s : float or array_like, shape (M,)
            Curve parameter. A closed curve accepts any value (it wraps); an open
            curve raises ``ValueError`` outside :attr:`domain`.
        order : {0, 1, 2, 3}
            0: orientations; 1: angular velocity (rad per unit s); 2: angular
            acceleration (rad per unit s^2); 3: angular jerk (rad per unit s^3).
        frame : {"world", "body"}
            Frame the derivative vectors are expressed in.
        side : {"right", "left"}
            At a key, evaluate the segment that starts there (``"right"``) or the
            one that ends there (``"left"``): the one-sided limits where a C1
            curve's acceleration jumps.

        Returns
        -------
        Rotation or ndarray, shape (3,) or (M, 3)
            A single Rotation for scalar ``s`` and ``order=0``.
        """
        if not _is_order(order):
            raise ValueError(f"order must be 0, 1, 2 or 3, got {order!r}{_not_int(order)}")
        scalar = np.ndim(s) == 0
        q, derivs = self._evaluate(s, order, frame, side)
        if order == 0:
            return Rotation.from_quat(q[0] if scalar else q)
        d = derivs[order - 1]
        return d[0] if scalar else d

    def evaluate(
        self,
        s: ArrayLike,
        max_order: int = 2,
        *,
        frame: Frame = "world",
        side: Side = "right",
    ) -> tuple[FloatArray, ...]:
        """Orientations and derivatives up to ``max_order`` in one pass.

        Cheaper than separate calls because the segment lookup and the
        quaternion chain are shared.

        Parameters
        ----------
        s : array_like, shape (M,)
        max_order : {0, 1, 2, 3}

        Returns
        -------
        tuple of ndarray
            ``(quat_xyzw (M, 4), angular_velocity (M, 3), angular_acceleration (M, 3),
            angular_jerk (M, 3))`` truncated after ``max_order``.
        """
        if not _is_order(max_order):
            raise ValueError(
                f"max_order must be 0, 1, 2 or 3, got {max_order!r}{_not_int(max_order)}")
        q, derivs = self._evaluate(s, max_order, frame, side)
        return (q, *derivs)

    def quat_xyzw(self, s: ArrayLike) -> FloatArray:
        """Raw unit quaternions ``(x, y, z, w)`` at ``s``, shape (M, 4).

        Signs follow the cumulative product and may flip between segments;
        use :func:`trajgen.quaternion.align_signs` for a sign-continuous chain.
        """
        return self._evaluate(s, 0, "world", "right")[0]

    def __repr__(self) -> str:
        kind = "closed" if self._closed else "open"
        return f"{type(self).__name__}({len(self._keys)} keys, {kind}, domain={self.domain})"


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product of (3, M) row-stacked vectors."""
    return np.stack(
        (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    )


def frozen(a: FloatArray) -> FloatArray:
    out = np.ascontiguousarray(a, dtype=np.float64)
    out.setflags(write=False)
    return out


# -------------------------------------------------------------- Kochanek-Bartels
