"""Switching a moving loop to a new one: the transition from any sample into a chosen phase.

:func:`plan_switch` takes the state of a running trajectory at one of its samples
(orientation, angular velocity and acceleration) and returns the samples that carry it into a
new trajectory at a phase it picks, so that the old samples before the switch, the transition
and the new loop are one continuous stream.

Direct join (no stop)
    A crossfade in time: both loops keep running and the orientation moves from the old one to
    the new one with a quintic smoothstep weight ``sigma(tau / T)`` (``sigma``, ``sigma'`` and
    ``sigma''`` are 0 at the start and 1, 0, 0 at the end)::

        q(tau) = exp(sigma * log(q_new(t_phi + tau) q_old(t_k + tau)^-1)) q_old(t_k + tau)

    At ``tau = 0`` it *is* the old loop's state (orientation, velocity, acceleration), at
    ``tau = T`` the new loop's, so nothing jumps and, for a jerk-limited pair of loops, the
    acceleration is continuous too. Between them the velocity is a blend of the two loops' plus
    terms in ``sigma'`` and ``sigma''`` times the gap between them; the shortest whole number of
    ticks ``T`` for which the transition (joined with its neighbouring samples) verifies within
    the *stricter* of the old and new limits is used. The angular derivatives are those of the
    orientation function, by a 5-point stencil in the tangent space at each time (``omega =
    r'``, ``alpha = r''``, ``jerk = r''' + r' x r'' / 2`` for ``r(u) = log(q(u) q(t)^-1)``).
Through a stop on the path
    When no direct join verifies (the new limits are below the current state, or the loops are
    too far apart for the allowed time), the old loop brakes along its own path to rest
    (``stop_from``, within the stricter limits where it can, else the old ones, which the
    device is following already) and a lead-in from there enters the new loop at the chosen
    phase (:func:`~trajgen.timing.transitions.lead_in`, stricter limits where it can, else the
    new ones).

Phase
    ``"nearest"``: the new sample whose state is closest to the current one, measured as the
    angle between the orientations plus ``|delta omega|^2 / (2 a)`` (the angle it takes to
    match the velocities at the acceleration limit ``a``), so a back-and-forth sweep is entered
    going the same way. ``"same"``: the new sample at the same point of the same path (same
    path parameter), for an edit that changed only the timing (limits or period). ``"auto"``:
    ``"same"`` when both trajectories follow the same path, else ``"nearest"``. An open new
    trajectory is always entered at its start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from trajgen import quaternion as quat
from trajgen.errors import LimitError
from trajgen.limits import Limits
from trajgen.timing.blends import BUMP_AREA, Crossfade, PathBlend, s_derivatives
from trajgen.timing.grid import FloatArray
from trajgen.timing.sources import Joined
from trajgen.timing.timing import Timing
from trajgen.trajectory import Trajectory, TrajectorySource

__all__ = [
    "Crossfade",
    "PathBlend",
    "PhaseChoice",
    "Switch",
    "from_phase",
    "plan_switch",
    "stricter",
]

#: How the new loop's entry phase is chosen (see the module docstring).
PhaseChoice = Literal["nearest", "same", "auto"]

#: Shortest and longest direct joins tried (s); the longest is also capped at two old periods.
MIN_JOIN = 0.05
MAX_JOIN = 4.0
#: Candidate entry phases tried for a direct join (best first by the state distance).
CANDIDATES = 3
#: Resampling factor of the transition's verification (the crossfade is smooth: a coarser
#: resampling than the loops' finds the same peaks, at a fraction of the cost).
OVERSAMPLE = 4
#: Depths of the slow-down during a blend tried in turn (0: both loops at their own speed).
SLOW_DOWNS = (0.0, 0.2, 0.4)
#: Spacing (s) of the first, coarse look at a candidate transition length (at least a tick).
COARSE = 0.01
#: The rough look before the coarse one: every ROUGH-th of its times (a subset of them, so
#: what fails the rough look fails the coarse one), all lengths and slow-downs at once.
ROUGH = 5
#: Later switch ticks tried (evenly over :data:`SEARCH` of the old loop) when no direct join
#: starts at the first one: a join along the same path (cheap to try), and a crossfade
#: between two paths (none: a failed crossfade costs tens of milliseconds per candidate, and
#: the switch goes through a stop at once instead).
SWITCH_TICKS_SAME = 24
SWITCH_TICKS_CROSSFADE = 0
#: How far ahead (s, at most one old period) later switch ticks are looked for by default.
SEARCH = 4.0


@dataclass(frozen=True)
class Switch:
    """A planned switch from one trajectory to another.

    Attributes
    ----------
    transition : Trajectory
        Open, at the common rate, ``t = 0, dt, ...``. Its first sample is the old trajectory's
        state at `index` (it replaces that sample); the sample that follows its last one is
        sample `entry` of the new trajectory.
    index : int
        The old trajectory's (continued) sample index the transition starts at.
    entry : int
        Index of the new trajectory's sample that follows the transition (``0 <= entry <
        len(new)``).
    phase : float
        The entry phase in the new trajectory (s): ``new.t[entry]``.
    kind : {"direct", "via-stop"}
        A direct join while moving, or a stop on the old path and a lead-in.
    limits : Limits
        The limits the transition was verified against.
    """

    transition: Trajectory
    index: int
    entry: int
    phase: float
    kind: Literal["direct", "via-stop"]
    limits: Limits

    @property
    def duration(self) -> float:
        """Transition length (s): its samples times the tick."""
        return len(self.transition) / self.transition.rate


def stricter(a: Limits, b: Limits) -> Limits:
    """The tighter of each limit of `a` and `b` (a norm bound when either bounds the norm).

    A norm bound ``|v| <= L`` implies every per-axis bound ``|v_i| <= L``, so the result is
    within both.
    """
    jerks = [j for j in (a.max_angular_jerk, b.max_angular_jerk) if j is not None]
    return Limits(
        min(a.max_angular_velocity, b.max_angular_velocity),
        min(a.max_angular_acceleration, b.max_angular_acceleration),
        min(jerks) if jerks else None,
        per_axis=a.per_axis and b.per_axis,
    )


def _looser(a: Limits, b: Limits) -> Limits:
    """The looser of each limit (what a stream made of a part within `a` and one within `b`
    is within)."""
    if a == b:
        return a
    jerk = None
    if a.max_angular_jerk is not None and b.max_angular_jerk is not None:
        jerk = max(a.max_angular_jerk, b.max_angular_jerk)
    return Limits(
        max(a.max_angular_velocity, b.max_angular_velocity),
        max(a.max_angular_acceleration, b.max_angular_acceleration),
        jerk,
        per_axis=a.per_axis or b.per_axis,
    )


# ======================================================================== planning


def _timing_of(traj: Trajectory, name: str) -> Timing:
    timing = traj.timing
    if not isinstance(timing, Timing):
        raise ValueError(
            f"{name} needs a trajectory sampled from a Timing (this one has none, e.g. it was "
            "read from a file)"
        )
    return timing


def _same_path(a: Timing, b: Timing) -> bool:
    """Whether two timings follow the same path (same domain and orientations)."""
    pa, pb = a.path, b.path
    if pa.closed != pb.closed or type(pa) is not type(pb):
        return False
    da, db = pa.domain, pb.domain
    if not np.allclose(da, db, rtol=0.0, atol=1e-12):
        return False
    s = np.linspace(da[0], da[1], 17)
    qa, qb = pa.quat_xyzw(s), pb.quat_xyzw(s)
    return bool(np.all(np.abs(np.sum(qa * qb, axis=1)) > 1.0 - 1e-12))


def _samples_at(traj: Trajectory, indices: FloatArray | list[int]) -> tuple[FloatArray, ...]:
    idx = np.asarray(indices, dtype=np.int64) % len(traj)
    return (
        traj.quat_xyzw[idx],
        traj.angular_velocity[idx],
        traj.angular_acceleration[idx],
        traj.angular_jerk[idx],
    )


def _candidates(
    old: Trajectory,
    old_timing: Timing,
    t_k: float,
    new: Trajectory,
    new_timing: Timing,
    choice: PhaseChoice,
    limits: Limits,
) -> list[int]:
    """Entry samples of the new trajectory to try, best first."""
    m = len(new)
    if not new.closed:
        return [0]
    if choice == "auto":
        choice = "same" if _same_path(old_timing, new_timing) else "nearest"
    if choice == "same":
        s_k = float(old_timing.s_of_t(t_k)[0][0])
        lo, hi = new_timing.path.domain
        period = hi - lo
        s_new = new.s if new.s is not None else new_timing.s_of_t(new.t)[0]
        gap = np.abs((s_new - s_k + 0.5 * period) % period - 0.5 * period)
        return [int(np.argmin(gap))]
    at = t_k if old.closed else min(t_k, old.duration)
    q_k, w_k = (x[0] for x in old_timing.evaluate(at)[:2])
    angle = quat.relative_angle(new.quat_xyzw, q_k[None, :])
    dw = np.linalg.norm(new.angular_velocity - w_k[None, :], axis=1)
    cost = angle + dw * dw / (2.0 * limits.max_angular_acceleration)
    picked: list[int] = []
    apart = max(1, m // 8)  # candidates at least an eighth of the loop apart
    free = np.ones(m, dtype=bool)
    ids = np.arange(m)
    while len(picked) < CANDIDATES and free.any():
        j = int(np.argmin(np.where(free, cost, np.inf)))  # the best one left
        picked.append(j)
        d = np.abs(ids - j)
        free &= np.minimum(d, m - d) >= apart
    return picked


def _coarse(n: int, rate: float, every: int = 1) -> FloatArray:
    """Transition times (s) of the coarse look at `n` ticks: every :data:`COARSE` seconds
    (every `every`-th of those)."""
    stride = max(1, round(COARSE * rate)) * every
    out: FloatArray = np.arange(0, n, stride) / rate
    return out


def _peaks_ok(samples: tuple[FloatArray, ...], limits: Limits) -> bool:
    """Quick check of the stencil values against the limits (before the full verification)."""
    _, w, a, j = samples
    slack = 1.0 + 1e-9
    if float(np.max(limits.magnitude(w))) > limits.max_angular_velocity * slack:
        return False
    if float(np.max(limits.magnitude(a))) > limits.max_angular_acceleration * slack:
        return False
    jm = limits.max_angular_jerk
    return jm is None or float(np.max(limits.magnitude(j))) <= jm * slack


def _joined_ok(
    before: Trajectory | None,
    samples: tuple[FloatArray, ...],
    after: tuple[FloatArray, ...],
    rate: float,
    source: TrajectorySource,
    limits: Limits,
    oversample: int = OVERSAMPLE,
) -> bool:
    """Verify the transition joined with the old samples before it and the new ones after.

    Analytic (stencil) values, finite differences at the rate, and finite differences of the
    crossfade resampled at :data:`OVERSAMPLE` times the rate.
    """
    parts = [samples, after]
    q = np.concatenate([p[0] for p in parts])
    w = np.concatenate([p[1] for p in parts])
    a = np.concatenate([p[2] for p in parts])
    j = np.concatenate([p[3] for p in parts])
    t = np.arange(len(q)) / rate
    if before is not None:
        q = np.concatenate([before.quat_xyzw, q])
        w = np.concatenate([before.angular_velocity, w])
        a = np.concatenate([before.angular_acceleration, a])
        j = np.concatenate([before.angular_jerk, j])
        t = np.concatenate([before.t, t])
    traj = Trajectory(t, quat.align_signs(q), w, a, j, rate, False, source=source)
    return traj.verify(limits, oversample=oversample).ok


def _before(old: Trajectory, index: int) -> Trajectory | None:
    """Up to three old samples before `index`, at times ``-3 dt .. -dt``."""
    k0 = max(0, index - 3)
    if k0 == index:
        return None
    ids = list(range(k0, index))
    q, w, a, j = _samples_at(old, ids)
    t = (np.arange(k0, index) - index) / old.rate
    return Trajectory(t, q, w, a, j, old.rate)


def _direct(
    old: Trajectory,
    old_timing: Timing,
    index: int,
    new: Trajectory,
    new_timing: Timing,
    entry0: int,
    limits: Limits,
) -> tuple[Trajectory, int] | None:
    """The shortest verified crossfade into new sample `entry0`, or None within the caps."""
    rate = old.rate
    t_k = float(old.t[0]) + index / rate
    t_phi = float(new.t[entry0])
    cap = MAX_JOIN
    if old.closed:
        cap = min(cap, 2.0 * old.duration)
    if not new.closed:
        cap = min(cap, (len(new) - 1 - entry0) / rate)
    # a first guess from the gap to close: sigma'' peaks at 5.77 / T^2, sigma' at 1.875 / T
    q_a = old_timing.evaluate(np.array([t_k if old.closed else min(t_k, old.duration)]))
    q_b = new_timing.evaluate(np.array([t_phi]))
    gap = float(quat.relative_angle(q_a[0], q_b[0])[0])
    dw = float(np.linalg.norm(q_a[1][0] - q_b[1][0]))
    spare = 0.5 * limits.max_angular_acceleration
    guess = max(MIN_JOIN, math.sqrt(5.77 * gap / spare), 3.75 * dw / spare)
    before = _before(old, index)
    sizes = []  # transition lengths (ticks) tried in turn, each 1.4x the last
    n = max(2, math.ceil(guess * rate))
    while n / rate <= cap:
        sizes.append(n)
        n = max(n + 1, math.ceil(n * 1.4))
    t0_new = float(new.t[0])

    def fades(n: int) -> list[tuple[float, float, float, int]]:
        """(t_new, duration, slow, entry) of each slow-down at `n` ticks: the new loop is
        started so that it arrives on its sample grid."""
        out = []
        for slow in SLOW_DOWNS:
            lag_ticks = round(slow * n / rate * BUMP_AREA * rate)
            entry = entry0 + n - lag_ticks
            t_new = t0_new + entry / rate - (n / rate - slow * n / rate * BUMP_AREA)
            out.append((t_new, n / rate, slow, entry))
        return out

    # a rough look (every ROUGH-th coarse time) at every length and slow-down in one
    # vectorised evaluation; the coarse look (every COARSE seconds, a superset of those
    # times) only where that passed, the full samples only for a likely length
    if not sizes:
        return None
    todo = [(n, f) for n in sizes for f in fades(n)]
    rough = Crossfade.evaluate_many(old_timing, t_k, new_timing, [f[:3] for _, f in todo],
                                    [_coarse(n, rate, ROUGH) for n, _ in todo])
    likely = {(n, f[2]) for (n, f), look in zip(todo, rough, strict=True)
              if _peaks_ok(look, limits)}
    for n in sizes:
        tries = [f for f in fades(n) if (n, f[2]) in likely]
        if not tries:
            continue
        looks = Crossfade.evaluate_many(old_timing, t_k, new_timing, [f[:3] for f in tries],
                                        [_coarse(n, rate) for _ in tries])
        passing = [f for f, look in zip(tries, looks, strict=True) if _peaks_ok(look, limits)]
        if not passing:
            continue
        t_new, duration, slow, entry = passing[0]
        fade = Crossfade(old_timing, t_k, new_timing, t_new, duration, slow)
        samples = fade.evaluate(np.arange(n) / rate)
        if not _peaks_ok(samples, limits):
            continue
        if new.closed:
            entry %= len(new)
        after = _samples_at(new, [entry, entry + 1, entry + 2]) if new.closed else (
            _samples_at(new, list(range(entry, min(entry + 3, len(new)))))
        )
        if _joined_ok(before, samples, after, rate, fade, limits):
            q = quat.align_signs(samples[0])
            t = np.arange(n) / rate
            traj = Trajectory(t, q, samples[1], samples[2], samples[3], rate, False,
                              source=fade)
            return traj, entry
    return None


def _blend_direct(
    old: Trajectory,
    old_timing: Timing,
    index: int,
    new: Trajectory,
    new_timing: Timing,
    limits: Limits,
) -> tuple[Trajectory, int] | None:
    """The shortest verified :class:`PathBlend` from old sample `index` (same path), or None.

    For a transition of ``n`` ticks the new loop is started so that it is at the old loop's
    path parameter half-way through the blend: the two timings then differ little all along
    it, and the blend only has to absorb the difference in speed.
    """
    rate = old.rate
    t_k = float(old.t[0]) + index / rate
    lo, hi = new_timing.path.domain
    period = hi - lo
    s_new = new.s if new.s is not None else new_timing.derivatives(new.t)[0]
    cap = MAX_JOIN
    if old.closed:
        cap = min(cap, 2.0 * old.duration)
    w_old = old_timing.evaluate(np.array([t_k if old.closed else min(t_k, old.duration)]))[1][0]
    s_k = float(s_derivatives(old_timing, np.array([t_k]))[0][0])
    near = int(np.argmin(_gap(s_new, s_k, period, new.closed)))
    dw = float(np.linalg.norm(w_old - new.angular_velocity[near]))
    spare = 0.5 * limits.max_angular_acceleration
    n = max(2, math.ceil(max(MIN_JOIN, 3.75 * dw / spare) * rate))
    before = _before(old, index)
    sd_old = float(s_derivatives(old_timing, np.array([t_k]))[1][0])
    sd_new = float(new_timing.derivatives(np.array([float(new.t[near])]))[1][0])
    # where in the blend the two loops are at the same path parameter: where the slower one
    # is ahead before that point, the blend would push past the faster loop's speed; so the
    # new loop meets the old at the start when it is the slower one, at the end when faster
    aligns = (0.0, 0.5, 1.0) if sd_new <= sd_old else (1.0, 0.5, 0.0)
    while n / rate <= cap:
        for align in aligns:
            found = _blend_at(old, old_timing, t_k, new, new_timing, s_new, period, n, align,
                              before, limits)
            if found is not None:
                return found
        n = max(n + 1, math.ceil(n * 1.4))
    return None


def _blend_at(
    old: Trajectory,
    old_timing: Timing,
    t_k: float,
    new: Trajectory,
    new_timing: Timing,
    s_new: FloatArray,
    period: float,
    n: int,
    align: float,
    before: Trajectory | None,
    limits: Limits,
) -> tuple[Trajectory, int] | None:
    """A :class:`PathBlend` of `n` ticks whose loops meet at fraction `align` of it, if it
    verifies."""
    rate, m = old.rate, len(new)
    ticks = round(align * n)
    s_meet = float(s_derivatives(old_timing, np.array([t_k + ticks / rate]))[0][0])
    start = int(np.argmin(_gap(s_new, s_meet, period, new.closed))) - ticks
    entry = start + n  # the new sample that follows the transition
    if not new.closed and entry > m - 1:
        return None
    t_new = float(new.t[0]) + start / rate
    shift = 0.0
    if new.closed:
        s_at = float(s_derivatives(new_timing, np.array([t_new + ticks / rate]))[0][0])
        shift = period * round((s_meet - s_at) / period)
    blend = PathBlend(old_timing, t_k, new_timing, t_new, n / rate, shift)
    if not _peaks_ok(blend.evaluate(_coarse(n, rate)), limits):
        return None
    # analytic values between the samples too (the path's curvature peaks there)
    dense = blend.evaluate(np.arange(4 * n) / (4.0 * rate))
    if not _peaks_ok(dense, limits):
        return None
    samples = tuple(x[::4] for x in dense)
    if new.closed:
        entry %= m
        after = _samples_at(new, [entry, entry + 1, entry + 2])
    else:
        after = _samples_at(new, list(range(entry, min(entry + 3, m))))
    # the path's curvature makes peaks between samples: resampled as finely as verify does
    if not _joined_ok(before, samples, after, rate, blend, limits, oversample=10):
        return None
    q = quat.align_signs(samples[0])
    traj = Trajectory(np.arange(n) / rate, q, samples[1], samples[2], samples[3], rate, False,
                      source=blend)
    return traj, entry


def _gap(s: FloatArray, target: float, period: float, closed: bool) -> FloatArray:
    """Distance in path parameter from `s` to `target` (round the loop when `closed`)."""
    d = np.asarray(s) - target
    if closed:
        d = (d + 0.5 * period) % period - 0.5 * period
    out: FloatArray = np.abs(d)
    return out


def _can_start(old: Trajectory, index: int, limits: Limits) -> bool:
    """Whether the old samples a transition from `index` is joined to (three before it, and
    its own first one) are within `limits`."""
    ids = list(range(max(0, index - 3), index + 1))
    _, w, a, j = _samples_at(old, ids)
    return _peaks_ok((np.empty(0), w, a, j), limits)


def _switch_ticks(old: Trajectory, index: int, search: float, count: int) -> list[int]:
    """`index` and up to `count` later ticks evenly over `search` seconds (one old period at
    most; before the end of an open old trajectory)."""
    span = search * old.rate
    if old.closed:
        span = min(span, len(old) - 1)
    else:
        span = min(span, len(old) - 2 - index)
    ticks = [index]
    if count > 0 and span >= 1:
        later = index + np.unique(np.linspace(0.0, span, count + 1)[1:].round().astype(int))
        ticks += [int(k) for k in later if k > index]
    return ticks


def from_phase(trajectory: Trajectory, entry: int) -> Trajectory:
    """`trajectory`'s samples from `entry` on (a closed one wrapping round), as a trajectory
    that starts at that phase: a lead-in into it enters `trajectory` at sample `entry`."""
    return _rolled(trajectory, _timing_of(trajectory, "from_phase"), entry)


def _rolled(new: Trajectory, timing: Timing, entry: int) -> Trajectory:
    """The new trajectory's samples from `entry` on, as a trajectory starting at that phase."""
    if entry == 0:
        return new
    m = len(new) if new.closed else len(new) - entry
    t = float(new.t[0]) + (entry + np.arange(m)) / new.rate
    q, w, a, j = timing.evaluate(t)
    return Trajectory(t, q, w, a, j, new.rate, new.closed, source=timing, timing=timing)


