"""Continuous rotation vectors: the form UR controllers interpolate (pure math)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = ["continuous_rotvec"]

FloatArray = NDArray[np.float64]


def continuous_rotvec(
    quat_xyzw: ArrayLike | Rotation, previous: ArrayLike | None = None
) -> FloatArray:
    """Rotation vectors (rad) that never jump between consecutive samples.

    Each sample picks, among the equivalent vectors ``axis * (angle + 2 pi k)``
    (any integer ``k``), the one closest to the previous sample's, so a motion
    through 180 degrees, a full turn or several turns stays continuous (as a UR
    controller's ``servoL`` interpolation expects). The first sample is the one
    closest to `previous` (default: scipy's, angle in ``[0, pi]``), and so is
    every sample with ``k = 0``.

    Parameters
    ----------
    quat_xyzw : array_like, shape (M, 4), or scipy.spatial.transform.Rotation
    previous : array_like, shape (3,), optional
        The vector just before the first sample (e.g. the last one sent).

    Returns
    -------
    ndarray, shape (M, 3)
    """
    rotations = (
        quat_xyzw
        if isinstance(quat_xyzw, Rotation)
        else Rotation.from_quat(np.asarray(quat_xyzw, dtype=np.float64))
    )
    rv = np.asarray(rotations.as_rotvec(), dtype=np.float64).reshape(-1, 3)
    out: FloatArray = rv.copy()
    angle = np.linalg.norm(rv, axis=1)
    before = None if previous is None else np.asarray(previous, dtype=np.float64).reshape(3)
    start = 0
    if before is not None and len(rv):
        _pick(out, rv, angle, 0, before)
        start = 1
    if len(rv) - start >= _VECTORISED and _unwrapped(out, rv, angle, start):
        return out
    for i in range(start, len(rv)):
        _pick(out, rv, angle, i, out[i - 1] if i else None)
    return out


#: Samples from which the whole chain is taken in one vectorised pass (checked against the
#: sample-by-sample rule, which runs wherever the check fails).
_VECTORISED = 16
_TWO_PI = 2.0 * math.pi


def _unwrapped(out: FloatArray, rv: FloatArray, angle: FloatArray, start: int) -> bool:
    """Rows ``start:`` of `out` in one pass: the turns ``k`` of each sample from the unwrapped
    angle along a sign-continuous axis, accepted only if every ``k`` is the one the
    sample-by-sample rule picks (then the rows are its floats: the same operations). False
    (and `out` untouched) when a sample is the identity or a ``k`` is not certain."""
    a = angle[start:]
    if len(a) < 2 or not (a >= 1e-12).all():
        return False
    axis = rv[start:] / a[:, None]
    flips = np.where((axis[1:] * axis[:-1]).sum(axis=1) < 0.0, -1.0, 1.0)
    sign = np.concatenate([[1.0], np.cumprod(flips)])
    if start:  # continue from the row before (already picked)
        prev = out[start - 1]
        k0 = round((float(axis[0] @ prev) - float(a[0])) / _TWO_PI)
    else:
        k0 = 0
    phi = np.unwrap(sign * a, period=_TWO_PI) + _TWO_PI * k0
    k = np.rint((sign * phi - a) / _TWO_PI)
    if k[0] != k0:
        return False
    chosen = np.where((k != 0.0)[:, None], axis * (a + _TWO_PI * k)[:, None], rv[start:])
    # the rule, for every row after the first, from the row before as chosen
    x = ((axis[1:] * chosen[:-1]).sum(axis=1) - a[1:]) / _TWO_PI
    if not (np.abs(np.abs(x - np.floor(x)) - 0.5) > 1e-9).all():
        return False  # within round-off of a half turn: let the rule decide
    if not np.array_equal(np.round(x), k[1:]):
        return False
    out[start:] = chosen
    return True


def _pick(out: FloatArray, rv: FloatArray, angle: FloatArray, i: int,
          prev: FloatArray | None) -> None:
    """Row `i` of `out`: the equivalent of ``rv[i]`` closest to `prev` (the rule)."""
    two_pi = _TWO_PI
    if prev is None:
        return
    a = float(angle[i])
    if a < 1e-12:
        # The identity: its equivalents are n * 2 pi k for any unit n; keep the
        # previous direction (a whole number of turns along it).
        p_norm = float(np.linalg.norm(prev))
        turns = round(p_norm / two_pi) if p_norm > 1e-12 else 0
        if turns:
            out[i] = prev * (turns * two_pi / p_norm)
        return
    axis = rv[i] / a
    # |axis * (a + 2 pi k) - prev| is smallest for a + 2 pi k closest to axis . prev.
    k = round((float(axis @ prev) - a) / two_pi)
    if k:
        out[i] = axis * (a + two_pi * k)
