"""``trajgen run``: stream a keyframe file to a simulator or a robot.

Contributed to the ``trajgen`` command line through the ``trajgen.commands`` entry-point group.
Every installed driver plugin (:class:`~trajgen.drivers.plugin.DriverPlugin`) adds its own
options and turns them into its driver's configuration, so this module names no driver.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import logging
import math
import os
import signal
import statistics
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import fields, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from trajgen.drivers import registry
from trajgen.drivers.base import Driver
from trajgen.drivers.clock import FakeClock, RealClock
from trajgen.drivers.device import check_device
from trajgen.drivers.hygiene import RealtimeGrant, request_realtime
from trajgen.drivers.live import (
    LIVE_MARGIN,
    Edit,
    LivePlanner,
    Refusal,
    SwitchRecord,
    keyframe_planner,
)
from trajgen.drivers.plugin import RunSetup
from trajgen.drivers.progress import RunProgress
from trajgen.drivers.run_files import TrajectoryFile, read_run_file
from trajgen.drivers.streamer import Streamer, StreamReport, TickInfo
from trajgen.drivers.watch import FileWatcher

import trajgen
from trajgen.cli_common import (
    EXIT_OK,
    EXIT_VIOLATION,
    BadInput,
    add_device_arg,
    add_limit_args,
    add_shape_args,
    add_tool_position_arg,
    device_from_args,
    limits_from_args,
    load_keys,
    quantity,
    summary,
    tool_position_from_args,
)
from trajgen.limits import Limits
from trajgen.linear_limits import LinearLimits

__all__ = ["add_command", "cmd_run"]

DEFAULT_EXAMPLE = Path(trajgen.__file__).resolve().parent / "data" / "ur_tool_sweep.yaml"


def add_command(sub: Any, common: argparse.ArgumentParser) -> None:
    """Add ``run`` to the ``trajgen`` subcommands (`sub`), with every driver's options."""
    plugins = registry.plugins()
    p = sub.add_parser("run", parents=[common],
                       help="stream a keyframe file to a simulator or a robot",
                       description="Plan at the driver's own rate, lead in from the device's "
                                   "orientation, stream the loop, stop on path on Ctrl-C, "
                                   "SIGTERM or SIGHUP, and report. Exit status 0 when it ran "
                                   "(or a requested stop ended on path), 1 on a limit "
                                   "violation or device failure, 2 on bad input.")
    p.add_argument("keys", metavar="KEYS|TRAJ", nargs="?", default=str(DEFAULT_EXAMPLE),
                   help="keyframe file, or a file plan writes: a trajectory (.csv, .json, "
                        ".npz, ur-csv), joints (ur-joints, pan-tilt; read through the "
                        "device's kinematics) or a ROS 2 bag (.mcap); its path is re-timed at "
                        "the device's rate and checked by the pre-flight (default: the "
                        "built-in UR tool sweep example)")
    names = [plugin.name for plugin in plugins]
    p.add_argument("--driver", default="sim-arm", choices=names,
                   help="; ".join(f"{plugin.name}: {plugin.summary}" for plugin in plugins)
                   + " (default sim-arm)")
    p.add_argument("--loops", type=int, metavar="N", help="loops to stream (default 1)")
    p.add_argument("--forever", action="store_true", help="loop until Ctrl-C")
    p.add_argument("--fast", action="store_true",
                   help="virtual time: same code path, faster than real time (simulators)")
    p.add_argument("--rate", metavar="HZ",
                   help="control rate (default: the driver's own, e.g. 500 Hz for an e-Series "
                        "arm)")
    p.add_argument("--period", metavar="T",
                   help="fixed loop period, e.g. 12s (default: the file's period, else the "
                        "shortest within the limits)")
    p.add_argument("--watch", action="store_true",
                   help="re-read KEYS whenever it changes on disk (an editor's save), plan it "
                        "and switch to it while running; a file with an error is reported and "
                        "the running loop goes on (default: off)")
    p.add_argument("--check-only", action="store_true",
                   help="connect, read the device's state and run the whole pre-flight "
                        "(lead-in, loop, final stop); move nothing")
    add_shape_args(p)
    add_tool_position_arg(p, "for an arm (ur, sim-arm)")
    lead = p.add_argument_group(
        "position lead-in (arms: ur, sim-arm)",
        "When the arm's TCP is not at the plan's tool position, the stream starts with a "
        "straight, jerk-limited tool move from rest there to rest at the tool position, "
        "together with the orientation lead-in. Defaults: the file's position_lead_in, else "
        "0.25 m/s, 0.5 m/s^2, 2 m/s^3.")
    lead.add_argument("--no-position-lead-in", action="store_true",
                      help="refuse, before any motion, a plan whose tool position is not "
                           "where the arm's TCP is, naming the distance (also: "
                           "position_lead_in: false in the file)")
    for name, example, default in (("velocity", "250mm/s", "0.25 m/s"),
                                   ("acceleration", "0.5m/s^2", "0.5 m/s^2"),
                                   ("jerk", "2m/s^3", "2 m/s^3")):
        lead.add_argument(f"--max-linear-{name}", metavar=name[0].upper(),
                          help=f"lead-in tool {name} limit, e.g. {example} (default: the "
                               f"file's position_lead_in, else {default})")
    p.add_argument("--realtime", action="store_true",
                   help="ask for the SCHED_FIFO real-time scheduling class and locked memory "
                        "while streaming (needs root, CAP_SYS_NICE / CAP_IPC_LOCK or raised "
                        "rtprio and memlock limits); says on stderr what was refused, and "
                        "streams anyway (default: off)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON document (plan, stream, device report, exit status) "
                        "instead of text; progress goes to stderr")
    group = p.add_argument_group("device options")
    add_device_arg(group)
    for plugin in plugins:
        plugin.add_arguments(group)
    add_limit_args(p)
    p.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Plan, stream and report; the exit status (0 ok, 1 violation or device failure)."""
    from trajgen.pipeline import limits_of

    samples = read_run_file(args)  # a trajectory file, checked against the limits first
    if samples is not None and not samples.report.ok:
        for line in summary(samples.trajectory, samples.report):
            out.write(line + "\n")
        for c in samples.report.violations():
            err.write(f"{args.keys}: LIMIT EXCEEDED: {c.quantity.replace('_', ' ')} "
                      f"{c.peak:.6g} > limit {c.limit:.6g} at t = {c.time:.6g} s; nothing "
                      "was sent\n")
        return EXIT_VIOLATION
    kf: Any = samples if samples is not None else load_keys(args.keys)
    check_device(device_from_args(args, kf))  # every device described, whichever is used
    if args.loops is not None and args.loops < 1:
        raise BadInput(f"--loops must be >= 1, got {args.loops}")
    limits_override = limits_from_args(args, required=False)
    name = args.driver
    plugin = registry.plugin(name)
    if args.fast and plugin is not None and plugin.real_time:
        fast_ok = ", ".join(p.name for p in registry.plugins() if not p.real_time)
        raise BadInput(f"--fast is for the simulators ({fast_ok}): the {name} "
                       "driver talks to a real device (or its stand-in), which needs real time")
    rate = None if args.rate is None else quantity(args.rate, "frequency", "--rate")
    period = None if args.period is None else quantity(args.period, "time", "--period")
    file_limits = limits_override if samples is not None else limits_of(kf, limits_override)
    tool = tool_position_from_args(args, kf)
    lead_in, linear = _position_lead_in(args, kf)
    setup = RunSetup(kf, file_limits, tool_position=tool)
    config = {} if plugin is None else plugin.configure(args, setup)
    driver = registry.open(name, **config)
    stop = threading.Event()
    loops = None if args.forever else (args.loops or 1)
    text = io.StringIO() if args.json else out  # --json: the document alone on stdout
    with driver:  # connects; stops and closes on the way out, whatever happens
        plan_limits = driver.plan_limits(file_limits)  # a device slower than the plan
        # sample at the device's own control rate (UR: 500 or 125 Hz, detected at connect);
        # the file's rate is for export
        hz = float(driver.rate) if rate is None else rate
        result = _plan_run(args, kf, samples, hz, plan_limits, period, text)
        traj, limits = result.trajectory, result.limits
        if loops != 1 and not traj.closed:
            raise BadInput(f"{kf.source}: an open curve runs once (rest to rest); give --closed "
                           "to loop it, or leave out --loops/--forever")
        text.write(f"planned {kf.source}: " + summary(traj, result.report)[0] + "\n")
        if lead_in:
            _say_position_lead_in(driver, linear, text)
        clock = FakeClock() if args.fast else driver.clock() or RealClock()
        progress = RunProgress(err if args.json else out, limits, loops)
        watch = args.watch and not args.check_only
        if watch and samples is not None:
            raise BadInput(f"--watch re-plans a keyframe file; {args.keys} is a trajectory file")
        live = (_Live(args, driver, hz, limits_override, period, text, err, progress)
                if watch else None)
        streamer = Streamer(driver, traj, limits, clock=clock, loops=loops, stop_event=stop,
                            position_lead_in=lead_in, linear_limits=linear,
                            live=None if live is None else live.planner,
                            on_tick=progress if live is None else live.on_tick,
                            label=f"{Path(args.keys).name} #0" if live is not None else "")
        if args.check_only:
            with _signals_stop_like_ctrl_c(err):
                text.write(streamer.check().format() + "\n")
            if args.json:
                out.write(json.dumps({"keys": str(kf.source), "driver": name,
                                      "check_only": True, "exit_status": EXIT_OK}) + "\n")
            return EXIT_OK
        mode = "fast (virtual time)" if args.fast else "real time"
        grant = _realtime(err) if args.realtime else None
        if grant is not None:
            mode += f" ({grant.describe()})"
        text.write(f"streaming to {name} at {traj.rate:g} Hz, {mode}; Ctrl-C stops on path\n")
        if live is not None:
            text.write(f"watching {args.keys}: save it to switch to the edited loop\n")
        text.flush()
        report: Any
        try:
            with _signals_stop_like_ctrl_c(err) as received:
                report = streamer.run()
        except KeyboardInterrupt:
            report = streamer.report
            progress.close(None if report is None else report.loops_completed)
            how = received[-1] if received else "Ctrl-C"
            if report is None:
                text.write(f"interrupted ({how}) before any motion: nothing moved\n")
            elif report.ended_on_path:
                text.write(f"interrupted ({how}): stopped on path and holding\n")
            else:
                err.write(f"interrupted ({how}): the stop on path could not be planned (see "
                          "the warning above); the device's own stop brought it to rest\n")
        else:
            progress.close(report.loops_completed)
        finally:
            if grant is not None:
                grant.restore()
            if live is not None:
                live.planner.close()
        device = driver.report()
    code = EXIT_OK
    notes: list[str] = []
    if live is not None and report is not None:
        notes.append(live.summary(report))
    if device.violations:
        code = EXIT_VIOLATION
        notes.append(f"{device.violations} limit violation(s) on the device; first: "
                     f"{device.first_violation}")
    elif report is not None and not _ended_well(report):
        code = EXIT_VIOLATION
        if report.stop_reason.startswith("held:"):
            notes.append(f"trajgen: failed: {report.stop_reason[6:]}")
    if args.json:
        doc = {
            "keys": str(kf.source),
            "driver": name,
            "plan": {"rate": traj.rate, "closed": traj.closed, "samples": len(traj),
                     "period" if traj.closed else "duration":
                         traj.period if traj.closed else traj.duration,
                     "peak_ratios": {c.quantity: result.report.ratio(c.quantity)
                                     for c in result.report.checks}},
            "stream": None if report is None else {
                f.name: getattr(report, f.name) for f in fields(report) if f.name != "device"},
            "device": device.as_dict(),
            "notes": notes,
            "realtime": None if grant is None else {
                "scheduler": grant.scheduler, "memory_locked": grant.memory_locked,
                "priority": grant.priority, "refused": list(grant.notes)},
            "exit_status": code,
        }
        out.write(json.dumps(_plain(doc), indent=2) + "\n")
        return code
    if report is not None:
        out.write(report.format() + "\n")
    out.write(f"device {device.device}:\n")
    for line in device.lines():
        out.write(line + "\n")
    for note in notes:
        err.write(note + "\n")
    if not device.violations:  # "0", or why the device cannot tell (UR: servoL gaps)
        out.write(f"violations: {device.violations_summary()}\n")
    return code


def _position_lead_in(args: argparse.Namespace, kf: Any) -> tuple[bool, LinearLimits]:
    """Whether to lead an arm in in position, and within which linear limits (command line
    over the file's ``position_lead_in``, over the defaults)."""
    from trajgen.linear_limits import LINEAR_RANGES, LINEAR_UNITS
    from trajgen.validate import range_text

    enabled = bool(getattr(kf, "position_lead_in", True)) and not args.no_position_lead_in
    base = getattr(kf, "linear_limits", None) or LinearLimits()
    given = {}
    for name in LINEAR_RANGES:
        text = getattr(args, f"max_{name}")
        if text is None:
            continue
        flag = f"--max-{name.replace('_', '-')}"
        value = quantity(text, name, flag)
        low, high = LINEAR_RANGES[name]
        if not low <= value <= high:
            raise BadInput(f"{flag} must be {range_text(low, high, unit=LINEAR_UNITS[name])}, "
                           f"got {text!r}")
        given[f"max_{name}"] = value
    if given and not enabled:
        raise BadInput("--max-linear-* limit the position lead-in, which "
                       + ("--no-position-lead-in" if args.no_position_lead_in else
                          f"{kf.source}'s position_lead_in: false") + " turns off")
    return enabled, replace(base, **given) if given else base


def _say_position_lead_in(driver: Driver, linear: LinearLimits, text: TextIO) -> None:
    """One line when the arm's TCP is away from the tool position: the lead-in moves it."""
    from trajgen.drivers.lead_plan import position_target

    actual = driver.read_position()
    target = position_target(driver, True, actual)
    if actual is None or target is None:
        return
    distance = float(np.linalg.norm(target - actual))
    text.write(f"position lead-in: the tool moves {distance:.3f} m in a straight line from "
               f"{np.round(actual, 4).tolist()} m to {np.round(target, 4).tolist()} m "
               f"(at most {linear.describe()})\n")


def _realtime(err: TextIO) -> RealtimeGrant:
    """``--realtime``: ask for SCHED_FIFO and locked memory; say on `err` what was refused."""
    grant = request_realtime()
    for note in grant.notes:
        err.write(f"trajgen: --realtime: {note}\n")
    err.flush()
    return grant


def _ended_well(report: Any) -> bool:
    """Completed, or a stop the user asked for (stop request, Ctrl-C, SIGTERM) ended on path."""
    if report.stop_reason == "completed":
        return True
    return bool(report.stop_reason in ("stop-request", "interrupt") and report.ended_on_path)


@contextmanager
def _signals_stop_like_ctrl_c(err: TextIO) -> Iterator[list[str]]:
    """SIGTERM and SIGHUP raise KeyboardInterrupt, so they stop on path like Ctrl-C.

    Warnings of the library (e.g. why a stop could not be planned) go to `err` meanwhile.
    Yields the names of the signals received. Outside the main thread signals cannot be
    handled; the run goes on without.
    """
    received: list[str] = []

    def handler(signum: int, frame: object) -> None:
        received.append(signal.Signals(signum).name)
        raise KeyboardInterrupt

    handled = [getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name)]
    previous = {}
    log = logging.getLogger("trajgen")
    console = logging.StreamHandler(err)
    console.setLevel(logging.WARNING)
    console.setFormatter(_Brief())
    log.addHandler(console)
    try:
        for sig in handled:
            try:
                previous[sig] = signal.signal(sig, handler)
            except ValueError:  # not the main thread
                break
        yield received
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        log.removeHandler(console)