def _via_stop(
    old: Trajectory,
    index: int,
    new: Trajectory,
    new_timing: Timing,
    entry: int,
    old_limits: Limits,
    new_limits: Limits,
    both: Limits,
) -> tuple[Trajectory, Limits]:
    from trajgen.timing.transitions import lead_in

    try:
        stop = old.stop_from(index, both)
        stop_limits = both
    except LimitError:
        stop = old.stop_from(index, old_limits)
        stop_limits = old_limits
    target = _rolled(new, new_timing, entry)
    rest = stop.quat_xyzw[-1]
    try:
        lead = lead_in(rest, target, both)
        lead_limits = both
    except LimitError:
        lead = lead_in(rest, target, new_limits)
        lead_limits = new_limits
    rate = old.rate
    n_stop = len(stop)
    q = quat.align_signs(np.concatenate([stop.quat_xyzw, lead.quat_xyzw]))
    w = np.concatenate([stop.angular_velocity, lead.angular_velocity])
    a = np.concatenate([stop.angular_acceleration, lead.angular_acceleration])
    j = np.concatenate([stop.angular_jerk, lead.angular_jerk])
    t = np.arange(len(q)) / rate
    parts: list[TrajectorySource] = []
    starts: list[float] = []
    offsets: list[float] = []
    if stop.source is not None and lead.source is not None:
        parts = [stop.source, lead.source]
        starts = [-math.inf, n_stop / rate]
        offsets = [-float(stop.t[0]), n_stop / rate]
    source = Joined(parts, starts, offsets) if parts else None
    return Trajectory(t, q, w, a, j, rate, False, source=source), _looser(stop_limits, lead_limits)


