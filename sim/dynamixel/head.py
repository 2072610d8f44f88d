"""Servo model of a two-axis pan-tilt head (two Dynamixel X-series servos, position control).

Pure simulation: no I/O, no clock (virtual time advances only when the model is stepped), no
global mutable state.

The model
---------
* **Goals.**  :meth:`SimPanTilt.command` writes one goal per axis, as a driver writes Goal
  Position (register 116): the goal is rounded to the encoder grid (4096 ticks per turn,
  :func:`~trajgen.drivers.dynamixel.geometry.angle_to_ticks`), so the head can only be asked for
  what a real servo can
  be asked for.  Pan is multi-turn (Extended Position Mode, no limit); a tilt goal outside
  ``[model.tilt_min, model.tilt_max]`` is a fault: :class:`TiltOutOfRange` is raised and the
  goal is *not* written (a real servo answers an out-of-range Goal Position with a Data Range
  Error and keeps the previous goal); nothing is clamped.
* **Motion.**  Each axis runs its own profile at the servo's internal rate ``control_rate``
  (1 kHz by default).  A new goal is approached along a straight ramp from the previous goal
  over the command's duration ``dt`` (the servo re-plans at every goal, and a goal streamed at
  a fixed rate moves; the ramp is the feed-forward that lets a well-tuned servo follow it one
  command period behind).  Per internal tick ``h`` the axis asks for the ramp's velocity plus a
  correction towards the ramp point ``g`` of ``min(|g - x| / h, sqrt(2 a |g - x|))`` (reach it
  within one tick, but never faster than the speed from which the axis can still brake to
  it), limited to the model's ``max_velocity`` and to a change of ``max_acceleration * h`` per
  tick.  These are hard caps: the simulated axes never move faster than the servo can; a
  stream that asks for more falls behind.
* **Encoder.**  The motion itself is continuous; :attr:`SimPanTilt.present_ticks` and
  :attr:`SimPanTilt.present_position` report it rounded to the encoder grid, as Present Position
  (register 132) does, and :meth:`SimPanTilt.rotation` is the head orientation at the
  quantised positions.  One tick is ``2 pi / 4096`` = 1.53 mrad.

The model knows nothing of load, torque, temperature or voltage; the servo's ``max_velocity`` is
its no-load speed (an upper bound).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation
from trajgen.drivers.dynamixel.geometry import (
    AXIS_NAMES,
    XM430_W350,
    PanTiltModel,
    angle_to_ticks,
    pan_tilt_to_rotation,
)
from trajgen.drivers.errors import Unreachable
from trajgen.drivers.validate import positive
from trajgen.sim.dynamixel.motion import profile_ramp

__all__ = ["AXIS_NAMES", "HeadHistory", "SimPanTilt", "TiltOutOfRange"]

FloatArray = npt.NDArray[np.float64]

#: Names of the two axes, in the order of every (2,) array of this module.

_TWO_PI = 2.0 * math.pi

#: A run of internal ticks in the history: (time before it, tick length h, pan positions,
#: tilt positions, pan speeds, tilt speeds, the goal followed)
_Run = tuple[float, float, list[float], list[float], list[float], list[float], list[float]]


def _quantised(angle: float, ticks_per_turn: int) -> float:
    """``angle`` (rad) rounded to the encoder grid (centre tick 0), in Python floats.

    The same IEEE operations as ``ticks_to_angle(angle_to_ticks(angle, center=0))`` (ties away
    from zero), without numpy's per-call overhead on a scalar.
    """
    x = angle * (ticks_per_turn / _TWO_PI)
    ticks = math.floor(abs(x) + 0.5)
    return float(-ticks if x < 0.0 else ticks) * (_TWO_PI / ticks_per_turn)


def quantised(angles: npt.ArrayLike, ticks_per_turn: int) -> FloatArray:
    """:func:`_quantised` of every angle (rad): the same IEEE operations, vectorised."""
    x = np.asarray(angles, dtype=np.float64) * (ticks_per_turn / _TWO_PI)
    ticks = np.floor(np.abs(x) + 0.5)
    signed = np.where(x < 0.0, -ticks, ticks) + 0.0  # + 0.0: a whole tick count has no -0
    out: FloatArray = signed * (_TWO_PI / ticks_per_turn)
    return out


class TiltOutOfRange(Unreachable):
    """A tilt goal lies outside the head's tilt range (the goal is refused, not clamped).

    Parameters
    ----------
    tilt : float
        The requested tilt (rad).
    tilt_min, tilt_max : float
        The head's range (rad).

    Attributes
    ----------
    tilt, tilt_min, tilt_max : float
    """

    tilt: float
    tilt_min: float
    tilt_max: float

    def __init__(self, tilt: float, tilt_min: float, tilt_max: float) -> None:
        self.tilt = float(tilt)
        self.tilt_min = float(tilt_min)
        self.tilt_max = float(tilt_max)
        super().__init__(
            f"tilt goal {self.tilt:.6g} rad ({math.degrees(self.tilt):.4g} deg) is outside the "
            f"tilt range [{self.tilt_min:.6g}, {self.tilt_max:.6g}] rad "
            f"([{math.degrees(self.tilt_min):.4g}, {math.degrees(self.tilt_max):.4g}] deg)"
        )

    def __reduce__(self) -> tuple[type[TiltOutOfRange], tuple[float, float, float]]:
        return (type(self), (self.tilt, self.tilt_min, self.tilt_max))


@dataclass(frozen=True)
class HeadHistory:
    """Recorded state of a :class:`SimPanTilt`, one row per internal tick (after the tick).

    Columns of the (N, 2) arrays are ``(pan, tilt)``.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Virtual time (s).
    positions : ndarray, shape (N, 2)
        True (unquantised) axis angles (rad).
    velocities : ndarray, shape (N, 2)
        Axis speeds (rad/s).
    goals : ndarray, shape (N, 2)
        Goal positions being followed (rad, on the encoder grid).
    """

    t: FloatArray
    positions: FloatArray
    velocities: FloatArray
    goals: FloatArray

    def __len__(self) -> int:
        return int(self.t.shape[0])


class SimPanTilt:
    """A simulated pan-tilt head following goal positions under its servos' caps.

    See the module docstring for the model.

    Parameters
    ----------
    model : PanTiltModel, optional
        Limits of the head (:data:`~trajgen.drivers.dynamixel.geometry.XM430_W350` by default).
    rate : float, optional
        Command rate (Hz): the default duration of one :meth:`command` is ``1 / rate``.
        100 Hz by default, a typical sync-write rate for two X-series servos on a 1 Mbps bus.
    home : (float, float), optional
        Initial ``(pan, tilt)`` (rad), at rest.  Must be within the tilt range.
    control_rate : float, optional
        Internal profile rate of the servos (Hz), default 1000.
    history_length : int or None, optional
        Keep at most this many internal ticks of :attr:`history` (``None``: all).
    """

    def __init__(
        self,
        model: PanTiltModel = XM430_W350,
        *,
        rate: float = 100.0,
        home: tuple[float, float] = (0.0, 0.0),
        control_rate: float = 1000.0,
        history_length: int | None = None,
    ) -> None:
        if not isinstance(model, PanTiltModel):
            raise TypeError(f"model must be a PanTiltModel, got {type(model).__name__}")
        self._model = model
        self._rate = positive(rate, "rate")
        self._control_rate = positive(control_rate, "control_rate")
        if history_length is not None and (
            isinstance(history_length, bool) or int(history_length) < 1
        ):
            raise ValueError(f"history_length must be a positive int or None, got {history_length}")
        self._history_length = None if history_length is None else int(history_length)
        self._home = self._check_home(home)
        self.reset()

    # ----------------------------------------------------------------- state

    def _check_home(self, home: tuple[float, float]) -> FloatArray:
        arr = np.array(home, dtype=float)
        if arr.shape != (2,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"home must be (pan, tilt) in rad, got {home!r}")
        if not bool(self._model.within_tilt_limits(arr[1])):
            raise TiltOutOfRange(float(arr[1]), self._model.tilt_min, self._model.tilt_max)
        return arr

    def reset(self, home: tuple[float, float] | None = None) -> None:
        """Put the head at rest at `home` (default: the constructor's), time 0, empty history.

        Raises
        ------
        TiltOutOfRange
            If the home tilt is outside the range.
        """
        position = self._home.copy() if home is None else self._check_home(home)
        # (pan, tilt) state in Python floats: a command runs ~10 internal ticks of a few
        # scalar operations each, which numpy's per-call overhead would make 10x slower
        self._x: list[float] = position.tolist()
        self._v: list[float] = [0.0, 0.0]
        self._goal: list[float] = self._quantise(self._x)
        self._time = 0.0
        self._ticks = 0
        # the history in runs of internal ticks, one per command (its rows are made when
        # history is read): (time before, h, pan x, tilt x, pan v, tilt v, goal)
        self._history: deque[_Run] = deque()
        self._history_rows = 0

    def _quantise(self, angles: list[float]) -> list[float]:
        n = self._model.ticks_per_turn
        return [_quantised(a, n) for a in angles]

    @property
    def model(self) -> PanTiltModel:
        """The head's limits."""
        return self._model

    @property
    def rate(self) -> float:
        """Command rate (Hz)."""
        return self._rate

    @property
    def period(self) -> float:
        """Default command duration ``1 / rate`` (s)."""
        return 1.0 / self._rate

    @property
    def control_rate(self) -> float:
        """Internal profile rate (Hz)."""
        return self._control_rate

    @property
    def time(self) -> float:
        """Virtual time (s) since creation or :meth:`reset`."""
        return self._time

    @property
    def positions(self) -> FloatArray:
        """True (unquantised) ``(pan, tilt)`` (rad), shape (2,) (a copy)."""
        return np.array(self._x, dtype=float)

    @property
    def velocities(self) -> FloatArray:
        """``(pan, tilt)`` speeds (rad/s), shape (2,) (a copy)."""
        return np.array(self._v, dtype=float)

    @property
    def goals(self) -> FloatArray:
        """Goal ``(pan, tilt)`` being followed (rad, on the encoder grid), shape (2,)."""
        return np.array(self._goal, dtype=float)

    @property
    def present_ticks(self) -> tuple[int, int]:
        """Present Position of both servos in encoder ticks (0 rad = tick 2048)."""
        ticks = angle_to_ticks(np.array(self._x), ticks_per_turn=self._model.ticks_per_turn)
        return int(ticks[0]), int(ticks[1])

    @property
    def present_position(self) -> FloatArray:
        """``(pan, tilt)`` as the encoders read them (rad, quantised), shape (2,)."""
        return np.array(self._quantise(self._x))

    def present_list(self) -> list[float]:
        """:attr:`present_position` as 2 Python floats (the per-tick accessor)."""
        return self._quantise(self._x)

    def position_list(self) -> list[float]:
        """True ``(pan, tilt)`` (rad) as the head's own list of 2 floats (not a copy: the head
        never changes it in place); :func:`quantised` of it is :meth:`present_list`."""
        return self._x

    def velocity_list(self) -> list[float]:
        """:attr:`velocities` as 2 Python floats (a copy)."""
        return list(self._v)

    @property
    def pan(self) -> float:
        """Encoder reading of the pan axis (rad, multi-turn)."""
        return self.present_list()[0]

    @property
    def tilt(self) -> float:
        """Encoder reading of the tilt axis (rad)."""
        return self.present_list()[1]

    def rotation(self) -> Rotation:
        """Head orientation at the encoder readings, ``Rz(pan) Ry(-tilt)`` (body -> world)."""
        p = self.present_list()
        return pan_tilt_to_rotation(p[0], p[1])

    @property
    def history(self) -> HeadHistory:
        """The recorded internal ticks as stacked arrays (see :class:`HeadHistory`)."""
        t: list[float] = []
        x: list[tuple[float, float]] = []
        v: list[tuple[float, float]] = []
        g: list[list[float]] = []
        for time, h, pan_x, tilt_x, pan_v, tilt_v, goal in self._history:
            for _ in pan_x:
                time += h  # as the ticks counted it
                t.append(time)
            x += zip(pan_x, tilt_x, strict=True)
            v += zip(pan_v, tilt_v, strict=True)
            g += [goal] * len(pan_x)
        keep = len(t) if self._history_length is None else self._history_length
        if not t:
            empty = np.zeros((0, 2))
            return HeadHistory(np.zeros(0), empty, empty.copy(), empty.copy())
        return HeadHistory(
            np.array(t[-keep:], dtype=float),
            np.array(x[-keep:], dtype=float),
            np.array(v[-keep:], dtype=float),
            np.array(g[-keep:], dtype=float),
        )

    def _record(self, run: _Run) -> None:
        """Keep a run of internal ticks in the history (dropping runs that are too old)."""
        history = self._history
        history.append(run)
        self._history_rows += len(run[2])
        limit = self._history_length
        if limit is not None:
            while self._history_rows - len(history[0][2]) >= limit:
                self._history_rows -= len(history.popleft()[2])

    # ----------------------------------------------------------------- commands

    def command(self, pan: float, tilt: float, dt: float | None = None) -> None:
        """Write goal positions and follow them for `dt` seconds.

        Parameters
        ----------
        pan : float
            Pan goal (rad), any value (multi-turn).
        tilt : float
            Tilt goal (rad), within the model's range.
        dt : float, optional
            Time until the next command (s); default ``1 / rate``.

        Raises
        ------
        TiltOutOfRange
            The tilt goal is outside the range; the previous goal is kept and no time passes.
        ValueError
            Non-finite goals or a non-positive `dt`.
        """
        try:
            goal = [float(pan), float(tilt)]
        except (TypeError, ValueError):
            raise ValueError(
                f"pan and tilt must be finite numbers, got {pan!r}, {tilt!r}") from None
        if not (math.isfinite(goal[0]) and math.isfinite(goal[1])):
            raise ValueError(f"pan and tilt must be finite numbers, got {pan!r}, {tilt!r}")
        model = self._model
        if not model.tilt_min <= goal[1] <= model.tilt_max:
            raise TiltOutOfRange(goal[1], model.tilt_min, model.tilt_max)
        if dt is None:
            duration = self.period
        elif type(dt) is float and 0.0 < dt < math.inf:
            duration = dt
        else:
            duration = positive(dt, "dt")
        previous = self._goal
        self._goal = self._quantise(goal)
        self._run(duration, previous)

    def step(self, dt: float | None = None) -> None:
        """Advance `dt` seconds (default ``1 / rate``) towards the current goal (goal at rest)."""
        duration = self.period if dt is None else positive(dt, "dt")
        self._run(duration, self._goal)

    def stop(self, max_time: float = 10.0) -> float:
        """Decelerate both axes at the acceleration cap to rest and hold there.

        Virtual time advances by the stopping time (a whole number of internal ticks); the goal
        becomes the rest position (on the encoder grid, so the axes may still settle to it by
        less than half a tick on later steps).

        Returns
        -------
        float
            The stopping time (s).
        """
        h = 1.0 / self._control_rate
        limit = positive(max_time, "max_time")
        elapsed = 0.0
        step = self._model.max_acceleration * h
        while any(v != 0.0 for v in self._v) and elapsed < limit:
            v_new = [0.0 if abs(v) <= step else v - math.copysign(step, v) for v in self._v]
            self._advance(v_new, h)
            elapsed += h
        self._goal = self._quantise(self._x)
        return elapsed

    # ----------------------------------------------------------------- internals

    def _run(self, duration: float, start_goal: list[float]) -> None:
        n = max(1, round(duration * self._control_rate))
        h = duration / n
        vmax = self._model.max_velocity
        amax = self._model.max_acceleration
        p0, t0 = start_goal
        dp, dtilt = self._goal[0] - p0, self._goal[1] - t0
        # the axes are independent: each runs its n steps of the motion law in one loop
        x, v = self._x, self._v
        pan_x, pan_v = profile_ramp(x[0], v[0], p0, dp, dp / duration, n, vmax, amax, h)
        tilt_x, tilt_v = profile_ramp(x[1], v[1], t0, dtilt, dtilt / duration, n, vmax, amax, h)
        self._record((self._time, h, pan_x, tilt_x, pan_v, tilt_v, self._goal))
        time = self._time
        for _ in range(n):
            time += h  # as _advance counts it
        self._x = [pan_x[-1], tilt_x[-1]]
        self._v = [pan_v[-1], tilt_v[-1]]
        self._time = time
        self._ticks += n

    def _advance(self, v_new: list[float], h: float) -> None:
        """Take ``v_new`` (a list this object owns from now on) for one tick of ``h``."""
        self._v = v_new
        self._x = [self._x[0] + v_new[0] * h, self._x[1] + v_new[1] * h]
        self._record((self._time, h, [self._x[0]], [self._x[1]], [v_new[0]], [v_new[1]],
                      self._goal))
        self._time += h
        self._ticks += 1
