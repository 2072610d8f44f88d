"""No call can hang (issue 11, item 5): a UR controller lost at any phase ends the run with
``ConnectionLost`` within 3 s; Ctrl-C during a blocked call ends it too.

The controller is lost two ways: its process is killed (the OS resets every connection), or a
network partition (``connection_drop``: the sockets stay open and nothing more arrives, the
case in which ``ur_rtde`` 1.6.5 waits for minutes: ``isPoseWithinSafetyLimits`` in the
pre-flight used to hang ``trajgen run`` for good). Real ur_rtde client, simulated controller in
a child process; each scenario runs in a process of its own (``helpers/ur_loss_scenario.py``
says why).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from loopback import loopback

#: Real sockets and a controller process: depends on the wall clock (see conftest).
WALLCLOCK = True

pytest.importorskip("trajgen.drivers.ur.driver", exc_type=ImportError)

SCENARIO = Path(__file__).resolve().parents[2] / "helpers" / "ur_loss_scenario.py"
#: The bound of the issue; the driver's call deadlines make it about 1-2 s.
BOUND = 3.0
_HOSTS = iter(range(100, 150))


def scenario(phase: str, how: str) -> dict[str, object]:
    for attempt in range(2):
        host = loopback(next(_HOSTS))  # a fresh address: nothing of an earlier run can reach it
        proc = subprocess.run(
            [sys.executable, str(SCENARIO), phase, how, host],
            capture_output=True, text=True, timeout=120,
        )
        # ur_rtde 1.6.5 itself can segfault when servoL is what finds a killed controller's
        # connection closed (a NULL read in rtde_control.so: 3 of 100 'loop kill' runs
        # before the driver's link watch, 0 of 100 since, bench/results_ur_loss.md); the
        # watch can still lose that race by microseconds, and the crash is the client
        # library's, so such a run is tried once more, and a second crash fails the test
        if proc.returncode >= 0 or attempt == 1:
            break
    assert proc.returncode == 0, proc.stderr[-3000:]
    result: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.parametrize("how", ["kill", "drop"])
@pytest.mark.parametrize("phase", ["connect", "pre-flight", "lead-in", "loop", "stop"])
def test_a_controller_lost_at_any_phase_ends_the_run_within_3_s(phase: str, how: str) -> None:
    result = scenario(phase, how)
    assert result["error"] == "ConnectionLost", result
    assert isinstance(result["elapsed"], float) and result["elapsed"] < BOUND, result
    assert result["connected"] is False
    if phase not in ("connect", "pre-flight"):
        assert phase in result["phases"], result  # it was lost in that phase


def test_the_preflight_query_that_used_to_hang_is_abandoned_at_its_deadline() -> None:
    result = scenario("query", "drop")  # the query blocks right after the last good poll
    assert result["error"] == "ConnectionLost", result
    assert "isPoseWithinSafetyLimits did not return within 1 s" in str(result["message"])
    assert isinstance(result["elapsed"], float) and result["elapsed"] < BOUND, result


def test_ctrl_c_during_a_blocked_call_ends_the_run() -> None:
    result = scenario("ctrl-c", "drop")  # SIGINT 0.3 s into the blocked query
    assert result["error"] == "KeyboardInterrupt", result
    # stop() and close() give up on the stuck client within their deadlines
    assert isinstance(result["after_error"], float) and result["after_error"] < BOUND, result
    assert isinstance(result["elapsed"], float) and result["elapsed"] < 0.3 + BOUND, result
    assert result["connected"] is False


def test_no_servo_command_is_sent_to_a_controller_that_is_gone() -> None:
    """ur_rtde 1.6.5 can segfault when servoL is what finds the controller's connection closed
    (its error path disconnects the socket its receive thread reads): the driver finds the end
    first, on a connection of its own, and sends nothing."""
    result = scenario("send", "kill")
    assert result["error"] == "ConnectionLost", result
    assert "servoL not sent" in str(result["message"]), result
    assert "closed the connection" in str(result["message"]), result
    assert isinstance(result["elapsed"], float) and result["elapsed"] < BOUND, result
