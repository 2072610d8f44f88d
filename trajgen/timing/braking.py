"""Hardest braking (and its time reverse, a run-up from rest) along a timed path.

:func:`stop_profile` decelerates from a state ``(s, sdot)`` to rest along the
path; :func:`start_profile` accelerates from rest so as to arrive in a state.
Both reuse a timing's grid data and obey the reachability constraints of
:mod:`trajgen.timing.solver`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from trajgen.errors import LimitError
from trajgen.limits import Limits
from trajgen.splines import QuaternionSpline
from trajgen.timing.grid import FloatArray, PathData, magnitude
from trajgen.timing.profiles import Pieces
from trajgen.timing.solver import (
    Stages,
    backward,
    reversed_stages,
    stages,
    velocity_caps,
    x_range,
    y_range,
    ystar,
)

__all__ = ["LoopGrid", "start_profile", "stop_profile"]


@dataclass(frozen=True)
class LoopGrid:
    """What braking along a timed path needs from its timing.

    Attributes
    ----------
    path : QuaternionSpline
    data : PathData
        The timing's grid data.
    corners : ndarray of int, shape (K,)
        Grid indices where the path's angular velocity jumps (the speed is zero there).
    loop_sdot : ndarray, shape (N + 1,) or None
        For a jerk-limited timing, the unfiltered (time-scaled) ``sdot`` at each
        grid point: braking never goes faster than the loop where it is. ``None``
        otherwise.
    """

    path: QuaternionSpline
    data: PathData
    corners: NDArray[np.int64]
    loop_sdot: FloatArray | None


def _max_brake(g: FloatArray, gp: FloatArray, g_rest: FloatArray, x: float, lim: Limits) -> float:
    """Largest constant deceleration ``U = -sddot`` from ``sdot^2 = x`` to rest.

    Needs ``|g' x - g U| <= a`` where the motion starts (derivatives ``g``,
    ``g'``) and ``|g_rest U| <= a`` where it stops; ``g_rest`` is the larger of the
    interval's end values (conservative). 0 when no deceleration is admissible.
    """
    a = lim.max_angular_acceleration
    if lim.per_axis:
        r = float(np.max(np.abs(g_rest)))
        hi = a / r if r > 0 else math.inf
        c = gp * x
        for j in range(3):
            if g[j] > 0:
                hi = min(hi, (c[j] + a) / g[j])
            elif g[j] < 0:
                hi = min(hi, (c[j] - a) / g[j])
            elif abs(c[j]) > a:
                return 0.0
        return max(hi, 0.0)
    r = float(np.sqrt(g_rest @ g_rest))
    hi = a / r if r > 0 else math.inf
    gg = float(g @ g)
    b = float(g @ gp) * x
    disc = b * b - gg * (float(gp @ gp) * x * x - a * a)
    if gg <= 0.0 or disc < 0.0:
        return 0.0
    return max(min(hi, (b + math.sqrt(disc)) / gg), 0.0)


def _brake_forward(
    st: Stages,
    v: FloatArray,
    x0: float,
    data: PathData,
    lim: Limits,
    umax: FloatArray | None,
    k: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Decelerate from ``x_0 = x0`` at ``data.s[0]`` to rest; returns (s, x) of the profile.

    Greedy: the smallest feasible next ``x``, or with ``umax`` (per interval) the
    gentlest deceleration ``-sddot <= umax`` that stays within the controllable
    sets of the horizon (computed here, so a gentle stop never runs into a part
    of the path it cannot take). The last interval ends where the motion stops
    (inside a grid interval when it can). Raises LimitError when the horizon is
    too short. ``k`` is the horizon's controllable set (:func:`_horizon`).
    """
    n = len(v) - 1
    ds = data.ds
    if x0 > k[0] * (1.0 + 1e-9) + 1e-300:
        raise LimitError("cannot stop along the path within the limits before the path ends")
    x = np.zeros(n + 1)
    x[0] = x0
    xc = x0
    for i in range(n):
        lo, hi = y_range(st, i, xc)
        hi = min(hi, float(v[i + 1]), float(k[i + 1]))
        y = max(lo, 0.0)
        if umax is not None:
            y = max(y, xc - 2.0 * float(ds[i]) * float(umax[i]))
        if y > hi:
            y = max(hi, 0.0)
        if y == 0.0:
            big = np.abs(data.gR[i]).max() >= np.abs(data.gL[i]).max()
            g_rest = data.gR[i] if big else data.gL[i]
            u = _max_brake(data.gR[i], data.gpR[i], g_rest, xc, lim)
            if umax is not None:
                u = min(u, float(umax[i]))
            d = xc / (2.0 * u) if u > 0.0 else math.inf
            s_out = data.s[: i + 2].copy()
            if d < ds[i]:
                s_out[-1] = data.s[i] + d
            x[i + 1] = 0.0
            return s_out, x[: i + 2]
        x[i + 1] = y
        xc = y
    raise LimitError(  # pragma: no cover - k[n] = 0 forces rest at the horizon end
        "cannot stop along the path within the limits before the path ends"
    )


