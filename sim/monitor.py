"""Limit monitor for dry runs: checks every commanded sample and every device state.

Pure bookkeeping: no I/O, no clock (the caller passes the times), no global mutable state.

What is checked
---------------
:meth:`LimitMonitor.check_command`
    One commanded tool orientation, with the angular velocity and acceleration the sample
    carries, against the plan's :class:`~trajgen.limits.Limits` (norm, or each world-frame
    component with ``per_axis=True``).  Two independent estimates are checked:

    * the values the sample *carries* (``"tool angular velocity"``,
      ``"tool angular acceleration"``, and, when a jerk limit is set, the change of the
      carried acceleration per tick, ``"tool angular jerk"``);
    * finite differences of consecutive *commanded orientations* at the tick period ``dt``:
      ``w_k = 2 log(q_k q_{k-1}^-1) / dt`` (world frame), its difference per tick, and the
      difference of that (``"... (finite difference)"``).  This is what the device really
      receives, so an orientation that jumps (say 180 degrees in one tick) is caught even when
      the sample claims to be at rest.

    The velocity difference is a chord of the path, never longer than the path, so it is
    compared with the limit at the strict `tolerance`.  Second and third differences only
    approximate the derivative (a rotation whose axis turns makes them differ by ``O(|w| dt)``
    relative), so they are compared with ``limit * (1 + fd_tolerance)``.
:meth:`LimitMonitor.check_joints`
    Joint velocity and acceleration per joint (``"joint 2 (shoulder)"``, ...) against the
    device's joint limits.
:meth:`LimitMonitor.check_axes`
    Pan and tilt speed (and optionally acceleration) against the servo's limits.
:meth:`LimitMonitor.check_value`
    Any other named scalar against a limit (e.g. the roll a pan-tilt head cannot make).
:meth:`LimitMonitor.hold`
    Not a check: the device held its last setpoint through a host pause (no command arrived).
    Coming to rest from the commanded motion is what the device itself does when its stream
    stops, not a commanded motion, so it is recorded as a :class:`Hold` (when, how long, the
    speed it stopped from), never as a violation. The next command is differenced against the
    held orientation *at rest*: a stream that goes on from anywhere else, or at speed, is
    still a commanded jump and a violation.

Every check that exceeds its limit is recorded as a :class:`Violation`; with
``raise_on_first=True`` the first one raises :class:`LimitViolation` instead.  Whatever the
outcome, the largest ``value / limit`` of each quantity is kept (:meth:`LimitMonitor.peaks`,
:meth:`LimitMonitor.peak_ratios`), so a report can say how close a clean run came.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from trajgen.drivers.validate import positive
from trajgen.sim.monitor_batch import (
    Batch,
    CommandState,
    Entry,
    evaluate,
)
from trajgen.sim.monitor_batch import as_floats as _floats
from trajgen.sim.monitor_batch import rotvec_between as _rotvec_between
from trajgen.sim.monitor_batch import unit_quaternion as _unit_quaternion
from trajgen.sim.monitor_batch import vector3 as _vector3
from trajgen.sim.monitor_records import Hold, LimitsLike, LimitViolation, Peak, Violation

__all__ = [
    "DEFAULT_AXIS_NAMES",
    "DEFAULT_JOINT_NAMES",
    "MONITOR_BATCH",
    "Hold",
    "LimitMonitor",
    "LimitViolation",
    "LimitsLike",
    "Peak",
    "Violation",
]

FloatArray = npt.NDArray[np.float64]

#: Joint names used by default (UR order, base to wrist 3).
DEFAULT_JOINT_NAMES: tuple[str, ...] = (
    "joint 1 (base)",
    "joint 2 (shoulder)",
    "joint 3 (elbow)",
    "joint 4 (wrist 1)",
    "joint 5 (wrist 2)",
    "joint 6 (wrist 3)",
)
#: Axis names used by default for :meth:`LimitMonitor.check_axes`.
DEFAULT_AXIS_NAMES: tuple[str, str] = ("pan", "tilt")

_WORLD_AXES = ("x", "y", "z")

#: Checks the simulated drivers queue before evaluating them together (``batch``); a dry
#: run raising at the first violation checks each at once.
MONITOR_BATCH = 2048


def _non_negative(value: float, name: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
    return v


def _limit_vector(values: npt.ArrayLike | None, n: int, name: str) -> FloatArray | None:
    if values is None:
        return None
    arr: FloatArray = np.array(np.broadcast_to(np.asarray(values, dtype=float), (n,)))
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"{name} must be positive finite values, got {values!r}")
    return arr


class LimitMonitor:
    """Check commanded samples and device states against the plan's and the device's limits.

    Parameters
    ----------
    limits : trajgen.limits.Limits or None
        The plan's own angular limits, checked on the commanded tool orientation; ``None``
        skips the tool checks.
    joint_velocity_limits : float or sequence of float, optional
        Per-joint speed limits (rad/s); ``None`` skips joint velocity checks.
    joint_acceleration_limits : float or sequence of float, optional
        Per-joint acceleration limits (rad/s^2); ``None`` skips them.
    axis_velocity_limit : float or (float, float), optional
        Pan/tilt speed limit(s) (rad/s); ``None`` skips them.
    axis_acceleration_limit : float or (float, float), optional
        Pan/tilt acceleration limit(s) (rad/s^2), checked when accelerations are passed.
    joint_names : sequence of str, optional
        Names used in violations, one per joint (default: the six UR joints).
    axis_names : (str, str), optional
        Names of the two axes of :meth:`check_axes` (default ``("pan", "tilt")``).
    rate : float, optional
        Command rate (Hz): the tick period ``1 / rate`` of the finite differences.
    raise_on_first : bool, optional
        Raise :class:`LimitViolation` at the first violation instead of recording it.
    tolerance : float, optional
        Relative slack of the strict checks: a value counts as a violation above
        ``limit * (1 + tolerance)`` (default 1e-6, absorbs rounding).
    fd_tolerance : float, optional
        Relative slack of the second and third finite differences of the orientation and of
        the carried acceleration (default 0.02, see the module notes).
    max_recorded : int or None, optional
        Keep at most this many violations (the first ones); :attr:`violation_count` counts all.
    batch : int or None, optional
        Queue the checks and evaluate them vectorised, up to this many calls at a time
        (:mod:`trajgen.sim.monitor_batch`: the same checks, peaks and violations, in the same
        order, as checking call by call). The ``check_*`` methods then return an empty list;
        whatever reads the results (the properties, :meth:`peaks`, :meth:`summary`) or
        changes the state (:meth:`reset`, :meth:`hold`, :meth:`clear`) evaluates the queue
        first, as does :meth:`flush`. Not with `raise_on_first`, which must raise at the
        call. Default None: every call is checked at once.
    """

    def __init__(
        self,
        limits: LimitsLike | None,
        *,
        joint_velocity_limits: npt.ArrayLike | None = None,
        joint_acceleration_limits: npt.ArrayLike | None = None,
        axis_velocity_limit: npt.ArrayLike | None = None,
        axis_acceleration_limit: npt.ArrayLike | None = None,
        joint_names: Sequence[str] = DEFAULT_JOINT_NAMES,
        axis_names: Sequence[str] = DEFAULT_AXIS_NAMES,
        rate: float = 500.0,
        raise_on_first: bool = False,
        tolerance: float = 1e-6,
        fd_tolerance: float = 0.02,
        max_recorded: int | None = 10_000,
        batch: int | None = None,
    ) -> None:
        self._limits = limits
        if limits is not None:
            positive(limits.max_angular_velocity, "limits.max_angular_velocity")
            positive(limits.max_angular_acceleration, "limits.max_angular_acceleration")
            if limits.max_angular_jerk is not None:
                positive(limits.max_angular_jerk, "limits.max_angular_jerk")
        self._joint_names = tuple(str(n) for n in joint_names)
        if not self._joint_names:
            raise ValueError("joint_names must not be empty")
        n_joints = len(self._joint_names)
        self._qd_max = _limit_vector(joint_velocity_limits, n_joints, "joint_velocity_limits")
        self._qdd_max = _limit_vector(
            joint_acceleration_limits, n_joints, "joint_acceleration_limits"
        )
        self._axis_names = tuple(str(n) for n in axis_names)
        if len(self._axis_names) != 2:
            raise ValueError(f"axis_names must name 2 axes, got {axis_names!r}")
        self._axis_v_max = _limit_vector(axis_velocity_limit, 2, "axis_velocity_limit")
        self._axis_a_max = _limit_vector(axis_acceleration_limit, 2, "axis_acceleration_limit")
        self._rate = positive(rate, "rate")
        self._raise = bool(raise_on_first)
        self._tol = _non_negative(tolerance, "tolerance")
        self._fd_tol = _non_negative(fd_tolerance, "fd_tolerance")
        if max_recorded is not None and (isinstance(max_recorded, bool) or int(max_recorded) < 0):
            raise ValueError(f"max_recorded must be a non-negative int or None, got {max_recorded}")
        self._max_recorded = None if max_recorded is None else int(max_recorded)
        self._violations: list[Violation] = []
        self._holds: list[Hold] = []
        self._hold_count = 0
        self._longest_hold = 0.0
        self._count = 0
        self._counts: dict[str, int] = {}
        self._peaks: dict[str, Peak] = {}
        # the limits as Python floats, and the quantity names per label (the per-tick path)
        self._qd_list = None if self._qd_max is None else self._qd_max.tolist()
        self._qdd_list = None if self._qdd_max is None else self._qdd_max.tolist()
        self._axis_v_list = None if self._axis_v_max is None else self._axis_v_max.tolist()
        self._axis_a_list = None if self._axis_a_max is None else self._axis_a_max.tolist()
        self._labels: dict[str, tuple[str, str]] = {}
        self._checked = 0
        self._stream: tuple[int, float] | None = None
        # queued checks by kind (and label), each (call number, entry); see monitor_batch
        self._queue: dict[tuple[str, str], list[tuple[int, Entry]]] | None = None
        self._queued = 0
        if batch is not None:
            if isinstance(batch, bool) or int(batch) < 1:
                raise ValueError(f"batch must be a positive int or None, got {batch!r}")
            if self._raise:
                raise ValueError("batch cannot be used with raise_on_first (it raises at the call)")
            self._queue, self._batch = {}, int(batch)
            self._batch_cfg = Batch(
                None if limits is None else float(limits.max_angular_velocity),
                None if limits is None else float(limits.max_angular_acceleration),
                None if limits is None or limits.max_angular_jerk is None
                else float(limits.max_angular_jerk),
                False if limits is None else bool(limits.per_axis), self._tol, self._fd_tol,
                self._joint_names, self._qd_list, self._qdd_list, self._axis_names,
                self._axis_v_list, self._axis_a_list, self._labels)
        self.reset()

    # ----------------------------------------------------------------- state

    def reset(self, quat_xyzw: npt.ArrayLike | None = None, *, at_rest: bool = True) -> None:
        """Forget the previous command (violations and peaks are kept; see :meth:`clear`).

        Parameters
        ----------
        quat_xyzw : array_like, shape (4,), optional
            Orientation the device holds now.  The next command is then differenced against
            it, so a first sample away from where the device is counts as a jump.  Without it
            the finite differences start with the next command.
        at_rest : bool, optional
            With `quat_xyzw`: the device is at rest, so the next command's velocity difference
            is differenced against zero (a stream that starts at speed is an acceleration
            step).
        """
        self.flush()
        self._prev_q: list[float] | None = None
        self._prev_w: list[float] | None = None
        self._prev_a: list[float] | None = None
        self._prev_carried_a: list[float] | None = None
        if quat_xyzw is not None:
            self._prev_q = _unit_quaternion(quat_xyzw, "quat_xyzw")
            if at_rest:
                self._prev_w = [0.0, 0.0, 0.0]
                self._prev_a = [0.0, 0.0, 0.0]
                self._prev_carried_a = [0.0, 0.0, 0.0]

    def at_stream(self, index: int | None, time: float | None = None) -> None:
        """Where the next checks are in the stream (sample number from its first sample, time
        from its start in s; None: unknown): the violations found until the next call carry
        them (:attr:`Violation.stream_index`, :attr:`Violation.stream_time`)."""
        self._stream = None if index is None else (int(index), float(
            index / self._rate if time is None else time))

    def clear(self) -> None:
        """Forget violations, peaks and the previous command."""
        self.flush()
        self._violations = []
        self._holds = []
        self._hold_count = 0
        self._longest_hold = 0.0
        self._count = 0
        self._counts = {}
        self._peaks = {}
        self._checked = 0
        self.reset()

    @property
    def limits(self) -> LimitsLike | None:
        """The plan's limits (or None)."""
        return self._limits

    @property
    def rate(self) -> float:
        """Default command rate (Hz) of the finite differences."""
        return self._rate

    @property
    def violations(self) -> tuple[Violation, ...]:
        """Recorded violations, in the order found (at most ``max_recorded``)."""
        self.flush()
        return tuple(self._violations)

    @property
    def violation_count(self) -> int:
        """Number of violations found (recorded or not)."""
        self.flush()
        return self._count

    def violation_counts(self) -> dict[str, int]:
        """Quantity -> number of violations found (recorded or not)."""
        self.flush()
        return dict(self._counts)

    @property
    def holds(self) -> tuple[Hold, ...]:
        """Recorded holds through host pauses, in order (at most ``max_recorded``)."""
        return tuple(self._holds)

    @property
    def hold_count(self) -> int:
        """Number of holds (recorded or not)."""
        return self._hold_count

    @property
    def longest_hold(self) -> float:
        """The longest hold (s), 0 without any."""
        return self._longest_hold

    @property
    def commands_checked(self) -> int:
        """Number of :meth:`check_command` calls."""
        self.flush()
        return self._checked

    @property
    def first_violation(self) -> Violation | None:
        """The earliest recorded violation, or None."""
        self.flush()
        return self._violations[0] if self._violations else None

    def peaks(self) -> dict[str, Peak]:
        """The largest ``value / limit`` of each checked quantity (a copy)."""
        self.flush()
        return dict(self._peaks)

    def peak_ratios(self) -> dict[str, tuple[float, float]]:
        """Quantity -> ``(peak value / limit, time of the peak in s)``."""
        return {name: (p.ratio, p.time) for name, p in self._peaks.items()}

    def summary(self) -> dict[str, object]:
        """Plain values: violation counts (total, per quantity), the first one, peak ratios."""
        first = self.first_violation
        return {
            "violations": self._count,
            "violation_counts": self.violation_counts(),
            "first_violation": None if first is None else str(first),
            "holds": self._hold_count,
            "longest_hold": self._longest_hold,
            "peak_ratios": {k: v[0] for k, v in self.peak_ratios().items()},
        }

    # ----------------------------------------------------------------- holds

    def hold(self, t: float, duration: float, *, index: int | None = None) -> Hold:
        """The device held the last command for `duration` s (no command came): record a hold.

        Parameters
        ----------
        t : float
            Time of the held command (s).
        duration : float
            Seconds held beyond the command's own period (``>= 0``).
        index : int, optional
            Index of the held sample.

        Returns
        -------
        Hold
            The record (not a violation). The next command is checked as one from rest at
            the held orientation.
        """
        seconds = _non_negative(duration, "duration")
        self.flush()
        w = self._prev_w
        speed = 0.0 if w is None else math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
        record = Hold(float(t), seconds, speed, index)
        self._hold_count += 1
        self._longest_hold = max(self._longest_hold, seconds)
        if self._max_recorded is None or len(self._holds) < self._max_recorded:
            self._holds.append(record)
        if self._prev_q is not None:
            self.reset(self._prev_q, at_rest=True)
        return record

    # ----------------------------------------------------------------- checks

    def check_command(
        self,
        t: float,
        quat_xyzw: npt.ArrayLike,
        angular_velocity: npt.ArrayLike | None = None,
        angular_acceleration: npt.ArrayLike | None = None,
        *,
        dt: float | None = None,
        index: int | None = None,
    ) -> list[Violation]:
        """Check one commanded tool orientation (and what the sample carries).

        Parameters
        ----------
        t : float
            Time of the sample (s), used to label violations.
        quat_xyzw : array_like, shape (4,)
            Commanded orientation (scalar-last unit quaternion).
        angular_velocity, angular_acceleration : array_like, shape (3,), optional
            World-frame values carried by the sample (rad/s, rad/s^2).
        dt : float, optional
            Time since the previous command (s); default ``1 / rate``.
        index : int, optional
            Index of the sample in its trajectory, recorded in the violations.

        Returns
        -------
        list of Violation
            The violations of this sample (empty if none).

        Raises
        ------
        LimitViolation
            With ``raise_on_first=True``, at the first violation.
        """
        if dt is None:
            h = 1.0 / self._rate
        elif type(dt) is float and 0.0 < dt < math.inf:
            h = dt
        else:
            h = positive(dt, "dt")
        if self._queue is not None:
            self._enqueue(("c", ""), ("c", float(t), quat_xyzw, angular_velocity,
                                      angular_acceleration, h, index, self._stream))
            return []
        time = float(t)
        q = _unit_quaternion(quat_xyzw, "quat_xyzw")
        w = _vector3(angular_velocity, "angular_velocity")
        a = _vector3(angular_acceleration, "angular_acceleration")
        self._checked += 1
        found: list[Violation] = []

        w_fd: list[float] | None = None
        a_fd: list[float] | None = None
        j_fd: list[float] | None = None
        if self._prev_q is not None:
            w_fd = [v / h for v in _rotvec_between(q, self._prev_q)]
            if self._prev_w is not None:
                a_fd = [(v - p) / h for v, p in zip(w_fd, self._prev_w, strict=True)]
                if self._prev_a is not None:
                    j_fd = [(v - p) / h for v, p in zip(a_fd, self._prev_a, strict=True)]
        j_carried: list[float] | None = None
        if a is not None and self._prev_carried_a is not None:
            j_carried = [(v - p) / h for v, p in zip(a, self._prev_carried_a, strict=True)]
        self._prev_q = q
        self._prev_w = w_fd
        self._prev_a = a_fd
        self._prev_carried_a = a

        lim = self._limits
        if lim is not None:
            v_max = float(lim.max_angular_velocity)
            a_max = float(lim.max_angular_acceleration)
            j_max = None if lim.max_angular_jerk is None else float(lim.max_angular_jerk)
            strict, loose = self._tol, self._fd_tol
            tool = self._tool_check
            per_axis = lim.per_axis
            tool(found, per_axis, time, "tool angular velocity", w, v_max, "rad/s", strict, index)
            tool(found, per_axis, time, "tool angular acceleration", a, a_max, "rad/s^2", strict,
                 index)
            if j_max is not None:
                tool(found, per_axis, time, "tool angular jerk", j_carried, j_max, "rad/s^3",
                     loose, index)
            tool(found, per_axis, time, "tool angular velocity (finite difference)", w_fd, v_max,
                 "rad/s", strict, index)
            tool(found, per_axis, time, "tool angular acceleration (finite difference)", a_fd,
                 a_max, "rad/s^2", loose, index)
            if j_max is not None:
                tool(found, per_axis, time, "tool angular jerk (finite difference)", j_fd, j_max,
                     "rad/s^3", loose, index)
        return found

    def check_joints(
        self,
        t: float,
        q: npt.ArrayLike | None,
        qd: npt.ArrayLike | None,
        qdd: npt.ArrayLike | None = None,
        *,
        label: str = "",
        index: int | None = None,
    ) -> list[Violation]:
        """Check joint speeds and accelerations against the joint limits.

        Parameters
        ----------
        t : float
            Time (s).
        q : array_like, shape (n,) or None
            Joint angles (rad); only validated (no position limits are checked).
        qd : array_like, shape (n,) or None
            Joint speeds (rad/s).
        qdd : array_like, shape (n,), optional
            Joint accelerations (rad/s^2).
        label : str, optional
            Appended to the quantity names in parentheses, e.g. ``"demanded"`` gives
            ``"joint velocity (demanded)"``.
        index : int, optional
            Sample index recorded in the violations.

        Returns
        -------
        list of Violation
        """
        time = float(t)
        names = self._joint_names
        n = len(names)
        quantities = self._labels.get(label)
        if quantities is None:
            suffix = f" ({label})" if label else ""
            quantities = ("joint velocity" + suffix, "joint acceleration" + suffix)
            self._labels[label] = quantities
        if self._queue is not None:
            self._enqueue(("j", label), ("j", label, time, q, qd, qdd, index, self._stream))
            return []
        found: list[Violation] = []
        if q is not None:
            _floats(q, n, "q", f"{n} finite values")  # only validated
        if qd is not None:
            vals = _floats(qd, n, "qd", f"{n} finite values")
            if self._qd_list is not None:
                found += self._check_list(time, quantities[0], names, vals, self._qd_list,
                                          "rad/s", self._tol, index)
        if qdd is not None:
            vals = _floats(qdd, n, "qdd", f"{n} finite values")
            if self._qdd_list is not None:
                found += self._check_list(time, quantities[1], names, vals, self._qdd_list,
                                          "rad/s^2", self._tol, index)
        return found

    def check_axes(
        self,
        t: float,
        pan_rate: float,
        tilt_rate: float,
        *,
        pan_acceleration: float | None = None,
        tilt_acceleration: float | None = None,
        label: str = "",
        index: int | None = None,
    ) -> list[Violation]:
        """Check pan and tilt speed (and acceleration, if given) against the axis limits.

        Parameters
        ----------
        t : float
            Time (s).
        pan_rate, tilt_rate : float
            Axis speeds (rad/s).
        pan_acceleration, tilt_acceleration : float, optional
            Axis accelerations (rad/s^2); checked only if both are given and a limit is set.
        label : str, optional
            Appended to the quantity names in parentheses (e.g. ``"demanded"``).
        index : int, optional
            Sample index recorded in the violations.

        Returns
        -------
        list of Violation
        """
        time = float(t)
        key = "axes " + label
        quantities = self._labels.get(key)
        if quantities is None:
            suffix = f" ({label})" if label else ""
            quantities = ("axis velocity" + suffix, "axis acceleration" + suffix)
            self._labels[key] = quantities
        if self._queue is not None:
            both = pan_acceleration is not None and tilt_acceleration is not None
            self._enqueue(("x", label), ("x", label, time, [pan_rate, tilt_rate],
                           [pan_acceleration, tilt_acceleration] if both else None, index,
                           self._stream))
            return []
        found: list[Violation] = []
        rates = [abs(float(pan_rate)), abs(float(tilt_rate))]
        if not (math.isfinite(rates[0]) and math.isfinite(rates[1])):
            raise ValueError(f"axis rates must be finite, got {pan_rate!r}, {tilt_rate!r}")
        if self._axis_v_list is not None:
            found += self._check_list(time, quantities[0], self._axis_names, rates,
                                      self._axis_v_list, "rad/s", self._tol, index)
        if pan_acceleration is not None and tilt_acceleration is not None:
            acc = [abs(float(pan_acceleration)), abs(float(tilt_acceleration))]
            if not (math.isfinite(acc[0]) and math.isfinite(acc[1])):
                raise ValueError("axis accelerations must be finite")
            if self._axis_a_list is not None:
                found += self._check_list(time, quantities[1], self._axis_names, acc,
                                          self._axis_a_list, "rad/s^2", self._tol, index)
        return found

    def check_value(
        self,
        t: float,
        quantity: str,
        axis: str,
        value: float,
        limit: float,
        *,
        unit: str = "",
        index: int | None = None,
    ) -> list[Violation]:
        """Check one named scalar: a violation if ``|value| > limit * (1 + tolerance)``.

        Parameters
        ----------
        t : float
            Time (s).
        quantity, axis : str
            Labels, e.g. ``"head roll residual"``, ``"roll"``.
        value : float
            The value (its absolute value is compared).
        limit : float
            Positive limit.
        unit : str, optional
            Unit of `value` and `limit`.
        index : int, optional
            Sample index recorded in the violations.

        Returns
        -------
        list of Violation
        """
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"value must be finite, got {value!r}")
        lim = positive(limit, "limit")
        if self._queue is not None:
            self._enqueue(("v", ""), ("v", float(t), quantity, axis, v, lim, unit, index,
                                      self._stream))
            return []
        return self._check_list(float(t), quantity, (axis,), [abs(v)], [lim], unit, self._tol,
                                index)

    # ----------------------------------------------------------------- batches

    def flush(self) -> None:
        """Evaluate the queued checks (with `batch`; nothing to do otherwise)."""
        queue = self._queue
        if not queue:
            return
        self._queue, self._queued = {}, 0
        state = CommandState(self._prev_q, self._prev_w, self._prev_a, self._prev_carried_a)
        outcome = evaluate(queue, self._batch_cfg, state)
        if outcome is None:  # not vectorisable: call by call (raises what a call raises)
            self._replay(sorted(e for rows in queue.values() for e in rows))
            return
        s = outcome.state
        self._prev_q, self._prev_w, self._prev_a, self._prev_carried_a = s.q, s.w, s.a, \
            s.carried_a
        self._checked += len(queue.get(("c", ""), ()))
        for quantity, (ratio, _, peak) in outcome.peaks.items():
            old = self._peaks.get(quantity)
            if old is None or ratio > old.ratio:
                self._peaks[quantity] = peak
        for violation in outcome.violations:
            self._count += 1
            self._counts[violation.quantity] = self._counts.get(violation.quantity, 0) + 1
            self._record(violation)

    def _enqueue(self, key: tuple[str, str], entry: Entry) -> None:
        queue = self._queue
        assert queue is not None
        seq = self._queued
        rows = queue.get(key)
        if rows is None:
            rows = queue[key] = []
        rows.append((seq, entry))
        self._queued = seq + 1
        if seq + 1 >= self._batch:
            self.flush()

    def _replay(self, queue: list[tuple[int, Entry]]) -> None:
        saved, self._queue = self._queue, None
        where = self._stream
        try:
            for _, entry in queue:
                kind, self._stream = entry[0], entry[-1]
                if kind == "c":
                    self.check_command(entry[1], entry[2], entry[3], entry[4], dt=entry[5],
                                       index=entry[6])
                elif kind == "j":
                    self.check_joints(entry[2], entry[3], entry[4], entry[5], label=entry[1],
                                      index=entry[6])
                elif kind == "x":
                    acc = entry[4] or (None, None)
                    self.check_axes(entry[2], entry[3][0], entry[3][1], pan_acceleration=acc[0],
                                    tilt_acceleration=acc[1], label=entry[1], index=entry[5])
                else:
                    self.check_value(entry[1], entry[2], entry[3], entry[4], entry[5],
                                     unit=entry[6], index=entry[7])
        finally:
            self._queue, self._stream = saved, where

    # ----------------------------------------------------------------- internals

    def _tool_check(
        self,
        found: list[Violation],
        per_axis: bool,
        time: float,
        quantity: str,
        vector: list[float] | None,
        limit: float,
        unit: str,
        tol: float,
        index: int | None,
    ) -> None:
        """Check one tool vector (its norm, or each world component) against ``limit``;
        append the violations to ``found``. Nothing to check when ``vector`` is None."""
        if vector is None:
            return
        if per_axis:
            values = [abs(v) for v in vector]
            names: Sequence[str] = _WORLD_AXES
            top = max(values)
            i = values.index(top)
        else:
            x, y, z = vector
            top = math.sqrt(x * x + y * y + z * z)
            values, names, i = [top], ("norm",), 0
        ratio = top / limit
        peak = self._peaks.get(quantity)
        if peak is None or ratio > peak.ratio:
            self._peaks[quantity] = Peak(ratio, time, names[i], top, limit, unit)
        if top > limit * (1.0 + tol):
            found += self._violations_of(time, quantity, names, values, [limit] * len(values),
                                         tol, unit, index)

    def _check_list(
        self,
        time: float,
        quantity: str,
        names: Sequence[str],
        values: list[float],
        limits: list[float],
        unit: str,
        tol: float,
        index: int | None,
    ) -> list[Violation]:
        """Check values (plain floats; their magnitudes) against per-name limits; keep the
        peak ratio."""
        ratios = [abs(v) / lim for v, lim in zip(values, limits, strict=True)]
        top = max(ratios)
        i = ratios.index(top)  # the first of equal ratios
        peak = self._peaks.get(quantity)
        if peak is None or top > peak.ratio:
            self._peaks[quantity] = Peak(top, time, names[i], abs(values[i]), limits[i], unit)
        if top <= 1.0 + tol - 1e-12:  # clear of the bound by far more than round-off
            return []
        return self._violations_of(time, quantity, names, [abs(v) for v in values], limits, tol,
                                   unit, index)

    def _violations_of(
        self,
        time: float,
        quantity: str,
        names: Sequence[str],
        values: list[float],
        limits: list[float],
        tol: float,
        unit: str,
        index: int | None,
    ) -> list[Violation]:
        found: list[Violation] = []
        for k, (v, lim) in enumerate(zip(values, limits, strict=True)):
            if v > lim * (1.0 + tol):
                violation = Violation(time, quantity, names[k], v, lim, unit, index,
                                      *self._where())
                self._count += 1
                self._counts[quantity] = self._counts.get(quantity, 0) + 1
                if self._raise:
                    self._record(violation)
                    raise LimitViolation(violation)
                self._record(violation)
                found.append(violation)
        return found

    def _where(self) -> tuple[int | None, float | None]:
        return (None, None) if self._stream is None else self._stream

    def _record(self, violation: Violation) -> None:
        if self._max_recorded is None or len(self._violations) < self._max_recorded:
            self._violations.append(violation)
