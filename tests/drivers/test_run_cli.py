"""``trajgen run`` as a user sees it: progress, --json, shape options, the tool position."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from loopback import loopback
from trajgen.drivers.progress import RunProgress
from trajgen.drivers.streamer import TickInfo

from trajgen.cli import main
from trajgen.limits import Limits
from trajgen.trajectory import Sample

ROOT = Path(__file__).resolve().parents[2]
ARM = ROOT / "examples" / "ur_tool_sweep.yaml"
HEAD = ROOT / "examples" / "pan_tilt_sweep.yaml"


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), out=out, err=err)
    return code, out.getvalue(), err.getvalue()


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def _tick(tick: int, phase: str, loop: int, speed: float, late: float = 0.0) -> TickInfo:
    sample = Sample(tick, tick * 0.01, np.array([0.0, 0.0, 0.0, 1.0]),
                    np.array([speed, 0.0, 0.0]), np.array([0.0, 2.0 * speed, 0.0]))
    return TickInfo(tick=tick, phase=phase, index=tick, loop=loop,  # type: ignore[arg-type]
                    deadline=tick * 0.01, sent_at=tick * 0.01 + late, lateness=late,
                    sample=sample)


def test_progress_writes_one_line_per_loop_off_a_terminal() -> None:
    out = io.StringIO()
    progress = RunProgress(out, Limits(1.0, 4.0), loops=2)
    progress(_tick(0, "lead-in", 0, 0.1))
    for k in range(1, 50):
        progress(_tick(k, "loop", 0, 0.5))
    assert out.getvalue() == ""  # nothing before the first loop is done
    progress(_tick(50, "loop", 1, 0.9, late=0.002))
    lines = out.getvalue().splitlines()
    assert lines == ["loop 1/2 done: 0.50 s; peak velocity 90.0%, acceleration 45.0% of the "
                     "limits; lateness max 2.00 ms"]
    progress(_tick(99, "stop", 2, 0.2))
    progress.close(2)
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and lines[1].startswith("loop 2/2 done: 0.99 s")
    assert "\r" not in out.getvalue()


def test_progress_redraws_one_line_on_a_terminal_also_forever() -> None:
    out = _Tty()
    progress = RunProgress(out, Limits(1.0, 4.0), loops=None)
    progress(_tick(0, "lead-in", 0, 0.1))
    assert out.getvalue().startswith("\rlead-in: 0.00 s; peak velocity 10.0%")
    progress(_tick(1, "loop", 3, 0.3))  # within the redraw interval: not drawn
    progress.close()
    text = out.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n")
    assert "loop 4/forever: 0.01 s; peak velocity 30.0%" in text


def test_run_prints_a_line_per_loop_and_accepts_shape_options(tmp_path: Path) -> None:
    keys = tmp_path / "keys.csv"  # a user's own keyframe CSV: an open curve by default
    keys.write_text("qx,qy,qz,qw\n0,0,0,1\n0,0.2588190451,0,0.9659258263\n"
                    "0.1305261922,0.2588190451,0,0.9570920265\n",
                    encoding="utf-8")
    limits = ["--max-angular-velocity", "40deg/s", "--max-angular-acceleration", "80deg/s^2"]
    code, out, err = run("run", str(keys), "--driver", "sim-pan-tilt", "--loops", "2",
                         "--fast", "--open", *limits)
    assert code == 2 and "give --closed to loop it" in err
    code, out, err = run("run", str(keys), "--driver", "sim-pan-tilt", "--loops", "2",
                         "--fast", "--closed", "--spline", "catmull-rom", *limits)
    assert code == 0, out + err
    done = [line for line in out.splitlines() if " done: " in line]
    assert [line.split(":")[0] for line in done] == ["loop 1/2 done", "loop 2/2 done"]
    assert "loops completed: 2" in out


def test_run_json_is_one_document_for_scripts() -> None:
    code, out, err = run("run", str(HEAD), "--driver", "sim-pan-tilt", "--loops", "2", "--fast",
                         "--json")
    assert code == 0, err
    doc = json.loads(out)  # nothing else on stdout
    assert doc["exit_status"] == 0 and doc["driver"] == "sim-pan-tilt"
    assert doc["stream"]["loops_completed"] == 2 and doc["stream"]["stop_reason"] == "completed"
    assert doc["device"]["violations"] == 0 and doc["device"]["samples"] > 0
    assert 0.9 < doc["plan"]["peak_ratios"]["angular_velocity"] <= 1.0
    assert "loop 2/2 done" in err  # progress on stderr


@pytest.mark.parametrize("driver", ["sim-arm", "ur"])
def test_run_tool_position_reaches_the_arm_drivers(driver: str) -> None:
    from trajgen.drivers import registry
    from trajgen.drivers.plugin import RunSetup

    from trajgen.cli import build_parser
    from trajgen.cli_common import tool_position_from_args
    from trajgen.keyfile import load_keyframes
    from trajgen.pipeline import limits_of

    args = build_parser().parse_args(["run", str(ARM), "--driver", driver, "--host",
                                      loopback(1), "--tool-position", "0.45", "50mm", "0.35"])
    kf = load_keyframes(ARM)
    setup = RunSetup(kf, limits_of(kf), tool_position=tool_position_from_args(args, kf))
    plugin = registry.plugin(driver)
    assert plugin is not None
    config = plugin.configure(args, setup)
    assert np.allclose(config["tool_position"], [0.45, 0.05, 0.35])


def test_forever_shows_progress_in_a_log_and_stops_on_ctrl_c() -> None:
    proc = subprocess.Popen([sys.executable, "-m", "trajgen", "run", str(HEAD), "--driver",
                             "sim-pan-tilt", "--forever", "--fast"], cwd=ROOT,
                            env=dict(os.environ), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    try:
        seen = []
        while len(seen) < 2:
            line = proc.stdout.readline()
            assert line, "the run ended before two loops"
            if " done: " in line:
                seen.append(line)
        assert seen[0].startswith("loop 1/forever done:")
        assert seen[1].startswith("loop 2/forever done:")
    finally:
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    assert "stopped on path" in rest or "stream interrupt" in rest


HEAD_LIMITS = ["--max-angular-velocity", "60deg/s", "--max-angular-acceleration", "120deg/s^2",
               "--max-angular-jerk", "1000deg/s^3"]


def test_run_streams_a_trajectory_file_checked_first(tmp_path: Path) -> None:
    traj = tmp_path / "head.npz"
    assert run("plan", str(HEAD), "-o", str(traj))[0] == 0
    code, _, err = run("run", str(traj), "--driver", "sim-pan-tilt", "--fast")
    assert code == 2 and "carries no limits: give --max-angular-velocity" in err
    code, out, err = run("run", str(traj), "--driver", "sim-pan-tilt", "--fast",
                         "--max-angular-velocity", "40deg/s", "--max-angular-acceleration",
                         "120deg/s^2")
    assert code == 1 and "LIMIT EXCEEDED: angular velocity" in err
    assert "nothing was sent" in err and "stream" not in out
    code, out, err = run("run", str(traj), "--driver", "sim-pan-tilt", "--fast", "--loops", "2",
                         *HEAD_LIMITS)
    assert code == 0, out + err
    assert f"re-timed the path of {traj}" in out and "loops completed: 2" in out
    assert "violations: 0" in out


def test_plan_samples_follows_the_file_path() -> None:
    from trajgen import quaternion as quat
    from trajgen.keyfile import load_keyframes
    from trajgen.pipeline import plan, plan_samples

    original = plan(load_keyframes(HEAD))
    again = plan_samples(original.trajectory, rate=100.0, limits=original.limits)
    assert again.report.ok and again.trajectory.closed
    assert original.trajectory.period is not None and again.trajectory.period is not None
    assert abs(again.trajectory.period / original.trajectory.period - 1.0) < 0.05
    # every re-timed sample lies on the file's path: within 0.2 mrad of its samples at
    # 10 kHz (about 0.05 mrad apart)
    fine = original.timing.sample(10000.0).quat_xyzw
    new = again.trajectory.quat_xyzw
    gap = [float(np.min(quat.relative_angle(fine, q))) for q in new]
    assert max(gap) < 2e-4


@pytest.mark.parametrize("check_only", [False, True])
def test_a_library_warning_during_a_run_is_shown_once(
        monkeypatch: pytest.MonkeyPatch, check_only: bool) -> None:
    """The streamer's warning (here: no stop on path after the last loop) reaches stderr once,
    in the CLI's own style, from the pre-flight of a run and of --check-only alike."""
    from trajgen.errors import LimitError
    from trajgen.trajectory import Trajectory

    def no_room(self: Trajectory, index: int, limits: Limits) -> Trajectory:
        raise LimitError("no room to brake (test)")

    monkeypatch.setattr(Trajectory, "stop_from", no_room)
    _, _, err = run("run", str(ARM), "--driver", "sim-arm", "--fast",
                    *(["--check-only"] if check_only else []))
    lines = [line for line in err.splitlines() if "no room to brake" in line]
    assert lines == ["trajgen: warning: sim-arm: cannot plan the stop on the path after the "
                     "last loop (no room to brake (test)); the device's own stop will end the "
                     "stream"], err
    assert "WARNING" not in err


def test_a_device_fault_mid_stream_is_reported_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """The fault ends the run with one ``trajgen: failed:`` line, not also a warning that
    repeats it (the streamer re-raises what it logs)."""
    from trajgen.drivers.errors import DeviceFault
    from trajgen.sim.dynamixel.driver import SimPanTiltDriver

    send = SimPanTiltDriver.send
    sent = [0]

    def failing(self: SimPanTiltDriver, sample: Sample) -> None:
        sent[0] += 1
        if sent[0] == 60:
            raise DeviceFault("servo 2: overload (test)", device="dynamixel", code="overload")
        send(self, sample)

    monkeypatch.setattr(SimPanTiltDriver, "send", failing)
    code, _, err = run("run", str(HEAD), "--driver", "sim-pan-tilt", "--fast")
    assert code == 1
    assert [line for line in err.splitlines() if "overload (test)" in line] == [
        "trajgen: failed: servo 2: overload (test) (device dynamixel, code 'overload')"], err
