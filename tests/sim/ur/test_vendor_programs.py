"""Contract tests: ur_rtde's own example programs, *unchanged*, against the simulated controller.

The programs are ur_rtde 1.6.5's ``examples/py`` (MIT licence, Copyright (c) 2025 Anders
Prier Lindvig - SDU Robotics; the licence is unpacked beside them), downloaded at test time
from the release on PyPI and checked against a pinned SHA-256 (``tests/helpers/
vendor_programs.py``); no copy is committed here. Each runs in its own Python process with
only the robot's address replaced. Its key input is Ctrl-C, which the test sends as SIGINT.

What each test asserts is what a real UR5e would show: where the arm went and how long the
controller took, what the program printed, outputs read back, and for the commands the
simulator does not model (force mode, contact detection, direct torque) a refusal the
client sees, the way the real controller refuses a program it cannot run. A separate RTDE
receive client in the test process watches the arm while the program runs.

``tests/sim/ur/test_vendor_examples.py`` keeps the same programs as in-process replays
(they assert more intermediate states through the test's own client).
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from loopback import loopback
from trajgen.sim.ur.controller import URControllerSim
from trajgen.sim.ur.motion import trapezoid_duration
from ur_clients import connected_clients, wait_for
from vendor_programs import adapt, ur_rtde_examples

#: Real sockets, a controller process and the programs' own timing: wall-clock dependent.
WALLCLOCK = True

rtde_receive = pytest.importorskip("rtde_receive")

HOST = loopback(41)
#: The start joints of several examples.
JOINT_Q = [-1.54, -1.83, -2.28, -0.59, 1.60, 0.023]


@pytest.fixture(scope="module")
def examples() -> Path:
    return ur_rtde_examples()


@pytest.fixture(scope="module")
def sim() -> Iterator[URControllerSim]:
    with URControllerSim("ur5e", HOST) as controller:
        yield controller


@dataclass
class Sample:
    t: float
    q: np.ndarray
    qd: np.ndarray
    tcp: np.ndarray
    tcp_speed: np.ndarray


@dataclass
class Observer:
    """Every controller package a receive client of the test saw while a program ran."""

    receive: object
    samples: list[Sample] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def run(self) -> None:
        r = self.receive
        last = -1.0
        while not self._stop.is_set():
            t = float(r.getTimestamp())  # type: ignore[attr-defined]
            if t != last:
                last = t
                self.samples.append(
                    Sample(
                        t,
                        np.array(r.getActualQ()),  # type: ignore[attr-defined]
                        np.array(r.getActualQd()),  # type: ignore[attr-defined]
                        np.array(r.getActualTCPPose()),  # type: ignore[attr-defined]
                        np.array(r.getActualTCPSpeed()),  # type: ignore[attr-defined]
                    )
                )
            time.sleep(0.0005)

    def stop(self) -> None:
        self._stop.set()

    def start(self) -> None:
        self._thread = threading.Thread(target=self.run, daemon=True)
        self._thread.start()

    def freeze(self) -> None:
        """Stop watching: the columns read afterwards all have the same samples."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)

    def column(self, name: str) -> np.ndarray:
        return np.array([getattr(s, name) for s in self.samples])

    @property
    def times(self) -> np.ndarray:
        return np.array([s.t for s in self.samples])


@pytest.fixture()
def observer(sim: URControllerSim) -> Iterator[Observer]:
    sim.reset()
    receive = rtde_receive.RTDEReceiveInterface(HOST)
    watcher = Observer(receive)
    watcher.start()
    try:
        assert wait_for(lambda: len(watcher.samples) > 2), "no data from the controller"
        yield watcher
    finally:
        watcher.freeze()
        receive.disconnect()


