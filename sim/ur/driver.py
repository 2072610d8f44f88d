"""``sim-arm``: a simulated UR e-Series arm behind the :class:`~trajgen.drivers.base.Driver`
interface.

``drivers.open("sim-arm")`` returns a :class:`SimArmDriver`. It wraps the servoL-like arm model
(:class:`~trajgen.sim.ur.arm.SimArm`) and a :class:`~trajgen.sim.monitor.LimitMonitor`, in
virtual time (see :mod:`trajgen.sim.base`).

What the monitor checks on every :meth:`send`, in addition to the plan's own
:class:`~trajgen.limits.Limits` on the commanded tool orientation (the values the sample
carries *and* finite differences of the commanded orientations): the joint velocity and
acceleration the command stream *demands* (finite differences of the inverse-kinematics joint
targets, ``"joint velocity (demanded)"``) against the UR model's joint limits, and the
simulated joints' own state (``"... (actual)"``; the model caps it, so it reaches at most 1.0: a
ratio of 1.0 means the arm was saturated). A plan that respects its own limits but is too fast
for the joints is therefore flagged, which is what a dry run is for. :meth:`check_plan` is the
real UR driver's pre-flight (:mod:`trajgen.drivers.ur.preflight`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation
from trajgen.drivers.base import SampleLike, TrajectoryLike, sample_position
from trajgen.drivers.errors import KinematicsError, Singularity
from trajgen.drivers.ur.kinematics import HOME_JOINTS, JOINT_NAMES, URModel, forward, get_model
from trajgen.drivers.ur.preflight import (
    JointSpaceCheck,
    StreamPoses,
    check_stream,
    first_at_rest,
    plan_poses,
    stream_poses,
)
from trajgen.drivers.validate import check_rate, positive
from trajgen.sim.base import SimDeviceReport, SimDriverBase
from trajgen.sim.monitor import MONITOR_BATCH, LimitMonitor, LimitsLike
from trajgen.sim.ur.arm import SimArm

#: A planned solution is reused only this close (rad, every joint) to the arm's joints.
_SAME_BRANCH = 0.5
#: Ticks whose tracking error is computed together.
_TRACK_BATCH = 4096

__all__ = ["SimArmDriver", "SimArmReport"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class SimArmReport(SimDeviceReport):
    """``sim-arm``'s report: the common fields and the final joint angles (rad)."""

    joints: tuple[float, ...] = ()

    DETAILS = (("joints", "final joints", "rad"), *SimDeviceReport.HOLD_DETAILS)


