"""The one servo motion law of the simulated Dynamixel servos (pure math, no I/O, no clock).

A servo in Position Mode moves towards its goal at up to the profile velocity and
acceleration, braking so as to stop at the goal. Both the bus's
:class:`~trajgen.sim.dynamixel.servo.VirtualServo` and the head model
:class:`~trajgen.sim.dynamixel.head.SimPanTilt` integrate it with :func:`profile_step`
(the head through :func:`profile_ramp`, the same steps in one loop).
"""

from __future__ import annotations

import math

__all__ = ["profile_ramp", "profile_step"]


def profile_step(
    x: float,
    v: float,
    target: float,
    feedforward: float,
    vmax: float,
    amax: float,
    h: float,
) -> tuple[float, float]:
    """One integration step of an axis following `target` under speed and acceleration caps.

    The commanded speed is `feedforward` plus the speed that closes the error within the
    step, no faster than braking at `amax` allows (``sqrt(2 amax |error|)``); it is capped at
    `vmax`, then changes by at most ``amax h`` from `v`.

    Parameters
    ----------
    x, v : float
        Position and speed (any unit, per second).
    target : float
        Where the axis should be at the end of the step.
    feedforward : float
        Speed of the target itself (0 for a fixed goal).
    vmax : float
        Speed cap (> 0).
    amax : float
        Acceleration cap (> 0; ``inf`` for an unlimited profile).
    h : float
        Step (s, > 0).

    Returns
    -------
    (float, float)
        Position and speed after the step.
    """
    error = target - x
    magnitude = abs(error)
    brake = math.sqrt(2.0 * amax * magnitude) if math.isfinite(amax) else math.inf
    desired = feedforward + math.copysign(min(magnitude / h, brake), error)
    desired = min(max(desired, -vmax), vmax)
    if math.isfinite(amax):
        dv = amax * h
        desired = min(max(desired, v - dv), v + dv)
    return x + desired * h, desired


def profile_ramp(
    x: float,
    v: float,
    start: float,
    delta: float,
    feedforward: float,
    n: int,
    vmax: float,
    amax: float,
    h: float,
) -> tuple[list[float], list[float]]:
    """``n`` steps of :func:`profile_step` along a ramp goal, as one loop.

    Step ``i`` (1 .. n) follows ``target = start + delta * (i / n)`` with `feedforward` (the
    ramp's speed); each step is :func:`profile_step`'s statements
    (the same IEEE operations, so the same floats), without a function call per step: the
    head model runs two of these per command, ten steps each at 100 Hz.

    Returns
    -------
    (list of float, list of float)
        Position and speed after each step.
    """
    xs: list[float] = []
    vs: list[float] = []
    sqrt, copysign = math.sqrt, math.copysign
    if not math.isfinite(amax):
        for i in range(1, n + 1):
            error = (start + delta * (i / n)) - x
            magnitude = abs(error)
            desired = feedforward + copysign(magnitude / h, error)  # brake is inf
            if desired < -vmax:
                desired = -vmax
            if desired > vmax:
                desired = vmax
            x = x + desired * h
            v = desired
            xs.append(x)
            vs.append(v)
        return xs, vs
    dv = amax * h
    two_amax = 2.0 * amax  # 2.0 * amax * magnitude is (2.0 * amax) * magnitude
    for i in range(1, n + 1):
        error = (start + delta * (i / n)) - x
        magnitude = abs(error)
        brake = sqrt(two_amax * magnitude)
        closing = magnitude / h
        desired = feedforward + copysign(brake if brake < closing else closing, error)
        if desired < -vmax:
            desired = -vmax
        elif desired > vmax:
            desired = vmax
        low = v - dv
        if desired < low:
            desired = low
        else:
            high = v + dv
            if desired > high:
                desired = high
        x = x + desired * h
        v = desired
        xs.append(x)
        vs.append(v)
    return xs, vs
