"""The block system of the C2 fit (:mod:`trajgen.c2fit`): equations and analytic Jacobian.

Block ``k`` (``k = 0..N-1``) holds six unknowns, the body rotation of control
``c_k`` (full-angle vector) and the increment ``v_k`` (half-angle vector), and
six equations, the knot residual ``r_k = Log(q(t_k)^-1 key_k)`` and the
consistency ``g_k = Log((c_k exp(v_k))^-1 c_{k+1})``, with
``q(t_k) = c_{k-1} exp(b1_k v_{k-1}) exp(b2_k v_k)``. So ``r_k`` involves blocks
``k - 1, k`` and ``g_k`` blocks ``k, k + 1``: the Jacobian is block tridiagonal
(cyclic for loops). Slots an open curve does not have (the end controls are the
end keys, the end knots are met by construction, there is no last increment)
are identity rows of zero residual.

The Jacobian is closed form (the derivative of ``exp`` is the right Jacobian
of SO(3), that of ``Log(exp(a) x)`` the inverse left Jacobian), as a sparse
matrix for any subset of blocks (the others held fixed) or, for the whole
chain, straight into the band storage of LAPACK's banded LU
(:class:`BandedFactor`). Pure math, no I/O.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg import lapack

from trajgen import quaternion as quat

__all__ = ["BandedFactor", "BlockSystem"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


def _so3(x: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """``I + a hat(x) + b hat(x)^2`` for (K, 3) ``x`` and (K,) ``a``, ``b``: (K, 3, 3)."""
    t2 = np.einsum("ij,ij->i", x, x)
    out = x[:, :, None] * (b[:, None] * x)[:, None, :]  # b x x^T
    diag = 1.0 - b * t2  # hat(x)^2 = x x^T - |x|^2 I
    out[:, 0, 0] += diag
    out[:, 1, 1] += diag
    out[:, 2, 2] += diag
    ax = a[:, None] * x
    out[:, 0, 1] -= ax[:, 2]
    out[:, 0, 2] += ax[:, 1]
    out[:, 1, 0] += ax[:, 2]
    out[:, 1, 2] -= ax[:, 0]
    out[:, 2, 0] -= ax[:, 1]
    out[:, 2, 1] += ax[:, 0]
    return out


def _right_jacobian(phi: FloatArray) -> FloatArray:
    """``Jr(phi)``: ``Exp(phi + d) = Exp(phi) Exp(Jr d)`` to first order, (K, 3, 3)."""
    t2 = np.einsum("ij,ij->i", phi, phi)
    t = np.sqrt(t2)
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    a = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
    b = np.where(small, 1.0 / 6.0 - t2 / 120.0, (ts - np.sin(ts)) / ts**3)
    return _so3(phi, -a, b)


def _left_jacobian_inv(x: FloatArray, sign: float) -> FloatArray:
    """``Jl^-1(x)`` (sign -1) or ``Jr^-1(x)`` (sign +1), for angles up to pi, (K, 3, 3).

    ``Log(Exp(d) Exp(x)) = x + Jl^-1(x) d`` and ``Log(Exp(x) Exp(d)) = x + Jr^-1(x) d``.
    """
    t2 = np.einsum("ij,ij->i", x, x)
    t = np.sqrt(t2)
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    coef = np.where(small, 1.0 / 12.0 + t2 / 720.0, 1.0 / ts**2 - 0.5 / (ts * np.tan(0.5 * ts)))
    return _so3(x, np.full(len(x), 0.5 * sign), coef)


def _matrix_t(q: FloatArray) -> FloatArray:
    """Transposed rotation matrices (the inverse rotations) of unit quaternions, (K, 3, 3)."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty((len(q), 3, 3))
    out[:, 0, 0] = 1 - 2 * (y * y + z * z)
    out[:, 1, 0] = 2 * (x * y - z * w)
    out[:, 2, 0] = 2 * (x * z + y * w)
    out[:, 0, 1] = 2 * (x * y + z * w)
    out[:, 1, 1] = 1 - 2 * (x * x + z * z)
    out[:, 2, 1] = 2 * (y * z - x * w)
    out[:, 0, 2] = 2 * (x * z - y * w)
    out[:, 1, 2] = 2 * (y * z + x * w)
    out[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return out


class BlockSystem:
    """Knot residuals and increment consistency for one set of keys and knots.

    Parameters
    ----------
    target : ndarray, shape (N, 4)
        Keys, unit quaternions ``(x, y, z, w)``.
    beta : ndarray, shape (N, 2)
        ``Bt_1``, ``Bt_2`` at each knot (see :func:`trajgen.c2fit.fit_controls`).
    closed : bool
        Closed loop (N increments) or open curve (N - 1 increments, end controls fixed).

    Notes
    -----
    States are ``c`` (N, 4) controls and ``v`` (N, 3) increments (an open
    curve's last row unused and kept zero).
    """

    def __init__(self, target: FloatArray, beta: FloatArray, closed: bool) -> None:
        n = len(target)
        self.n = n
        self.m = n if closed else n - 1  # number of increments
        self.closed = closed
        self.target = target
        idx = np.arange(n)
        self.prev: IntArray = (idx - 1) % n
        self.next: IntArray = (idx + 1) % n
        #: blocks whose knot residual is an equation (= whose control is free)
        self.has_r: BoolArray = np.ones(n, dtype=bool)
        if not closed:
            self.has_r[[0, -1]] = False
        #: blocks with an increment (and its consistency equation)
        self.has_v: BoolArray = idx < self.m
        self.b1: FloatArray = beta[:, 0].copy()
        self.b2: FloatArray = beta[:, 1].copy()
        self.rows: IntArray = idx[self.has_r]
        self._layout: _BandLayout | None = None

    def equations(self, c: FloatArray, v: FloatArray, blocks: IntArray | None = None) -> FloatArray:
        """Residuals of the given blocks (all when None), shape (K, 6): ``r_k`` then ``g_k``.

        Slots a block does not have are zero.
        """
        k = np.arange(self.n) if blocks is None else blocks
        out = np.zeros((len(k), 6))
        kp, kn = self.prev[k], self.next[k]
        q = quat.mul(
            c[kp],
            quat.mul(
                quat.exp(self.b1[k, None] * v[kp]), quat.exp(self.b2[k, None] * v[k])
            ),
        )
        out[:, :3] = 2.0 * quat.log(quat.mul(quat.conj(q), self.target[k]))
        d = quat.mul(quat.conj(quat.mul(c[k], quat.exp(v[k]))), c[kn])
        out[:, 3:] = 2.0 * quat.log(d)
        out[~self.has_r[k], :3] = 0.0
        out[~self.has_v[k], 3:] = 0.0
        return out

    def _terms(
        self, c: FloatArray, v: FloatArray, k: IntArray, eqs: FloatArray
    ) -> list[tuple[int, IntArray, int, FloatArray, BoolArray]]:
        """The Jacobian's 3x3 blocks of the equations of blocks ``k``.

        Each entry: (equation slot offset, unknown block (K,), unknown slot
        offset, matrices (K, 3, 3), valid (K,)).
        """
        kp, kn = self.prev[k], self.next[k]
        r, g = eqs[:, :3], eqs[:, 3:]
        a = quat.exp(self.b1[k, None] * v[kp])
        b = quat.exp(self.b2[k, None] * v[k])
        jl_r = _left_jacobian_inv(r, -1.0)
        jl_g = _left_jacobian_inv(g, -1.0)
        jr_g = np.ascontiguousarray(jl_g.transpose(0, 2, 1))  # Jr^-1(g) = Jl^-1(g)^T
        rb_t = _matrix_t(b)
        rab_t = _matrix_t(quat.mul(a, b))
        rd_t = _matrix_t(quat.exp(v[k]))
        jr1 = _right_jacobian(2.0 * self.b1[k, None] * v[kp])
        jr2 = _right_jacobian(2.0 * self.b2[k, None] * v[k])
        jrv = _right_jacobian(2.0 * v[k])
        free_c = self.has_r  # a free control <=> its knot residual is an equation
        m1 = jl_r @ rab_t
        m1 *= -1.0
        m2 = jl_r @ (rb_t @ jr1)
        m2 *= (-2.0 * self.b1[k])[:, None, None]
        m3 = jl_r @ jr2
        m3 *= (-2.0 * self.b2[k])[:, None, None]
        m4 = jl_g @ rd_t
        m4 *= -1.0
        m5 = jl_g @ jrv
        m5 *= -2.0
        return [
            (0, kp, 0, m1, self.has_r[k] & free_c[kp]),
            (0, kp, 3, m2, self.has_r[k] & self.has_v[kp]),
            (0, k, 3, m3, self.has_r[k] & self.has_v[k]),
            (3, k, 0, m4, self.has_v[k] & free_c[k]),
            (3, k, 3, m5, self.has_v[k]),
            (3, kn, 0, jr_g, self.has_v[k] & free_c[kn]),
        ]

    def factor(self, c: FloatArray, v: FloatArray, eqs: FloatArray) -> BandedFactor:
        """Banded LU factor of the whole chain's Jacobian (:meth:`jacobian` of all blocks).

        Parameters
        ----------
        c, v : ndarray, shapes (N, 4), (N, 3)
            The state.
        eqs : ndarray, shape (N, 6)
            :meth:`equations` at this state.

        Raises
        ------
        RuntimeError
            The Jacobian is exactly singular.
        """
        k = np.arange(self.n)
        terms = self._terms(c, v, k, eqs)
        if self._layout is None:
            self._layout = _BandLayout(self, terms)
        return BandedFactor(self._layout, terms)

    def jacobian(
        self, c: FloatArray, v: FloatArray, blocks: IntArray, eqs: FloatArray
    ) -> sp.csc_matrix:
        """Jacobian of the equations of ``blocks`` w.r.t. the unknowns of ``blocks``.

        Parameters
        ----------
        c, v : ndarray, shapes (N, 4), (N, 3)
            The state.
        blocks : ndarray of int, shape (K,)
            Sorted distinct block indices; unknowns of other blocks are held fixed.
        eqs : ndarray, shape (K, 6)
            :meth:`equations` of ``blocks`` at this state.

        Returns
        -------
        scipy.sparse.csc_matrix, shape (6K, 6K)
            Row ``6i + s`` is equation slot ``s`` of ``blocks[i]``, column
            ``6j + s`` unknown slot ``s`` of ``blocks[j]`` (0-2 control rotation,
            3-5 increment); slots a block does not have are identity.
        """
        k = blocks
        nk = len(k)
        pos = np.full(self.n, -1, dtype=np.intp)
        pos[k] = np.arange(nk)
        terms = self._terms(c, v, k, eqs)
        ri: list[IntArray] = []
        ci: list[IntArray] = []
        vals: list[FloatArray] = []
        three = np.arange(3)
        for off_r, col_block, off_c, mats, valid in terms:
            cp = pos[col_block]
            keep = valid & (cp >= 0)
            rows = 6 * np.nonzero(keep)[0][:, None] + off_r + three  # (K', 3)
            cols = 6 * cp[keep][:, None] + off_c + three
            ri.append(np.repeat(rows, 3, axis=1).reshape(-1))
            ci.append(np.tile(cols, (1, 3)).reshape(-1))
            vals.append(mats[keep].reshape(-1))
        # identity for the slots a block does not have
        slots = np.stack(
            [~self.has_r[k], ~self.has_r[k], ~self.has_r[k], ~self.has_v[k], ~self.has_v[k],
             ~self.has_v[k]], axis=1,
        )
        dummy = np.nonzero(slots.reshape(-1))[0]
        ri.append(dummy)
        ci.append(dummy)
        vals.append(np.ones(len(dummy)))
        size = 6 * nk
        return sp.csc_matrix(
            (np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))), shape=(size, size)
        )

    def step(
        self, c: FloatArray, v: FloatArray, blocks: IntArray, delta: FloatArray, scale: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """The state moved by ``scale * delta`` (K, 6) on ``blocks``, others unchanged."""
        c2, v2 = c.copy(), v.copy()
        d = scale[:, None] * delta
        moved = quat.mul(c[blocks], quat.exp(0.5 * d[:, :3]))
        c2[blocks] = moved / np.linalg.norm(moved, axis=1, keepdims=True)
        v2[blocks] = v[blocks] + d[:, 3:]
        return c2, v2


class _BandLayout:
    """Where each Jacobian entry of a whole chain goes: LAPACK band storage and a border.

    In the interleaved order a chain's matrix is banded. A loop's is banded
    too except for its corners (the first knot's residual depends on the last
    block, the last consistency on the first control): its last block is
    kept as a border of 6 rows and columns, eliminated by a 6x6 Schur
    complement, so the band stays as narrow as a chain's.
    """

    def __init__(
        self,
        system: BlockSystem,
        terms: list[tuple[int, IntArray, int, FloatArray, BoolArray]],
    ) -> None:
        size = 6 * system.n
        self.border = 6 if system.closed else 0
        inner = size - self.border
        self.inner = inner
        three = np.arange(3)
        k = np.arange(system.n)
        self.valid: list[IntArray | None] = []
        self.pick: list[tuple[BoolArray, BoolArray, BoolArray, BoolArray]] = []
        rows, cols = [], []
        for off_r, col_block, off_c, _mats, valid in terms:  # valid: fixed by the layout
            r = 6 * k[valid, None] + off_r + three  # (N', 3)
            c = 6 * col_block[valid, None] + off_c + three
            row = np.repeat(r, 3, axis=1).reshape(-1)
            col = np.tile(c, (1, 3)).reshape(-1)
            band = (row < inner) & (col < inner)
            self.valid.append(None if np.all(valid) else np.flatnonzero(valid))
            self.pick.append(
                (band, (row < inner) & ~band, (col < inner) & ~band, ~band & (row >= inner)
                 & (col >= inner))
            )
            rows.append(row)
            cols.append(col)
        band_r = np.concatenate([r[p[0]] for r, p in zip(rows, self.pick, strict=True)])
        band_c = np.concatenate([c[p[0]] for c, p in zip(cols, self.pick, strict=True)])
        self.kl = int(max(0, np.max(band_r - band_c)))
        self.ku = int(max(0, np.max(band_c - band_r)))
        height = 2 * self.kl + self.ku + 1
        self.shape = (height, inner)
        # band entries: Fortran order (LAPACK's), as the flat index of its C-order transpose
        self.flat: list[IntArray] = []
        self.e_at: list[IntArray] = []  # E (inner, 6): rows of the band, border columns
        self.f_at: list[IntArray] = []  # F (6, inner)
        self.d_at: list[IntArray] = []  # D (6, 6)
        for r, c, (band, e, f, d) in zip(rows, cols, self.pick, strict=True):
            self.flat.append(c[band] * height + self.kl + self.ku + r[band] - c[band])
            self.e_at.append(r[e] * 6 + (c[e] - inner))
            self.f_at.append((r[f] - inner) * inner + c[f])
            self.d_at.append((r[d] - inner) * 6 + (c[d] - inner))
        # index arrays: faster than the masks when filling
        self.picks: list[tuple[IntArray, ...]] = [
            tuple(np.flatnonzero(m) for m in p) for p in self.pick
        ]
        missing = np.stack([~system.has_r] * 3 + [~system.has_v] * 3, axis=1).reshape(-1)
        d_idx = np.nonzero(missing)[0]  # none in a loop
        self.dummy: IntArray = d_idx * height + self.kl + self.ku


class BandedFactor:
    """LU factor (LAPACK ``gbtrf``, partial pivoting) of a whole chain's Jacobian.

    O(N) in time and memory; a loop's border is eliminated through its 6x6
    Schur complement. See :meth:`BlockSystem.factor`.
    """

    def __init__(
        self,
        layout: _BandLayout,
        terms: list[tuple[int, IntArray, int, FloatArray, BoolArray]],
    ) -> None:
        inner, nb6 = layout.inner, layout.border
        ab_t = np.zeros(layout.shape[::-1])  # C order of the transpose = Fortran order
        flat = ab_t.reshape(-1)
        e = np.zeros(inner * nb6)
        f = np.zeros(nb6 * inner)
        d = np.zeros(nb6 * nb6)
        for (_r, _b, _c, mats, _v), valid, pick, idx, e_at, f_at, d_at in zip(
            terms, layout.valid, layout.picks, layout.flat, layout.e_at, layout.f_at,
            layout.d_at, strict=True,
        ):
            # (the terms' entries are distinct from 8 blocks on, so plain stores do)
            vals = mats.reshape(-1) if valid is None else mats.reshape(-1, 9)[valid].reshape(-1)
            if nb6:
                flat[idx] = vals[pick[0]]
                e[e_at] = vals[pick[1]]
                f[f_at] = vals[pick[2]]
                d[d_at] = vals[pick[3]]
            else:  # a chain: all in the band
                flat[idx] = vals
        flat[layout.dummy] = 1.0
        self._lu, self._piv, info = lapack.dgbtrf(ab_t.T, layout.kl, layout.ku, overwrite_ab=1)
        if info > 0:
            raise RuntimeError("singular matrix")
        self._layout = layout
        if nb6:
            self._z = self._band_solve(e.reshape(inner, nb6))  # B^-1 E
            self._f = f.reshape(nb6, inner)
            schur = d.reshape(nb6, nb6) - self._f @ self._z
            self._s_lu, self._s_piv, info = lapack.dgetrf(schur)
            if info > 0:
                raise RuntimeError("singular matrix")

    def _band_solve(self, rhs: FloatArray) -> FloatArray:
        lay = self._layout
        x, _info = lapack.dgbtrs(self._lu, lay.kl, lay.ku, rhs, self._piv)
        out: FloatArray = np.asarray(x, dtype=np.float64)
        return out

    def solve(self, rhs: FloatArray) -> FloatArray:
        """Solution of ``jacobian x = rhs`` for ``rhs`` of shape (6N,)."""
        lay = self._layout
        if not lay.border:
            return self._band_solve(rhs)
        y = self._band_solve(rhs[: lay.inner])
        x2, _info = lapack.dgetrs(self._s_lu, self._s_piv, rhs[lay.inner:] - self._f @ y)
        out: FloatArray = np.concatenate([y - self._z @ x2, x2])
        return out
