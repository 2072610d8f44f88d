"""Dry runs (``trajgen run ... --fast``) against real time, with the per-tick cost split.

Run from the repository root::

    PYTHONPATH=. python bench/bench_dryrun.py [--quick]

Each case runs the real command line in this process (``trajgen.cli.main``), so the
stream goes through the same :class:`~trajgen.drivers.streamer.Streamer` path as a user's
run, on the simulators ``sim-arm`` (500 Hz) and ``sim-pan-tilt`` (100 Hz). Timers wrap:

- ``Streamer.run``: the stream's wall time and CPU time (``time.thread_time``: on a
  shared machine the wall time also counts waiting for a core), pre-flight, lead-in and
  final-stop planning of every plan included;
- in a separate run (the timers cost about a microsecond a call), the driver's ``send``
  (the device model and the monitor per tick), ``LimitMonitor.check_*`` and
  ``LimitMonitor.flush`` (the monitor alone: the simulated drivers queue the checks and
  evaluate them in batches, inside ``send`` when the queue is full, else when the driver
  stops or reports) and the drivers' ``_flush_tracking`` (the tracking error, computed in
  batches: part of the device model), in CPU time.

"Streamer" is the stream's CPU time minus the time inside ``send`` and the monitor's and
the model's batches outside it (sample lookup, pacing with the virtual clock, bookkeeping,
the progress line, and the pre-flight), per tick. The real-time factor is the motion's
duration over the stream's wall time (and over its CPU time); the whole command's wall time
(imports, planning, reporting) is given too.
Each case is run ``--repeats`` times (best kept); the long cases (20 and 30 loops) show
the per-tick cost once the fixed planning cost is spread out. The markdown is printed and
written to ``bench/results_dryrun.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from trajgen.drivers.streamer import Streamer
from trajgen.sim.dynamixel.driver import SimPanTiltDriver
from trajgen.sim.monitor import LimitMonitor
from trajgen.sim.ur.driver import SimArmDriver

import trajgen.cli

REPO = Path(__file__).resolve().parents[1]


class Timers:
    """Wall time (``perf_counter``) and CPU time of this thread (``thread_time``) per key: on
    a loaded machine the wall time includes waiting for a core, the CPU time does not."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._undo: list[Callable[[], None]] = []
        self._active: set[str] = set()

    def wrap(self, owner: Any, name: str, key: str) -> None:
        """Time calls of ``owner.name`` under `key`; a call made inside another call of the
        same key is not counted again, one made inside ``send`` is counted as ``key + "@send"``
        too (what the rest of the stream did is told apart from what the send did)."""
        original = getattr(owner, name)

        def timed(*args: Any, **kwargs: Any) -> Any:
            if key in self._active:
                return original(*args, **kwargs)
            self._active.add(key)
            c0 = time.thread_time()
            t0 = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                cpu = time.thread_time() - c0
                self._active.discard(key)
                self.totals[key] = self.totals.get(key, 0.0) + time.perf_counter() - t0
                self.cpu[key] = self.cpu.get(key, 0.0) + cpu
                self.calls[key] = self.calls.get(key, 0) + 1
                if key != "send" and "send" in self._active:
                    self.cpu[key + "@send"] = self.cpu.get(key + "@send", 0.0) + cpu

        setattr(owner, name, timed)
        self._undo.append(lambda: setattr(owner, name, original))

    def restore(self) -> None:
        for undo in reversed(self._undo):
            undo()
        self._undo = []