class SimArmDriver(SimDriverBase):
    """A simulated UR e-Series arm streaming ``servoL`` setpoints (registered as ``"sim-arm"``).

    The trajectory's orientation is the tool (flange) orientation in the base frame; the tool
    position is held at `tool_position` (default: the flange position at the home joints).

    Parameters
    ----------
    model : str or URModel, optional
        ``"ur3e"``, ``"ur5e"`` (default), ``"ur10e"`` or a
        :class:`~trajgen.drivers.ur.kinematics.URModel`.
    home_joints : array_like, shape (6,), optional
        Joints (rad) at start; :data:`trajgen.sim.ur.arm.HOME_JOINTS` by default.
    tool_position : array_like, shape (3,), optional
        Fixed tool position (m) of every setpoint.
    limits : trajgen.limits.Limits, optional
        The plan's own limits, checked on every commanded sample.
    raise_on_violation : bool, optional
        Raise :class:`~trajgen.sim.monitor.LimitViolation` from :meth:`send` at the first violation.
    rate : float, optional
        Controller rate (Hz), 500 (e-Series); plans faster than this are refused.
    lookahead_time, gain : float, optional
        ``servoL`` parameters of the model (s, 1/s); see :mod:`trajgen.sim.ur.arm`.
    joint_velocity_limits : float or sequence of 6 float, optional
        Joint speed limits for the monitor and :meth:`check_plan` (rad/s); default the model's.
    joint_acceleration_limits : float or sequence of 6 float, optional
        Joint acceleration limits (rad/s^2); default the model's.
    singularity_tolerance : float, optional
        See :class:`~trajgen.sim.ur.arm.SimArm`.
    fd_tolerance : float, optional
        Relative slack of second finite differences (the monitor's and :meth:`check_plan`'s).
    history_length : int or None, optional
        Controller ticks kept in ``arm.history`` (default 10000, 20 s at 500 Hz; ``None``
        keeps all, which grows without bound on a long dry run).
    """

    _NAME = "sim-arm"

    def __init__(
        self,
        *,
        model: str | URModel = "ur5e",
        home_joints: npt.ArrayLike = HOME_JOINTS,
        tool_position: npt.ArrayLike | None = None,
        limits: LimitsLike | None = None,
        raise_on_violation: bool = False,
        rate: float = 500.0,
        lookahead_time: float = 0.1,
        gain: float = 300.0,
        joint_velocity_limits: npt.ArrayLike | None = None,
        joint_acceleration_limits: npt.ArrayLike | None = None,
        singularity_tolerance: float = 1e-3,
        fd_tolerance: float = 0.02,
        history_length: int | None = 10_000,
    ) -> None:
        ur = get_model(model) if isinstance(model, str) else model
        if not isinstance(ur, URModel):
            raise TypeError(f"model must be a model name or a URModel, got {type(model).__name__}")
        rate_value = positive(rate, "rate")
        self._arm = SimArm(
            ur,
            home_joints=home_joints,
            lookahead_time=lookahead_time,
            gain=gain,
            rate=rate_value,
            singularity_tolerance=singularity_tolerance,
            history_length=history_length,
        )
        qd_max = (
            ur.joint_velocity_limits if joint_velocity_limits is None else joint_velocity_limits
        )
        qdd_max = (
            ur.joint_acceleration_limit
            if joint_acceleration_limits is None
            else joint_acceleration_limits
        )
        monitor = LimitMonitor(
            limits,
            joint_velocity_limits=qd_max,
            joint_acceleration_limits=qdd_max,
            joint_names=JOINT_NAMES,
            rate=rate_value,
            raise_on_first=raise_on_violation,
            fd_tolerance=fd_tolerance,
            batch=None if raise_on_violation else MONITOR_BATCH,
        )
        super().__init__(rate_value, monitor)
        self._qd_max = np.array(np.broadcast_to(np.asarray(qd_max, dtype=float), (6,)))
        self._qdd_max = np.array(np.broadcast_to(np.asarray(qdd_max, dtype=float), (6,)))
        self._fd_tol = float(fd_tolerance)
        self._sing_tol = float(singularity_tolerance)
        if tool_position is None:
            self._position = self._arm.start_position
        else:
            p = np.array(tool_position, dtype=float)
            if p.shape != (3,) or not np.all(np.isfinite(p)):
                raise ValueError(
                    f"tool_position must be 3 finite values (m), got {tool_position!r}"
                )
            self._position = p
        self._position_key = _key(self._position)
        # pre-flight IK of the checked plans, by the sample's pose bytes: a streamed
        # sample the pre-flight solved is not solved again (the same branch-nearest
        # solution; a sample the plans did not contain, e.g. a stop from Ctrl-C, is)
        self._plan_joints: dict[bytes, list[float]] = {}
        # commanded quaternions and the joints reached, for the tracking error (FK in
        # batches rather than per tick)
        self._pending: list[tuple[FloatArray, list[float]]] = []
        self._reset_stream_state()

    def _reset_stream_state(self) -> None:
        # per-tick state in Python floats (6-lists): see send()
        self._prev_target = self._arm.joint_list()
        self._prev_demanded = [0.0] * 6

    # ----------------------------------------------------------------- properties

    @property
    def arm(self) -> SimArm:
        """The simulated arm (state, history)."""
        return self._arm

    @property
    def tool_position(self) -> FloatArray:
        """The fixed tool position of every setpoint (m), shape (3,)."""
        return np.array(self._position, dtype=float)

    # ----------------------------------------------------------------- lifecycle

    def connect(self) -> None:
        """Mark connected and clear a latched fault; the arm keeps its joints and is at rest."""
        if self._connected:
            return
        self._arm.stop()
        self._fault = None
        self._connected = True
        self._start_stream()
        self._reset_stream_state()
        self._monitor.reset(self._arm.tool_rotation().as_quat(), at_rest=True)

    def read_orientation(self) -> Rotation:
        """The tool (flange) orientation in the base frame, from the current joints."""
        self._require_connected()
        return self._arm.tool_rotation()

    def read_position(self) -> FloatArray:
        """The tool (flange) position (m) in the base frame, from the current joints."""
        self._require_connected()
        return np.asarray(forward(self._arm.model, self._arm.joints)[:3, 3], dtype=float)

    def send(self, sample: SampleLike) -> None:
        """Solve the setpoint pose, step the arm one command period, check everything.

        Raises
        ------
        DeviceFault
            The pose is unreachable or singular (``code`` ``"unreachable"`` or
            ``"singularity"``); the fault is latched until :meth:`connect` after :meth:`close`.
        LimitViolation
            With ``raise_on_violation=True``, at the first violation (the arm has moved).
        NotConnected
            Before :meth:`connect`.
        """
        # Per tick in Python floats (6-lists), not numpy 6-vectors: each numpy call on a
        # small array costs about a microsecond, which made the model the bulk of a dry run.
        self._require_ready()
        index, t = int(sample.index), float(sample.t)
        quat = sample.quat_xyzw
        if type(quat) is not np.ndarray or quat.dtype != np.float64 or not quat.flags.c_contiguous:
            quat = np.ascontiguousarray(quat, dtype=float)
        position = sample_position(sample)
        if position is None:
            position, where = self._position, self._position_key
        else:
            where = _key(position)
        dt = self._period
        arm = self._arm
        planned = self._plan_joints.get(where + quat.tobytes())
        if planned is not None:
            for p, j in zip(planned, arm.state_lists()[0], strict=True):
                if abs(p - j) >= _SAME_BRANCH:
                    planned = None  # on another branch now: solve as servo_l does
                    break
        if planned is not None:
            arm.servo_joints(planned, dt)  # what servo_l does after solving the same pose
            target = planned
        else:
            pose = np.concatenate([position, Rotation.from_quat(quat).as_rotvec()])
            try:
                target = arm.servo_l(pose, dt).tolist()
            except KinematicsError as exc:
                code = "singularity" if isinstance(exc, Singularity) else "unreachable"
                raise self._latch(
                    f"{self.name}: servoL to sample {index} (t = {t:.6g} s) failed: {exc}", code
                ) from exc
        self._samples += 1
        self._virtual_time += dt
        self._last_command = (t, index)
        self._at_stream(dt)
        demanded = [(v - p) / dt for v, p in zip(target, self._prev_target, strict=True)]
        demanded_acc = [(v - p) / dt for v, p in zip(demanded, self._prev_demanded, strict=True)]
        self._prev_target, self._prev_demanded = target, demanded
        joints, velocities, accelerations = arm.state_lists()
        self._pending.append((quat, joints))
        if len(self._pending) >= _TRACK_BATCH:
            self._flush_tracking()
        monitor = self._monitor
        monitor.check_command(
            t, quat, sample.angular_velocity, sample.angular_acceleration, dt=dt, index=index
        )
        monitor.check_joints(t, target, demanded, demanded_acc, label="demanded", index=index)
        monitor.check_joints(t, joints, velocities, accelerations, label="actual", index=index)

    def _hold_model(self, seconds: float) -> None:
        """The arm follows the held servo target (joints at rest there after a while)."""
        if seconds >= 0.5 / self._arm.rate:
            self._arm.step(seconds)
        self._prev_demanded = [0.0] * 6  # the held target was demanded at rest

    def _flush_tracking(self) -> None:
        """Tracking errors of the pending ticks, in order (one vectorised FK)."""
        if not self._pending:
            return
        quats = np.array([p[0] for p in self._pending])
        joints = np.array([p[1] for p in self._pending])
        self._pending = []
        actual = Rotation.from_matrix(forward(self._arm.model, joints)[:, :3, :3])
        for error in (Rotation.from_quat(quats).inv() * actual).magnitude():
            self._track(float(error))

    def base_report_fields(self) -> dict[str, Any]:
        self._flush_tracking()
        return super().base_report_fields()

    def stop(self) -> None:
        """Decelerate every joint at the acceleration limit to rest (virtual time) and hold."""
        self._require_connected()
        self._virtual_time += self._arm.stop()
        self._reset_stream_state()
        self._monitor.reset(self._arm.tool_rotation().as_quat(), at_rest=True)

    # ----------------------------------------------------------------- pre-flight

    def live_check(self) -> JointSpaceCheck:
        """:meth:`check_plan` from the arm's joints now, for a planning process (no state is
        kept: the new plan's samples are solved again when they are sent)."""
        return JointSpaceCheck(
            self._arm.model, np.array(self._position, dtype=float), np.array(self._arm.joints),
            np.asarray(self._qd_max, dtype=float), np.asarray(self._qdd_max, dtype=float),
            self.name, float(self._rate), tcp_offset=None,
            singularity_tolerance=self._sing_tol, fd_tolerance=self._fd_tol,
        )

    def check_plan(self, trajectory: TrajectoryLike) -> None:
        """Refuse a plan the arm cannot follow; set the command period to ``1 / trajectory.rate``.

        The UR pre-flight (:func:`trajgen.drivers.ur.preflight.check_plan`, shared with the
        real ``ur`` driver): the tool position must be where the arm's TCP is; every sample is
        solved on the branch nearest the previous solution (the first from the current
        joints); joint speeds and accelerations are finite differences of the solutions at
        the trajectory rate, from rest at the current joints when the plan starts there.

        Raises
        ------
        PlanRefused
            ``reason`` ``"rate"`` (faster than the controller), ``"start position"``,
            ``"unreachable"`` or
            ``"singularity"`` (the kinematics error is the ``__cause__``), ``"joint velocity"``
            or ``"joint acceleration"`` (beyond `fd_tolerance`).
        """
        self._check([trajectory], plan_poses(trajectory, self._position), trajectory)

    def check_stream(
        self,
        lead: TrajectoryLike | None,
        loop: TrajectoryLike,
        final_stop: TrajectoryLike | None,
        loops: int | None,
    ) -> None:
        """Refuse a stream the arm cannot follow: :meth:`check_plan`'s checks over the whole
        stream (a position lead-in with its own tool positions, the loop and its seam, the
        final stop) as one joint path from the current joints
        (:func:`trajgen.drivers.ur.preflight.check_stream`, shared with the real ``ur`` driver).

        Raises
        ------
        PlanRefused
            As :meth:`check_plan`; a refusal names the part and its sample.
        """
        parts = [p for p in (lead, loop, final_stop) if p is not None and len(p)]
        stream = stream_poses(lead, loop, final_stop, loops, self._position)
        self._check(parts, stream, parts[0])

    def _check(self, parts: list[TrajectoryLike], stream: StreamPoses,
               first: TrajectoryLike) -> None:
        self._require_ready()
        name = self.name
        rate = float(first.rate)
        check_rate(rate, name, self._rate)
        for part in parts:
            times = np.asarray(part.t, dtype=float)
            quats = np.asarray(part.quat_xyzw, dtype=float)
            if quats.ndim != 2 or quats.shape[1] != 4 or times.shape != (quats.shape[0],):
                raise ValueError(
                    f"trajectory t and quat_xyzw must have shapes (M,) and (M, 4), "
                    f"got {times.shape} and {quats.shape}"
                )
        joints = check_stream(
            self._arm.model,
            stream,
            rate,
            self._arm.joints,
            self._qd_max,
            self._qdd_max,
            device=name,
            singularity_tolerance=self._sing_tol,
            fd_tolerance=self._fd_tol,
            first_at_rest=first_at_rest(first),
        )
        self._period = 1.0 / rate
        quats = np.concatenate([np.asarray(p.quat_xyzw, dtype=float) for p in parts])
        positions = stream.poses[:, :3]
        rows = _part_rows(stream, len(quats))
        listed = joints.tolist()
        # the keys of all samples at once: each row's position and quaternion bytes, as _key
        keyed = np.ascontiguousarray(np.column_stack([positions[rows], quats]), dtype=float)
        raw, size = keyed.tobytes(), keyed.shape[1] * keyed.itemsize
        for i, row in enumerate(rows):
            self._plan_joints[raw[i * size:(i + 1) * size]] = listed[row]

    # ----------------------------------------------------------------- report

    def report(self) -> SimArmReport:
        """Statistics of the run so far (see :class:`SimArmReport`)."""
        return SimArmReport(
            **self.base_report_fields(), joints=tuple(float(v) for v in self._arm.joints)
        )


def _key(position: FloatArray, quat: FloatArray | None = None) -> bytes:
    """The cache key of a commanded pose (its exact bytes; the position's alone without
    `quat`, which send() appends)."""
    key = np.ascontiguousarray(position, dtype=float).tobytes()
    return key if quat is None else key + np.ascontiguousarray(quat, dtype=float).tobytes()


def _part_rows(stream: StreamPoses, count: int) -> list[int]:
    """Stream rows of the parts' own samples (not the loop seam's repeat), `count` of them."""
    rows = [r for name, first, m, _ in stream.parts if name != "loop seam"
            for r in range(first, first + m)]
    assert len(rows) == count
    return rows
