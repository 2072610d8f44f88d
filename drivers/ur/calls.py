"""Every blocking ``ur_rtde`` call under a deadline: :class:`DeadlineCaller`.

``ur_rtde`` 1.6.5 can block without bound: a non-real-time command (``isPoseWithinSafetyLimits``,
``getTCPOffset``, ``servoStop``, ``stopScript``) waits for the control script's "done" register
for up to ``UR_EXECUTION_TIMEOUT`` (300 s) when the data stream stops, and any command that meets
a broken connection calls ``reconnect()``, which waits without a timeout for the first data
package of the new connection. The bindings release the GIL during these calls, so a dedicated
thread can make them while the caller waits with a deadline (and stays responsive to Ctrl-C).

:class:`DeadlineCaller` is that thread: the client objects are only ever used from it (one
thread, as ``ur_rtde`` expects), one call at a time, in order. A call that misses its deadline
is abandoned: the caller gets :class:`~trajgen.drivers.errors.ConnectionLost`, the caller is
*broken* (the thread is still inside the client library and nothing more can be asked of it),
and every later call raises at once. The thread is a daemon, so an abandoned call never keeps
the process from exiting; the ``trajgen`` command then ends with ``os._exit``
(:mod:`trajgen.process_exit`), as the library's threads can abort a normal interpreter exit.

What it cannot bound: the ``ur_rtde`` 1.6.5 *constructors* are bound without releasing the GIL,
so while one blocks, no other Python thread runs. :func:`probe` (a plain TCP connect to the
controller's ports under a deadline) is made first, so that a controller that is gone or
unreachable is a prompt :class:`ConnectionLost`; a controller that accepts the connection and
then stops answering in the ~0.1 s of the handshake is not covered.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Sequence
from queue import SimpleQueue
from typing import Any, TypeVar

import dashboard_client
from trajgen.drivers.errors import ConnectionLost, DeviceFault

from trajgen.process_exit import request_hard_exit

__all__ = [
    "CALL_TIMEOUTS",
    "EXTENSION",
    "PORTS",
    "DeadlineCaller",
    "LinkWatch",
    "NotSent",
    "data_flows",
    "detect_frequency",
    "probe",
    "unless_gone",
]

#: Deadlines (s) of the client calls (:mod:`trajgen.drivers.ur.calls`). A real-time command
#: (servoL) returns in microseconds; a query waits a few controller cycles for the script's
#: answer; servoStop waits until the arm is at rest (a tenth of a second at 10 m/s^2).
#: Together they keep a controller lost at any phase under 3 s to ConnectionLost and exit.
CALL_TIMEOUTS: dict[str, float] = {
    "connect": 1.0,  # each port's TCP probe, and the dashboard's own connect timeout
    "realtime": 0.5,
    "query": 1.0,
    "stop": 1.0,  # past a deadline a call is waited for while the data stream flows
    "disconnect": 0.5,
}
#: The controller's ports ur_rtde connects to: dashboard, RTDE, script.
PORTS = (29999, 30004, 30003)


#: A call past its deadline is waited for up to this many deadlines while the device is alive.
EXTENSION = 10.0
_RECHECK = 0.05  # s between liveness checks past the deadline

_T = TypeVar("_T")


def _done() -> None:
    """What a job's callable becomes once it ran (the client object is released)."""


class _Job:
    __slots__ = ("args", "done", "error", "fn", "result")

    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self.fn = fn
        self.args = args
        self.done = threading.Event()
        self.result: Any = None
        self.error: BaseException | None = None