class _Brief(logging.Formatter):
    """``trajgen: warning: <message>[: <exception>]``, without a traceback."""

    def format(self, record: logging.LogRecord) -> str:
        text = f"trajgen: warning: {record.getMessage()}"
        if record.exc_info and record.exc_info[1] is not None:
            text += f": {type(record.exc_info[1]).__name__}: {record.exc_info[1]}"
        return text


def _plan_run(args: argparse.Namespace, kf: Any, samples: TrajectoryFile | None, hz: float,
              limits: Any, period: float | None, text: TextIO) -> Any:
    """Plan what ``run`` streams at the device's rate `hz` within the device's `limits`."""
    from trajgen.errors import LimitError
    from trajgen.pipeline import plan, plan_samples

    if samples is None:
        margin = LIVE_MARGIN if getattr(args, "watch", False) else None  # room to switch
        return plan(kf, rate=hz, limits=limits, period=period, spline=args.spline,
                    closed=args.closed, margin=margin)
    traj = samples.trajectory
    keep = traj.period if period is None and traj.closed else period
    try:
        result = plan_samples(traj, rate=hz, limits=limits, period=keep)
    except LimitError:
        if period is not None or keep is None:
            raise
        result = plan_samples(traj, rate=hz, limits=limits)
        text.write(f"note: the file's loop period {keep:.6g} s is too short for its re-timed "
                   "path within the limits; streaming the shortest period that fits\n")
    length = "loop period" if traj.closed else "duration"
    new = result.trajectory.period if traj.closed else result.trajectory.duration
    old = traj.period if traj.closed else traj.duration
    text.write(f"re-timed the path of {samples.source} ({len(traj)} samples at {traj.rate:g} "
               f"Hz, {length} {old:.6g} s) at {hz:g} Hz: {length} {new:.6g} s\n")
    return result