@dataclass
class Run:
    returncode: int
    output: str
    seconds: float
    killed: bool = False


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def run_program(
    examples: Path,
    name: str,
    tmp_path: Path,
    *,
    args: tuple[str, ...] = (),
    interrupt_when: Callable[[], bool] | None = None,
    timeout: float = 90.0,
    kill_after: float | None = None,
) -> Run:
    """Run the example `name` (address adapted) to its end, or Ctrl-C it once
    `interrupt_when()` holds; its output goes to a file (a pipe could fill and block it).
    With `kill_after`, a program still running that many seconds after Ctrl-C is killed."""
    program = tmp_path / name
    program.write_text(adapt((examples / name).read_text(), HOST))
    log = tmp_path / f"{name}.out"
    start = time.monotonic()
    with log.open("w") as out:
        child = subprocess.Popen(
            [sys.executable, "-u", str(program), *args],
            cwd=tmp_path,
            stdout=out,
            stderr=subprocess.STDOUT,
            # a shell's background job ignores SIGINT, and Python then installs no Ctrl-C
            # handler: give the program the default disposition a terminal would
            preexec_fn=_default_sigint,
        )
        try:
            if interrupt_when is not None:
                while not interrupt_when():
                    assert child.poll() is None, f"{name} ended early:\n{log.read_text()[-2000:]}"
                    assert time.monotonic() - start < timeout, f"{name}: condition never met"
                    time.sleep(0.02)
                child.send_signal(signal.SIGINT)
                if kill_after is not None:
                    try:
                        returncode = child.wait(timeout=kill_after)
                    except subprocess.TimeoutExpired:
                        child.kill()
                        child.wait()
                        return Run(child.returncode, log.read_text(), 0.0, killed=True)
            returncode = child.wait(timeout=max(5.0, timeout - (time.monotonic() - start)))
        except BaseException:
            child.kill()
            child.wait()
            raise
    return Run(returncode, log.read_text(), time.monotonic() - start)


def rest_after_motion(watcher: Observer) -> None:
    """Wait until the arm has been at rest for two packages, then stop watching."""

    def still() -> bool:
        tail = watcher.samples[-3:]
        return len(tail) == 3 and all(not np.any(s.qd) for s in tail)

    assert wait_for(still, timeout=10.0), "the arm did not come to rest"
    watcher.freeze()


def deceleration(times: np.ndarray, speed: np.ndarray) -> float:
    """Median rate (units/s^2) at which `speed` falls while it falls."""
    dv = np.diff(speed) / np.diff(times)
    falling = dv < -1e-6
    assert np.count_nonzero(falling) > 5, "no deceleration seen"
    return float(-np.median(dv[falling]))


# ----------------------------------------------------------------------------- motion


def test_servoj_example(examples: Path, observer: Observer, tmp_path: Path) -> None:
    home = observer.samples[-1].q
    run = run_program(examples, "servoj_example.py", tmp_path)
    assert run.returncode == 0, run.output
    rest_after_motion(observer)
    t, q = observer.times, observer.column("q")
    # moveJ with its defaults (1.05 rad/s, 1.4 rad/s^2) takes the controller's trapezoid time
    moving = np.flatnonzero(np.any(np.abs(q - home) > 1e-9, axis=1))
    arrived = np.flatnonzero(np.max(np.abs(q - JOINT_Q), axis=1) < 1e-9)
    assert moving.size and arrived.size, "moveJ never reached the start joints"
    took = t[arrived[0]] - t[moving[0] - 1]
    expected = trapezoid_duration(float(np.max(np.abs(np.subtract(JOINT_Q, home)))), 1.05, 1.4)
    assert abs(took - expected) < 0.1 * expected, (took, expected)
    # then 1000 servoJ targets, 1 mrad apart on the base and shoulder: the arm follows
    final = observer.samples[-1].q
    assert final[0] - JOINT_Q[0] > 0.8 and final[1] - JOINT_Q[1] > 0.8
    np.testing.assert_allclose(final[2:], JOINT_Q[2:], atol=1e-9)


