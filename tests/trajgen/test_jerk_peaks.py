"""The peak measurements behind jerk-limited timing (trajgen.timing.peaks, profiles)."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from trajgen.limits import Limits
from trajgen.splines import CumulativeBSpline
from trajgen.timing.arclength import arc_length_path
from trajgen.timing.grid import jumps, magnitude, make_grid, path_data
from trajgen.timing.peaks import JetTable, breakpoints, exact_peaks
from trajgen.timing.profiles import Filtered, Pieces, combine
from trajgen.timing.solver import solve


def key_chain(n: int, seed: int, spread: float) -> Rotation:
    rng = np.random.default_rng(seed)
    base = Rotation.from_rotvec(rng.normal(size=3))
    v = rng.normal(size=(n, 3))
    v *= (spread * rng.uniform(0.3, 1.0, n) / np.linalg.norm(v, axis=1))[:, None]
    return base * Rotation.from_rotvec(v)


def setup(seed: int, n: int, closed: bool, grid: int | None, width: float, per_axis: bool):
    path = CumulativeBSpline.interpolate(key_chain(n, seed, 0.6), closed=closed)
    lim = Limits(1.0, 2.0, per_axis=per_axis)
    data = path_data(path, make_grid(path, grid), third=True)
    sol = solve(path, data, lim, jumps(data)[0])
    raw = Pieces.from_grid(sol.data.s, sol.x, 0.0, path.period if closed else None)
    f = Filtered(raw, width)
    return path, data, raw, f


cases = st.tuples(
    st.integers(0, 2**31 - 1),
    st.integers(3, 6),
    st.booleans(),
    st.sampled_from([None, 300]),
    st.floats(0.02, 1.0),
    st.booleans(),
)


@settings(max_examples=25, deadline=None)
@given(cases)
def test_filtered_sides_are_the_one_sided_limits(case: tuple) -> None:
    _, _, raw, f = setup(*case)
    b = breakpoints(f, np.concatenate([raw.t, raw.t + f.w]))
    s, sd, sdd, right, left = f.sides(b)
    eps = 1e-7 * f.duration
    inner = b[1:-1]  # the ends of an open profile have no outside
    after = f.eval(inner + eps)
    before = f.eval(inner - eps)
    at = f.eval(inner)
    for got, want in ((s, at[0]), (sd, at[1]), (sdd, at[2])):
        assert np.allclose(got[1:-1], want, rtol=1e-9, atol=1e-9 * np.max(np.abs(want)))
    scale = np.max(np.abs(right)) + 1e-300
    apart = np.minimum(np.diff(b)[:-1], np.diff(b)[1:]) > 2.0 * eps  # no breakpoint within eps
    assert np.max(np.abs(right[1:-1] - after[3])[apart]) <= 1e-6 * scale
    assert np.max(np.abs(left[1:-1] - before[3])[apart]) <= 1e-6 * scale


@settings(max_examples=20, deadline=None)
@given(cases)
def test_exact_peaks_bound_a_dense_sample(case: tuple) -> None:
    """Screened on the table or not, the peaks are those of a dense sample (or above)."""
    path, data, raw, f = setup(*case)
    per_axis = case[-1]
    breaks = np.concatenate([raw.t, raw.t + f.w])
    plain = exact_peaks(path, f, per_axis, breaks)
    screened = exact_peaks(path, f, per_axis, breaks, JetTable(path, data))
    assert np.allclose(screened, plain, rtol=1e-12)
    t = f.start + np.linspace(0.0, f.duration, 200_001)
    _, w, a, j = combine(path, *f.eval(t))
    dense = [float(np.max(magnitude(x, per_axis))) for x in (w, a, j)]
    for got, want in zip(plain, dense, strict=True):
        assert got >= want * (1.0 - 1e-6)
        assert got <= want * 1.05 + 1e-9  # and not wildly above (a real peak)


@settings(max_examples=20, deadline=None)
@given(cases)
def test_jet_table_error_is_measured(case: tuple) -> None:
    """The table's recorded error bounds its interpolation error (x2) on random parameters."""
    path, data, _, _ = setup(*case)
    table = JetTable(path, data)
    rng = np.random.default_rng(case[0])
    lo, hi = path.domain
    s = rng.uniform(lo, hi, 5000)
    g, gp, gpp, i = table.jet(s)
    _, eg, egp, egpp = path.evaluate(s, 3)
    for approx, exact, err in ((g, eg, table.error[0]), (gp, egp, table.error[1]),
                               (gpp, egpp, table.error[2])):
        scale = float(np.max(np.linalg.norm(exact, axis=1)))
        assert np.all(np.linalg.norm(approx - exact, axis=1) <= 2.0 * err[i] + 1e-9 * scale)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(5.0, 80.0), min_size=2, max_size=5), st.booleans())
