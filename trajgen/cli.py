"""The ``trajgen`` command line: plan, check, plot, and the commands device packages add.

The core commands live here; ``run`` (:mod:`trajgen.drivers.cli`) and ``sim``
(:mod:`trajgen.sim.cli`) are contributed through the ``trajgen.commands`` entry-point group, so
the core imports no driver. Exit status: 0 success, 1 a limit violation or a device failure,
2 bad input. Errors go to stderr without a traceback unless ``--debug`` is given. The CLI
modules are the only ones that print.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from trajgen.cli_common import (
    EXIT_BAD_INPUT,
    EXIT_OK,
    EXIT_VIOLATION,
    BadInput,
    Parser,
    add_device_arg,
    add_limit_args,
    add_shape_args,
    add_tool_position_arg,
    describe,
    device_from_args,
    exit_code,
    is_trajectory_file,
    limits_from_args,
    load_keys,
    progress,
    quantity,
    summary,
    tool_position_from_args,
)
from trajgen.export import FORMATS
from trajgen.process_exit import hard_exit_requests

__all__ = ["COMMAND_GROUP", "build_parser", "main"]

#: Entry-point group of the subcommands other packages contribute (``run``, ``sim``):
#: ``name = "module:add_command"`` with ``add_command(subparsers, common_parser)``.
COMMAND_GROUP = "trajgen.commands"


def _plan(args: argparse.Namespace, rate: float | None, out: TextIO, kf: Any = None) -> Any:
    from trajgen.pipeline import plan

    kf = load_keys(args.keys) if kf is None else kf
    period = None
    if getattr(args, "period", None) is not None:
        period = quantity(args.period, "time", "--period")
    closed = None if getattr(args, "closed", None) is None else args.closed
    if out.isatty():
        out.write(f"planning {kf.source} ...\n")
    cap = getattr(args, "max_samples", None)
    if cap is not None and cap < 2:
        raise BadInput(f"--max-samples must be >= 2, got {cap}")
    extra = {} if cap is None else {"max_samples": cap}
    return kf, plan(kf, rate=rate, limits=limits_from_args(args, required=False), period=period,
                    spline=getattr(args, "spline", None), closed=closed, **extra)


def _violation_lines(report: Any) -> list[str]:
    return [
        f"LIMIT EXCEEDED: {c.quantity.replace('_', ' ')} {c.peak:.6g} > limit {c.limit:.6g} "
        f"({c.method.replace('_', ' ')}, ratio {c.ratio:.4f}) at t = {c.time:.6g} s "
        f"(sample {c.index})"
        for c in report.violations()
    ]


# ------------------------------------------------------------------ commands


def cmd_plan(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from trajgen.cli_exports import plan_target, write_export
    from trajgen.export import format_for, write_trajectory
    from trajgen.export_formats import export_formats

    formats = export_formats()
    target = plan_target(args.output, args.format, formats, args)  # a bag or joint space
    fmt = target[0] if target is not None else None
    if target is None:
        try:
            fmt = format_for(args.output, args.format)
        except ValueError as exc:
            raise BadInput(str(exc)) from None
    rate = None if args.rate is None else quantity(args.rate, "frequency", "--rate")
    kf = load_keys(args.keys)
    tool = tool_position_from_args(args, kf)
    if fmt == "ur-csv" and tool is None:
        raise BadInput(f"--format ur-csv writes the tool position in every row: give "
                       f"--tool-position X Y Z (e.g. 0.4 0.1 0.3, metres) or "
                       f"tool_position: in {args.keys}")
    kf, result = _plan(args, rate, out, kf)
    notes: list[str] = []
    bar = progress(err, f"writing {args.output}")
    if target is not None:
        xyz = None if tool is None else (tool[0], tool[1], tool[2])
        n, notes = write_export(target, args, kf, result.trajectory, xyz, formats, bar)
    else:
        n = write_trajectory(result.trajectory, args.output, fmt=fmt,
                             tool_position=(0.0, 0.0, 0.0) if tool is None else tool,
                             progress=bar)
    for line in summary(result.trajectory, result.report):
        out.write(line + "\n")
    for line in notes:
        out.write(f"  {line}\n")
    out.write(f"wrote {n} samples to {args.output} ({fmt})\n")
    if not result.report.ok:
        for line in _violation_lines(result.report):
            err.write(line + "\n")
        return EXIT_VIOLATION
    return EXIT_OK


def cmd_check(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    limits = limits_from_args(args, required=True, alone=True)
    traj = _read_trajectory(args.trajectory, args)
    report = traj.verify(limits)
    for line in summary(traj, report):
        out.write(line + "\n")
    if report.ok:
        out.write("ok: within the limits\n")
        return EXIT_OK
    for line in _violation_lines(report):
        err.write(line + "\n")
    return EXIT_VIOLATION


def _read_trajectory(path: str, args: argparse.Namespace) -> Any:
    """A trajectory file of any format ``plan`` writes, with ``--rate`` and ``--closed``."""
    from trajgen.cli_exports import read_any
    from trajgen.export import read_trajectory

    rate = getattr(args, "rate", None)
    hz = None if rate is None else quantity(rate, "frequency", "--rate")
    closed = getattr(args, "closed", None)
    traj = read_any(path, hz, closed, args)  # a bag or a joint-space file
    if traj is None:
        traj = read_trajectory(path, rate=hz, closed=closed)
    return traj


def cmd_plot(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from trajgen import plot
    from trajgen.cli_exports import is_bag
    from trajgen.export_formats import format_of_file

    source = Path(args.input)
    other = is_bag(source) or format_of_file(source) is not None  # a bag or joint space
    is_traj = other or is_trajectory_file(source)
    view = args.view or ("motion" if is_traj else "sphere")
    kf: Any = None if is_traj else load_keys(args.input)
    axis = _sphere_axis(args, kf)
    keys_dirs = None
    if is_traj:
        if args.spline is not None:
            raise BadInput(f"--spline is for keyframe files; {source.name} is a trajectory")
        traj = _read_trajectory(args.input, args)
        limits = limits_from_args(args, required=False, alone=True)
        title = source.name
    else:
        keys_dirs = kf.rotations.apply(axis)
        no_limits = not kf.has_limits and limits_from_args(args, required=False) is None
        if view == "sphere" and no_limits:
            from trajgen.pipeline import build_spline

            spline = build_spline(kf, spline=args.spline, closed=args.closed)
            fig = plot.plot_sphere([(f"{spline_name(kf, args)}",
                                     plot.pointing_path(spline, axis=axis))], keys=keys_dirs,
                                   title=kf.name or source.name)
            plot.save_png(fig, args.output)
            out.write(f"wrote {args.output}\n")
            return EXIT_OK
        args.keys = args.input
        _, result = _plan(args, None, out, kf)
        traj, limits = result.trajectory, result.limits
        title = kf.name or source.name
    if view == "device":
        fig = _device_figure(traj, kf, args, source, title)
    elif view == "sphere":
        up = None if kf is None or args.axis is not None else getattr(kf, "camera_up", None)
        fig = plot.plot_trajectory_sphere(traj, axis=axis, keys=keys_dirs, title=title,
                                          up_axis=up)
    else:
        units = args.units or ("rad" if kf is None else _file_angle_unit(source))
        fig = plot.plot_timeseries(traj, limits, title=title, degrees=units == "deg")
    plot.save_png(fig, args.output)
    out.write(f"wrote {args.output}\n")
    return EXIT_OK


def cmd_schema(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from trajgen.schema import shipped_schema_text

    text = shipped_schema_text()
    if args.output is None:
        out.write(text)
        return EXIT_OK
    from trajgen.safeio import atomic_open as atomic_write

    with atomic_write(Path(args.output), "w") as fh:
        fh.write(text)
    out.write(f"wrote {args.output}\n")
    return EXIT_OK


#: Entry-point group of the device views (``trajgen plot --view device``).
VIEW_GROUP = "trajgen.views"


def _device_figure(traj: Any, kf: Any, args: argparse.Namespace, source: Path,
                   title: str) -> Any:
    """The joints of the device (found through :data:`VIEW_GROUP`) against its limits."""
    from trajgen.export import read_tool_position
    from trajgen.plot_device import plot_device

    views = {e.name: e for e in metadata.entry_points(group=VIEW_GROUP)}
    if "device" not in views:
        raise BadInput("--view device needs the drivers (trajgen.drivers), which are not "
                       "installed")
    tool = tool_position_from_args(args, kf)
    if tool is None and kf is None:
        tool = read_tool_position(source)
    series = views["device"].load()(traj, kf, args.model, tool,
                                    device=device_from_args(args, kf))
    return plot_device(series, title=title)


def _file_angle_unit(path: Path) -> str:
    """``"deg"`` when a keyframe file writes its limits (or angles) in degrees, else ``"rad"``."""
    import yaml

    if path.suffix.lower() not in (".yaml", ".yml", ".json"):
        return "rad"
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return "rad"
    if not isinstance(doc, dict):
        return "rad"
    limits = doc.get("limits")
    if isinstance(limits, dict) and any(isinstance(v, str) and "deg" in v
                                        for v in limits.values()):
        return "deg"
    for section in ("euler", "spherical"):
        options = doc.get(section)
        if not (isinstance(limits, dict) and limits) and isinstance(options, dict) and (
                options.get("degrees") is True):
            return "deg"
    return "rad"


def spline_name(kf: Any, args: argparse.Namespace) -> str:
    closed = kf.closed if getattr(args, "closed", None) is None else args.closed
    return f"{getattr(args, 'spline', None) or kf.spline} ({'closed' if closed else 'open'})"


def _sphere_axis(args: argparse.Namespace, kf: Any) -> list[float]:
    """The body axis the sphere view draws: ``--axis``, else the file's camera axis, else z."""
    if args.axis is not None:
        try:
            axis = [float(x) for x in args.axis]
        except ValueError:
            raise BadInput(f"--axis takes three numbers, got {' '.join(args.axis)}") from None
        if not np.all(np.isfinite(axis)) or float(np.linalg.norm(axis)) == 0.0:
            raise BadInput(f"--axis must be a nonzero direction, got {' '.join(args.axis)}")
        return axis
    camera = None if kf is None else getattr(kf, "camera_axis", None)
    if camera is not None:
        return [float(x) for x in np.asarray(camera, dtype=float).reshape(3)]
    return [0.0, 0.0, 1.0]


