"""Spline core: interpolation, closed-form derivatives, continuity, seams, bad input."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from trajgen import CatmullRom, CumulativeBSpline, KochanekBartels
from trajgen.splines import QuaternionSpline

FD_STEP = 1e-5


@dataclass
class Case:
    keys: Rotation
    closed: bool
    times: np.ndarray | None
    tension: np.ndarray
    bias: np.ndarray
    continuity: np.ndarray


@st.composite
def cases(draw: st.DrawFn, *, corners: bool = False, max_step: float = 0.8,
          spans: tuple[float, float] = (0.3, 2.0)) -> Case:
    n = draw(st.integers(2, 7))
    closed = draw(st.booleans())
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    steps = rng.normal(scale=draw(st.floats(0.05, max_step)), size=(n, 3))
    keys = Rotation.from_rotvec(np.cumsum(steps, axis=0))
    if closed and n > 2:
        # keep the closing step short too, so no pair of neighbours is ambiguous
        keys = Rotation.from_rotvec(np.cumsum(steps, axis=0) - np.linspace(0, 1, n)[:, None]
                                    * np.cumsum(steps, axis=0)[-1])
    times = None
    if draw(st.booleans()):
        times = np.cumsum(rng.uniform(*spans, size=n + (1 if closed else 0)))
    scale = 0.9
    tension = rng.uniform(-scale, scale, n)
    bias = rng.uniform(-scale, scale, n)
    continuity = rng.uniform(-scale, scale, n) if corners else np.zeros(n)
    return Case(keys, closed, times, tension, bias, continuity)


def build(case: Case, family: str) -> QuaternionSpline:
    if family == "kb":
        return KochanekBartels(case.keys, case.times, tension=case.tension, bias=case.bias,
                               continuity=case.continuity, closed=case.closed)
    if family == "cr":
        return CatmullRom(case.keys, case.times, tension=case.tension, closed=case.closed)
    return CumulativeBSpline(case.keys, case.times, closed=case.closed)


def interior_samples(spline: QuaternionSpline, per_segment: int = 5) -> np.ndarray:
    k = spline.knots
    frac = np.linspace(0.1, 0.9, per_segment)
    return (k[:-1, None] + frac[None] * np.diff(k)[:, None]).ravel()


def key_params(spline: QuaternionSpline) -> np.ndarray:
    return spline.knots[:-1] if spline.closed else spline.knots


# ------------------------------------------------------------------ interpolation


@settings(max_examples=40, deadline=None)
@given(cases(corners=True), st.sampled_from(["kb", "cr"]))
def test_keys_interpolated_and_unit_norm(case: Case, family: str) -> None:
    spline = build(case, family)
    got = spline(key_params(spline))
    assert np.max((got * case.keys.inv()).magnitude()) <= 1e-12
    q = spline.quat_xyzw(np.linspace(*spline.domain, 301))
    assert np.max(np.abs(np.linalg.norm(q, axis=1) - 1.0)) <= 1e-12


def test_single_scalar_evaluation() -> None:
    spline = CatmullRom(Rotation.from_euler("z", np.array([0, 30, 60, 90])[:, None], degrees=True))
    r = spline(1.5)
    assert isinstance(r, Rotation) and r.single
    assert spline(1.5, 1).shape == (3,)
    assert spline([1.5], 1).shape == (1, 3)


def test_catmull_rom_agrees_with_kochanek_bartels() -> None:
    keys = Rotation.random(6, random_state=11)
    s = np.linspace(0, 6, 97)
    for tension in (0.0, 0.5, 1.0, -1.0):
        cr = CatmullRom(keys, tension=tension, closed=True)
        kb = KochanekBartels(keys, tension=tension, bias=0.0, continuity=0.0, closed=True)
        for order in (1, 2, 3):
            assert np.array_equal(cr(s, order), kb(s, order))


# --------------------------------------------------------------- derivatives (FD)


def fd_check(spline: QuaternionSpline, frame: str) -> None:
    s = interior_samples(spline)
    h = FD_STEP * float(np.min(np.diff(spline.knots)))
    r_p, r_m = spline(s + h), spline(s - h)
    omega = spline(s, 1, frame=frame)
    rel = (r_p * r_m.inv()).as_rotvec() if frame == "world" else (r_m.inv() * r_p).as_rotvec()
    fd = rel / (2 * h)
    scale = max(1.0, float(np.max(np.abs(omega))))
    assert np.max(np.abs(omega - fd)) <= 1e-6 * scale
    for order in (2, 3):
        d = spline(s, order, frame=frame)
        d_p = spline(s + h, order - 1, frame=frame)
        fd = (d_p - spline(s - h, order - 1, frame=frame)) / (2 * h)
        scale = max(1.0, float(np.max(np.abs(d))))
        assert np.max(np.abs(d - fd)) <= 1e-6 * scale, (order, frame)


@settings(max_examples=40, deadline=None)
@given(cases(corners=True), st.sampled_from(["kb", "cr", "bs"]), st.sampled_from(["world", "body"]))
def test_derivatives_match_finite_differences(case: Case, family: str, frame: str) -> None:
    fd_check(build(case, family), frame)


@settings(max_examples=30, deadline=None)
@given(cases(corners=True), st.sampled_from(["kb", "bs"]))
def test_world_and_body_frames_consistent(case: Case, family: str) -> None:
    spline = build(case, family)
    s = np.linspace(*spline.domain, 53)
    quat, *world = spline.evaluate(s, 3)
    _, *body = spline.evaluate(s, 3, frame="body")
    r = Rotation.from_quat(quat)
    assert np.allclose(r.apply(body[0]), world[0], atol=1e-12)
    assert np.allclose(r.apply(body[1]), world[1], atol=1e-11)
    # body jerk = R^T jerk_w - omega_b x alpha_b
    assert np.allclose(r.apply(body[2] + np.cross(body[0], body[1])), world[2], atol=1e-9)
    # evaluate() and __call__ agree
    for order in (1, 2, 3):
        assert np.array_equal(spline(s, order), world[order - 1])


# -------------------------------------------------------------------- continuity


def jump(spline: QuaternionSpline, s: np.ndarray, order: int) -> float:
    left = spline(s, order, side="left")
    right = spline(s, order, side="right")
    # relative to the curve's typical magnitude of that derivative
    typical = spline(interior_samples(spline, 9), order)
    scale = max(1e-300, float(np.max(np.linalg.norm(typical, axis=1))))
    return float(np.max(np.linalg.norm(left - right, axis=1)) / scale)


def inner_knots(spline: QuaternionSpline) -> np.ndarray:
    return spline.knots[:-1] if spline.closed else spline.knots[1:-1]


@settings(max_examples=40, deadline=None)
@given(cases(), st.sampled_from(["kb", "cr"]))
def test_angular_velocity_continuous_at_keys_and_seam(case: Case, family: str) -> None:
    spline = build(case, family)
    knots = inner_knots(spline)
    if len(knots):
        assert jump(spline, knots, 1) <= 1e-9


def test_continuity_makes_a_corner() -> None:
    keys = Rotation.from_euler("xyz", [[0, 0, 0], [40, 10, 0], [60, 50, 20], [10, 80, 0]],
                               degrees=True)
    spline = KochanekBartels(keys, continuity=[0, 0.5, -0.5, 0], closed=True)
    assert jump(spline, np.array([1.0]), 1) > 0.05
    assert jump(spline, np.array([2.0]), 1) > 0.05
    assert jump(spline, np.array([0.0]), 1) <= 1e-9  # continuity 0 there


def test_kochanek_bartels_acceleration_jumps_at_keys() -> None:
    keys = Rotation.random(5, random_state=5)
    spline = CatmullRom(keys, closed=True)
    assert jump(spline, spline.knots[:-1], 2) > 1e-3  # C1 only: documented


@settings(max_examples=40, deadline=None)
@given(cases())
def test_bspline_c2_at_knots_and_seam(case: Case) -> None:
    spline = build(case, "bs")
    knots = inner_knots(spline)
    if len(knots):
        assert jump(spline, knots, 1) <= 1e-9
        assert jump(spline, knots, 2) <= 1e-9


def test_seam_sign_flip_is_continuous() -> None:
    # four 90-degree steps about z: the sign-aligned chain returns as -q0
    keys = Rotation.from_euler("z", np.array([0, 90, 180, 270])[:, None], degrees=True)
    q = keys.as_quat()
    assert np.dot(q[0], -q[3]) > 0  # a consistent chain would end at -q0
    for spline in (CatmullRom(keys, closed=True), CumulativeBSpline(keys, closed=True),
                   CumulativeBSpline.interpolate(keys, closed=True)):
        eps = 1e-9
        a, b = spline(4.0 - eps), spline(4.0 + eps)
        assert (a.inv() * b).magnitude() < 1e-8
        assert np.allclose(spline(4.0, 1, side="left"), spline(0.0, 1), atol=1e-12)
        # wraps: any s
        assert (spline(-3.25) * spline(0.75).inv()).magnitude() < 1e-12
        # constant rate about z
        omega = spline(np.linspace(0, 4, 41), 1)
        assert np.allclose(omega[:, :2], 0, atol=1e-12)
        assert np.allclose(omega[:, 2], np.pi / 2, rtol=1e-9)


def test_uneven_times_keep_speed_continuous() -> None:
    keys = Rotation.from_euler("xyz", [[0, 0, 0], [30, 0, 0], [30, 40, 0], [0, 40, 30], [0, 0, 60]],
                               degrees=True)
    times = [0.0, 0.5, 2.5, 3.0, 6.0]
    spline = KochanekBartels(keys, times, tension=0.2, bias=0.3)
    assert jump(spline, np.array(times[1:-1]), 1) <= 1e-9
    assert np.max((spline(times) * keys.inv()).magnitude()) <= 1e-12


# --------------------------------------------------------------- tension = 1


def test_tension_one_is_slerp_arcs() -> None:
    keys = Rotation.random(5, random_state=7)
    spline = CatmullRom(keys, tension=1.0, closed=True)
    for k in range(5):
        u = np.linspace(0, 1, 21)
        got = spline(k + u)
        pair = Rotation.concatenate([keys[k], keys[(k + 1) % 5]])
        # the segment is the geodesic arc, eased: find the arc parameter and compare
        rel = (keys[k].inv() * got).as_rotvec()
        full = (keys[k].inv() * keys[(k + 1) % 5]).as_rotvec()
        frac = np.clip(np.linalg.norm(rel, axis=1) / np.linalg.norm(full), 0.0, 1.0)
        expected = Slerp([0, 1], pair)(frac)
        assert np.max((got * expected.inv()).magnitude()) <= 1e-12
        assert np.allclose(frac, 3 * u**2 - 2 * u**3, atol=1e-12)  # H01 easing


# ------------------------------------------------------------------ B-spline


@settings(max_examples=30, deadline=None)
@given(cases(max_step=0.3, spans=(0.6, 1.5)))
def test_bspline_interpolate_passes_through_keys(case: Case) -> None:
    # smooth key sequences (steps of ~30 degrees, spans within 2.5x): documented to converge
    spline = CumulativeBSpline.interpolate(case.keys, case.times, closed=case.closed)
    got = spline(key_params(spline))
    assert np.max((got * case.keys.inv()).magnitude()) <= 1e-12
    assert len(spline.controls) == len(case.keys)
    fd_check(spline, "world")


def test_open_bspline_starts_and_ends_at_end_controls() -> None:
    ctrl = Rotation.random(5, random_state=9)
    ctrl = Rotation.from_rotvec(0.3 * ctrl.as_rotvec())
    spline = CumulativeBSpline(ctrl)
    ends = spline([0.0, 4.0])
    assert (ends[0] * ctrl[0].inv()).magnitude() < 1e-12
    assert (ends[1] * ctrl[4].inv()).magnitude() < 1e-12


def test_bspline_interpolate_zig_zag_of_large_steps() -> None:
    # zig-zag of 150-degree steps about x: the C2 interpolant's controls overshoot to
    # -150 and 300 degrees (control steps of 450 degrees, beyond a half and a full
    # turn), which only free control increments can express (issue 16). On one axis
    # the cumulative form is the Euclidean B-spline of the angle: the curve stops at
    # every key (the neighbouring controls are equal).
    keys = Rotation.from_euler("x", np.array([0, 150, 0, 150, 0, 150])[:, None], degrees=True)
    spline = CumulativeBSpline.interpolate(keys, closed=True)
    assert np.max((spline(np.arange(6.0)) * keys.inv()).magnitude()) <= 1e-12
    assert np.allclose(np.abs(spline.control_increments[:, 0]), np.radians(450.0), atol=1e-9)
    assert np.allclose(spline(np.arange(6.0), 1), 0.0, atol=1e-9)
    # monotonic between keys: never beyond the keys' range
    angle = spline(np.linspace(0, 1, 101)).as_rotvec()[:, 0]
    assert np.all(np.diff(angle) >= -1e-12) and angle.max() <= np.radians(150.0) + 1e-9


def test_bspline_interpolate_refuses_when_it_cannot_converge() -> None:
    keys = Rotation.random(6, random_state=3)
    steps = np.degrees((keys[:-1].inv() * keys[1:]).magnitude())
    msg = rf"did not converge.*largest key step is {steps.max():.1f} deg.*insert keys"
    with pytest.raises(ValueError, match=msg):
        CumulativeBSpline.interpolate(keys, max_iterations=1)


@settings(max_examples=60, deadline=None)
@given(
    st.one_of(st.integers(2, 12), st.integers(13, 80)),
    st.booleans(),
    st.integers(0, 2**32 - 1),
    st.booleans(),
)
def test_bspline_interpolate_through_random_keys(
    n: int, closed: bool, seed: int, uneven: bool
) -> None:
    # any keys whose neighbours are less than 180 degrees apart (issue 16), uniform
    # knots or spans within 2.5x; short sets and chains long enough for the banded
    # factor of the whole chain (8 keys and more)
    keys = Rotation.random(n, random_state=seed)
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(0.6, 1.5, n + closed)) if uneven else None
    spline = CumulativeBSpline.interpolate(keys, times, closed=closed)
    got = spline(key_params(spline))
    assert np.max((got * keys.inv()).magnitude()) <= 1e-12
    knots = inner_knots(spline)
    if len(knots):
        assert jump(spline, knots, 1) <= 1e-9
        assert jump(spline, knots, 2) <= 1e-9
    # the increments chain the controls: controls[k] exp(inc[k]) = controls[k + 1]
    c = spline.controls
    nxt = np.arange(1, n + 1) % n if closed else np.arange(1, n)
    chained = c[: len(nxt)] * Rotation.from_rotvec(np.array(spline.control_increments))
    assert np.max((chained * c[nxt].inv()).magnitude()) <= 1e-9
    assert spline.control_increments.shape == (len(nxt), 3)


def test_bspline_interpolate_through_many_random_keys() -> None:
    # 2,000 random keys (about 11% of the steps above 170 degrees), open and closed:
    # through the keys and C2 at every knot
    keys = Rotation.random(2000, random_state=7)
    for closed in (False, True):
        spline = CumulativeBSpline.interpolate(keys, closed=closed)
        assert np.max((spline(key_params(spline)) * keys.inv()).magnitude()) <= 1e-12
        knots = inner_knots(spline)
        assert jump(spline, knots, 1) <= 1e-9
        assert jump(spline, knots, 2) <= 1e-9


# ------------------------------------------------------------------ degenerate


def test_identical_consecutive_keys_give_exact_zero() -> None:
    q = Rotation.from_euler("z", np.array([0, 0, 40, 40])[:, None], degrees=True)
    spline = CatmullRom(q)
    s = np.linspace(0, 3, 31)
    for order in (0, 1, 2, 3):
        v = spline(s, order)
        arr = v.as_quat() if order == 0 else v
        assert np.all(np.isfinite(arr))
    # the constant segment between equal keys 0 and 1 does not move in x, y
    assert np.array_equal(spline(np.linspace(0, 1, 5), 1)[:, :2], np.zeros((5, 2)))


def test_near_antipodal_keys_accepted_but_exact_180_refused() -> None:
    ok = Rotation.from_euler("z", np.array([0, 179.9, 60])[:, None], degrees=True)
    CatmullRom(ok)
    bad = Rotation.from_euler("z", np.array([0, 90, 270])[:, None], degrees=True)
    with pytest.raises(ValueError, match=r"keys 1 and 2 are 180 degrees apart.*insert a key"):
        CatmullRom(bad)


# ------------------------------------------------------------------ properties


def test_properties_and_immutability() -> None:
    keys = Rotation.random(4, random_state=1)
    spline = KochanekBartels(keys, tension=[0, 0.1, 0.2, 0.3], closed=True)
    assert spline.closed and spline.domain == (0.0, 4.0) and spline.period == 4.0
    assert spline.n_segments == 4
    assert np.allclose(spline.tension, [0, 0.1, 0.2, 0.3])
    with pytest.raises(ValueError):
        spline.knots[0] = 5.0
    with pytest.raises(AttributeError):
        spline.foo = 1  # type: ignore[attr-defined]
    assert "4 keys, closed" in repr(spline)
    spline2 = CatmullRom(keys.as_quat() * 3.0)  # arrays are normalised like scipy
    assert np.max((spline2(np.arange(4.0)) * keys.inv()).magnitude()) < 1e-12


# ------------------------------------------------------------------ bad input


def test_bad_input_raises() -> None:
    keys = Rotation.random(4, random_state=0)
    q = keys.as_quat()
    with pytest.raises(ValueError, match="at least 2 keys, got 1"):
        CatmullRom(q[:1])
    with pytest.raises(ValueError, match="at least 2 keys, got a single Rotation"):
        CatmullRom(keys[0])
    with pytest.raises(ValueError, match=r"key 2: quaternion \[nan"):
        CatmullRom(np.where(np.arange(4)[:, None] == 2, np.nan, q))
    with pytest.raises(ValueError, match=r"key 1: quaternion \[inf"):
        CatmullRom(np.where(np.arange(4)[:, None] == 1, np.inf, q))
    with pytest.raises(ValueError, match=r"key 3: .* has zero norm"):
        CatmullRom(np.where(np.arange(4)[:, None] == 3, 0.0, q))
    with pytest.raises(ValueError, match=r"shape \(N, 4\)"):
        CatmullRom(np.zeros((4, 3)))
    with pytest.raises(TypeError, match="scipy Rotation or an"):
        CatmullRom("abc")
    with pytest.raises(ValueError, match=r"tension = 1.5 is outside \[-1, 1\]"):
        CatmullRom(keys, tension=1.5)
    with pytest.raises(ValueError, match=r"bias\[2\] = -2.0 is outside \[-1, 1\]"):
        KochanekBartels(keys, bias=[0, 0, -2, 0])
    with pytest.raises(ValueError, match=r"continuity\[0\] = nan is outside"):
        KochanekBartels(keys, continuity=[np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match=r"tension must be a scalar or have one value per key"):
        KochanekBartels(keys, tension=[0, 0])
    with pytest.raises(TypeError, match="tension must be a number"):
        KochanekBartels(keys, tension="high")
    with pytest.raises(TypeError, match="tension must be a number"):
        KochanekBartels(keys, tension=True)
    with pytest.raises(ValueError, match=r"times\[2\] = 1.0 and times\[3\] = 1.0"):
        CatmullRom(keys, [0, 0.5, 1, 1])
    with pytest.raises(ValueError, match=r"times must have 5 values for a closed curve"):
        CatmullRom(keys, [0, 1, 2, 3], closed=True)
    with pytest.raises(ValueError, match=r"times\[1\] = nan is not finite"):
        CatmullRom(keys, [0, np.nan, 2, 3])
    with pytest.raises(TypeError, match="closed must be True or False"):
        CatmullRom(keys, closed="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="controls 0 and 1 are 180 degrees apart"):
        CumulativeBSpline(Rotation.from_euler("z", np.array([0, 180, 90])[:, None], degrees=True))
    spline = CatmullRom(keys)
    with pytest.raises(ValueError, match=r"s = 3.5 is outside the domain \[0.0, 3.0\]"):
        spline([1.0, 3.5])
    with pytest.raises(ValueError, match=r"s = -0.1 is outside"):
        spline(-0.1, 1)
    with pytest.raises(ValueError, match="s = nan is not finite"):
        spline(np.nan)
    with pytest.raises(ValueError, match="order must be 0, 1, 2 or 3, got 4"):
        spline(1.0, 4)
    with pytest.raises(ValueError, match="frame must be 'world' or 'body', got 'tool'"):
        spline(1.0, 1, frame="tool")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="side must be 'right' or 'left'"):
        spline(1.0, 1, side="up")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="max_order must be"):
        spline.evaluate([1.0], 5)
    with pytest.raises(ValueError, match="tolerance must be > 0"):
        CumulativeBSpline.interpolate(keys, tolerance=0)
