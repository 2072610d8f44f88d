"""The C2 fit's block system: closed-form Jacobian and the banded factor of a chain."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from trajgen.c2fit import _initial
from trajgen.c2system import BlockSystem
from trajgen.spline_base import knot_vector
from trajgen.splines import _bspline_coeffs, _knot_betas


def system(n: int, closed: bool, seed: int, uneven: bool) -> BlockSystem:
    keys = Rotation.random(n, random_state=seed).as_quat()
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(0.6, 1.5, n + closed)) if uneven else None
    knots, _ = knot_vector(times, n, closed)
    return BlockSystem(keys, _knot_betas(_bspline_coeffs(knots, closed), closed), closed)


def state(s: BlockSystem, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Controls and increments away from any solution, increments up to ~2 turns."""
    rng = np.random.default_rng(seed + 1)
    c = Rotation.random(s.n, random_state=seed + 2).as_quat()
    if not s.closed:
        c[[0, -1]] = s.target[[0, -1]]
    v = rng.normal(size=(s.n, 3)) * 1.5
    v[~s.has_v] = 0.0
    return c, v


@settings(max_examples=25, deadline=None)
@given(st.integers(3, 10), st.booleans(), st.integers(0, 2**31), st.booleans())
def test_jacobian_matches_finite_differences(
    n: int, closed: bool, seed: int, uneven: bool
) -> None:
    s = system(n, closed, seed, uneven)
    c, v = state(s, seed)
    blocks = np.arange(n)
    eqs = s.equations(c, v)
    jac = s.jacobian(c, v, blocks, eqs).toarray()
    h = 1e-6
    ones = np.ones(n)
    for j in range(n):
        for slot in range(6):
            if (slot < 3 and not s.has_r[j]) or (slot >= 3 and not s.has_v[j]):
                # a slot the block does not have: an identity row and column
                assert jac[6 * j + slot, 6 * j + slot] == 1.0
                continue
            d = np.zeros((n, 6))
            d[j, slot] = h
            c2, v2 = s.step(c, v, blocks, d, ones)
            fd = ((s.equations(c2, v2) - eqs) / h).reshape(-1)
            assert np.allclose(jac[:, 6 * j + slot], fd, atol=2e-5, rtol=1e-5)


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("n", [8, 9, 31])
def test_banded_factor_solves_the_jacobian(n: int, closed: bool) -> None:
    s = system(n, closed, n, uneven=True)
    c, v = _initial(s, np.stack([s.b1, s.b2], axis=1))
    eqs = s.equations(c, v)
    jac = s.jacobian(c, v, np.arange(n), eqs)
    rhs = np.random.default_rng(n).normal(size=6 * n)
    x = s.factor(c, v, eqs).solve(rhs)
    assert np.max(np.abs(jac @ x - rhs)) <= 1e-10 * max(1.0, float(np.max(np.abs(x))))


def test_subset_jacobian_is_the_submatrix() -> None:
    s = system(12, True, 3, uneven=False)
    c, v = state(s, 3)
    full = s.jacobian(c, v, np.arange(12), s.equations(c, v)).toarray()
    sub = np.array([0, 1, 2, 7, 11])
    part = s.jacobian(c, v, sub, s.equations(c, v, sub)).toarray()
    idx = (6 * sub[:, None] + np.arange(6)).reshape(-1)
    assert np.array_equal(part, full[np.ix_(idx, idx)])