# ------------------------------------------------------------------ parser


def _add_verbosity(p: argparse.ArgumentParser, default: Any) -> None:
    p.add_argument("-v", "--verbose", action="count", default=default,
                   help="more log messages: -v info, -vv debug (default: warnings and errors)")
    p.add_argument("-q", "--quiet", action="count", default=default,
                   help="fewer log messages: errors only (default: warnings and errors)")


def _log_handler(args: argparse.Namespace, stream: TextIO) -> logging.Handler:
    """Show the library's log records (logger ``trajgen`` and below) on `stream`.

    The one place the command line shows them, for every command and phase (a second handler
    would print each warning twice).
    """
    verbose = int(getattr(args, "verbose", 0)) - int(getattr(args, "quiet", 0))
    level = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}.get(
        max(-1, min(verbose, 2)), logging.DEBUG)
    handler = logging.StreamHandler(stream)
    handler.setLevel(level)
    handler.setFormatter(_Brief(names=level <= logging.INFO,
                                tracebacks=bool(getattr(args, "debug", False))))
    logging.getLogger("trajgen").addHandler(handler)
    return handler


class _Brief(logging.Formatter):
    """``trajgen: warning: <message>[: <Type>: <exception>]``, in the style of the CLI's own
    ``trajgen: error: ...`` lines: the level in lower case, the logger's name only with -v,
    an exception's traceback only with --debug."""

    def __init__(self, *, names: bool, tracebacks: bool) -> None:
        super().__init__()
        self._names = names
        self._tracebacks = tracebacks

    def format(self, record: logging.LogRecord) -> str:
        name = f"{record.name}: " if self._names else ""
        text = f"trajgen: {record.levelname.lower()}: {name}{record.getMessage()}"
        if record.exc_info and record.exc_info[1] is not None:
            if self._tracebacks:
                return text + "\n" + self.formatException(record.exc_info)
            text += f": {type(record.exc_info[1]).__name__}: {record.exc_info[1]}"
        return text