def _plain(value: Any) -> Any:
    """`value` with NaN and infinities as None, tuples as lists, mappings as dicts (for JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (int, str, bool)) or value is None:
        return value
    if hasattr(value, "item"):  # numpy scalar
        return _plain(value.item())
    return str(value)


class _Live:
    """``--watch``: the file watcher, the live planner and what the user sees of them."""

    def __init__(self, args: argparse.Namespace, driver: Driver, rate: float,
                 limits: Limits | None, period: float | None, out: TextIO, err: TextIO,
                 progress: Callable[[TickInfo], None]) -> None:
        self.path = Path(args.keys)
        self.out, self.err = out, err
        self.lock = threading.Lock()
        # the file is read here, planned in the live planner's process (a fast virtual-time
        # run waits for the planner, so it plans in the planner's thread: no process start)
        plan = keyframe_planner(driver, rate=rate, limits=limits, period=period)
        self.planner = LivePlanner(driver, plan, synchronous=bool(args.fast),
                                   on_event=self.event, process=not args.fast)
        self.watcher = FileWatcher(self.path)
        self.every = max(1, round(rate * 0.01))  # look at the file every 10 ms of stream time
        self.tty = out.isatty()
        self.progress = progress  # the run's progress line, fed every tick
        self.refused = 0
        self.period = 1.0 / rate
        self.missed_planning = 0
        self.last_sent = math.inf

    def on_tick(self, info: TickInfo) -> None:
        self.progress(info)
        gap = info.sent_at - self.last_sent
        self.last_sent = info.sent_at
        if gap > 1.5 * self.period and self.planner.busy:
            # ticks that passed without a send while the worker was planning
            self.missed_planning += round(gap / self.period) - 1
        if info.tick % self.every == 0 and self.watcher.check():
            label = f"{self.path.name} #{self.watcher.changes}"
            self.planner.submit(Edit(label, payload=self.path, edited=self.watcher.edited_at))
            with self.lock:
                start = "\r\x1b[K" if self.tty else ""
                self.out.write(f"{start}{self.path} changed: planning {label}\n")
                self.out.flush()

    def event(self, event: SwitchRecord | Refusal) -> None:
        with self.lock:
            start = "\r\x1b[K" if self.tty else ""
            if isinstance(event, Refusal):
                self.refused += 1
                self.err.write(f"{start}{event.label}: not switched, the running loop goes on: "
                               f"{event.reason}\n")
                self.err.flush()
            else:
                self.out.write(f"{start}switched {event.old} -> {event.new}: {event.kind}, "
                               f"transition {event.transition_duration:.3f} s; "
                               f"{event.edit_to_transition * 1e3:.0f} ms from the save "
                               f"(planning CPU {event.cpu[0] * 1e3:.0f} ms loop + "
                               f"{event.cpu[1] * 1e3:.0f} ms transition)\n")
                self.out.flush()

    def summary(self, report: StreamReport) -> str:
        """The closing note: the figures of a live run."""
        records = report.switches
        line = (f"live edits: {len(records)} switch(es), {self.refused} refused; tick periods "
                f"lost to late sends while planning: {self.missed_planning} "
                f"(deadlines missed in the whole run: {report.missed_deadlines})")
        if records:
            def ms(values: list[float]) -> str:  # median and worst
                return f"{statistics.median(values) * 1e3:.0f} ms (worst {max(values) * 1e3:.0f})"

            line += (f"; save to first transition sample "
                     f"{ms([r.edit_to_transition for r in records])}; planning CPU "
                     f"{ms([r.cpu[0] + r.cpu[1] for r in records])}: loop "
                     f"{ms([r.cpu[0] for r in records])} + transition "
                     f"{ms([r.cpu[1] for r in records])}; wall "
                     f"{ms([r.planning + r.transition_planning for r in records])}; "
                     f"load average {os.getloadavg()[0]:.1f}")
        return line
