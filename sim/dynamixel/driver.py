"""``sim-pan-tilt``: a simulated Dynamixel pan-tilt head behind the Driver interface.

``drivers.open("sim-pan-tilt")`` returns a :class:`SimPanTiltDriver`: the head model
(:class:`~trajgen.sim.dynamixel.head.SimPanTilt`) and a :class:`~trajgen.sim.monitor.LimitMonitor`
in virtual time (see :mod:`trajgen.sim.base`). Besides the plan's own limits the monitor checks
the pan and tilt speed and acceleration the stream demands against the servo's caps, the actual
axis speeds, and the roll about the optical axis the head cannot make (``"head roll residual"``
against `roll_tolerance`). :meth:`SimPanTiltDriver.check_plan` is the pre-flight of the real
head (:mod:`trajgen.drivers.dynamixel.checks`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation
from trajgen.drivers.base import SampleLike, TrajectoryLike
from trajgen.drivers.dynamixel.checks import (
    AxisCheck,
    check_axis_limits,
    check_tilt_range,
    servo_limited,
)
from trajgen.drivers.dynamixel.geometry import (
    AXIS_NAMES,
    DEFAULT_ZENITH_TOLERANCE,
    XM430_W350,
    PanTiltModel,
    pan_tilt_to_rotation,
    rotation_to_pan_tilt,
)
from trajgen.drivers.validate import check_rate, positive
from trajgen.sim.base import SimDeviceReport, SimDriverBase
from trajgen.sim.dynamixel.head import SimPanTilt, TiltOutOfRange, quantised
from trajgen.sim.monitor import MONITOR_BATCH, LimitMonitor, LimitsLike

from trajgen.limits import Limits

__all__ = ["SimPanTiltDriver", "SimPanTiltReport"]

FloatArray = npt.NDArray[np.float64]

#: A planned pan is reused only this close (rad) to the previous command's pan (the same
#: turn of the multi-turn pan axis).
_SAME_TURN = math.pi / 2
#: Ticks whose tracking and pointing errors are computed together.
_TRACK_BATCH = 4096


@dataclass(frozen=True, kw_only=True)
class SimPanTiltReport(SimDeviceReport):
    """``sim-pan-tilt``'s report.

    Attributes
    ----------
    max_roll_residual : float
        Largest roll (rad) the head could not make.
    max_pointing_error : float
        Largest angle (rad) between the commanded and the actual optical axis.
    max_pan_rate_near_zenith : float
        Largest demanded pan speed (rad/s) within `near_zenith` of the zenith or nadir.
    min_zenith_distance : float or None
        Closest approach (rad) to the zenith or nadir (None before any setpoint).
    pan_tilt : tuple of float
        The encoder readings (rad).
    """

    max_roll_residual: float = 0.0
    max_pointing_error: float = 0.0
    max_pan_rate_near_zenith: float = 0.0
    min_zenith_distance: float | None = None
    pan_tilt: tuple[float, ...] = ()

    DETAILS = (
        ("max_pointing_error", "max pointing error", "rad"),
        ("max_roll_residual", "max roll the head cannot make", "rad"),
        ("pan_tilt", "final pan, tilt", "rad"),
        *SimDeviceReport.HOLD_DETAILS,
    )


class SimPanTiltDriver(SimDriverBase):
    """A simulated Dynamixel pan-tilt head (registered as ``"sim-pan-tilt"``).

    The trajectory's orientation is the camera orientation (camera -> world); each setpoint is
    turned into pan and tilt with :func:`~trajgen.drivers.dynamixel.geometry.rotation_to_pan_tilt`,
    and the roll
    about the optical axis that a pan-tilt head cannot make is reported (and is a violation
    above `roll_tolerance`, when one is set).

    Parameters
    ----------
    model : PanTiltModel, optional
        Servo limits and tilt range (two XM430-W350 by default).
    rate : float, optional
        Default command rate (Hz): 100, a typical Sync Write / Sync Read cycle for two
        X-series servos at 1 Mbps with margin for polling the hardware error register.
    home : (float, float), optional
        Initial ``(pan, tilt)`` (rad).
    limits : trajgen.limits.Limits, optional
        The plan's own limits, checked on every commanded sample.
    raise_on_violation : bool, optional
        Raise :class:`~trajgen.sim.monitor.LimitViolation` from :meth:`send` at the first violation.
    camera_axis, camera_up : array_like, shape (3,), optional
        Optical axis and image-up direction in the camera frame of the trajectory (defaults:
        the head's ``+x`` and ``+z``).
    roll_tolerance : float, optional
        Roll residual (rad) above which a setpoint is a violation. Default None: the roll a
        2-axis head cannot make is reported (``max_roll_residual_rad``) but is not a violation,
        because an orientation spline between pure pan/tilt keys rolls a little between
        them while pointing exactly where asked.
    zenith_tolerance : float, optional
        Passed to :func:`~trajgen.drivers.dynamixel.geometry.rotation_to_pan_tilt` (rad).
    near_zenith : float, optional
        Setpoints closer than this to the zenith or nadir (rad, default 5 deg) count as "near
        the zenith" for the report's pan-speed statistic.
    fd_tolerance : float, optional
        The monitor's slack on second finite differences.
    history_length : int or None, optional
        Internal (1 kHz) ticks kept in ``head.history`` (default 10000; ``None`` keeps all).
    """

    _NAME = "sim-pan-tilt"

    def __init__(
        self,
        *,
        model: PanTiltModel = XM430_W350,
        rate: float = 100.0,
        home: tuple[float, float] = (0.0, 0.0),
        limits: LimitsLike | None = None,
        raise_on_violation: bool = False,
        camera_axis: npt.ArrayLike = (1.0, 0.0, 0.0),
        camera_up: npt.ArrayLike = (0.0, 0.0, 1.0),
        roll_tolerance: float | None = None,
        zenith_tolerance: float = DEFAULT_ZENITH_TOLERANCE,
        near_zenith: float = math.radians(5.0),
        fd_tolerance: float = 0.02,
        history_length: int | None = 10_000,
    ) -> None:
        if not isinstance(model, PanTiltModel):
            raise TypeError(f"model must be a PanTiltModel, got {type(model).__name__}")
        rate_value = positive(rate, "rate")
        self._head = SimPanTilt(model, rate=rate_value, home=home, history_length=history_length)
        monitor = LimitMonitor(
            limits,
            axis_velocity_limit=model.max_velocity,
            axis_acceleration_limit=model.max_acceleration,
            axis_names=AXIS_NAMES,
            rate=rate_value,
            raise_on_first=raise_on_violation,
            fd_tolerance=fd_tolerance,
            batch=None if raise_on_violation else MONITOR_BATCH,
        )
        super().__init__(rate_value, monitor)
        self._camera_axis = np.array(camera_axis, dtype=float)
        self._camera_up = np.array(camera_up, dtype=float)
        # Validates the pair (shapes, non-zero, perpendicular) with the kinematics' own rules.
        rotation_to_pan_tilt(Rotation.identity(), self._camera_axis, camera_up=self._camera_up)
        axis = self._camera_axis / np.linalg.norm(self._camera_axis)
        up = self._camera_up / np.linalg.norm(self._camera_up)
        # head body -> camera frame: columns are the head's x, y, z in camera coordinates
        self._mount = Rotation.from_matrix(np.column_stack([axis, np.cross(up, axis), up]))
        self._roll_tol = (
            None if roll_tolerance is None else positive(roll_tolerance, "roll_tolerance")
        )
        self._zenith_tol = float(zenith_tolerance)
        self._near_zenith = positive(near_zenith, "near_zenith")
        self._max_roll = 0.0
        self._max_pointing = 0.0
        self._max_pan_rate_near_zenith = 0.0
        self._min_zenith_distance = math.inf
        # pan, tilt, roll of the checked plans by the sample's quaternion bytes (not
        # computed again per tick), and the commanded quaternions with the encoder readings
        # for the tracking and pointing errors (computed in batches)
        self._plan_axes: dict[bytes, tuple[float, float, float]] = {}
        self._pending: list[tuple[FloatArray, list[float]]] = []
        self._reset_stream_state()

    def _reset_stream_state(self) -> None:
        # per-tick state in Python floats (pan, tilt): see send()
        self._prev_cmd = self._head.positions.tolist()
        self._prev_rate = [0.0, 0.0]

    # ----------------------------------------------------------------- properties

    @property
    def head(self) -> SimPanTilt:
        """The simulated head (state, history)."""
        return self._head

    @property
    def max_roll_residual(self) -> float:
        """Largest roll (rad) the head could not make, over all setpoints so far."""
        return self._max_roll

    # ----------------------------------------------------------------- lifecycle

    def connect(self) -> None:
        """Mark connected and clear a latched fault; the head keeps its position, at rest."""
        if self._connected:
            return
        self._head.stop()
        self._fault = None
        self._connected = True
        self._start_stream()
        self._reset_stream_state()
        self._monitor.reset(self._camera_rotation().as_quat(), at_rest=True)

    def _camera_rotation(self) -> Rotation:
        """Camera orientation at the encoder readings (camera -> world)."""
        return self._head.rotation() * self._mount.inv()

    def read_orientation(self) -> Rotation:
        """The camera orientation at the encoder readings (``Rz(pan) Ry(-tilt)`` and the mount).

        With the default `camera_axis` / `camera_up` this is
        :func:`~trajgen.drivers.dynamixel.geometry.pan_tilt_to_rotation` of the present positions.
        """
        self._require_connected()
        return self._camera_rotation()

    def send(self, sample: SampleLike) -> None:
        """Turn the setpoint into pan/tilt goals, step the head one command period, check.

        Raises
        ------
        DeviceFault
            The tilt goal is outside the range (``code`` ``"tilt range"``); latched.
        LimitViolation
            With ``raise_on_violation=True``, at the first violation.
        NotConnected
            Before :meth:`connect`.
        """
        # Per tick in Python floats, not numpy 2-vectors (numpy's per-call overhead on small
        # arrays made the model the bulk of a dry run).
        self._require_ready()
        index, t = int(sample.index), float(sample.t)
        quat = np.asarray(sample.quat_xyzw, dtype=float)
        planned = self._plan_axes.get(quat.tobytes())
        if planned is not None and abs(planned[0] - self._prev_cmd[0]) < _SAME_TURN:
            pan, tilt, roll = planned  # as the pre-flight computed them, pan continuous
        else:
            pan_a, tilt_a, roll_a = rotation_to_pan_tilt(
                Rotation.from_quat(quat),
                self._camera_axis,
                camera_up=self._camera_up,
                previous_pan=self._prev_cmd[0],
                zenith_tolerance=self._zenith_tol,
            )
            pan, tilt, roll = float(pan_a[0]), float(tilt_a[0]), float(roll_a[0])
        dt = self._period
        try:
            self._head.command(pan, tilt, dt)
        except TiltOutOfRange as exc:
            raise self._latch(
                f"{self.name}: sample {index} (t = {t:.6g} s): {exc}", "tilt range"
            ) from exc
        self._samples += 1
        self._virtual_time += dt
        self._last_command = (t, index)
        self._at_stream(dt)
        prev_cmd, prev_rate = self._prev_cmd, self._prev_rate
        rates = [(pan - prev_cmd[0]) / dt, (tilt - prev_cmd[1]) / dt]
        accelerations = [(rates[0] - prev_rate[0]) / dt, (rates[1] - prev_rate[1]) / dt]
        self._prev_cmd, self._prev_rate = [pan, tilt], rates
        zenith_distance = math.pi / 2 - abs(tilt)
        self._min_zenith_distance = min(self._min_zenith_distance, zenith_distance)
        if zenith_distance < self._near_zenith:
            self._max_pan_rate_near_zenith = max(self._max_pan_rate_near_zenith, abs(rates[0]))
        self._max_roll = max(self._max_roll, abs(roll))
        self._pending.append((quat, self._head.position_list()))  # encoder reading: at flush
        if len(self._pending) >= _TRACK_BATCH:
            self._flush_tracking()

        monitor = self._monitor
        monitor.check_command(
            t, quat, sample.angular_velocity, sample.angular_acceleration, dt=dt, index=index
        )
        if self._roll_tol is not None:
            monitor.check_value(
                t, "head roll residual", "roll", roll, self._roll_tol, unit="rad", index=index
            )
        monitor.check_axes(
            t,
            rates[0],
            rates[1],
            pan_acceleration=accelerations[0],
            tilt_acceleration=accelerations[1],
            label="demanded",
            index=index,
        )
        v = self._head.velocity_list()
        monitor.check_axes(t, v[0], v[1], label="actual", index=index)

    def _hold_model(self, seconds: float) -> None:
        """The servos follow the held goals (their profiles bring them to rest there)."""
        if seconds >= 0.5 / self._head.control_rate:
            self._head.step(seconds)
        self._prev_rate = [0.0, 0.0]  # the held goals were demanded at rest

    def _flush_tracking(self) -> None:
        """Tracking and pointing errors of the pending ticks, in order (vectorised)."""
        if not self._pending:
            return
        quats = np.array([p[0] for p in self._pending])
        pos = quantised(np.array([p[1] for p in self._pending]), self._head.model.ticks_per_turn)
        self._pending = []
        commanded = Rotation.from_quat(quats)
        actual = pan_tilt_to_rotation(pos[:, 0], pos[:, 1]) * self._mount.inv()
        for error in (commanded.inv() * actual).magnitude():
            self._track(float(error))
        axis = self._mount.apply([1.0, 0.0, 0.0])  # the optical axis in the camera frame
        cos_pointing = np.einsum("ij,ij->i", commanded.apply(axis), actual.apply(axis))
        worst = float(np.max(np.arccos(np.clip(cos_pointing, -1.0, 1.0))))
        self._max_pointing = max(self._max_pointing, worst)

    def base_report_fields(self) -> dict[str, Any]:
        self._flush_tracking()
        return super().base_report_fields()

    def stop(self) -> None:
        """Decelerate both axes to rest at the acceleration cap (virtual time) and hold."""
        self._require_connected()
        self._virtual_time += self._head.stop()
        self._reset_stream_state()
        self._monitor.reset(self._camera_rotation().as_quat(), at_rest=True)

    # ----------------------------------------------------------------- pre-flight

    def plan_limits(self, limits: Limits) -> Limits:
        """`limits` tightened to the servos, as the real head's driver does (same plan)."""
        return servo_limited(limits, self._head.model)

    def live_check(self) -> AxisCheck:
        """:meth:`check_plan`'s checks from the head's commanded pan now, for a planning
        process (nothing is kept: the new plan's pan and tilt are computed when sent)."""
        self._require_ready()
        return AxisCheck(self._head.model, self.name, self._camera_axis.copy(),
                         self._camera_up.copy(), float(self._prev_cmd[0]), self._zenith_tol)

    def check_plan(self, trajectory: TrajectoryLike) -> None:
        """Refuse a plan the head cannot follow; set the command period to ``1 / trajectory.rate``.

        Pan and tilt of every sample are computed as :meth:`send` will (pan continuous from the
        current pan); tilt must be within the range and the pan and tilt speeds (finite
        differences at the trajectory rate) within the servo's limit, which fails near the
        zenith where pan must turn fast.  Roll residuals are not refused (they are reported by
        :meth:`send`).

        Raises
        ------
        PlanRefused
            ``reason == "tilt range"``, or ``"axis velocity"`` (the message gives the distance
            to the zenith).
        """
        self._require_ready()
        name = self.name
        rate = float(trajectory.rate)
        check_rate(rate, name)
        times = np.asarray(trajectory.t, dtype=float)
        quats = np.asarray(trajectory.quat_xyzw, dtype=float)
        if quats.ndim != 2 or quats.shape[1] != 4 or times.shape != (quats.shape[0],):
            raise ValueError(
                f"trajectory t and quat_xyzw must have shapes (M,) and (M, 4), "
                f"got {times.shape} and {quats.shape}"
            )
        pan, tilt, roll = rotation_to_pan_tilt(
            Rotation.from_quat(quats),
            self._camera_axis,
            camera_up=self._camera_up,
            previous_pan=float(self._prev_cmd[0]),
            zenith_tolerance=self._zenith_tol,
        )
        model = self._head.model
        check_tilt_range(name, model, tilt, times)
        self._period = 1.0 / rate
        check_axis_limits(name, model, pan, tilt, times, rate)
        for i, axes in enumerate(zip(pan.tolist(), tilt.tolist(), roll.tolist(), strict=True)):
            self._plan_axes[np.ascontiguousarray(quats[i]).tobytes()] = axes

    # ----------------------------------------------------------------- report

    def report(self) -> SimPanTiltReport:
        """Samples received, violations, peak ratios, tracking, pointing and roll errors (rad).

        ``max_tracking_error`` compares whole orientations (it includes the roll the head
        cannot make); ``max_pointing_error`` compares only the optical axes. See
        :class:`SimPanTiltReport`.
        """
        return SimPanTiltReport(
            **self.base_report_fields(),
            max_roll_residual=self._max_roll,
            max_pointing_error=self._max_pointing,
            max_pan_rate_near_zenith=self._max_pan_rate_near_zenith,
            min_zenith_distance=(
                None if math.isinf(self._min_zenith_distance) else self._min_zenith_distance
            ),
            pan_tilt=tuple(float(v) for v in self._head.present_position),
        )