def test_speedj_example(examples: Path, observer: Observer, tmp_path: Path) -> None:
    run = run_program(examples, "speedj_example.py", tmp_path)
    assert run.returncode == 0, run.output
    rest_after_motion(observer)
    q, qd = observer.column("q"), observer.column("qd")
    # after the moveJ to the start, the speed target ramps to 0.5 rad/s on the base and
    # shoulder together; then speedStop brakes
    arrived = np.flatnonzero(np.max(np.abs(q - JOINT_Q), axis=1) < 1e-9)
    assert arrived.size, "moveJ never reached the start joints"
    qd = qd[arrived[0] :]
    assert 0.4 < qd[:, 0].max() <= 0.5 + 1e-9
    np.testing.assert_allclose(qd[:, 0], qd[:, 1], atol=1e-12)
    assert not np.any(qd[:, 2:])
    final = observer.samples[-1].q
    assert final[0] - JOINT_Q[0] > 0.3
    assert final[0] - JOINT_Q[0] == pytest.approx(final[1] - JOINT_Q[1], abs=1e-9)


def test_move_async_example(examples: Path, observer: Observer, tmp_path: Path) -> None:
    init = observer.samples[-1]
    run = run_program(examples, "move_async_example.py", tmp_path)
    assert run.returncode == 0, run.output
    rest_after_motion(observer)
    t, q, qd = observer.times, observer.column("q"), observer.column("qd")
    tcp = observer.column("tcp")
    # phase 1: moveJ(base + 0.2 rad, async), stopJ(0.5) after 0.2 s: the base brakes at
    # 0.5 rad/s^2 (the move's own braking would be 1.4)
    first_rest = np.flatnonzero((np.abs(qd[:, 0]) < 1e-12) & (q[:, 0] > init.q[0] + 1e-6))[0]
    window = slice(0, first_rest + 1)
    assert deceleration(t[window], qd[window, 0]) == pytest.approx(0.5, rel=0.05)
    assert q[first_rest, 0] > init.q[0] + 0.04
    # phase 2: moveL(z + 0.1 m, async), stopL(0.5) after 0.2 s: up, and short of the target
    z0 = tcp[first_rest, 2]
    assert tcp[:, 2].max() > z0 + 0.005
    assert tcp[:, 2].max() < z0 + 0.09
    # phase 3: moveJ back to the initial joints
    np.testing.assert_allclose(observer.samples[-1].q, init.q, atol=1e-9)


def test_move_path_async_example(examples: Path, observer: Observer, tmp_path: Path) -> None:
    run = run_program(examples, "move_path_async_example.py", tmp_path)
    assert run.returncode == 0, run.output
    assert "Path finished!" in run.output
    assert "Async path started" in run.output and "Async path finished" in run.output
    assert run.output.count("Moving to path waypoint") >= 3  # the progress counter moved
    rest_after_motion(observer)
    np.testing.assert_allclose(observer.samples[-1].tcp[:3], [-0.14, -0.4, 0.1], atol=1e-5)


def test_movel_path_with_blend_example(examples: Path, observer: Observer, tmp_path: Path) -> None:
    start = observer.samples[-1].tcp
    run = run_program(examples, "movel_path_with_blend_example.py", tmp_path)
    assert run.returncode == 0, run.output
    rest_after_motion(observer)
    tcp, speed, t = observer.column("tcp"), observer.column("tcp_speed"), observer.times
    path = [(-0.143, -0.435, 0.20), (-0.143, -0.51, 0.21), (-0.32, -0.61, 0.31)]
    np.testing.assert_allclose(tcp[-1, :3], path[-1], atol=1e-5)
    # the 0.02 m blend at the via point: the tool passes it without stopping
    near = np.linalg.norm(tcp[:, :3] - path[1], axis=1) < 0.02
    assert near.any() and np.linalg.norm(speed[near, :3], axis=1).min() > 0.05
    # three trapezoids at 0.5 m/s, 0.5 m/s^2, less the blend's overlap
    points = [start[:3], *path]
    legs = [float(np.linalg.norm(np.subtract(points[k + 1], points[k]))) for k in range(3)]
    expected = sum(trapezoid_duration(d, 0.5, 0.5) for d in legs) - math.sqrt(2 * 0.02 / 0.5)
    moving = np.flatnonzero(np.linalg.norm(speed[:, :3], axis=1) > 0)
    took = t[moving[-1] + 1] - t[moving[0] - 1]
    assert abs(took - expected) < 0.1 * expected, (took, expected)