def plan_switch(
    old: Trajectory,
    index: int,
    new: Trajectory,
    old_limits: Limits,
    new_limits: Limits,
    *,
    phase: PhaseChoice = "auto",
    allow_stop: bool = True,
    search: float | None = None,
) -> Switch:
    """Plan the transition from sample `index` of `old` into `new` at a phase it chooses.

    Parameters
    ----------
    old : Trajectory
        The running trajectory (sampled from a Timing).
    index : int
        The first old sample not yet sent; for a closed trajectory the continued index
        ``pass * M + k`` (any ``>= 0``), for an open one ``0 <= index < len(old)``.
    new : Trajectory
        The trajectory to switch to (sampled from a Timing), at the same rate.
    old_limits, new_limits : Limits
        The limits each was planned for; the transition keeps within the stricter of the two
        (see the module notes for the stop fallback).
    phase : {"auto", "nearest", "same"}, optional
        How the entry phase is chosen (module notes). Default ``"auto"``.
    allow_stop : bool, optional
        Fall back to a stop on the old path and a lead-in when no direct join verifies
        (default True); with False that case raises :class:`~trajgen.errors.LimitError`.
    search : float, optional
        Seconds of the old trajectory (at most one period) over which later switch ticks are
        tried when no direct join starts at `index` (default :data:`SEARCH`; 0 tries `index`
        only). The switch then starts at the first tick from which a direct join verifies
        (``Switch.index >= index``); only when there is none does it go through a stop, from
        `index`. A same-path edit (``phase="same"``, or ``"auto"`` on the same path) is joined
        by a :class:`PathBlend`, any other by a :class:`Crossfade`.

    Returns
    -------
    Switch

    Raises
    ------
    ValueError
        Trajectories without a Timing, different rates, an index out of range.
    LimitError
        No transition within the limits was found.
    """
    for name, lim in (("old_limits", old_limits), ("new_limits", new_limits)):
        if not isinstance(lim, Limits):
            raise TypeError(f"{name} must be a Limits, got {type(lim).__name__}")
    if phase not in ("auto", "nearest", "same"):
        raise ValueError(f"phase must be 'auto', 'nearest' or 'same', got {phase!r}")
    old_timing = _timing_of(old, "plan_switch (old)")
    new_timing = _timing_of(new, "plan_switch (new)")
    if not math.isclose(old.rate, new.rate, rel_tol=1e-9):
        raise ValueError(f"the new trajectory's rate {new.rate:g} Hz differs from the running "
                         f"one's {old.rate:g} Hz")
    index = int(index)
    if index < 0 or (not old.closed and index >= len(old)):
        hi = "any index >= 0" if old.closed else f"0 <= index < {len(old)}"
        raise ValueError(f"index {index} is out of range ({hi})")
    both = stricter(old_limits, new_limits)
    same = new.closed and (phase == "same" or (
        phase == "auto" and _same_path(old_timing, new_timing)))
    search = SEARCH if search is None else float(search)
    if not math.isfinite(search) or search < 0.0:
        raise ValueError(f"search must be a number of seconds >= 0, got {search!r}")
    count = SWITCH_TICKS_SAME if same else SWITCH_TICKS_CROSSFADE
    # the first tick first; then later ones: a join that exists from some point of the old
    # loop is found whatever tick the switch was first asked for
    first: list[int] | None = None  # the entry phases tried from `index`
    for k in _switch_ticks(old, index, search, count):
        if not _can_start(old, k, both):
            continue  # the old loop is over the stricter limits here: no join starts at k
        if same:
            found = _blend_direct(old, old_timing, k, new, new_timing, both)
            if found is not None:
                traj, entry = found
                return Switch(traj, k, entry, float(new.t[entry]), "direct", both)
            continue
        t_k = float(old.t[0]) + k / old.rate
        picked = _candidates(old, old_timing, t_k, new, new_timing, phase, both)
        if k == index:
            first = picked  # the stop below enters the same phase
        for entry0 in picked:
            found = _direct(old, old_timing, k, new, new_timing, entry0, both)
            if found is not None:
                traj, entry = found
                return Switch(traj, k, entry, float(new.t[entry]), "direct", both)
    if first is None:
        t_k = float(old.t[0]) + index / old.rate
        first = _candidates(old, old_timing, t_k, new, new_timing, phase, both)
    if not allow_stop:
        raise LimitError(
            "no direct join into the new trajectory within the stricter limits "
            f"({both.max_angular_velocity:.4g} rad/s, {both.max_angular_acceleration:.4g} "
            f"rad/s^2) was found within {MAX_JOIN:g} s from any switch tick in the next "
            f"{search:g} s"
        )
    entry = first[0]
    try:
        traj, used = _via_stop(old, index, new, new_timing, entry, old_limits, new_limits, both)
    except LimitError as exc:
        raise LimitError(f"no transition into the new trajectory was found: {exc}") from None
    return Switch(traj, index, entry, float(new.t[entry]), "via-stop", used)
