"""continuous_rotvec: the vectorised pass gives the sample-by-sample rule's floats exactly, on
smooth chains through half turns and several turns, with and without a previous vector, and
on chains where it must hand over to the rule (identity samples, jumps)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from trajgen import rotvec
from trajgen.rotvec import continuous_rotvec


def _by_the_rule(quat: npt.NDArray[np.float64], previous: npt.ArrayLike | None
                 ) -> npt.NDArray[np.float64]:
    rv = Rotation.from_quat(quat).as_rotvec().reshape(-1, 3)
    out = rv.copy()
    angle = np.linalg.norm(rv, axis=1)
    before = None if previous is None else np.asarray(previous, dtype=np.float64)
    for i in range(len(rv)):
        rotvec._pick(out, rv, angle, i, out[i - 1] if i else before)
    return out


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(1, 400), turns=st.floats(0.0, 6.0),
       with_previous=st.booleans(), jumps=st.booleans(), identity=st.booleans())
def test_vectorised_chain_is_the_rule(seed: int, m: int, turns: float, with_previous: bool,
                                      jumps: bool, identity: bool) -> None:
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    wobble = rng.normal(size=(m, 3)) * 0.02
    angle = np.linspace(0.0, turns * 2 * math.pi, m) + rng.uniform(-math.pi, math.pi)
    vectors = angle[:, None] * axis + np.cumsum(wobble, axis=0)
    if jumps and m > 3:
        vectors[rng.integers(1, m, size=2)] = rng.normal(size=(2, 3)) * 2.0
    quat = Rotation.from_rotvec(vectors).as_quat()
    if identity and m > 3:
        quat[rng.integers(0, m)] = [0.0, 0.0, 0.0, 1.0]
    quat *= np.where(rng.random(m) < 0.5, -1.0, 1.0)[:, None]  # either sign
    previous = vectors[0] + rng.normal(size=3) * 0.01 + 2 * math.pi * axis if with_previous \
        else None
    got = continuous_rotvec(quat, previous)
    assert np.array_equal(got, _by_the_rule(quat, previous))


def test_a_long_sweep_through_half_turns_is_continuous() -> None:
    t = np.linspace(0.0, 1.0, 5000)
    rotation = Rotation.from_euler("xyz", np.column_stack(
        [np.pi + 0.35 * np.sin(2 * np.pi * t), 0.35 * np.cos(2 * np.pi * t), np.full_like(t, 0.5)]))
    quat = rotation.as_quat()
    out = continuous_rotvec(quat)
    assert np.max(np.linalg.norm(np.diff(out, axis=0), axis=1)) < 0.01
    assert np.array_equal(out, _by_the_rule(quat, None))