def test_realtime_control_example(
    examples: Path, observer: Observer, sim: URControllerSim, tmp_path: Path
) -> None:
    actual = observer.samples[-1].tcp
    run = run_program(
        examples,
        "realtime_control_example.py",
        tmp_path,
        interrupt_when=lambda: len(sim.received_poses) >= 500,
    )
    assert run.returncode == 0, run.output
    assert "Control Interrupted!" in run.output
    rest_after_motion(observer)
    poses = sim.received_poses
    # the opening moveL put the tool on the circle's start: the first servoL target is there
    start = actual[:3] + np.array([0.075, 0.0, 0.0])
    np.testing.assert_allclose(poses[0][:3], start, atol=1e-6)
    np.testing.assert_allclose(observer.samples[0].tcp[:3], actual[:3], atol=1e-9)
    # then the tool follows the 7.5 cm circle at 1 Hz, in the plane it started in
    tcp = observer.column("tcp")
    radius = np.linalg.norm(tcp[:, :2] - actual[:2], axis=1)
    assert radius.max() == pytest.approx(0.075, abs=0.005)
    # (servoL servos the joints: at 0.47 m/s and 0.1 s lookahead the tool leaves the plane
    # by a millimetre or two while it lags the target)
    np.testing.assert_allclose(tcp[:, 2], actual[2], atol=5e-3)
    assert sim.safety_mode == 1  # no protective stop


# ----------------------------------------------------------------------------- state and I/O


def test_record_data_example(
    examples: Path, observer: Observer, sim: URControllerSim, tmp_path: Path
) -> None:
    out = tmp_path / "robot_data.csv"
    with connected_clients(HOST) as (_, control):
        moved: list[bool] = []

        def move_then_interrupt() -> bool:
            if not out.exists() or out.stat().st_size < 10_000:
                return False
            if not moved:
                q = list(observer.samples[-1].q)
                q[0] += 0.6
                moved.append(bool(control.moveJ(q, 1.05, 1.4)))  # blocks until there
                return False
            return True

        run = run_program(
            examples,
            "record_data_example.py",
            tmp_path,
            args=("-o", str(out)),
            interrupt_when=move_then_interrupt,
        )
    assert moved == [True]
    assert run.returncode == 0, run.output
    assert "Data recording stopped." in run.output
    import csv

    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) > 100
    t = np.array([float(r["timestamp"]) for r in rows])
    assert np.all(np.diff(t) >= 0) and t[-1] - t[0] > 1.0

    def column(name: str) -> np.ndarray:
        return np.array([[float(r[f"{name}_{k}"]) for k in range(6)] for r in rows])

    speed = np.linalg.norm(column("actual_TCP_speed")[:, :3], axis=1)
    assert speed.max() > 0.1  # the tool moved
    current = column("actual_current")
    assert np.abs(current[:, 1]).min() > 0.5  # the shoulder holds the arm against gravity
    assert current[:, 0].max() - current[:, 0].min() > 0.05  # the base accelerates and brakes
    accelerometer = np.array(
        [[float(r[f"actual_tool_accelerometer_{k}"]) for k in range(3)] for r in rows]
    )
    at_rest = speed < 1e-9
    assert np.any(at_rest)
    np.testing.assert_allclose(np.linalg.norm(accelerometer[at_rest], axis=1), 9.82, rtol=1e-6)
    assert not np.any(column("actual_TCP_force"))  # no contact: a real arm's force in free space