def run_case(keys: str, driver: str, loops: int, split: bool) -> dict[str, float]:
    """One ``trajgen run``; with `split`, the driver's ``send`` and the monitor are timed too
    (the timers add about a microsecond per call, so the real-time factor is taken from
    runs without them)."""
    timers = Timers()
    timers.wrap(Streamer, "run", "stream")
    if split:
        timers.wrap(SimArmDriver, "send", "send")
        timers.wrap(SimPanTiltDriver, "send", "send")
        for name in ("check_command", "check_joints", "check_axes", "check_value", "flush"):
            timers.wrap(LimitMonitor, name, "monitor")
        timers.wrap(SimArmDriver, "_flush_tracking", "tracking")
        timers.wrap(SimPanTiltDriver, "_flush_tracking", "tracking")
    out = io.StringIO()
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            status = trajgen.cli.main(
                ["run", str(REPO / keys), "--driver", driver, "--loops", str(loops), "--fast"]
            )
    finally:
        timers.restore()
    whole = time.perf_counter() - t0
    if status != 0:
        raise RuntimeError(f"trajgen run failed ({status}):\n{out.getvalue()}")
    text = out.getvalue()
    line = next(ln for ln in text.splitlines() if ln.startswith("stream completed"))
    # "stream completed: 5551 samples at 500 Hz in 11.100 s"
    words = line.split()
    samples = int(words[2])
    rate = float(words[5])
    motion = float(words[8])
    ticks = timers.calls.get("send", samples)
    stream = timers.totals["stream"]
    cpu = timers.cpu["stream"]
    send = timers.cpu.get("send", 0.0)
    monitor = timers.cpu.get("monitor", 0.0)  # all of it, in send or not
    monitor_out = monitor - timers.cpu.get("monitor@send", 0.0)
    tracking_out = timers.cpu.get("tracking", 0.0) - timers.cpu.get("tracking@send", 0.0)
    return {
        "samples": samples,
        "rate": rate,
        "motion": motion,
        "stream": stream,
        "stream_cpu": cpu,
        "whole": whole,
        "factor": motion / stream,
        "factor_cpu": motion / cpu,
        "streamer_us": 1e6 * (cpu - send - monitor_out - tracking_out) / ticks,
        "model_us": 1e6 * (send - (monitor - monitor_out) + tracking_out) / ticks,
        "monitor_us": 1e6 * monitor / ticks,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    cases = [
        ("examples/ur_tool_sweep.yaml", "sim-arm", 2, 20.0),
        ("examples/pan_tilt_sweep.yaml", "sim-pan-tilt", 3, 100.0),
    ]
    if not args.quick:
        cases += [
            ("examples/ur_tool_sweep.yaml", "sim-arm", 20, 20.0),
            ("examples/pan_tilt_sweep.yaml", "sim-pan-tilt", 30, 100.0),
        ]
    repeats = 1 if args.quick else args.repeats
    lines = [
        "# Dry runs (--fast) against real time",
        "",
        f"python {platform.python_version()}, numpy {np.__version__}; best of {repeats} "
        f"runs at a 1-minute load average of {os.getloadavg()[0]:.1f} on "
        f"{os.cpu_count()} cores when the runs began. \"x real time\": the motion's duration "
        "over the stream's wall time "
        "(`Streamer.run`: pre-flight, lead-in and stop planning included) and over its CPU "
        "time (this thread's; on a loaded machine the wall time also counts waiting for a "
        "core). Per-tick split: CPU microseconds per tick, from one more run with the driver's "
        "`send`, the monitor's checks and batches and the model's tracking batches timed "
        "(Streamer = the stream's CPU time less those).",
        "",
        "| command | ticks | motion (s) | stream wall (s) | x real time (wall) "
        "| x real time (CPU) | target | met (wall / CPU) | whole command (s) | Streamer / tick "
        "| model / tick | monitor / tick |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for keys, driver, loops, target in cases:
        runs = [run_case(keys, driver, loops, split=False) for _ in range(repeats)]
        r = min(runs, key=lambda x: x["stream"])
        c = min(runs, key=lambda x: x["stream_cpu"])
        sp = run_case(keys, driver, loops, split=True)
        lines.append(
            f"| `trajgen run {keys} --driver {driver} --loops {loops} --fast` "
            f"| {r['samples']} @ {r['rate']:g} Hz | {r['motion']:.2f} | {r['stream']:.3f} "
            f"| {r['factor']:.1f}x | {c['factor_cpu']:.1f}x | >= {target:g}x "
            f"| {'yes' if r['factor'] >= target else 'no'} / "
            f"{'yes' if c['factor_cpu'] >= target else 'no'} "
            f"| {r['whole']:.2f} | {sp['streamer_us']:.0f} | {sp['model_us']:.0f} "
            f"| {sp['monitor_us']:.0f} |"
        )
        print(lines[-1])
    lines += ["", f"Load average when the runs ended: {os.getloadavg()[0]:.1f}."]
    text = "\n".join(lines)
    print(text)
    if not args.quick:
        Path(__file__).with_name("results_dryrun.md").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
