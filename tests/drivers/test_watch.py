"""The keyframe file watcher, and ``trajgen run --watch`` end to end with an editor's save."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from trajgen.drivers.watch import FileWatcher

ROOT = Path(__file__).resolve().parents[2]
SWEEP = (ROOT / "examples" / "pan_tilt_sweep.yaml").read_text()


def atomic_save(path: Path, text: str) -> None:
    """What editors do: write a temporary file next to it, then rename it over the original."""
    tmp = path.with_name(f".{path.name}.swp")
    tmp.write_text(text)
    os.replace(tmp, path)


def test_an_atomic_save_is_seen_once(tmp_path: Path) -> None:
    path = tmp_path / "keys.yaml"
    path.write_text("a")
    watcher = FileWatcher(path, settle=1)
    assert not watcher.check()
    atomic_save(path, "a")  # same content and maybe the same mtime: a new inode all the same
    assert watcher.check()
    assert not watcher.check() and watcher.changes == 1


def test_the_edit_time_is_the_saves_within_the_checks_around_it(tmp_path: Path) -> None:
    path = tmp_path / "keys.yaml"
    path.write_text("a")
    watcher = FileWatcher(path, settle=1)
    assert not watcher.check()
    before = time.perf_counter()
    atomic_save(path, "b")
    after = time.perf_counter()
    assert watcher.check()
    # the file's mtime (a coarse clock) put on perf_counter's, between the two checks
    assert before - 0.02 <= watcher.edited_at <= time.perf_counter()
    os.utime(path, (0, 0))  # an mtime in the past (a copy that kept it): the checks bound it
    assert watcher.check()
    assert watcher.edited_at >= after


def test_an_in_place_rewrite_is_reported_once_it_has_settled(tmp_path: Path) -> None:
    path = tmp_path / "keys.yaml"
    path.write_text("a")
    watcher = FileWatcher(path, settle=2)
    with path.open("a") as f:
        f.write("bb")  # size changes
    assert not watcher.check()  # seen once: maybe still being written
    with path.open("a") as f:
        f.write("c")
    assert not watcher.check()  # changed again: start over
    assert watcher.check()  # unchanged since the last look: report it
    assert not watcher.check()


def test_a_file_missing_for_a_moment_is_waited_for(tmp_path: Path) -> None:
    path = tmp_path / "keys.yaml"
    path.write_text("a")
    watcher = FileWatcher(path, settle=1)
    path.unlink()
    assert not watcher.check()
    path.write_text("abc")
    assert watcher.check()
    with pytest.raises(ValueError, match="settle"):
        FileWatcher(path, settle=0)


class Process:
    """A ``trajgen`` subprocess whose output lines are read in the background."""

    def __init__(self, *argv: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "trajgen.cli", *argv], cwd=ROOT,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)

    def wait_for(self, text: str, timeout: float = 120.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.5)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            self.seen.append(line)
            if text in line:
                return line
        raise AssertionError(f"{text!r} not seen; output so far:\n{''.join(self.seen)}")

    def finish(self, timeout: float = 300.0) -> tuple[int, str]:
        """Wait for the process to end (interrupting it after `timeout` s); code and output."""
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGINT)
            code = self.proc.wait(timeout=60)
        time.sleep(0.2)  # let the reader thread drain the pipe
        while not self.lines.empty():
            self.seen.append(self.lines.get())
        return code, "".join(self.seen)


def test_run_watch_switches_on_an_atomic_save_and_refuses_a_broken_file(tmp_path: Path) -> None:
    # virtual time, 15 loops: the run ends by itself (the new plan runs its own 15 passes)
    path = tmp_path / "sweep.yaml"
    path.write_text(SWEEP)
    run = Process("run", str(path), "--driver", "sim-pan-tilt", "--watch", "--loops", "15",
                  "--fast")
    try:
        run.wait_for("watching")
        atomic_save(path, SWEEP.replace("[1.0, 0.6, 0.05]", "[1.0, 0.7, 0.12]"))
        switched = run.wait_for("switched")
        assert "sweep.yaml #0 -> sweep.yaml #1" in switched
        atomic_save(path, SWEEP.replace("keys:", "keys:\n  - [1.0, 0.0"))
        refused = run.wait_for("not switched")
        # the file and the line of the error, and the loop goes on
        assert f"{path}:6:" in refused and "the running loop goes on" in refused
    finally:
        code, out = run.finish()
    assert code == 0, out
    assert "stream completed" in out and "loops completed: 15" in out
    assert "plan at the end: sweep.yaml #1; 1 live switch(es)" in out
    assert ("live edits: 1 switch(es), 1 refused; tick periods lost to late sends while "
            "planning: 0") in out
    assert "violations: 0" in out, out


@pytest.mark.wallclock
def test_done_when_run_watch_forever_in_real_time_switches_on_edits(tmp_path: Path) -> None:
    # the "done when": `trajgen run examples/pan_tilt_sweep.yaml --driver
    # sim-pan-tilt --watch --forever` in real time, the file edited while it runs (a moved
    # key, then a slower loop on the same path), then Ctrl-C
    path = tmp_path / "pan_tilt_sweep.yaml"
    path.write_text(SWEEP)
    run = Process("run", str(path), "--driver", "sim-pan-tilt", "--watch", "--forever")
    moved = SWEEP.replace("[1.0, 0.6, 0.05]", "[1.0, 0.7, 0.12]")
    try:
        run.wait_for("watching")
        atomic_save(path, moved)
        assert "#0 -> pan_tilt_sweep.yaml #1" in run.wait_for("switched")
        atomic_save(path, moved.replace("angular_velocity: 60 deg/s", "angular_velocity: 45 deg/s"))
        second = run.wait_for("switched")
        assert "#1 -> pan_tilt_sweep.yaml #2: direct" in second  # same path: joined along it
        run.wait_for("loop")  # a progress line of the new plan
    finally:
        run.proc.send_signal(signal.SIGINT)
        code, out = run.finish(timeout=120)
    assert "Traceback" not in out, out  # nor from the planning process
    assert "stopped on path" in out
    assert "plan at the end: pan_tilt_sweep.yaml #2; 2 live switch(es)" in out
    assert "live edits: 2 switch(es), 0 refused" in out
    # a pause of this shared host is a hold the simulator records as such, not a violation
    assert code == 0, out
    assert "violations: 0" in out, out