def test_io_example(examples: Path, observer: Observer, tmp_path: Path) -> None:
    run = run_program(examples, "io_example.py", tmp_path)
    assert run.returncode == 0, run.output
    lines = [line for line in run.output.splitlines() if "digital out" in line]
    assert lines[:2] == ["Standard digital out (7) is LOW", "Tool digital out (16) is LOW"]
    # Lines 3 and 4 read the outputs 10 ms after they were set, which holds on a real arm's
    # network but not always here: ur_rtde asks for TCP_NODELAY before boost::asio::connect,
    # which re-opens the socket, so the second of the two set packages can wait for the first
    # one's delayed ACK (40 ms on Linux), and this VM pauses processes for up to ~110 ms. So
    # each may print LOW; the outputs read back as set once the packages are in (below).
    assert lines[2] in ("Standard digital out (7) is HIGH", "Standard digital out (7) is LOW")
    assert lines[3] in ("Tool digital out (16) is HIGH", "Tool digital out (16) is LOW")
    assert len(lines) == 4, run.output
    receive = observer.receive
    assert wait_for(lambda: receive.getDigitalOutState(7) and receive.getDigitalOutState(16))  # type: ignore[attr-defined]
    assert wait_for(lambda: receive.getStandardAnalogOutput1() == 0.25)  # type: ignore[attr-defined]


# ----------------------------------------------------------------------------- refused


def test_forcemode_example(
    examples: Path, observer: Observer, sim: URControllerSim, tmp_path: Path
) -> None:
    run = run_program(examples, "forcemode_example.py", tmp_path)
    assert run.returncode == 0, run.output  # the program ignores what its calls return
    assert sim.program_error is not None and "FORCE_MODE" in sim.program_error
    assert not sim.program_running
    # the moveJ ran; force mode never moved the arm
    np.testing.assert_allclose(observer.samples[-1].q, JOINT_Q, atol=1e-9)
    assert not np.any(observer.samples[-1].qd)


def test_move_until_contact(
    examples: Path, observer: Observer, sim: URControllerSim, tmp_path: Path
) -> None:
    home = observer.samples[-1].q
    run = run_program(examples, "move_until_contact.py", tmp_path)
    assert run.returncode == 0, run.output
    assert sim.program_error is not None and "MOVE_UNTIL_CONTACT" in sim.program_error
    assert not np.any(np.abs(observer.column("q") - home) > 0)


def test_joint_pd_torque_control(
    examples: Path, observer: Observer, sim: URControllerSim, tmp_path: Path
) -> None:
    home = observer.samples[-1].q

    def refused() -> bool:
        error = sim.program_error
        return error is not None and "DIRECT_TORQUE" in error

    run = run_program(
        examples, "joint_pd_torque_control.py", tmp_path, interrupt_when=refused, timeout=30
    )
    # the program has no Ctrl-C handler: it ends with KeyboardInterrupt
    assert run.returncode != 0 and "KeyboardInterrupt" in run.output
    assert "torque:" in run.output
    assert not sim.program_running
    assert not np.any(np.abs(observer.column("q") - home) > 0)


def test_external_control_without_the_urcap(
    examples: Path, observer: Observer, sim: URControllerSim, tmp_path: Path
) -> None:
    """FLAG_USE_EXT_UR_CAP: the client waits for the External Control URCap's program to
    connect to it; a controller without the URCap (this simulator, like a real arm on which
    it is not installed and started) never runs it, and nothing moves."""
    log = tmp_path / "test_external_control.py.out"
    started = time.monotonic()

    def waited() -> bool:
        text = log.read_text() if log.exists() else ""
        return "Waiting for RTDE control program" in text and time.monotonic() - started > 3.0

    run = run_program(
        examples,
        "test_external_control.py",
        tmp_path,
        interrupt_when=waited,
        timeout=30,
        kill_after=3.0,
    )
    # it waits inside ur_rtde's constructor, which holds the GIL: Ctrl-C is not even seen
    # (as on a real arm without the URCap); the program had to be killed
    assert run.killed or run.returncode != 0
    assert "RTDE synchronization started" in run.output
    assert not sim.program_running
    assert sim.scripts == ()  # no script was ever sent to the controller
    home = observer.samples[0].q
    assert not np.any(np.abs(observer.column("q") - home) > 0)
