"""What a user sees of the command line: version, ``python -m``, help, logging, packaging."""

from __future__ import annotations

import argparse
import io
import logging
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from loopback import loopback

import trajgen
from trajgen.cli import build_parser, main
from trajgen.keyfile import load_keyframes
from trajgen.pipeline import plan

ROOT = Path(__file__).resolve().parents[2]
ARM = ROOT / "examples" / "ur_tool_sweep.yaml"


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), out=out, err=err)
    return code, out.getvalue(), err.getvalue()


def module(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "trajgen", *argv], cwd=ROOT,
                          env=dict(os.environ), capture_output=True, text=True, timeout=120)


def test_version_and_python_dash_m() -> None:
    proc = module("--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"trajgen {trajgen.__version__}"
    proc = module("plan", "--help")
    assert proc.returncode == 0 and proc.stdout.startswith("usage: trajgen plan")


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("no subcommands")


_FLAGS = (argparse._HelpAction, argparse._VersionAction, argparse._StoreTrueAction,
          argparse._CountAction)


def test_every_option_has_help_that_states_its_default() -> None:
    parser = build_parser()
    commands = _subparsers(parser)
    assert {"plan", "check", "plot", "run", "sim"} <= set(commands)
    missing = []
    for name, sub in [("trajgen", parser), *commands.items()]:
        for action in sub._actions:
            if not action.option_strings or isinstance(action, _FLAGS):
                continue
            text = action.help or ""
            if not re.search(r"\bdefault\b|\brequired\b", text):
                missing.append(f"{name} {'/'.join(action.option_strings)}: {text!r}")
    assert not missing, "\n".join(missing)


def test_help_names_the_baud_rate_factory_default() -> None:
    text = build_parser().format_help() + _subparsers(build_parser())["run"].format_help()
    assert "1000000" in text and "57600" in text


def test_log_records_of_the_library_reach_stderr(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """A library warning is shown; -q hides it; -v shows info records; nothing leaks after."""
    import trajgen.cli as cli

    log = logging.getLogger("trajgen.cli_probe")

    def probe(args: argparse.Namespace, out: io.StringIO, err: io.StringIO) -> int:
        log.warning("the device is slow")
        log.info("connected")
        return 0

    monkeypatch.setattr(cli, "cmd_plan", probe)
    argv = ["plan", str(ARM), "-o", str(tmp_path / "x.csv")]
    _, _, err = run(*argv)
    assert "trajgen: warning: the device is slow" in err and "connected" not in err
    _, _, err = run(*argv, "-q")
    assert err == ""
    _, _, err = run("-v", *argv)
    assert "trajgen: info: trajgen.cli_probe: connected" in err
    assert not [h for h in logging.getLogger("trajgen").handlers
                if not isinstance(h, logging.NullHandler)]


def test_ur_csv_without_a_tool_position_names_the_option(tmp_path: Path) -> None:
    out_file = tmp_path / "poses.csv"
    code, _, err = run("plan", str(ARM), "-o", str(out_file), "--format", "ur-csv")
    assert code == 2
    assert "--tool-position X Y Z" in err and "tool_position:" in err
    assert not out_file.exists()


def test_a_busy_simulator_port_is_named_with_another_address() -> None:
    pytest.importorskip("rtde_control")
    import socket

    host = loopback(77)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        taken.bind((host, 30004))
        taken.listen(1)
        code, _, err = run("sim", "ur", "--host", host)
    assert code == 2, err
    assert f"port 30004 (rtde) on {host} is already in use" in err
    assert "try another loopback address: trajgen sim ur --host 127.0.0." in err
    assert "Errno" not in err


def test_packaging_metadata() -> None:
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    licence = (ROOT / "LICENSE").read_text()
    assert meta["license"]["text"] == "MIT" and licence.startswith("MIT License")
    assert "License :: OSI Approved :: MIT License" in meta["classifiers"]
    extras = meta["optional-dependencies"]
    vendor = [req for name in ("ur", "dynamixel") for req in extras[name]]
    assert vendor and not [req for req in vendor if "==" in req], vendor
    assert all(">=" in req and "<" in req for req in vendor), vendor
    # the test extra installs the same ranges as the device extras
    assert set(vendor) <= set(extras["test"])


def test_readme_says_what_to_install_in_each_section() -> None:
    text = (ROOT / "README.md").read_text()
    sections = re.split(r"^## ", text, flags=re.M)[1:]
    for section in sections:
        title = section.splitlines()[0]
        if title in ("Quick start", "Layout"):
            continue
        assert "pip install" in section, title
    quick = next(s for s in sections if s.startswith("Quick start"))
    assert "'.[plot]'" in text and "| `plot` |" in quick


# ------------------------------------------------------------------ formats in and out

HEAD = ROOT / "examples" / "pan_tilt_sweep.yaml"


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The arm example planned once into every format ``plan`` writes."""
    folder = tmp_path_factory.mktemp("formats")
    files = {}
    for fmt, name in (("csv", "t.csv"), ("json", "t.json"), ("npz", "t.npz"),
                      ("ur-csv", "poses.csv")):
        path = folder / name
        extra = ["--format", "ur-csv", "--tool-position", "0.4", "100mm", "0.3"] if (
            fmt == "ur-csv") else []
        code, _, err = run("plan", str(ARM), "-o", str(path), *extra)
        assert code == 0, err
        files[fmt] = path
    return files


def _planned_period() -> float:
    """The loop period ``plan`` gives the arm example (what every written file must hold)."""
    from trajgen.keyfile import load_keyframes
    from trajgen.pipeline import plan

    period = plan(load_keyframes(ARM)).trajectory.period
    assert period is not None
    return float(period)


@pytest.mark.parametrize("fmt", ["csv", "json", "npz", "ur-csv"])
def test_check_reads_every_format_plan_writes(fmt: str, written: dict[str, Path]) -> None:
    closed = ["--closed"] if fmt in ("csv", "ur-csv") else []
    code, out, err = run("check", str(written[fmt]), "--max-angular-velocity", "30deg/s",
                         *closed)
    assert code == 0, err
    assert "ok: within the limits" in out and f"loop period: {_planned_period():.6g} s" in out
    code, _, err = run("check", str(written[fmt]), "--max-angular-velocity", "25deg/s", *closed)
    assert code == 1 and "LIMIT EXCEEDED: angular velocity" in err


def test_ur_csv_reads_back_the_planned_motion(written: dict[str, Path]) -> None:
    from trajgen.export import read_tool_position, read_trajectory

    api = plan(load_keyframes(ARM)).trajectory
    back = read_trajectory(written["ur-csv"], closed=True)
    assert back.rate == api.rate and len(back) == len(api)
    # the orientations round-trip through rotation vectors; the rates are estimated
    # by central differences at 500 Hz
    dot = np.abs(np.sum(back.quat_xyzw * api.quat_xyzw, axis=1))
    assert np.all(dot > 1 - 1e-12)
    w_err = np.abs(back.angular_velocity - api.angular_velocity).max()
    assert w_err < 1e-3 * np.abs(api.angular_velocity).max()
    assert read_tool_position(written["ur-csv"]) == (0.4, 0.1, 0.3)
    assert read_tool_position(written["csv"]) is None


@pytest.mark.parametrize(("limit", "value", "checked"), [
    ("--max-angular-velocity", "60deg/s", "angular velocity"),
    ("--max-angular-acceleration", "120deg/s^2", "angular acceleration"),
    ("--max-angular-jerk", "1000deg/s^3", "angular jerk"),
])
def test_check_accepts_each_limit_alone(limit: str, value: str, checked: str,
                                        tmp_path: Path) -> None:
    traj = tmp_path / "head.json"
    assert run("plan", str(HEAD), "-o", str(traj))[0] == 0
    code, out, err = run("check", str(traj), limit, value)
    assert code == 0, err
    lines = {line.split(":")[0].strip(): line for line in out.splitlines()}
    assert "% of the limit" in lines[f"peak {checked}"]
    others = [k for k in lines if k.startswith("peak ") and k != f"peak {checked}"]
    assert len(others) == 2 and all(lines[k].endswith("no limit") for k in others)


# ------------------------------------------------------------------ plots


def _plotted(monkeypatch: pytest.MonkeyPatch, *argv: str) -> object:
    """Run ``trajgen plot`` and return the figure it saved."""
    pytest.importorskip("matplotlib")
    from trajgen import plot

    saved = []
    real = plot.save_png

    def capture(fig: object, path: object, **kw: object) -> object:
        saved.append(fig)
        return real(fig, path, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(plot, "save_png", capture)
    code, _, err = run("plot", *argv)
    assert code == 0, err
    (fig,) = saved
    return fig


def test_sphere_view_follows_the_file_camera_axis(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    fig: Any = _plotted(monkeypatch, str(HEAD), "-o", str(tmp_path / "s.png"))
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[0] == "body +x axis"  # camera_axis: x, not the head's up axis z
    assert "body +z axis (roll), at the ticks" in labels  # up_axis: z
    (ax,) = fig.get_axes()
    start = [a for a in ax.get_children() if a.get_gid() == "start"]
    first = plan(load_keyframes(HEAD)).trajectory.rotations[0].apply([1.0, 0.0, 0.0])
    assert np.allclose(np.asarray(start[0]._offsets3d).reshape(3), first, atol=1e-9)
    fig = _plotted(monkeypatch, str(HEAD), "-o", str(tmp_path / "z.png"), "--axis", "0", "0",
                   "1")
    assert fig.legends[0].get_texts()[0].get_text() == "body +z axis"


def test_motion_plot_in_the_file_units(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fig: Any = _plotted(monkeypatch, str(HEAD), "-o", str(tmp_path / "m.png"), "--view",
                        "motion")
    assert fig.get_axes()[0].get_ylabel() == "angular velocity (deg/s)"  # the file says deg/s
    traj = tmp_path / "t.npz"
    assert run("plan", str(HEAD), "-o", str(traj))[0] == 0
    fig = _plotted(monkeypatch, str(traj), "-o", str(tmp_path / "n.png"))
    assert fig.get_axes()[0].get_ylabel() == "angular velocity (rad/s)"  # an SI file
    fig = _plotted(monkeypatch, str(traj), "-o", str(tmp_path / "d.png"), "--units", "deg")
    assert fig.get_axes()[0].get_ylabel() == "angular velocity (deg/s)"


def test_plot_reads_a_ur_csv(written: dict[str, Path], tmp_path: Path,
                             monkeypatch: pytest.MonkeyPatch) -> None:
    fig: Any = _plotted(monkeypatch, str(written["ur-csv"]), "-o", str(tmp_path / "u.png"),
                        "--closed", "--view", "sphere")
    assert fig.legends[0].get_texts()[0].get_text() == "body +z axis"
