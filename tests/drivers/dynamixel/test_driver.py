"""DynamixelDriver end to end: the real dynamixel_sdk over the virtual bus's pseudo-terminal.

Streams (goals on the bus equal the planned pan/tilt ticks, zero violations), the servo setup,
pre-flight refusals, every injected fault ending in the right exception or a bounded retry with
the head holding, the error mapping, and the achieved loop rate."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Iterator

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from trajgen.drivers import FakeClock, RealClock, Streamer, TickInfo
from trajgen.drivers.dynamixel.geometry import (
    angle_to_ticks,
    pan_tilt_to_rotation,
    rotation_to_pan_tilt,
)
from trajgen.drivers.errors import (
    ConnectionLost,
    DeviceFault,
    DriverError,
    MissingExtra,
    PlanRefused,
)
from trajgen.sim.dynamixel.bus import VirtualDynamixelBus
from trajgen.sim.monitor import LimitMonitor

from trajgen import drivers
from trajgen.limits import Limits
from trajgen.splines import CatmullRom
from trajgen.timing import retime
from trajgen.trajectory import Sample, Trajectory

#: Real sockets / ptys and a controller process: depends on the wall clock (see conftest).
WALLCLOCK = True


sdk = pytest.importorskip("dynamixel_sdk")
port_handler = pytest.importorskip("dynamixel_sdk.port_handler")
from trajgen.drivers.dynamixel.control_table import to_signed32  # noqa: E402
from trajgen.drivers.dynamixel.driver import DynamixelDriver  # noqa: E402
from trajgen.drivers.dynamixel.sdk import (  # noqa: E402
    COMM_NOT_AVAILABLE,
    COMM_PORT_BUSY,
    COMM_RX_CORRUPT,
    COMM_RX_FAIL,
    COMM_RX_TIMEOUT,
    COMM_TX_ERROR,
    COMM_TX_FAIL,
    comm_error,
)

RATE = 100.0
LIMITS = Limits(1.5, 4.0)
PAN_TILT_KEYS = pan_tilt_to_rotation(np.radians([0, 50, 100, 50]), np.radians([0, 20, -10, -20]))


@pytest.fixture(scope="module", autouse=True)
def responsive_threads() -> Iterator[None]:
    # The bus answers from a thread of this process; a short switch interval keeps the GIL
    # from adding up to 5 ms to every answer.
    old = sys.getswitchinterval()
    sys.setswitchinterval(5e-4)
    yield
    sys.setswitchinterval(old)


@pytest.fixture(scope="module")
def loop() -> Trajectory:
    return retime(CatmullRom(PAN_TILT_KEYS, closed=True), LIMITS, rate=RATE).sample(RATE)


@pytest.fixture
def bus() -> Iterator[VirtualDynamixelBus]:
    with VirtualDynamixelBus() as b:
        yield b


@pytest.fixture(autouse=True)
def pause_tolerant_timeout(monkeypatch: pytest.MonkeyPatch) -> None:
    # This VM pauses whole processes for up to ~110 ms now and then; with the SDK's default
    # 34 ms packet timeout such a pause looks like a lost answer. A long timeout costs nothing
    # while the bus answers; the fault tests shorten it again (fast_timeout).
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 100)


@pytest.fixture
def fast_timeout(monkeypatch: pytest.MonkeyPatch) -> None:
    # 34 ms per timeout (the SDK default): short enough for fast fault tests, and with
    # retries a process pause (up to ~110 ms here) cannot exhaust every attempt
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 16)


def pan_tilt_trajectory(pan: np.ndarray, tilt: np.ndarray, rate: float = RATE) -> Trajectory:
    m = len(pan)
    zeros = np.zeros((m, 3))
    q = pan_tilt_to_rotation(pan, tilt).as_quat()
    return Trajectory(np.arange(m) / rate, q, zeros, zeros, rate=rate)


def expected_ticks(samples: list[Sample], start_pan: float) -> tuple[list[int], list[int]]:
    pan, tilt, _ = rotation_to_pan_tilt(
        Rotation.from_quat([s.quat_xyzw for s in samples]), previous_pan=start_pan
    )
    return angle_to_ticks(pan).tolist(), angle_to_ticks(tilt).tolist()


# ---------------------------------------------------------------------- streaming


def test_loops_stream_the_planned_ticks_with_zero_violations(
    bus: VirtualDynamixelBus, loop: Trajectory
) -> None:
    sent: list[Sample] = []
    with drivers.open("dynamixel", port=bus.path, retries=3) as head:
        assert isinstance(head, DynamixelDriver)
        limits = head.plan_limits(LIMITS)
        bus.clear_goal_log()  # drop connect()'s Goal Position = Present Position
        report = Streamer(
            head,
            loop,
            limits,
            clock=FakeClock(),
            loops=3,
            on_tick=lambda info: sent.append(info.sample),
        ).run()
        # the hold's Sync Write has no answer: a read's answer says the bus has handled it
        # (packets are handled in order), however late the bus thread ran on a loaded host
        head.read_orientation()
        streamed = len(bus.goal_log)
    assert report.completed and report.loops_completed == 3
    assert report.missed_deadlines == 0
    pan_goals, tilt_goals = bus.goals(1), bus.goals(2)
    want_pan, want_tilt = expected_ticks(sent, 0.0)
    assert streamed == 2 * len(sent) + 2  # + the hold of stop()
    assert pan_goals[: len(sent)] == want_pan
    assert tilt_goals[: len(sent)] == want_tilt
    # the limit monitor on what the bus received: servo caps and the plan's limits
    monitor = LimitMonitor(
        limits,
        axis_velocity_limit=head.model.max_velocity,
        axis_acceleration_limit=head.model.max_acceleration,
        rate=RATE,
    )
    angles = np.column_stack([pan_goals[: len(sent)], tilt_goals[: len(sent)]]) - 2048
    rates = np.diff(angles * (2 * math.pi / 4096), axis=0) * RATE
    for k, sample in enumerate(sent):
        monitor.check_command(
            sample.t,
            sample.quat_xyzw,
            sample.angular_velocity,
            sample.angular_acceleration,
            dt=1 / RATE,
            index=k,
        )
        if 0 < k:
            monitor.check_axes(sample.t, *rates[k - 1], index=k)
    assert monitor.violation_count == 0, monitor.first_violation
    # left holding: torque on (the default), at rest where the stream ended
    for servo in bus.servos.values():
        assert servo.torque_enabled
    assert bus.servos[1].get("operating_mode") == 4 and bus.servos[2].get("operating_mode") == 3


def test_real_time_loop_rate(bus: VirtualDynamixelBus) -> None:
    """100 Hz on the real clock; the driver's report has the per-tick bus time.

    Asserted is what holds on a loaded machine whose VM pauses processes for ~110 ms: the
    stream keeps its schedule (never faster than 100 Hz; later only by the late ticks it
    reports), and the per-tick bus time is real (at least the bytes' time on the wire) and
    short of the SDK's packet timeout (no median tick waited for a lost answer). How fast
    the bus answers under load is for bench/, not for a test.
    """
    pan = np.radians(30) * (1 - np.cos(np.linspace(0, 2 * np.pi, 201)))
    motion = pan_tilt_trajectory(pan, 0.3 * pan)
    with DynamixelDriver(bus.path, retries=3) as head:
        # arrays without a timing cannot plan a resume after a VM pause: send on, late
        streamer = Streamer(head, motion, LIMITS, clock=RealClock(), gap_tolerance=math.inf)
        report = streamer.run()
    device = report.device
    assert report.completed and device.samples == report.samples_sent == len(motion)
    # tick k is due k / 100 s after the first, moved on only by the late ticks
    scheduled = (len(motion) - 1) / RATE + report.late_slip
    assert scheduled - 1e-6 <= report.duration <= scheduled + max(report.lateness_max, 0.0)
    # median poll + sync write + sync read: the sync read of velocity and position alone is
    # 14 + 2 x 19 bytes on the wire at 10 bits a byte; a timeout would cost 2 latency timers
    wire = (14 + 2 * 19) * 10 / bus.baudrate
    assert device.io_p50 is not None and wire <= device.io_p50 <= device.io_max  # type: ignore[operator]
    assert device.io_p50 < 2 * port_handler.LATENCY_TIMER * 1e-3
    assert (
        device.max_tracking_error_ticks < 600
    )  # wall-time servo model; loose on a loaded machine


def test_setup_writes_modes_limits_profile_and_close_keeps_torque(bus: VirtualDynamixelBus) -> None:
    head = DynamixelDriver(
        bus.path,
        multi_turn_pan=False,
        pan_range=(-2.0, 2.0),
        tilt_range=(-1.0, 1.2),
        max_velocity=3.0,
        max_acceleration=10.0,
    )
    with head:
        pan, tilt = bus.servos[1], bus.servos[2]
        assert pan.get("operating_mode") == 3 and tilt.get("operating_mode") == 3
        assert tilt.get("min_position_limit") == 2048 - 652
        assert tilt.get("max_position_limit") == 2048 + 782
        assert pan.get("min_position_limit") == 2048 - 1304
        assert pan.get("velocity_limit") == round(3.0 * 60 / (2 * math.pi) / 0.229)
        assert pan.get("profile_acceleration") == round(10.0 * 3600 / (2 * math.pi) / 214.577)
        assert pan.torque_enabled and tilt.torque_enabled
        assert head.servo_models[1].name == "XM430-W350"
        assert np.allclose(head.read_orientation().as_quat(), [0, 0, 0, 1])
    assert bus.servos[1].torque_enabled  # torque_off_on_close=False by default
    with DynamixelDriver(bus.path, torque_off_on_close=True):
        pass
    assert not bus.servos[1].torque_enabled and not bus.servos[2].torque_enabled


def test_multi_turn_pan_goes_past_one_turn(bus: VirtualDynamixelBus) -> None:
    pan = np.linspace(0.0, 2.5 * np.pi, 600)
    spin = pan_tilt_trajectory(pan, np.full_like(pan, 0.2))
    with DynamixelDriver(bus.path, retries=3) as head:
        bus.clear_goal_log()
        head.check_plan(spin)
        for sample in spin:
            head.send(sample)
    assert bus.goals(1)[len(pan) - 1] == int(angle_to_ticks(pan[-1]))
    assert bus.goals(1)[len(pan) - 1] > 4096 + 2048


# ---------------------------------------------------------------------- pre-flight


def test_impossible_tilt_is_refused_before_motion(bus: VirtualDynamixelBus) -> None:
    pan = np.zeros(50)
    tilt = np.linspace(0.0, 1.4, 50)
    with DynamixelDriver(bus.path, tilt_range=(-0.5, 1.0)) as head:
        bus.clear_goal_log()
        with pytest.raises(PlanRefused, match="tilt") as info:
            Streamer(head, pan_tilt_trajectory(pan, tilt), LIMITS, clock=FakeClock()).run()
        assert info.value.reason == "tilt range" and info.value.axis == "tilt"
    assert bus.goals(2)[:1] == [2048] or bus.goals(2) == []  # only the hold on close


def test_zenith_singularity_and_rate_and_pan_range_are_refused(bus: VirtualDynamixelBus) -> None:
    with DynamixelDriver(bus.path) as head:
        # look-at straight over the top: pan must flip by pi in one tick
        tilt = np.linspace(1.2, math.pi - 1.2, 41)
        over = np.where(tilt > math.pi / 2, math.pi, 0.0)
        with pytest.raises(PlanRefused) as info:
            head.check_plan(pan_tilt_trajectory(over, np.minimum(tilt, math.pi - tilt)))
        assert info.value.reason == "singularity" and info.value.axis == "pan"
    with DynamixelDriver(bus.path, multi_turn_pan=False) as head:
        fast = pan_tilt_trajectory(np.zeros(10), np.zeros(10), rate=250.0)
        with pytest.raises(PlanRefused, match="250") as rate_info:
            head.check_plan(fast)
        assert rate_info.value.reason == "rate"
        spin = np.linspace(0, 2 * np.pi, 400, endpoint=False)
        quats = pan_tilt_to_rotation(spin, np.zeros(400)).as_quat()
        zeros = np.zeros((400, 3))
        winding = Trajectory(np.arange(400) / RATE, quats, zeros, zeros, rate=RATE, closed=True)
        with pytest.raises(PlanRefused, match="multi_turn_pan") as pan_info:
            head.check_plan(winding)
        assert pan_info.value.reason == "pan range"
    with DynamixelDriver(bus.path) as head:  # extended position mode accepts the winding
        head.check_plan(winding)


def test_unsupported_model_is_refused(bus: VirtualDynamixelBus) -> None:
    with pytest.raises(DeviceFault, match="unsupported Model Number 1020") as info:
        with DynamixelDriver(bus.path, allowed_models=[1060]):
            pass
    assert info.value.code == 1020 and info.value.device == "dynamixel id 1"


def test_missing_port_and_missing_ids(bus: VirtualDynamixelBus, fast_timeout: None) -> None:
    with pytest.raises(ConnectionLost, match="cannot open"):
        DynamixelDriver("/dev/does-not-exist").connect()
    with pytest.raises(ConnectionLost, match=r"ping .* id 3: .*no status packet"):
        DynamixelDriver(bus.path, tilt_id=3).connect()


def test_missing_sdk_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib

    real = importlib.import_module

    def fake(name: str, package: str | None = None) -> object:
        if name == "dynamixel_sdk":
            raise ModuleNotFoundError("No module named 'dynamixel_sdk'", name="dynamixel_sdk")
        return real(name, package)

    monkeypatch.setattr(importlib, "import_module", fake)
    with pytest.raises(MissingExtra, match=r"trajgen\[dynamixel\]"):
        DynamixelDriver("/dev/null").connect()


# ---------------------------------------------------------------------- faults


def stream_with_fault(
    bus: VirtualDynamixelBus,
    fault: str,
    dxl_id: int,
    *,
    count: int | None = 1,
    at: int = 20,
    retries: int = 3,
) -> tuple[DynamixelDriver, BaseException | None, int]:
    pan = np.radians(20) * (1 - np.cos(np.linspace(0, 2 * np.pi, 200)))
    motion = pan_tilt_trajectory(pan, 0.5 * pan)
    head = DynamixelDriver(bus.path, retries=retries)
    raised: BaseException | None = None

    def on_tick(info: TickInfo) -> None:
        if info.tick == at:
            bus.inject(dxl_id, fault, count=count)  # type: ignore[arg-type]

    with head:
        try:
            Streamer(head, motion, LIMITS, clock=FakeClock(), on_tick=on_tick).run()
        except DriverError as exc:
            raised = exc
        goals_at_fault = len(bus.goal_log)
    return head, raised, goals_at_fault


@pytest.mark.parametrize("fault", ["drop", "corrupt", "truncate", "garbage"])
def test_a_single_bad_status_is_retried(bus: VirtualDynamixelBus, fault: str) -> None:
    head, raised, _ = stream_with_fault(bus, fault, 2, retries=2)
    assert raised is None
    if fault != "garbage":
        assert head.report().retries >= 1
    assert head.report().samples == 200


def test_a_servo_that_stops_answering_ends_in_connection_lost(
    bus: VirtualDynamixelBus, fast_timeout: None
) -> None:
    head, raised, _ = stream_with_fault(bus, "mute", 2, count=None)
    assert isinstance(raised, ConnectionLost)
    # the silent servo is named (a process pause can make id 1 miss that ping too)
    assert "dynamixel id 2" in str(raised).split("no answer from ")[1]
    assert "There is no status packet" in str(raised)
    assert head.report().samples < 200 and not head.connected
    # stopped and holding: the last goals are the hold (sync write needs no answer); the
    # simulated servo moves in wall time, so give it a moment to reach the hold
    pan = bus.servos[1]
    deadline = time.monotonic() + 1.0
    while abs(pan.get("goal_position") - pan.position) >= 60 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert pan.torque_enabled and abs(pan.get("goal_position") - pan.position) < 60


def test_persistent_corruption_ends_in_connection_lost(
    bus: VirtualDynamixelBus, fast_timeout: None
) -> None:
    _, raised, _ = stream_with_fault(bus, "corrupt", 1, count=None)
    assert isinstance(raised, ConnectionLost) and "Incorrect status packet" in str(raised)


def test_overload_is_a_device_fault_and_the_other_servo_holds(
    bus: VirtualDynamixelBus, fast_timeout: None
) -> None:
    head, raised, _ = stream_with_fault(bus, "overload", 2)
    assert isinstance(raised, DeviceFault)
    assert raised.device == "dynamixel id 2" and raised.code == 0x20
    assert "overload" in str(raised) and "Hardware Error Status" in str(raised)
    assert not bus.servos[2].torque_enabled and bus.servos[1].torque_enabled
    assert head.report().fault is not None
    # reconnecting is refused until the servo is rebooted
    with pytest.raises(DeviceFault, match="reboot"):
        DynamixelDriver(bus.path).connect()
    bus.servos[2].reboot()
    with DynamixelDriver(bus.path):
        assert bus.servos[2].torque_enabled


def test_error_mapping() -> None:
    ph = sdk.PacketHandler(2.0)
    for code in (COMM_RX_TIMEOUT, COMM_RX_CORRUPT, COMM_TX_FAIL, COMM_RX_FAIL, COMM_PORT_BUSY):
        exc = comm_error(ph, code, 0, operation="read", servo_id=1, address=132)
        assert isinstance(exc, ConnectionLost)
        assert ph.getTxRxResult(code) in str(exc) and "Present Position (132)" in str(exc)
    for code in (COMM_TX_ERROR, COMM_NOT_AVAILABLE):
        exc = comm_error(ph, code, 0, operation="read", servo_id=1, address=132)
        assert type(exc) is DriverError
    for error in range(1, 8):
        exc = comm_error(ph, 0, error, operation="write", servo_id=2, address=11)
        assert isinstance(exc, DeviceFault) and exc.code == error
        assert exc.device == "dynamixel id 2" and ph.getRxPacketError(error) in str(exc)
    alert = comm_error(ph, 0, 0x80, operation="write", servo_id=2, address=116, hardware_error=0x24)
    assert isinstance(alert, DeviceFault) and alert.code == 0x24
    assert "overheating, overload" in str(alert)
    assert comm_error(ph, 0, 0, operation="read", servo_id=1, address=0) is None
    assert to_signed32(0xFFFFFFFF) == -1 and to_signed32(2048) == 2048
    assert to_signed32(0x80000000) == -(2**31)
