"""A command is never the first to touch a UR controller that is gone (``calls.unless_gone``).

ur_rtde 1.6.5 can segfault when servoL is what finds the controller's connection closed, so
the driver watches the controller on an idle connection of its own (:class:`LinkWatch`) and
checks it, with both interfaces, right before each command. Here the controller's RTDE port
is a plain listening socket, and the ur_rtde interfaces are stand-ins with the two methods the
check reads (``isConnected``, ``getTimestamp``): what is tested is the check's own logic; the
real client against a killed controller is ``test_lost_controller``.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import pytest
from loopback import loopback
from trajgen.drivers.ur.calls import PORTS, LinkWatch, NotSent, unless_gone

#: A real socket pair on loopback: depends on the wall clock (see conftest).
WALLCLOCK = True

HOST = loopback(90)


class _Interface:
    """``isConnected`` and ``getTimestamp`` of a ur_rtde interface (data flowing or not)."""

    def __init__(self, *, connected: bool = True, flowing: bool = True) -> None:
        self.connected = connected
        self.flowing = flowing
        self._start = time.monotonic()

    def isConnected(self) -> bool:
        return self.connected

    def getTimestamp(self) -> float:
        return time.monotonic() - self._start if self.flowing else 1.0


@pytest.fixture
def controller() -> Iterator[socket.socket]:
    with socket.create_server((HOST, PORTS[1])) as server:
        yield server


def _command(calls: list[str]) -> object:
    calls.append("servoL")
    return True


def test_the_watch_sees_the_controller_close_its_end_at_once(controller: socket.socket) -> None:
    watch = LinkWatch(HOST, 1.0)
    conn, _ = controller.accept()
    assert not watch.ended()
    conn.close()
    deadline = time.monotonic() + 1.0
    while not watch.ended() and time.monotonic() < deadline:
        pass
    assert watch.ended()
    calls: list[str] = []
    result = unless_gone(_Interface(flowing=False), _Interface(), watch, 500.0, HOST, _command,
                         calls)
    assert isinstance(result, NotSent) and calls == []
    assert "closed the connection" in result.reason
    watch.close()


def test_a_controller_that_closes_only_the_idle_connection_is_still_commanded(
        controller: socket.socket) -> None:
    watch = LinkWatch(HOST, 1.0)
    conn, _ = controller.accept()
    conn.close()
    deadline = time.monotonic() + 1.0
    while not watch.ended() and time.monotonic() < deadline:
        pass
    calls: list[str] = []
    # its data stream flows on: the command is sent, and that connection is watched no more
    assert unless_gone(_Interface(), _Interface(), watch, 500.0, HOST, _command, calls) is True
    assert calls == ["servoL"] and not watch.ended()


@pytest.mark.parametrize("lost", ["receive", "control"])
def test_an_interface_that_says_it_is_disconnected_gets_no_command(
        controller: socket.socket, lost: str) -> None:
    watch = LinkWatch(HOST, 1.0)
    receive, control = _Interface(), _Interface()
    (receive if lost == "receive" else control).connected = False
    calls: list[str] = []
    result = unless_gone(receive, control, watch, 500.0, HOST, _command, calls)
    assert isinstance(result, NotSent) and calls == []
    assert f"RTDE {lost} interface lost the connection" in result.reason
    watch.close()


def test_an_unreachable_controller_port_is_connection_lost() -> None:
    from trajgen.drivers.errors import ConnectionLost

    with pytest.raises(ConnectionLost, match=f"{HOST}:{PORTS[1]}"):
        LinkWatch(HOST, 0.5)