def _brake_backward(
    st: Stages,
    v: FloatArray,
    x_end: float,
    data: PathData,
    lim: Limits,
    umax: FloatArray | None,
    k: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The fastest run-up from rest into ``x_N = x_end`` at ``data.s[-1]``; returns (s, x).

    The time-reverse of braking: from the end, the smallest feasible ``x`` going
    down the grid until rest (inside a grid interval when it can). ``umax``
    optionally caps ``sddot``; ``k`` is the horizon's controllable set (:func:`_horizon`).
    """
    n = len(v) - 1
    ds = data.ds
    if x_end > k[n] * (1.0 + 1e-9) + 1e-300:
        raise LimitError("cannot reach the loop's speed from rest within the limits along the path")
    x = np.zeros(n + 1)
    x[n] = x_end
    yc = x_end
    for i in range(n - 1, -1, -1):
        lo, hi = x_range(st, i, yc)
        hi = min(hi, float(v[i]), float(k[i]))
        xv = max(lo, 0.0)
        if umax is not None:
            xv = max(xv, yc - 2.0 * float(ds[i]) * float(umax[i]))
        if xv > hi:
            xv = max(hi, 0.0)
        if xv == 0.0:
            big = np.abs(data.gR[i]).max() >= np.abs(data.gL[i]).max()
            g_rest = data.gR[i] if big else data.gL[i]
            # time reversal: accelerating into (x_end) is braking on the reversed path
            u = _max_brake(-data.gL[i], data.gpL[i], g_rest, yc, lim)
            if umax is not None:
                u = min(u, float(umax[i]))
            d = yc / (2.0 * u) if u > 0.0 else math.inf
            s_out = data.s[i:].copy()
            if d < ds[i]:
                s_out[0] = data.s[i + 1] - d
            x[i] = 0.0
            return s_out, x[i:]
        x[i] = xv
        yc = xv
    raise LimitError(  # pragma: no cover - k[0] = 0 forces rest at the horizon start
        "cannot reach the loop's speed from rest within the limits along the path"
    )


def _tile(
    path: QuaternionSpline, data: PathData, s_a: float, forward: bool, periods: int
) -> tuple[PathData, NDArray[np.int64]]:
    """Grid data starting (``forward``) or ending at the unwrapped parameter ``s_a``.

    Reuses the timing's grid data (periodically for a closed path, ``periods``
    loops) and evaluates the path only at ``s_a``. Returns the data and, per
    point, its index in the original grid (-1 for ``s_a`` itself when it is not
    a grid point).
    """
    g = data.s
    n = len(g) - 1
    s0 = float(g[0])
    period = float(g[-1] - g[0])
    tol = 1e-9 * float(np.min(data.ds))
    if path.closed:
        if forward:
            m = math.floor((s_a - s0) / period)
        else:
            m = math.ceil((s_a - s0) / period) - 1
        c = s_a - m * period
    else:
        m = 0
        c = min(max(s_a, s0), float(g[-1]))
    off = m * period
    if forward:
        j = int(np.searchsorted(g, c + tol, side="right"))  # first grid point > c
        exact = j >= 1 and abs(float(g[j - 1]) - c) <= tol
        first = j - 1 if exact else j
        idx = list(range(first, n))  # stage indices (original) after the partial one
        s_pts = [c + off] if not exact else [float(g[first]) + off]
        orig = [first] if exact else [-1]
        s_pts += (g[first + 1 :] + off).tolist() if exact else (g[j:] + off).tolist()
        orig += list(range(first + 1, n + 1)) if exact else list(range(j, n + 1))
        gR = [data.gR[idx]]
        gpR = [data.gpR[idx]]
        gL = [data.gL[idx]]
        gpL = [data.gpL[idx]]
        if not exact:
            _, gr0, gpr0 = path.evaluate(np.array([c]), 2, side="right")
            gR.insert(0, gr0)
            gpR.insert(0, gpr0)
            gL.insert(0, data.gL[j - 1 : j])
            gpL.insert(0, data.gpL[j - 1 : j])
        if path.closed:
            for r in range(1, periods + 1):
                s_pts += (g[1:] + off + r * period).tolist()
                orig += list(range(1, n + 1))
                gR.append(data.gR)
                gpR.append(data.gpR)
                gL.append(data.gL)
                gpL.append(data.gpL)
    else:
        j = int(np.searchsorted(g, c - tol, side="left")) - 1  # last grid point < c
        exact = j + 1 <= n and abs(float(g[j + 1]) - c) <= tol
        last = j + 1 if exact else j
        idx = list(range(0, last))
        s_pts = (g[: last + 1] + off).tolist()
        orig = list(range(0, last + 1))
        gR = [data.gR[idx]]
        gpR = [data.gpR[idx]]
        gL = [data.gL[idx]]
        gpL = [data.gpL[idx]]
        if not exact:
            _, gl0, gpl0 = path.evaluate(np.array([c]), 2, side="left")
            s_pts.append(c + off)
            orig.append(-1)
            gR.append(data.gR[j : j + 1])
            gpR.append(data.gpR[j : j + 1])
            gL.append(gl0)
            gpL.append(gpl0)
        if path.closed:
            for r in range(1, periods + 1):
                s_pts = (g[:-1] + off - r * period).tolist() + s_pts
                orig = list(range(0, n)) + orig
                gR.insert(0, data.gR)
                gpR.insert(0, data.gpR)
                gL.insert(0, data.gL)
                gpL.insert(0, data.gpL)
    s_arr = np.asarray(s_pts, dtype=np.float64)
    out = PathData(
        s_arr,
        np.diff(s_arr),
        np.concatenate(gR),
        np.concatenate(gpR),
        np.concatenate(gL),
        np.concatenate(gpL),
        np.full(len(s_arr), -1, dtype=np.int64),
        False,
    )
    return out, np.asarray(orig, dtype=np.int64)


def _caps_for(
    loop: LoopGrid, data: PathData, orig: NDArray[np.int64], lim: Limits
) -> tuple[Stages, FloatArray]:
    """Constraints on a braking horizon.

    For a jerk-limited timing the speed is also capped by the loop's own
    (unfiltered, time-scaled) speed at each grid point: never faster than the
    loop where it is, so the path's own jerk ``g'' sdot^3`` stays as in the loop.
    """
    st = stages(data, lim.max_angular_acceleration, lim.per_axis)
    v = velocity_caps(data, lim.max_angular_velocity, lim.per_axis)
    if loop.loop_sdot is not None:
        loop_x = loop.loop_sdot**2
        on_grid = orig >= 0
        v[on_grid] = np.minimum(v[on_grid], loop_x[orig[on_grid]])
    corners = loop.corners
    if len(corners):
        n = len(loop.data.s) - 1
        o = np.where(orig == n, 0, orig) if loop.path.closed else orig
        v[np.isin(o, corners)] = 0.0
    return st, v


#: The last braking horizons built (see _horizon): a lead-in or a stop tries several braking
#: strengths on the same horizon, and only the greedy pass depends on the strength.
_HORIZONS: list[tuple[Any, ...]] = []
_HORIZONS_KEPT = 4


def _horizon(loop: LoopGrid, s_a: float, x_a: float, forward: bool, periods: int,
             lim: Limits) -> tuple[PathData, Stages, FloatArray, FloatArray]:
    """Grid data, stages, speed caps and controllable set of a braking (`forward`) or run-up
    horizon from (or into) ``(s_a, x_a)``: what :func:`stop_profile` and :func:`start_profile`
    need whatever the strength, computed once for the same loop, state and limits."""
    for entry in _HORIZONS:
        same = entry[0]  # a timing makes a new LoopGrid per call: the same parts
        if (same.path is loop.path and same.data is loop.data and same.corners is loop.corners
                and same.loop_sdot is loop.loop_sdot and entry[1] == s_a and entry[2] == x_a
                and entry[3] == forward and entry[4] == periods and entry[5] == lim):
            found: tuple[PathData, Stages, FloatArray, FloatArray] = entry[6]
            return found
    data, orig = _tile(loop.path, loop.data, s_a, forward, periods)
    st, v = _caps_for(loop, data, orig, lim)
    # the state is given: between grid points the loop may exceed the (margined) speed cap
    # by round-off, and braking only lowers the speed from there (or a run-up into it)
    if forward:
        v[0] = max(float(v[0]), x_a)
        k = backward(st, v, ystar(st, v), 0.0, False)
    else:
        v[-1] = max(float(v[-1]), x_a)
        rev = reversed_stages(st)
        vr = np.ascontiguousarray(v[::-1])
        k = backward(rev, vr, ystar(rev, vr), 0.0, False)[::-1]
    v.setflags(write=False)  # shared by the attempts (and threads): read only
    k.setflags(write=False)
    found = (data, st, v, k)
    _HORIZONS.insert(0, (loop, s_a, x_a, forward, periods, lim, found))
    del _HORIZONS[_HORIZONS_KEPT:]
    return found


def _umax(data: PathData, lim: Limits, strength: float) -> FloatArray | None:
    """Cap on |sddot| per interval: ``strength`` times what the acceleration limit allows."""
    if strength >= 1.0:
        return None
    m = np.maximum(magnitude(data.gR, lim.per_axis), magnitude(data.gL, lim.per_axis))
    out: FloatArray = strength * lim.max_angular_acceleration / np.maximum(m, 1e-300)
    return out


def stop_profile(
    loop: LoopGrid, s_a: float, x_a: float, t_a: float, lim: Limits, strength: float = 1.0
) -> Pieces:
    """Hardest braking along the path from ``(s_a, sdot^2 = x_a)`` at time ``t_a`` to rest.

    ``strength < 1`` brakes more gently (|sddot| capped at that fraction of what
    the acceleration limit allows) while still obeying the limits.
    """
    path = loop.path
    last: LimitError | None = None
    for periods in (1, 4) if path.closed else (0,):
        data, st, v, k = _horizon(loop, s_a, x_a, True, periods, lim)
        try:
            s_pts, x = _brake_forward(st, v, x_a, data, lim, _umax(data, lim, strength), k)
        except LimitError as exc:
            last = exc
            continue
        return Pieces.from_grid(s_pts, x, t_a, None)
    assert last is not None
    raise last


def start_profile(
    loop: LoopGrid, s_a: float, x_a: float, t_a: float, lim: Limits, strength: float = 1.0
) -> Pieces:
    """Hardest acceleration along the path from rest so as to reach ``(s_a, x_a)`` at ``t_a``.

    ``strength < 1`` accelerates more gently (see :func:`stop_profile`).
    """
    path = loop.path
    last: LimitError | None = None
    for periods in (1, 4) if path.closed else (0,):
        data, st, v, k = _horizon(loop, s_a, x_a, False, periods, lim)
        try:
            s_pts, x = _brake_backward(st, v, x_a, data, lim, _umax(data, lim, strength), k)
        except LimitError as exc:
            last = exc
            continue
        prof = Pieces.from_grid(s_pts, x, 0.0, None)
        return prof.shifted(t_a - float(prof.t[-1]))
    assert last is not None
    raise last
