"""Universal Robots adapter over ``ur_rtde`` (extra ``ur``): :class:`URDriver`.

The trajectory's orientation is the TCP orientation in the robot's base frame; every setpoint is
``servoL([x, y, z, rx, ry, rz], speed, acceleration, dt, lookahead_time, gain)`` with the TCP
position held fixed (the position read at :meth:`URDriver.connect`, or `tool_position`) and the
rotation vector of the sample chosen *continuous* with the previous one (the controller
interpolates rotation vectors, so a jump of 2 pi in the vector between two equal rotations
must never reach it).

Clock
-----
The :class:`~trajgen.drivers.streamer.Streamer` owns the clock, so the driver never paces itself.
For a UR, pass :meth:`URDriver.clock` (a :class:`URClock`) to the streamer: it sleeps with the
client's own ``waitPeriod()`` (``clock_nanosleep`` on ``CLOCK_MONOTONIC`` and a final spin), and
its time base is the same monotonic clock as ``initPeriod()``. A
:class:`~trajgen.drivers.clock.RealClock`
also works; the streamer's absolute deadlines ``t0 + k / rate`` keep either drift-free.

Faults
------
:meth:`URDriver.poll` (called by the streamer every tick) raises
:class:`~trajgen.drivers.errors.ConnectionLost` when either interface is disconnected or the RTDE
data stream stalls (no new ``timestamp`` for `stale_timeout`),
:class:`~trajgen.drivers.errors.EmergencyStop`, :class:`~trajgen.drivers.errors.ProtectiveStop`, and
:class:`~trajgen.drivers.errors.DeviceFault` for any other safety mode than normal / reduced, a
robot
mode other than RUNNING or a control script that is not running (stopped from the pendant, or
ended by a runtime error); the robot's own mode is in the message and in ``code``. Every
``False`` returned by the client raises :class:`~trajgen.drivers.errors.DeviceFault` naming the call
(after checking whether a stop or a lost link explains it). A fault is latched: nothing more
is sent; :meth:`URDriver.stop` then does not command the robot (its safety system or the
stopped program already holds it; over a lost link nothing can be sent) and :meth:`close` only
disconnects.

No call can hang
----------------
Every call into the control interface runs on one worker thread of the driver under a
deadline (:data:`CALL_TIMEOUTS`, :mod:`trajgen.drivers.ur.calls`): ur_rtde 1.6.5 waits up to
300 s for a query's answer when the data stream stops, and its reconnect waits without a
timeout. A call that misses its deadline is :class:`~trajgen.drivers.errors.ConnectionLost`
and is abandoned (nothing more is asked of that client). With the data-staleness check of
:meth:`URDriver.poll`, a controller lost at any phase (connect, pre-flight, lead-in, stream,
stop) ends the run within about 2 s, and Ctrl-C interrupts a blocked call at once. The
receive interface's getters (the latest data package, under the client's mutex) are called
directly. Connecting first probes the controller's ports with a TCP connect under a deadline:
the ur_rtde constructors hold the GIL while they wait, so they cannot be abandoned. A command
never goes to a controller that is gone (``calls.unless_gone``: ur_rtde can segfault then).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np
import numpy.typing as npt
import rtde_control
import rtde_receive
from scipy.spatial.transform import Rotation
from trajgen.drivers.base import Driver, SampleLike, TrajectoryLike, sample_position
from trajgen.drivers.errors import (
    ConnectionLost,
    DeviceFault,
    DriverError,
    EmergencyStop,
    NotConnected,
    PlanRefused,
    ProtectiveStop,
)
from trajgen.drivers.ur.calls import (
    CALL_TIMEOUTS,
    DeadlineCaller,
    LinkWatch,
    NotSent,
    data_flows,
    detect_frequency,
    probe,
    unless_gone,
)
from trajgen.drivers.ur.calls import PORTS as _PORTS
from trajgen.drivers.ur.clock import URClock
from trajgen.drivers.ur.kinematics import URModel
from trajgen.drivers.ur.modes import ROBOT_MODE_RUNNING, ROBOT_MODES, RUNTIME_STATES, SAFETY_MODES
from trajgen.drivers.ur.preflight import (
    JointSpaceCheck,
    StreamPoses,
    check_stream,
    first_at_rest,
    plan_poses,
    stream_poses,
)
from trajgen.drivers.ur.report import URReport
from trajgen.drivers.validate import check_rate

from trajgen.rotvec import continuous_rotvec

__all__ = [
    "URClock",
    "URDriver",
    "URReport",
    "continuous_rotvecs",
    "detect_frequency",
]

_log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]

_CATCH_UP = 0.05
_SAFE_MODES = (1, 2)

#: A servoL interval over this many control periods is a gap (the controller held meanwhile).
_GAP_PERIODS = 1.5
#: The constructors hold the GIL (not enforceable while they block; see ``calls``).
_CONSTRUCT_TIMEOUT = 10.0
_EMERGENCY_MODES = (6, 7)


def continuous_rotvecs(rotations: Rotation, previous: npt.ArrayLike | None = None) -> FloatArray:
    """Rotation vectors of `rotations`, each the equivalent one nearest the one before.

    A rotation by angle ``theta`` about ``u`` equals one by ``theta + 2 pi k`` about ``u``; the
    controller interpolates the vectors it receives, so consecutive vectors must not jump from
    ``theta ~ pi`` to ``-pi``. The first vector is the one nearest `previous` (default: scipy's,
    angle in ``[0, pi]``). A thin use of :func:`trajgen.rotvec.continuous_rotvec`.

    Parameters
    ----------
    rotations : scipy.spatial.transform.Rotation
        One or many rotations.
    previous : array_like, shape (3,), optional
        The vector sent just before.

    Returns
    -------
    ndarray, shape (M, 3) (or (3,) for a single rotation)
    """
    rotvecs = continuous_rotvec(rotations, previous)
    return rotvecs[0] if rotations.single else rotvecs


class URDriver(Driver):
    """A UR arm (e-Series or CB3) streaming ``servoL`` setpoints through ``ur_rtde``.

    Registered as ``"ur"``: ``drivers.open("ur", host="192.168.1.10")``.

    Parameters
    ----------
    host : str
        Address of the controller (or of :class:`trajgen.sim.ur.controller.URControllerSim`).
    frequency : float, optional
        Control rate (Hz) for the client and the plan; default: detected from the controller
        (500 e-Series, 125 CB3).
    model : str or URModel, optional
        Kinematic model for the local reachability check (``"ur3e"``, ``"ur5e"``, ``"ur10e"``),
        or a :class:`~trajgen.drivers.ur.kinematics.URModel` (e.g. with the user's own joint
        limits, :func:`trajgen.drivers.device.arm_device`).
    tool_position : array_like, shape (3,), optional
        Fixed TCP position (m, base frame); default the TCP position read at connect.
    lookahead_time : float, optional
        servoL lookahead time (s), ``[0.03, 0.2]``; default 0.1.
    gain : float, optional
        servoL proportional gain, ``[100, 2000]``; default 300.
    speed, acceleration : float, optional
        servoL speed / acceleration arguments (unused by the controller today); 0.5 / 0.5.
    stop_deceleration : float, optional
        servoStop deceleration (m/s^2); default 10.
    stale_timeout : float, optional
        A data stream without a new sample for this long (s) is a lost connection; 0.25 (the
        controller streams at 500 or 125 Hz; shorter values mistake host pauses for a lost link).
    safety_checks : int, optional
        Samples per plan (evenly spaced, first and last included) also checked with the
        controller's ``isPoseWithinSafetyLimits``; every sample is checked with the local
        kinematic model. Default 16.
    tcp_offset : array_like, shape (6,), optional
        The TCP offset (flange -> TCP, m and rotation vector) the user's device description
        says the controller has; :meth:`connect` refuses a controller whose ``getTCPOffset``
        differs (by more than 0.1 mm or 1 mrad): the plan would be for another tool. Default
        None: whatever the controller has.

    Raises
    ------
    ValueError
        For out-of-range parameters.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        *,
        frequency: float | None = None,
        model: str | URModel = "ur5e",
        tool_position: npt.ArrayLike | None = None,
        lookahead_time: float = 0.1,
        gain: float = 300.0,
        speed: float = 0.5,
        acceleration: float = 0.5,
        stop_deceleration: float = 10.0,
        stale_timeout: float = 0.25,
        safety_checks: int = 16,
        tcp_offset: npt.ArrayLike | None = None,
    ) -> None:
        from trajgen.drivers.ur.kinematics import get_model

        if not isinstance(host, str) or not host:
            raise ValueError(f"host must be a non-empty string, got {host!r}")
        if frequency is not None:
            frequency = float(frequency)
            if not math.isfinite(frequency) or frequency <= 0.0:
                raise ValueError(f"frequency must be a positive number of Hz, got {frequency!r}")
        if not 0.03 <= float(lookahead_time) <= 0.2:
            raise ValueError(f"lookahead_time must be in [0.03, 0.2] s, got {lookahead_time!r}")
        if not 100.0 <= float(gain) <= 2000.0:
            raise ValueError(f"gain must be in [100, 2000], got {gain!r}")
        if not 0.0 < float(stale_timeout) < 10.0:
            raise ValueError(f"stale_timeout must be in (0, 10) s, got {stale_timeout!r}")
        if int(safety_checks) < 0:
            raise ValueError(f"safety_checks must be >= 0, got {safety_checks!r}")
        self._host = host
        self._frequency_arg = frequency
        self._frequency = 500.0 if frequency is None else frequency
        self._model = get_model(model) if isinstance(model, str) else model
        self._expected_tcp: FloatArray | None = None
        if tcp_offset is not None:
            tcp = np.array(tcp_offset, dtype=float).reshape(-1)
            if tcp.shape != (6,) or not np.all(np.isfinite(tcp)):
                raise ValueError(f"tcp_offset must be 6 finite values (m, rad), got "
                                 f"{tcp_offset!r}")
            self._expected_tcp = tcp
        self._tool_position_arg: FloatArray | None = None
        if tool_position is not None:
            p = np.array(tool_position, dtype=float)
            if p.shape != (3,) or not np.all(np.isfinite(p)):
                raise ValueError(
                    f"tool_position must be 3 finite values (m), got {tool_position!r}"
                )
            self._tool_position_arg = p
        self._lookahead = float(lookahead_time)
        self._gain = float(gain)
        self._speed = float(speed)
        self._acceleration = float(acceleration)
        self._stop_deceleration = float(stop_deceleration)
        self._stale_timeout = float(stale_timeout)
        self._safety_checks = int(safety_checks)
        self._control: Any = None
        self._receive: Any = None
        self._watch: LinkWatch | None = None  # shows at once a controller gone (calls.py)
        # the control and the receive interface are each used from one worker thread, every
        # call under a deadline (CALL_TIMEOUTS); the receive getters read the client's latest
        # data package under its mutex and are called directly
        self._calls = DeadlineCaller(f"ur {host}")
        self._rx_calls = DeadlineCaller(f"ur {host}")
        self._position = np.zeros(3)
        self._tcp_offset = np.zeros(6)
        self._actual_q = np.zeros(6)  # the joints last read by the streaming thread (rad)
        self._reset_stats()

    def _reset_stats(self) -> None:
        self._fault: DriverError | None = None
        self._link_lost = False
        self._prev_rotvec: FloatArray | None = None
        self._sent = 0
        self._send_times: list[float] = []
        self._err_max = 0.0
        self._err_sq = 0.0
        self._err_last = 0.0
        self._last_stamp: float | None = None
        self._last_stamp_change = time.monotonic()

    # ----------------------------------------------------------------- identity

    @property
    def name(self) -> str:
        """``"ur"``."""
        return "ur"

    @property
    def rate(self) -> float:
        """Control rate (Hz): `frequency`, else the detected one (500 before connecting)."""
        return self._frequency

    @property
    def connected(self) -> bool:
        """Whether both RTDE interfaces are open (the link may have dropped since; see poll)."""
        return self._control is not None and self._receive is not None

    @property
    def host(self) -> str:
        """The controller's address."""
        return self._host

    @property
    def tool_position(self) -> FloatArray:
        """The fixed TCP position of every setpoint (m), shape (3,)."""
        return np.array(self._position, dtype=float)

    @property
    def samples_sent(self) -> int:
        """servoL commands sent since connect."""
        return self._sent

    # ----------------------------------------------------------------- lifecycle

    def connect(self) -> None:
        """Open the receive and control interfaces (the control script is uploaded).

        Reads the TCP pose (the fixed tool position unless `tool_position` was given) and the TCP
        offset, and refuses a robot that is not ready (see :meth:`poll`).

        Raises
        ------
        ConnectionLost
            The controller cannot be reached.
        DeviceFault
            The robot is stopped, faulted or not running.
        """
        if self.connected:
            return
        if self._frequency_arg is None:
            self._frequency = detect_frequency(self._host)
        self._reset_stats()
        # a gone or unreachable controller fails here, within the deadline: the ur_rtde
        # constructors hold the GIL while they wait, so they cannot be abandoned
        probe(self._host, _PORTS, CALL_TIMEOUTS["connect"], "ur")
        self._calls = DeadlineCaller(f"ur {self._host}")
        self._rx_calls = DeadlineCaller(f"ur {self._host}")
        try:
            self._receive = self._rx_calls.call(
                "RTDEReceiveInterface()", rtde_receive.RTDEReceiveInterface, self._host,
                self._frequency, timeout=_CONSTRUCT_TIMEOUT,
            )
            self._control = self._calls.call(
                "RTDEControlInterface()", rtde_control.RTDEControlInterface, self._host,
                self._frequency, timeout=_CONSTRUCT_TIMEOUT,
            )
            self._watch = LinkWatch(self._host, CALL_TIMEOUTS["connect"])
        except (RuntimeError, ConnectionLost) as exc:
            self.close()
            raise ConnectionLost(f"ur: cannot connect to {self._host}: {exc}") from exc
        try:
            self._check_state()
            pose = np.asarray(self._receive.getActualTCPPose(), dtype=float)
            if pose.shape != (6,):
                raise DeviceFault(
                    f"ur: getActualTCPPose returned {pose.tolist()!r}", device="ur", code="pose"
                )
            offset = np.asarray(self._call("getTCPOffset"), dtype=float)
            if offset.shape != (6,):
                raise DeviceFault(
                    "ur: getTCPOffset() failed (returned no offset)", device="ur", code="tcp"
                )
            expected = self._expected_tcp
            if expected is not None and (
                    np.max(np.abs(offset[:3] - expected[:3])) > 1e-4
                    or np.max(np.abs(offset[3:] - expected[3:])) > 1e-3):
                raise DeviceFault(
                    f"ur: the controller's TCP offset {np.round(offset, 6).tolist()} differs "
                    f"from the device description's tcp_offset {np.round(expected, 6).tolist()} "
                    "(m, rad): set the TCP on the robot (or correct the description)",
                    device="ur", code="tcp")
        except BaseException:
            self.close()
            raise
        self._tcp_offset = offset
        self._actual_q = np.asarray(self._receive.getActualQ(), dtype=float)
        self._position = (
            pose[:3].copy() if self._tool_position_arg is None else self._tool_position_arg
        )
        self._last_stamp = float(self._receive.getTimestamp())
        self._last_stamp_change = time.monotonic()
        _log.info("ur: connected to %s at %g Hz, TCP at %s", self._host, self._frequency, pose)

    def clock(self) -> URClock:
        """A :class:`URClock` pacing the streamer with this connection's ``waitPeriod()``."""
        self._require_connected()
        return URClock(self._control, self._frequency)

    def read_orientation(self) -> Rotation:
        """The actual TCP orientation (``getActualTCPPose``) in the base frame."""
        self._require_connected()
        pose = self._receive.getActualTCPPose()
        return Rotation.from_rotvec(np.asarray(pose, dtype=float)[3:])

    def read_position(self) -> FloatArray:
        """The actual TCP position (m, ``getActualTCPPose``) in the base frame."""
        self._require_connected()
        pose: FloatArray = np.array(self._receive.getActualTCPPose(), dtype=float)
        return pose[:3]

    def pose_for(self, sample: SampleLike) -> FloatArray:
        """The servoL pose of `sample` (its lead-in position or the fixed one, and a continuous
        rotation vector); no state.

        Returns
        -------
        ndarray, shape (6,)
        """
        rotation = Rotation.from_quat(np.asarray(sample.quat_xyzw, dtype=float))
        rv = continuous_rotvecs(rotation, self._prev_rotvec)
        position = sample_position(sample)
        return np.concatenate([self._position if position is None else position, rv])

    def send(self, sample: SampleLike) -> None:
        """Send one ``servoL`` to the sample's orientation at the fixed (or lead-in) position.

        Raises
        ------
        DeviceFault, ProtectiveStop, EmergencyStop, ConnectionLost
            servoL returned False (the cause is looked up), or an earlier fault is latched.
        """
        self._require_ready()
        pose = self.pose_for(sample)
        try:
            ok = self._call(
                "servoL",
                pose.tolist(),
                self._speed,
                self._acceleration,
                1.0 / self._frequency,
                self._lookahead,
                self._gain,
                timeout="realtime",
                command=True,
            )
        except RuntimeError as exc:
            raise self._latch(ConnectionLost(f"ur: servoL failed: {exc}")) from exc
        if not ok:
            self._failed("servoL")
        self._prev_rotvec = pose[3:]
        self._sent += 1
        self._send_times.append(time.perf_counter())
        actual = Rotation.from_rotvec(np.asarray(self._receive.getActualTCPPose())[3:])
        self._actual_q = np.asarray(self._receive.getActualQ(), dtype=float)  # live_check's
        target = Rotation.from_rotvec(pose[3:])
        error = float((target.inv() * actual).magnitude())
        self._err_max = max(self._err_max, error)
        self._err_sq += error * error
        self._err_last = error

    def stop(self) -> None:
        """``servoStop``: decelerate to rest and hold (the call returns once stopped).

        After a fault nothing is sent: a safety stop or a stopped program already holds the
        robot, and over a lost link nothing can be. Safe to call repeatedly.

        Raises
        ------
        DeviceFault
            servoStop returned False on a robot that looked ready.
        ConnectionLost
            The link is found lost (or servoStop missed its deadline): whether the robot
            stopped on path is unknown.
        """
        if not self.connected:
            return
        self._prev_rotvec = None
        if self._fault is not None:
            _log.info("ur: stop() after %s: not commanding the robot", type(self._fault).__name__)
            return
        try:
            self._check_state()
        except ConnectionLost as exc:
            # nothing can be known of the robot's motion over a lost link: that is a failure
            raise self._latch(exc) from None
        except DriverError as exc:
            _log.warning("ur: stop(): %s; the robot is held by its controller", exc)
            return
        try:
            ok = self._call("servoStop", self._stop_deceleration, timeout="stop", command=True)
        except RuntimeError as exc:
            raise self._latch(ConnectionLost(f"ur: servoStop failed: {exc}")) from exc
        if not ok:
            self._failed("servoStop")

    def close(self) -> None:
        """``stopScript`` (unless the link is lost or the script not running), then disconnect."""
        control, receive = self._control, self._receive
        self._control = self._receive = None
        if self._watch is not None:
            self._watch.close()
        calls, rx_calls = self._calls, self._rx_calls
        if control is not None and not calls.broken:
            query = CALL_TIMEOUTS["query"]
            try:
                if (
                    not self._link_lost
                    and calls.call("isConnected", control.isConnected, timeout=query)
                    and calls.call("isProgramRunning", control.isProgramRunning, timeout=query)
                ):
                    calls.call("stopScript", control.stopScript, timeout=query)
            except (RuntimeError, DriverError) as exc:
                _log.warning("ur: stopScript failed: %s", exc)
        for name, client, caller in (("control", control, calls), ("receive", receive, rx_calls)):
            if client is None:
                continue
            if caller.broken:
                # the worker is still inside the client library: leave the object to it
                _log.info("ur: %s interface not disconnected: %s never returned", name,
                          caller.stuck_in)
            else:
                # over a healthy link a slow disconnect is waited for (a new connection must
                # not race it); over a lost one the client waits for its read timeout
                timeout = CALL_TIMEOUTS["disconnect"] * (1.0 if self._link_lost else 10.0)
                try:
                    caller.call(f"{name} disconnect", client.disconnect, timeout=timeout)
                except (RuntimeError, DriverError) as exc:
                    # over a lost link this is expected (the client waits for its read timeout)
                    level = logging.INFO if self._link_lost else logging.WARNING
                    _log.log(level, "ur: %s disconnect failed: %s", name, exc)
            caller.close()

    def join(self, timeout: float = 10.0) -> bool:
        """After :meth:`close`, wait up to `timeout` s for calls abandoned at their deadline.

        ``close()`` returns within its deadlines; a client call that missed one goes on in
        the driver's worker thread (ur_rtde's disconnect waits for its read timeout, 2.5 s).
        A program that goes on using the controller (a new driver at the same address) joins
        first: ur_rtde 1.6.5 can crash when its disconnect races a new connection. Returns
        whether every call is over (a controller that is gone can keep one for good).
        """
        end = time.monotonic() + timeout
        done = self._calls.join(max(0.0, end - time.monotonic()))
        return self._rx_calls.join(max(0.0, end - time.monotonic())) and done

    # ----------------------------------------------------------------- state

    def poll(self) -> None:
        """Raise if the robot cannot follow setpoints (see the module notes).

        Raises
        ------
        ConnectionLost, EmergencyStop, ProtectiveStop, DeviceFault
        """
        self._require_ready()
        try:
            self._check_state()
        except DriverError as exc:
            raise self._latch(exc) from None

    def _receive_catch_up(self) -> bool:
        """Spin, at most `_CATCH_UP` s, until the receive interface delivers ~2 more packages.

        The control interface's state can be a cycle or two newer than the receive
        interface's; this is the one place the driver waits. Returns False on timeout.
        """
        return data_flows(self._receive, self._frequency, _CATCH_UP)

    def _check_state(self, *, caught_up: bool = False) -> None:
        receive = self._receive
        if not receive.isConnected() or not self._call("isConnected"):
            self._link_lost = True
            raise ConnectionLost(f"ur: the RTDE connection to {self._host} is lost")
        now = time.monotonic()
        stamp = float(receive.getTimestamp())
        if stamp != self._last_stamp:
            self._last_stamp, self._last_stamp_change = stamp, now
        elif now - self._last_stamp_change > self._stale_timeout and self._receive_catch_up():
            # our own process was paused (the receive thread had not run): data is flowing
            self._last_stamp, self._last_stamp_change = float(receive.getTimestamp()), now
        elif now - self._last_stamp_change > self._stale_timeout:
            self._link_lost = True
            raise ConnectionLost(
                f"ur: no RTDE data from {self._host} for "
                f"{(now - self._last_stamp_change) * 1e3:.0f} ms (stalled data stream or lost link)"
            )
        safety = int(receive.getSafetyMode())
        safety_name = SAFETY_MODES.get(safety, f"unknown safety mode {safety}")
        if receive.isEmergencyStopped() or safety in _EMERGENCY_MODES:
            raise EmergencyStop(
                f"ur: emergency stop (safety mode {safety_name})", device="ur", code=safety_name
            )
        if receive.isProtectiveStopped() or safety == 3:
            raise ProtectiveStop(
                f"ur: protective stop (safety mode {safety_name})", device="ur", code=safety_name
            )
        if safety not in _SAFE_MODES:
            raise DeviceFault(f"ur: safety mode {safety_name}", device="ur", code=safety_name)
        robot = int(receive.getRobotMode())
        if robot != ROBOT_MODE_RUNNING:
            name = ROBOT_MODES.get(robot, f"unknown robot mode {robot}")
            raise DeviceFault(f"ur: robot mode {name}, not RUNNING", device="ur", code=name)
        if not self._call("isProgramRunning"):
            if not caught_up and self._receive_catch_up():
                # a protective or emergency stop also stops the script: let the receive
                # interface show which, so the error names the cause
                self._check_state(caught_up=True)
            runtime = int(receive.getRuntimeState())
            name = RUNTIME_STATES.get(runtime, f"unknown runtime state {runtime}")
            if runtime == 2:  # the receive interface has not seen it yet
                name = "not PLAYING"
            raise DeviceFault(
                f"ur: the control script is not running (runtime state {name}; stopped from the "
                "pendant or by a runtime error)",
                device="ur",
                code=name,
            )

    def _failed(self, call: str) -> None:
        """A client call returned False: raise the reason (a stop, a lost link) or say so.

        The control interface's state can be a cycle or two newer than the receive interface's,
        so the receive interface is first given up to `_CATCH_UP` seconds (a bounded spin on its
        timestamp, the one place the driver waits) to deliver two more data packages.
        """
        try:
            if not self._receive_catch_up():
                self._link_lost = True
                raise ConnectionLost(
                    f"ur: {call}() returned False and no RTDE data arrived from {self._host} "
                    f"for {_CATCH_UP * 1e3:.0f} ms: the connection is lost"
                )
            self._check_state(caught_up=True)
        except DriverError as exc:
            raise self._latch(exc) from None
        raise self._latch(DeviceFault(f"ur: {call}() returned False", device="ur", code=call))

    def _call(self, name: str, *args: Any, timeout: str = "query", command: bool = False) -> Any:
        """``control.<name>(*args)`` on the worker thread within ``CALL_TIMEOUTS[timeout]``; a
        `command` (what writes: servoL, servoStop) only while the controller is not gone (the
        link watch, both interfaces), checked just before it on that thread (``unless_gone``).

        Raises
        ------
        ConnectionLost
            The call missed its deadline, or an earlier one did (latched, the link is lost),
            or a command was not sent over a lost link.
        RuntimeError
            Raised by the client.
        """
        fn = getattr(self._control, name)
        if command:
            fn, args = unless_gone, (self._receive, self._control, self._watch,
                                     self._frequency, self._host, fn, *args)
        try:
            result = self._calls.call(name, fn, *args, timeout=CALL_TIMEOUTS[timeout],
                                      alive=self._alive)
        except ConnectionLost as exc:
            raise self._latch(exc) from None
        if isinstance(result, NotSent):
            raise self._latch(ConnectionLost(f"ur: {name} not sent: {result.reason}"))
        return result

    def _alive(self) -> bool:
        """Whether the controller's data stream still flows (a slow call is not a lost link)."""
        receive = self._receive
        if receive is None or not receive.isConnected():
            return False
        stamp, now = float(receive.getTimestamp()), time.monotonic()
        if stamp != self._last_stamp:
            self._last_stamp, self._last_stamp_change = stamp, now
        return now - self._last_stamp_change < self._stale_timeout

    def _latch(self, exc: DriverError) -> DriverError:
        if isinstance(exc, ConnectionLost):
            self._link_lost = True
        if self._fault is None:
            self._fault = exc
        return exc

    def _require_connected(self) -> None:
        if not self.connected:
            raise NotConnected("ur: call connect() (or use 'with') first")

    def _require_ready(self) -> None:
        self._require_connected()
        if self._fault is not None:
            fault = self._fault
            message = f"{fault.args[0] if fault.args else fault}; close() and connect() to clear it"
            if isinstance(fault, DeviceFault):
                raise type(fault)(message, device=fault.device, code=fault.code)
            raise type(fault)(message)

    # ----------------------------------------------------------------- pre-flight

    def live_check(self) -> JointSpaceCheck:
        """The pre-flight of a live edit: :meth:`check_plan`'s joint-space checks, without a
        ur_rtde call (only the streaming thread calls ur_rtde).

        From the joints the streaming thread last read (at :meth:`connect`, then with every
        :meth:`send`); a picklable :class:`~trajgen.drivers.ur.preflight.JointSpaceCheck` a
        planning process runs. The controller's ``isPoseWithinSafetyLimits`` queries of
        :meth:`check_plan` are script calls on the control interface that streams: they are
        not made for live edits (the controller still protective-stops what its safety
        limits forbid).
        """
        self._require_ready()
        return JointSpaceCheck(
            self._model, np.array(self._position, dtype=float), self._actual_q.copy(),
            np.asarray(self._model.joint_velocity_limits, dtype=float),
            np.broadcast_to(np.asarray(self._model.joint_acceleration_limit, dtype=float),
                            (6,)).copy(),
            "ur", float(self._frequency), exact_rate=True,
            tcp_offset=np.array(self._tcp_offset, dtype=float), singularity_tolerance=1e-6,
        )

    def check_plan(self, trajectory: TrajectoryLike) -> None:
        """Refuse a plan the robot cannot follow, before any motion.

        Checks (:func:`trajgen.drivers.ur.preflight.check_plan`, shared with ``sim-arm``): the
        plan rate equals the control rate; the tool position is where the TCP actually is;
        every sample's pose (fixed position + orientation) is reachable and off the
        singularities, solved on the branch nearest the previous sample from the actual joints
        (``getActualQ``), with the local kinematic model; the joint speeds and accelerations
        are within the model's limits, from rest at the actual joints when the plan starts
        there; and up to
        `safety_checks` samples pass the controller's ``isPoseWithinSafetyLimits``.

        Raises
        ------
        PlanRefused
            With ``reason`` and the first offending sample ``index``.
        DeviceFault, ConnectionLost
            The robot is not ready, or a query failed.
        """
        self._check(plan_poses(trajectory, self._position), trajectory)

    def check_stream(
        self,
        lead: TrajectoryLike | None,
        loop: TrajectoryLike,
        final_stop: TrajectoryLike | None,
        loops: int | None,
    ) -> None:
        """Refuse a stream the robot cannot follow, before any motion: the checks of
        :meth:`check_plan` over the whole stream (a position lead-in with its own tool
        positions, the loop and its seam, the final stop) as one joint path from the actual
        joints (:func:`trajgen.drivers.ur.preflight.check_stream`, shared with ``sim-arm``).

        Raises
        ------
        PlanRefused, DeviceFault, ConnectionLost
            As :meth:`check_plan`; a refusal names the part and its sample.
        """
        stream = stream_poses(lead, loop, final_stop, loops, self._position)
        self._check(stream, lead if lead is not None and len(lead) else loop)

    def _check(self, stream: StreamPoses, first: TrajectoryLike) -> None:
        self._require_ready()
        self.poll()
        rate = float(first.rate)
        check_rate(rate, "ur", self._frequency, exact=True)
        times, poses = stream.times, stream.poses
        q = np.asarray(self._receive.getActualQ(), dtype=float)
        check_stream(
            self._model, stream, rate, q, self._model.joint_velocity_limits,
            self._model.joint_acceleration_limit, device="ur", tcp_offset=self._tcp_offset,
            singularity_tolerance=1e-6, first_at_rest=first_at_rest(first),
        )
        count = min(self._safety_checks, len(poses))
        if count:
            for i in np.unique(np.linspace(0, len(poses) - 1, count).round().astype(int)):
                tcp = poses[int(i)].tolist()
                try:
                    ok = self._call("isPoseWithinSafetyLimits", tcp)
                except RuntimeError as exc:
                    raise self._latch(
                        ConnectionLost(f"ur: isPoseWithinSafetyLimits failed: {exc}")
                    ) from exc
                if not ok:
                    self.poll()  # a stop or a lost link explains a False
                    name, local = stream.where(int(i))
                    raise PlanRefused(
                        f"ur: {name} sample {local} (t = {times[int(i)]:.6g} s), pose "
                        f"{np.round(tcp, 6).tolist()}, is outside the controller's safety limits",
                        device="ur",
                        reason="safety limits",
                        index=int(i),
                        time=float(times[int(i)]),
                    )

    # ----------------------------------------------------------------- report

    def report(self) -> URReport:
        """Statistics since connect (see :class:`URReport`)."""
        intervals = np.diff(np.asarray(self._send_times))
        have = intervals.size > 0
        tolerance = _GAP_PERIODS / self._frequency
        n = self._sent
        return URReport(
            device="ur",
            samples=n,
            rate=self._frequency,
            servo_interval_median=float(np.median(intervals)) if have else None,
            servo_interval_p99=float(np.percentile(intervals, 99)) if have else None,
            servo_interval_max=float(np.max(intervals)) if have else None,
            servo_gaps=int(np.count_nonzero(intervals > tolerance)),
            servo_gap_tolerance=tolerance,
            max_tracking_error=self._err_max,
            rms_tracking_error=math.sqrt(self._err_sq / n) if n else 0.0,
            final_tracking_error=self._err_last,
            lookahead_time=self._lookahead,
            gain=self._gain,
            tool_position=tuple(float(v) for v in self._position),
            fault=None if self._fault is None else str(self._fault),
        )