def test_arc_length_path_one_sided_at_its_knots(steps: list[float], interpolate: bool) -> None:
    """At a knot, side="left" / "right" give the limits from that side (where the map's
    derivatives jump: it matches the base path's one-sided ones)."""
    axis = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    angles = np.radians(np.concatenate([[0.0], np.cumsum(steps)]))
    keys = Rotation.from_rotvec(angles[:, None] * axis)
    base = CumulativeBSpline.interpolate(keys) if interpolate else CumulativeBSpline(keys)
    path = arc_length_path(base)
    assume(path is not None)
    assert path is not None
    knots = path.knots[1:-1]
    for side in ("left", "right"):
        _, w, a, j = path.evaluate(knots, 3, side=side)
        # |omega| = 1 per unit angle, so no acceleration and no jerk (to the map's fit;
        # the wrong side's map with the base's other-side jerk gave |jerk| ~ 1-5)
        assert np.allclose(np.linalg.norm(w, axis=1), 1.0, atol=1e-6)
        assert np.max(np.linalg.norm(a, axis=1)) <= 1e-3
        assert np.max(np.linalg.norm(j, axis=1)) <= 1e-2


@settings(max_examples=25, deadline=None)
@given(cases)
def test_trial_peaks_are_the_table_peaks_at_the_breakpoints(case: tuple) -> None:
    """The filter-width search's shortcut measures what the general evaluation measures."""
    path, data, raw, f = setup(*case)
    table = JetTable(path, data)
    per_axis = case[-1]
    want = table.peaks(f, np.concatenate([raw.t, raw.t + f.w]), per_axis)
    got = table.trial_peaks(raw, f.w, per_axis)
    np.testing.assert_allclose(got, want, rtol=1e-9)


def _exact_filtered_position(raw: Pieces, w: float, t: float) -> float:
    """(1/w) * integral of raw's s over [t - w, t], in exact rational arithmetic."""
    from bisect import bisect_right
    from fractions import Fraction as F

    tt = [F(x) for x in raw.t]
    coef = [[F(x) for x in c] for c in (raw.p, raw.v, raw.a, raw.j)]
    run = [F(0)]
    for i in range(len(tt) - 1):
        d = tt[i + 1] - tt[i]
        p, v, a, j = (c[i] for c in coef)
        run.append(run[-1] + p * d + v * d**2 / 2 + a * d**3 / 6 + j * d**4 / 24)
    period = tt[-1] - tt[0]
    shift = F(raw.shift) if raw.shift is not None else F(0)

    def big(x: F) -> F:
        m = 0
        if raw.shift is not None:
            while x < tt[0]:
                x, m = x + period, m - 1
            while x >= tt[-1]:
                x, m = x - period, m + 1
        if raw.shift is None and not tt[0] <= x < tt[-1]:  # the extensions: a = j = 0
            end = x >= tt[-1]
            d = x - tt[-1 if end else 0]
            p, v = F(raw.p[-1 if end else 0]), F(raw.v[-1 if end else 0])
            return (run[-1] if end else F(0)) + p * d + v * d**2 / 2
        i = min(max(bisect_right(tt, x) - 1, 0), len(tt) - 2)
        d = x - tt[i]
        p, v, a, j = (c[i] for c in coef)
        s0 = run[i] + p * d + v * d**2 / 2 + a * d**3 / 6 + j * d**4 / 24
        return s0 + m * run[-1] + shift * (m * (x - tt[0]) + period * m * (m - 1) / 2)

    return float((big(F(t)) - big(F(t) - F(w))) / F(w))


def test_filtered_position_is_exact_to_round_off() -> None:
    """No jitter from differencing two large running integrals: the box-filtered position
    is within a few ulps of the exact value, across the seam of a loop too (a difference of
    two float running integrals is off by ~1e-14 here, which reads the 5 kHz jerk high)."""
    for closed in (True, False):
        _, _, raw, f = setup(3, 6, closed, None, 0.25, False)
        span = f.duration
        ts = np.concatenate([np.linspace(0.0, 0.4, 23), np.linspace(0.3 * span, 0.9 * span, 23)])
        got = f.position(ts)
        want = np.array([_exact_filtered_position(raw, f.w, float(t)) for t in ts])
        scale = float(np.max(np.abs(want)))
        assert np.max(np.abs(got - want)) < 8 * np.finfo(float).eps * scale