def _version() -> str:
    try:
        return metadata.version("trajgen")
    except metadata.PackageNotFoundError:  # running from a source tree that is not installed
        import trajgen

        return trajgen.__version__


def build_parser() -> argparse.ArgumentParser:
    from trajgen.cli_exports import BAG_FORMAT, add_export_args, add_read_args
    from trajgen.export_formats import export_formats

    parser = Parser(
        prog="trajgen",
        description="Smooth looping orientation trajectories: plan from a keyframe file, check, "
                    "plot, and stream to a simulator or a robot.",
        epilog="Exit status: 0 success, 1 a limit violation or a device failure, 2 bad input. "
               "Also: python -m trajgen.",
    )
    parser.add_argument("--version", action="version", version=f"trajgen {_version()}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    _add_verbosity(parser, 0)
    # --debug, -v and -q are accepted after the command too (trajgen plan ... --debug)
    common = Parser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks on errors")
    _add_verbosity(common, argparse.SUPPRESS)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    p = sub.add_parser("plan", parents=[common],
                       help="plan a keyframe file and export the trajectory",
                       description="Build the spline, retime it under the limits, verify the "
                                   "samples and write them (.csv, .json, .npz, .mcap, or --format "
                                   "ur-csv).")
    p.add_argument("keys", metavar="KEYS", help="keyframe file (.yaml, .json or .csv)")
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="trajectory file to write (required)")
    formats = export_formats()
    p.add_argument("--format", choices=(*FORMATS, BAG_FORMAT, *formats),
                   help="file format (default: from the extension of OUT; .mcap: ros2-bag; "
                        "ur-csv needs a tool position); "
                        + "; ".join(f"{f.name}: {f.summary}" for f in formats.values()))
    p.add_argument("--rate", metavar="HZ",
                   help="sample rate (default: the file's rate, else 500 Hz)")
    p.add_argument("--period", metavar="T",
                   help="fixed loop period, e.g. 12s (default: the file's period, else the "
                        "shortest within the limits)")
    add_shape_args(p)
    add_tool_position_arg(p, "written in every row of a ur-csv, and used by ur-joints and "
                             "the ROS 2 bag")
    p.add_argument("--max-samples", type=int, metavar="N",
                   help="refuse plans of more samples than this (default 5000000)")
    add_export_args(p, formats)
    add_device_arg(p)
    add_limit_args(p)
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("check", parents=[common], help="verify a trajectory file against limits",
                       description="Exit status 1 and the offending time if a limit is "
                                   "exceeded. Give any of the limits; each is checked alone.")
    p.add_argument("trajectory", metavar="TRAJ",
                   help="trajectory file as plan writes it (.csv, .json, .npz, ur-csv)")
    p.add_argument("--rate", metavar="HZ",
                   help="sample rate of a CSV (default: from its time column)")
    p.add_argument("--closed", dest="closed", action="store_const", const=True, default=None,
                   help="the file is one period of a loop (default: the file's flag; a CSV is "
                        "open)")
    p.add_argument("--open", dest="closed", action="store_const", const=False,
                   help="the file is an open motion (default: the file's flag; a CSV is open)")
    add_read_args(p, formats)
    add_device_arg(p)
    add_limit_args(p, default="not checked; give at least one")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("plot", parents=[common], help="plot a keyframe file or a trajectory as PNG")
    p.add_argument("input", metavar="KEYS|TRAJ",
                   help="keyframe file, or a trajectory file as plan writes it")
    p.add_argument("-o", "--output", required=True, metavar="OUT.png",
                   help="PNG file to write (required)")
    p.add_argument("--view", choices=("sphere", "motion", "device"),
                   help="sphere: pointing path; motion: velocity/acceleration/jerk against "
                        "time; device: the joints of --model against its limits (default: "
                        "sphere for keys, motion for trajectories)")
    p.add_argument("--model", metavar="MODEL",
                   help="device of --view device: ur3e, ur5e, ur10e (arm) or xm430-w350 "
                        "(pan-tilt head) (default: the head for a file with a camera axis, "
                        "else ur5e)")
    p.add_argument("--axis", nargs=3, metavar=("X", "Y", "Z"),
                   help="body axis drawn on the sphere (default: the file's look_at "
                        "camera_axis, else z)")
    p.add_argument("--rate", metavar="HZ",
                   help="sample rate of a trajectory CSV (default: from its time column)")
    p.add_argument("--units", choices=("rad", "deg"),
                   help="angle unit of the motion view (default: the one a keyframe file writes "
                        "its limits in, else rad)")
    add_shape_args(p)
    add_tool_position_arg(p, "held by the arm of --view device")
    add_device_arg(p)
    add_read_args(p, formats)
    add_limit_args(p)
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("schema", parents=[common],
                       help="print the JSON Schema of keyframe files (for editors)",
                       description="The JSON Schema (draft 2020-12) of keyframe files, shipped "
                                   "in the package: point your editor's YAML/JSON support at "
                                   "it to validate and complete the fields.")
    p.add_argument("-o", "--output", metavar="OUT.json",
                   help="write it here instead of stdout (default: print it)")
    p.set_defaults(func=cmd_schema)

    for entry in sorted(metadata.entry_points(group=COMMAND_GROUP), key=lambda e: e.name):
        entry.load()(sub, common)  # run (trajgen.drivers.cli), sim (trajgen.sim.cli), ...
    return parser