class DeadlineCaller:
    """One worker thread that makes the calls; each caller waits at most its `timeout`.

    Parameters
    ----------
    label : str
        Names the device in the messages (e.g. ``"ur 192.168.1.10"``).
    """

    def __init__(self, label: str) -> None:
        self._label = label
        self._queue: SimpleQueue[_Job | None] = SimpleQueue()
        self._thread: threading.Thread | None = None
        self._last: threading.Thread | None = None
        self._stuck: str | None = None
        self._lock = threading.Lock()

    @property
    def broken(self) -> bool:
        """Whether a call missed its deadline (the worker may still be inside it)."""
        return self._stuck is not None

    @property
    def stuck_in(self) -> str | None:
        """The name of the call that missed its deadline, or None."""
        return self._stuck

    def call(
        self,
        name: str,
        fn: Callable[..., _T],
        *args: Any,
        timeout: float,
        alive: Callable[[], bool] | None = None,
    ) -> _T:
        """``fn(*args)`` on the worker thread; its result, or its exception re-raised.

        Parameters
        ----------
        name : str
            The call, for the message (``"servoL"``).
        fn : callable
            A bound method of a client object.
        *args
            Its arguments.
        timeout : float
            Seconds to wait for it (counted from now, queueing included).
        alive : callable, optional
            ``alive()`` says whether the device still shows signs of life (its data stream
            flows): past `timeout` the wait goes on while it does, up to ``EXTENSION`` times
            `timeout` (a slow, loaded controller is not a lost one).

        Raises
        ------
        ConnectionLost
            The call did not return within `timeout` (the caller is broken from now on), or an
            earlier one did not.
        KeyboardInterrupt
            Ctrl-C while waiting: the call goes on in the worker; the next call waits for it
            (within its own deadline).
        """
        if self._stuck is not None:
            raise ConnectionLost(
                f"{self._label}: {name} not sent: {self._stuck} never returned (the controller "
                "stopped answering)"
            )
        self._ensure_thread()
        job = _Job(fn, args)
        # this frame keeps no reference to the client object: a traceback that outlives the
        # call (a latched error) must not keep it for the garbage collector to destroy on some
        # other thread later (ur_rtde 1.6.5 can abort the process in such a destructor)
        del fn, args
        self._queue.put(job)
        start = time.monotonic()
        while not job.done.wait(max(0.0, start + timeout - time.monotonic())):
            now = time.monotonic()
            if alive is not None and now < start + EXTENSION * timeout and alive():
                if job.done.wait(_RECHECK):
                    break
                continue
            self._stuck = name
            request_hard_exit(f"{self._label}: {name} never returned")
            raise ConnectionLost(
                f"{self._label}: {name} did not return within {timeout:g} s: the controller "
                "is not answering (connection lost)"
            )
        error, result = job.error, job.result
        del job
        if error is not None:
            raise error
        return result  # type: ignore[no-any-return]

    def close(self) -> None:
        """Let the worker thread end once it is idle (a broken one ends when its call returns)."""
        with self._lock:
            if self._thread is not None:
                self._queue.put(None)
                self._thread = None

    def _ensure_thread(self) -> None:
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(
                    target=self._work, name=f"{self._label} calls", daemon=True
                )
                self._thread.start()
                self._last = self._thread

    def join(self, timeout: float) -> bool:
        """After :meth:`close`: wait up to `timeout` s for the worker to end (an abandoned call
        to return); True if it has. The client objects are released on the worker thread."""
        thread = self._last
        if thread is None:
            return True
        thread.join(timeout)
        return not thread.is_alive()

    def _work(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            try:
                job.result = job.fn(*job.args)
            except BaseException as exc:  # handed to the caller
                job.error = exc.with_traceback(None)  # no frame of this thread in it
            job.fn, job.args = _done, ()
            job.done.set()
            # no reference from this frame: a client object is released here, when its last
            # call is over, never by the garbage collector in another thread meanwhile
            job = None


class NotSent:
    """What :func:`unless_gone` returns instead of making the call: why the link is gone."""

    __slots__ = ("reason",)

    def __init__(self, reason: str) -> None:
        self.reason = reason


def data_flows(receive: Any, frequency: float, within: float) -> bool:
    """Spin at most `within` s until the `receive` interface has ~2 more data packages (its
    timestamp 1.5 controller periods on); False if it does not, or it is disconnected."""
    stamp = float(receive.getTimestamp())
    end = time.monotonic() + within
    while float(receive.getTimestamp()) < stamp + 1.5 / frequency:
        if time.monotonic() > end or not receive.isConnected():
            return False
    return True


class LinkWatch:
    """An idle TCP connection of our own to the controller's RTDE port: it ends when the
    controller's do (the controller's process ended, its host rebooted) and, holding no data,
    shows that end at once, where ``ur_rtde`` notices a closed connection only ~2 ms later
    (its receive thread reads again after 20 empty polls) or when a command writes to it.

    Parameters
    ----------
    host : str
    timeout : float
        Seconds to connect.

    Raises
    ------
    ConnectionLost
        The port cannot be reached.
    """

    def __init__(self, host: str, timeout: float) -> None:
        try:
            self._sock: socket.socket | None = socket.create_connection((host, PORTS[1]), timeout)
        except OSError as exc:
            raise ConnectionLost(f"ur: cannot reach {host}:{PORTS[1]} ({exc})") from exc
        self._sock.setblocking(False)

    def ended(self) -> bool:
        """Whether the controller closed or reset the connection (one non-blocking peek)."""
        if self._sock is None:
            return False
        try:
            return self._sock.recv(1, socket.MSG_PEEK) == b""
        except BlockingIOError:
            return False  # open, nothing to read: the controller is there
        except OSError:
            return True  # reset

    def close(self) -> None:
        """Close the connection (and watch no more)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def unless_gone(
    receive: Any, control: Any, watch: LinkWatch | None, frequency: float, host: str,
    fn: Callable[..., _T], *args: Any,
) -> _T | NotSent:
    """``fn(*args)``, unless the controller at `host` is gone: then nothing is called.

    Gone: the `watch` connection ended and the `receive` interface's data stream has stopped
    (a controller that closed only the idle connection goes on, watched no more), or the
    `receive` or the `control` interface of ``ur_rtde`` says its connection is lost.

    Made as one job on the :class:`DeadlineCaller` thread, so that nothing runs between the
    check and the command. ur_rtde 1.6.5 can crash the process (SIGSEGV, a NULL socket read in
    ``RTDE::isDataAvailable``) when a command is what finds the connection closed: its error
    handling then disconnects the socket that the client's own receive thread is reading. A
    command must never be the first to touch a link that is gone.
    """
    if watch is not None and watch.ended():
        if not data_flows(receive, frequency, 0.05):
            return NotSent(f"{host} closed the connection (no RTDE data since)")
        watch.close()  # the controller is there: it closed the idle connection alone
    for name, client in (("receive", receive), ("control", control)):
        if not client.isConnected():
            return NotSent(f"the RTDE {name} interface lost the connection to {host}")
    return fn(*args)


def probe(host: str, ports: Sequence[int], timeout: float, label: str) -> None:
    """Connect to each of `ports` of `host` (TCP) within `timeout` seconds each, then close.

    Raises
    ------
    ConnectionLost
        A port refuses, or does not accept within `timeout`, naming host and port.
    """
    for port in ports:
        try:
            with socket.create_connection((host, port), timeout=timeout):
                pass
        except OSError as exc:
            reason = "no answer" if isinstance(exc, TimeoutError) else str(exc)
            raise ConnectionLost(
                f"{label}: cannot reach {host}:{port} within {timeout:g} s ({reason})"
            ) from exc


def detect_frequency(host: str) -> float:
    """The controller rate from the dashboard server's PolyScope version (500 Hz e-Series).

    PolyScope 5 and later (e-Series) run at 500 Hz, PolyScope 3 (CB3) at 125 Hz.

    Raises
    ------
    ConnectionLost
        The dashboard server cannot be reached.
    """
    calls = DeadlineCaller(f"ur {host}")
    probe(host, PORTS[:1], CALL_TIMEOUTS["connect"], "ur")
    client = dashboard_client.DashboardClient(host)
    timeout = CALL_TIMEOUTS["query"]
    try:
        calls.call("dashboard connect", client.connect, int(CALL_TIMEOUTS["connect"] * 1000),
                   timeout=CALL_TIMEOUTS["connect"] + timeout)
        version = str(calls.call("polyscopeVersion", client.polyscopeVersion, timeout=timeout))
    except RuntimeError as exc:
        raise ConnectionLost(f"ur: cannot reach the dashboard server of {host}: {exc}") from exc
    finally:
        if not calls.broken:
            try:
                calls.call("dashboard disconnect", client.disconnect,
                           timeout=CALL_TIMEOUTS["disconnect"])
            except (RuntimeError, ConnectionLost):
                pass
        calls.close()
    try:
        major = int(version.strip().split(".")[0])
    except ValueError:
        raise DeviceFault(
            f"ur: unexpected PolyScope version {version!r}", device="ur", code=version
        ) from None
    return 500.0 if major >= 5 else 125.0
