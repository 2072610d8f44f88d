"""One lost-controller scenario in its own process: ``python ur_loss_scenario.py PHASE HOW HOST``.

Run by ``tests/drivers/ur/test_lost_controller.py``. A scenario runs in a child process of the
test because an abandoned ``ur_rtde`` call stays inside the client library (its reconnect
loop) for as long as the controller is gone: in the test process it would outlive the test,
reach the next test's controller at the same address, and race the interpreter's exit. Like
the ``trajgen`` command, the scenario ends with ``os._exit`` (:mod:`trajgen.process_exit`).

PHASE: ``connect``, ``pre-flight``, ``lead-in``, ``loop``, ``stop``, ``query`` (the pre-flight
query alone), ``ctrl-c`` (SIGINT while that query blocks), ``send`` (one ``send`` once the
controller's process has ended, before ``ur_rtde`` may have noticed). HOW: ``kill`` (the
controller's process is killed: every connection is reset) or ``drop`` (a partition: the
sockets stay open and nothing more arrives). Prints one JSON line: the error type, its
message, the seconds from the loss to the end of the run (``close()`` included) and the phases
the stream went through.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time

from scipy.spatial.transform import Rotation
from trajgen.drivers import Streamer, TickInfo
from trajgen.drivers.ur.driver import URDriver
from trajgen.sim.ur.arm import SimArm
from trajgen.sim.ur.controller import URControllerSim

from trajgen.limits import Limits
from trajgen.splines import CatmullRom
from trajgen.timing import retime
from trajgen.trajectory import Trajectory

RATE = 500.0
LIMITS = Limits(1.0, 4.0)


def loop(offset_deg: float) -> Trajectory:
    start = SimArm().tool_rotation()
    keys = (
        Rotation.from_euler("z", offset_deg, degrees=True)
        * start
        * Rotation.from_euler("zyx", [[0, 0, 0], [12, 4, 0], [18, -4, 2], [6, -6, 0]], degrees=True)
    )
    return retime(CatmullRom(keys, closed=True), LIMITS, rate=RATE).sample(RATE)


def main(phase: str, how: str, host: str) -> dict[str, object]:
    traj = loop(8.0 if phase == "lead-in" else 0.0)
    sim = URControllerSim("ur5e", host, limits=LIMITS).start()
    lost: list[float] = []
    phases: list[str] = []
    stop = threading.Event()

    def lose() -> None:
        lost.append(time.monotonic())
        if how == "kill":
            assert sim._process is not None
            sim._process.kill()
        else:
            sim.inject("connection_drop")

    def on_tick(info: TickInfo) -> None:
        phases.append(info.phase)
        if phase == "stop" and len(phases) == 100:
            stop.set()
        if not lost and info.phase == phase and (phase != "loop" or len(phases) > 50):
            lose()

    stale = 0.25
    driver = URDriver(host, frequency=RATE, stale_timeout=stale)
    error: BaseException | None = None
    try:
        if phase == "connect":
            lose()
        driver.connect()
        if phase in ("pre-flight", "query", "ctrl-c", "send"):
            lose()
        if phase == "ctrl-c":
            main_thread = threading.main_thread().ident
            assert main_thread is not None
            threading.Timer(0.3, signal.pthread_kill, (main_thread, signal.SIGINT)).start()
        if phase == "send":
            assert sim._process is not None
            sim._process.wait(5.0)  # gone: every connection of the controller is closed
            driver.send(next(iter(traj)))
        elif phase in ("query", "ctrl-c"):
            driver.check_plan(traj)
        else:
            Streamer(
                driver, traj, LIMITS, clock=driver.clock(), loops=None, on_tick=on_tick,
                stop_event=stop,
            ).run()
    except BaseException as exc:  # reported to the test
        error = exc
    interrupted = time.monotonic()
    for step in (driver.stop, driver.close):  # as ``with driver:`` does
        try:
            step()
        except BaseException as exc:
            error = error or exc
    end = time.monotonic()
    return {
        "error": None if error is None else type(error).__name__,
        "message": "" if error is None else str(error),
        "elapsed": end - lost[0] if lost else None,
        "after_error": end - interrupted,
        "phases": sorted(set(phases)),
        "connected": driver.connected,
    }


if __name__ == "__main__":
    result = main(*sys.argv[1:4])
    sys.stdout.write(json.dumps(result) + "\n")
    sys.stdout.flush()
    os._exit(0)