def main(argv: Sequence[str] | None = None, *, out: TextIO | None = None,
         err: TextIO | None = None) -> int:
    """Run the command line; returns the exit status."""
    stdout = out or sys.stdout
    stderr = err or sys.stderr
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(stdout)
        return EXIT_BAD_INPUT
    np.seterr(all="ignore")
    handler = _log_handler(args, stderr)
    logger = logging.getLogger("trajgen")
    old_level = logger.level
    logger.setLevel(handler.level)
    try:
        return int(args.func(args, stdout, stderr))
    except KeyboardInterrupt:
        stderr.write("trajgen: interrupted\n")
        return 130
    except Exception as exc:  # report without a traceback unless --debug
        if args.debug:
            raise
        code = exit_code(exc)
        stderr.write(f"trajgen: {'error' if code == EXIT_BAD_INPUT else 'failed'}: "
                     f"{describe(exc)}\n")
        return code
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)


def run() -> None:
    """The ``trajgen`` script: :func:`main`, then exit with its status.

    When a driver left a vendor call that never returned (see :mod:`trajgen.process_exit`), the
    output is flushed and the process ends with ``os._exit``: the vendor library's threads must
    not race the interpreter's exit sequence (they can abort the process, status 134).
    """
    code = main()
    if hard_exit_requests():
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    run()
