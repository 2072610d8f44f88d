"""Replays of three of ur_rtde's example programs, for what the programs themselves cannot show.

``test_vendor_programs.py`` runs ur_rtde 1.6.5's ``examples/py`` unchanged against the
simulated controller. These replays follow the call sequences of three of those programs in
the test's own process, to assert what the programs do not look at: what each call returns
(forceMode and moveUntilContact are refused: the control script stops and the calls return
False) and the asynchronous progress while move_async_example's moves run.

Before issue 13 (recorded in its text) the programs ran with these results; after it, as
asserted here and in ``test_vendor_programs.py``:

==========================  ==============================  ===============================
program                     before                          now
==========================  ==============================  ===============================
servoj_example              moveJ to the start instant      moveJ takes the trapezoid time
realtime_control_example    opening moveL ignored           moveL reaches the circle start
speedj_example              never moves                     joints ramp, speedStop brakes
move_async_example          moveL no motion, stops ignored  async moves, stopJ/L decelerate
move_path_async_example     hangs forever                   progress 1-4, blends, ends
movel_path_with_blend       exit 0, no motion               no stop at the via, on time
record_data_example         force, currents 0, accel fixed  currents, accel from the model
io_example                  outputs read back LOW           outputs read back as set
forcemode_example           2000 calls "accepted"           refused: script stops, False
move_until_contact          returns after 0.56 s            refused: returns False
joint_pd_torque_control     (not tried)                     refused: script stops
test_external_control       (not tried)                     waits for the URCap, as a real
                                                            arm without it
==========================  ==============================  ===============================
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest
from loopback import loopback
from trajgen.sim.ur.controller import URControllerSim
from ur_clients import connected_clients

#: Real sockets and a controller process: depends on the wall clock (see conftest).
WALLCLOCK = True

rtde_receive = pytest.importorskip("rtde_receive")
rtde_control = pytest.importorskip("rtde_control")
rtde_io = pytest.importorskip("rtde_io")

HOST = loopback(8)
#: The start joints of several examples.
JOINT_Q = [-1.54, -1.83, -2.28, -0.59, 1.60, 0.023]


@pytest.fixture(scope="module")
def sim() -> Iterator[URControllerSim]:
    with URControllerSim("ur5e", HOST) as controller:
        yield controller


@pytest.fixture()
def robot(sim: URControllerSim) -> Iterator[tuple[object, object]]:
    sim.reset()
    with connected_clients(HOST) as pair:
        yield pair


def stamp(receive: object) -> float:
    return float(receive.getTimestamp())  # type: ignore[attr-defined]


def settle(receive: object) -> None:
    """Wait for two fresh data packages (the receive thread can lag on a loaded machine)."""
    start = stamp(receive)
    deadline = time.monotonic() + 2.0
    while stamp(receive) < start + 0.0039 and time.monotonic() < deadline:
        time.sleep(0.002)


def wait_for(predicate: object, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():  # type: ignore[operator]
            return True
        time.sleep(0.002)
    return False


def test_move_async_example(robot: tuple[object, object]) -> None:
    receive, control = robot
    init_q = list(receive.getActualQ())  # type: ignore[attr-defined]
    new_q = list(init_q)
    new_q[0] += 0.20
    assert control.moveJ(new_q, 1.05, 1.4, True)  # type: ignore[attr-defined]
    # the example sleeps 0.2 s; on a loaded machine the controller may have run fewer cycles,
    # so wait until the arm is as fast as it is 0.2 s into the move (0.28 rad/s)
    assert wait_for(lambda: receive.getActualQd()[0] >= 0.27)  # type: ignore[attr-defined]
    assert control.getAsyncOperationProgress() >= 0  # still running  # type: ignore[attr-defined]
    at_stop = receive.getActualQ()[0]  # type: ignore[attr-defined]
    control.stopJ(0.5)  # type: ignore[attr-defined]
    settle(receive)
    q = receive.getActualQ()  # type: ignore[attr-defined]
    assert not np.any(receive.getActualQd())  # type: ignore[attr-defined]
    # decelerated at 0.5 rad/s^2 from about 0.28 rad/s: some 0.08 rad further, short of new_q
    assert at_stop + 0.04 < q[0] < new_q[0] - 0.03
    target = list(receive.getActualTCPPose())  # type: ignore[attr-defined]
    start_z = target[2]
    target[2] += 0.10
    assert control.moveL(target, 0.25, 0.5, True)  # type: ignore[attr-defined]
    assert wait_for(lambda: receive.getActualTCPPose()[2] > start_z + 0.005)  # type: ignore[attr-defined]
    control.stopL(0.5)  # type: ignore[attr-defined]
    settle(receive)
    z = receive.getActualTCPPose()[2]  # type: ignore[attr-defined]
    assert not np.any(receive.getActualQd())  # type: ignore[attr-defined]
    assert start_z + 0.005 < z < target[2] - 0.01  # moved up, stopped short of the target
    assert control.moveJ(init_q)  # type: ignore[attr-defined]
    settle(receive)
    np.testing.assert_allclose(receive.getActualQ(), init_q, atol=1e-9)  # type: ignore[attr-defined]
    control.stopScript()  # type: ignore[attr-defined]


def test_forcemode_example(robot: tuple[object, object], sim: URControllerSim) -> None:
    _, control = robot
    task_frame = [0.0] * 6
    selection = [0, 0, 1, 0, 0, 0]
    wrench = [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]
    limits = [2.0, 2.0, 1.5, 1.0, 1.0, 1.0]
    results = []
    for _ in range(50):
        t_start = control.initPeriod()  # type: ignore[attr-defined]
        results.append(control.forceMode(task_frame, selection, wrench, 2, limits))  # type: ignore[attr-defined]
        control.waitPeriod(t_start)  # type: ignore[attr-defined]
    # refused: the first call is not waited for (real time), the script stopped, then False
    assert results[0] is True and results[-1] is False
    assert not control.isProgramRunning()  # type: ignore[attr-defined]
    assert sim.program_error is not None and "FORCE_MODE" in sim.program_error


def test_move_until_contact(robot: tuple[object, object], sim: URControllerSim) -> None:
    _, control = robot
    assert control.moveUntilContact([0.0, 0.0, -0.1, 0.0, 0.0, 0.0]) is False  # type: ignore[attr-defined]
    assert sim.program_error is not None and "MOVE_UNTIL_CONTACT" in sim.program_error
