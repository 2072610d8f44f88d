"""Live edits: planning compute for 8 keys, and a real-time switch on the simulated arm.

Run from the repository root::

    .venv/bin/python bench/bench_live.py [--repeats 11] [--edits 4]

Part 1 (compute, one process, medians of `--repeats`): for 8-key loops at 500 Hz, the new
loop's planning (spline + timing + samples + verification, what ``--watch`` runs for each
save) and the transition (:func:`trajgen.timing.switch.plan_switch` from a moving sample into
the edited loop), against today's way of changing a loop, a stop on the old path plus a
lead-in into the new loop (``Trajectory.stop_from`` + ``lead_in``).

Part 2 (real time): ``sim-pan-tilt`` at 500 Hz (and 100 Hz) on the real clock with a
:class:`LivePlanner` (planning process at each ``--nice``, or a worker thread); `--edits`
edits of the 8 keys are submitted while it runs. Reported: time from each edit to its first
transition sample and where it went (the record's stages), the planning compute (CPU in the
planning process), ticks missed while the planner was busy and while it was not, and in the
whole run. Every figure comes with CPU time (``time.process_time``) and the load average.

The markdown table is printed and written to ``bench/results_live.md``.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from trajgen.drivers import RealClock, Streamer, TickInfo
from trajgen.drivers.live import LIVE_MARGIN, Edit, LivePlanner, SwitchRecord
from trajgen.sim.dynamixel.driver import SimPanTiltDriver

from trajgen.limits import Limits
from trajgen.splines import CatmullRom, CumulativeBSpline
from trajgen.timing import lead_in, retime
from trajgen.timing.switch import plan_switch
from trajgen.trajectory import Trajectory

RATE = 500.0
OUT = Path(__file__).with_name("results_live.md")


def keys8(base: Rotation, seed: int, spread: float = 0.25) -> Rotation:
    rng = np.random.default_rng(seed)
    return base * Rotation.from_rotvec(rng.normal(size=(8, 3)) * spread)


def nudged(keys: Rotation, seed: int, by: float = np.radians(2.0)) -> Rotation:
    rng = np.random.default_rng(seed)
    return Rotation.from_rotvec(rng.normal(size=(len(keys), 3)) * by) * keys


def plan(keys: Rotation, family: str, lim: Limits, rate: float = RATE) -> Trajectory:
    path = (CumulativeBSpline.interpolate(keys, closed=True) if family == "b-spline"
            else CatmullRom(keys, closed=True))
    traj = retime(path, lim, rate=rate, margin=LIVE_MARGIN).sample(rate)  # as live edits do
    if not traj.verify(lim).ok:
        raise RuntimeError("plan does not verify")
    return traj


class Ms:
    """Median wall time and median CPU time (ms) of a call; formats as ``wall (cpu)``."""

    def __init__(self, wall: float, cpu: float) -> None:
        self.wall, self.cpu = wall, cpu

    def __format__(self, spec: str) -> str:
        return f"{format(self.wall, spec)} ({format(self.cpu, spec)} CPU)"


def median_ms(fn: Callable[[], object], repeats: int) -> Ms:
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return Ms(statistics.median(walls) * 1e3, statistics.median(cpus) * 1e3)


def compute_rows(repeats: int) -> list[str]:
    rows = []
    base = Rotation.identity()
    for family, lim in (("catmull-rom", Limits(1.0, 2.0)), ("b-spline", Limits(1.0, 2.0)),
                        ("b-spline", Limits(1.0, 2.0, 20.0))):
        k = keys8(base, 1)
        old = plan(k, family, lim)
        new = plan(nudged(k, 2), family, lim)
        t_plan = median_ms(lambda: plan(nudged(k, 2), family, lim), repeats)  # noqa: B023
        index = len(old) // 3
        kinds = plan_switch(old, index, new, lim, lim)
        t_switch = median_ms(lambda: plan_switch(old, index, new, lim, lim), repeats)  # noqa: B023

        def today() -> None:
            stop = old.stop_from(index, lim)  # noqa: B023
            lead_in(stop.quat_xyzw[-1], new, lim)  # noqa: B023

        try:
            t_today = f"{median_ms(today, repeats):.1f}"
        except Exception as exc:  # the stop or the lead-in may not be plannable
            t_today = f"fails ({type(exc).__name__})"
        jerk = "jerk-limited" if lim.max_angular_jerk else "no jerk limit"
        rows.append(f"| {family}, {jerk} | {len(old)} | {t_plan:.1f} | {t_switch:.1f} | "
                    f"{kinds.kind}, {kinds.duration:.3f} s | {t_today} |")
    # the same keys, a lower speed limit: a blend of the two timings along the path
    lim, slow = Limits(1.0, 2.0), Limits(0.7, 2.0)
    k = keys8(base, 1)
    old, new = plan(k, "catmull-rom", lim), plan(k, "catmull-rom", slow)
    index = len(old) // 3
    found = plan_switch(old, index, new, lim, slow)
    t_switch = median_ms(lambda: plan_switch(old, index, new, lim, slow), repeats)
    t_plan = median_ms(lambda: plan(k, "catmull-rom", slow), repeats)
    rows.append(f"| catmull-rom, same keys, speed limit 0.7x | {len(new)} | {t_plan:.1f} | "
                f"{t_switch:.1f} | {found.kind}, {found.duration:.3f} s, "
                f"{(found.index - index) / RATE:.2f} s later | |")
    return rows


class Clocked:
    """CPU time (``time.process_time``) spent in wrapped functions, by name."""

    def __init__(self) -> None:
        self.cpu: dict[str, float] = {}

    def wrap(self, owner: object, attr: str, name: str) -> None:
        inner = getattr(owner, attr)

        def timed(*args: object, **kwargs: object) -> object:
            c0 = time.process_time()
            try:
                return inner(*args, **kwargs)
            finally:
                self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c0

        setattr(owner, attr, timed)
        self._undo = [*getattr(self, "_undo", []), (owner, attr, inner)]

    def restore(self) -> None:
        for owner, attr, inner in reversed(getattr(self, "_undo", [])):
            setattr(owner, attr, inner)


def split_rows(repeats: int) -> list[str]:
    """Where the planning CPU goes (pan-tilt 8 keys at 500 Hz, the real-time part's loops):
    the loop's spline, retime's solve, its sampling and verification at the rate; the
    transition's search, its verification, the stop and lead-in (timing core), and the
    driver's pre-flight."""
    import importlib

    rt = importlib.import_module("trajgen.timing.retime")  # the package's name is the function
    sw = importlib.import_module("trajgen.timing.switch")

    lim = Limits(0.5, 1.0)
    old = plan(pan_tilt_keys(5), "catmull-rom", lim)
    rows = []
    with SimPanTiltDriver(limits=lim, rate=RATE) as head:
        check = head.live_check()
        for n in range(1, repeats + 1):
            k = nudged_pan_tilt(5, n)
            clock = Clocked()
            clock.wrap(rt, "_verify_at_rate", "sampling + verification at the rate")
            clock.wrap(sw, "_joined_ok", "transition verification")
            clock.wrap(sw, "_via_stop", "stop + lead-in")
            try:
                c0 = time.process_time()
                path = CatmullRom(k, closed=True)
                c1 = time.process_time()
                timing = retime(path, lim, rate=RATE, margin=LIVE_MARGIN)
                new = timing.sample(RATE)
                assert new.verify(lim).ok
                c2 = time.process_time()
                check(new)
                c3 = time.process_time()
                found = plan_switch(old, len(old) * n // (repeats + 1), new, lim, lim)
                c4 = time.process_time()
                check(found.transition)
                c5 = time.process_time()
            finally:
                clock.restore()
            ver = clock.cpu.get("sampling + verification at the rate", 0.0)
            tver = clock.cpu.get("transition verification", 0.0)
            stop = clock.cpu.get("stop + lead-in", 0.0)
            rows.append(
                f"| edit {n} | {(c1 - c0) * 1e3:.1f} | {(c2 - c1 - ver) * 1e3:.1f} | "
                f"{ver * 1e3:.1f} | {(c3 - c2) * 1e3:.1f} | {found.kind} | "
                f"{(c4 - c3 - tver - stop) * 1e3:.1f} | {tver * 1e3:.1f} | {stop * 1e3:.1f} | "
                f"{(c5 - c4) * 1e3:.1f} | {(c5 - c0) * 1e3:.1f} |")
    return rows


def pan_tilt_keys(seed: int) -> Rotation:
    """8 camera directions (pan, tilt) of a pan-tilt head, no roll."""
    rng = np.random.default_rng(seed)
    pan = np.linspace(-0.6, 0.6, 8) * np.array([1, 1, 1, 1, -1, -1, -1, -1])
    tilt = rng.uniform(-0.3, 0.3, 8)
    return Rotation.from_euler("ZY", np.column_stack([pan, -tilt]))


def nudged_pan_tilt(seed: int, n: int) -> Rotation:
    base = pan_tilt_keys(seed)
    rng = np.random.default_rng(100 + n)
    e = base.as_euler("ZYX")
    e[:, :2] += rng.normal(size=(8, 2)) * np.radians(2.0)
    return Rotation.from_euler("ZYX", e)


class PanTiltPlan:
    """The bench's plan function (picklable: the live planner's process runs it)."""

    def __init__(self, lim: Limits, rate: float) -> None:
        self.lim, self.rate = lim, rate

    def __call__(self, keys: Rotation) -> tuple[Trajectory, Limits]:
        return plan(keys, "catmull-rom", self.lim, self.rate), self.lim


#: Stages shown in the "where the time goes" table (ms after the edit).
SHOWN = ("read", "job sent", "worker start", "loop planned", "loop checked",
         "transition planned", "transition checked", "result received", "order ready",
         "switch tick due", "first transition sample")

SUMMARY: list[str] = []  # the figures of item 2, one line per real-time run
STAGE_ROWS: list[str] = []


def _med_max(values: list[float]) -> str:
    if not values:
        return "-"
    return f"{statistics.median(values):.1f} / {max(values):.1f}"


def stage_row(name: str, records: tuple[SwitchRecord, ...]) -> str:
    cells = []
    for stage in SHOWN:
        got = [dict(r.stages).get(stage) for r in records]
        vals = [v * 1e3 for v in got if v is not None]
        cells.append(f"{statistics.median(vals):.1f}" if vals else "-")
    again = sum(any(n.endswith("(again)") for n, _ in r.stages) for r in records)
    return f"| {name} | " + " | ".join(cells) + f" | {again} |"


def realtime(edits: int, rate: float, process: bool, nice: int = 5) -> list[str]:
    lim = Limits(0.5, 1.0)
    with SimPanTiltDriver(limits=lim, rate=rate) as arm:
        k = pan_tilt_keys(5)
        traj = plan(k, "catmull-rom", lim, rate)
        planner = LivePlanner(arm, PanTiltPlan(lim, rate), process=process, nice=nice)
        stop = threading.Event()
        period = 1.0 / rate
        state: dict[str, float] = {"missed_planning": 0, "last": math.inf, "missed_idle": 0,
                                   "busy_s": 0.0, "idle_s": 0.0, "cpu0": math.nan,
                                   "thread0": math.nan, "cpu": 0.0, "thread": 0.0}
        # an edit 2.5 s after the last, made while the loop runs (the stream can not switch
        # out of a lead-in or a transition: an edit made then waits for it to end)
        when = [int(rate * 3.0)]
        end = [math.inf]

        state_edits: list[int] = []

        def on_tick(info: TickInfo) -> None:
            gap = info.sent_at - state["last"]
            state["last"] = info.sent_at
            # CPU of this process outside the streaming thread: the planner's share of the lock
            cpu, mine = time.process_time(), time.thread_time()
            if math.isfinite(state["cpu0"]):
                state["cpu"] += cpu - state["cpu0"]
                state["thread"] += mine - state["thread0"]
            state["cpu0"], state["thread0"] = cpu, mine
            busy = planner.busy
            if math.isfinite(gap):
                state["busy_s" if busy else "idle_s"] += gap
            if gap > 1.5 * period:  # ticks without a send, while planning or not
                state["missed_planning" if busy else "missed_idle"] += round(gap / period) - 1
            if when and info.tick >= when[0] and info.phase == "loop" and not planner.pending:
                n = len(state_edits)
                state_edits.append(info.tick)
                planner.submit(Edit(f"edit {n + 1}", payload=nudged_pan_tilt(5, edits - n)))
                when[0] = info.tick + int(rate * 2.5)
                if len(state_edits) == edits:
                    when.clear()
            if not when and info.phase == "loop" and not planner.pending and math.isinf(end[0]):
                end[0] = info.tick + int(rate * 1.0)
            if info.tick >= end[0] or info.tick > rate * 90.0:
                stop.set()

        streamer = Streamer(arm, traj, lim, clock=RealClock(), loops=None, stop_event=stop,
                            on_tick=on_tick, live=planner, label="start")
        load = os.getloadavg()[0]
        cpu0 = time.process_time()
        with planner:
            report = streamer.run()
        cpu_run = time.process_time() - cpu0
        load = max(load, os.getloadavg()[0])
    where = f"planning process (nice +{nice})" if process else "worker thread (same process)"
    rows = [f"| **{rate:g} Hz, {where}, load average {load:.1f}** | | | | | |"]
    for record in report.switches:
        rows.append(f"| {record.new} | {record.kind} | {record.edit_to_transition * 1e3:.1f} | "
                    f"{record.planning * 1e3:.1f} ({record.cpu[0] * 1e3:.1f} CPU) | "
                    f"{record.transition_planning * 1e3:.1f} ({record.cpu[1] * 1e3:.1f} CPU) | "
                    f"{record.transition_duration:.3f} |")
    for refusal in planner.refusals:
        rows.append(f"| {refusal.label} | refused: {refusal.reason} | | | | |")
    busy_rate = state["missed_planning"] / max(state["busy_s"], 1e-9)
    idle_rate = state["missed_idle"] / max(state["idle_s"], 1e-9)
    others = (state["cpu"] - state["thread"]) * 1e3
    rows.append(f"| CPU of the streaming process outside its streaming thread (planner, "
                f"result hand-over): {others:.0f} ms in all, {others / edits:.1f} ms per edit | "
                "| | | | |")
    rows.append(f"| ticks missed while planning: {state['missed_planning']:.0f} in "
                f"{state['busy_s']:.2f} s ({busy_rate:.1f}/s); while not planning: "
                f"{state['missed_idle']:.0f} in {state['idle_s']:.1f} s ({idle_rate:.1f}/s); "
                "in the "
                f"whole run: {report.missed_deadlines} of {report.samples_sent} "
                f"(lateness p99 {report.lateness_p99 * 1e3:.2f} ms, max "
                f"{report.lateness_max * 1e3:.1f} ms); host pauses resumed: {report.resumes}; "
                f"CPU of the streaming process {cpu_run:.1f} s in "
                f"{report.samples_sent / rate:.1f} s | | | | | |")
    recs = report.switches
    name = f"{rate:g} Hz, {where}"
    STAGE_ROWS.append(stage_row(name, recs))
    SUMMARY.append(
        f"| {name} | {load:.1f} | {len(recs)} of {edits} "
        f"({sum(r.kind == 'direct' for r in recs)} direct) | "
        f"{_med_max([r.edit_to_transition * 1e3 for r in recs])} | "
        f"{state['missed_planning']:.0f} in {state['busy_s']:.2f} s ({busy_rate:.1f}/s) vs "
        f"{idle_rate:.1f}/s not planning | "
        f"{_med_max([r.cpu[0] * 1e3 for r in recs])} | "
        f"{_med_max([r.cpu[1] * 1e3 for r in recs])} | "
        f"{_med_max([(r.cpu[0] + r.cpu[1]) * 1e3 for r in recs])} |")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--edits", type=int, default=4)
    ap.add_argument("--rates", type=float, nargs="+", default=[500.0, 100.0])
    ap.add_argument("--switch-interval", type=float, default=None,
                    help="sys.setswitchinterval for the real-time part (s)")
    ap.add_argument("--where", nargs="+", default=["process", "thread"],
                    choices=["process", "thread"], help="where the live planner plans")
    ap.add_argument("--nice", type=int, nargs="+", default=[5],
                    help="niceness added to the planning process (one run each)")
    args = ap.parse_args()
    if args.switch_interval is not None:
        sys.setswitchinterval(args.switch_interval)
    lines = [
        "# live edits: planning compute and a real-time switch",
        "",
        f"python {platform.python_version()}, numpy {np.__version__}; 8 keys, 500 Hz; "
        f"medians of {args.repeats} runs; load average at the start "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (shared with other work).",
        "",
        "## compute (one process)",
        "",
        "| loop | samples | plan the edited loop (ms: wall, CPU) | transition (ms) | "
        "transition found | today: stop on path + lead-in (ms) |",
        "|---|---|---|---|---|---|",
        *(compute_rows(args.repeats) if args.repeats else []),
        "",
        "## where the planning CPU goes: sim-pan-tilt loops, 8 keys (Catmull-Rom), 500 Hz",
        "",
        "CPU ms (``time.process_time``), one process; retime's solve and its sampling and "
        "verification at the rate (trajgen/timing/retime.py, ``_verify_at_rate``) are the "
        "timing core's, the stop + lead-in too (``stop_from``, ``lead_in``).",
        "",
        "| edit | spline | retime: solve | retime: sampling + verification at the rate | "
        "loop pre-flight | transition | transition search | transition verification | "
        "stop + lead-in | transition pre-flight | all |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *(split_rows(args.repeats) if args.repeats else []),
        "",
        "## real time: sim-pan-tilt, 8 keys (Catmull-Rom), edits of about 2 degrees per key",
        "",
        "| edit | kind | edit to first transition sample (ms) | loop plan + pre-flight (ms) | "
        "transition + pre-flight (ms) | transition (s) |",
        "|---|---|---|---|---|---|",
        *[row for rate in args.rates for where in args.where
          for nice in (args.nice if where == "process" else [0])
          for row in realtime(args.edits, rate, where == "process", nice)],
    ]
    lines[lines.index("## real time: sim-pan-tilt, 8 keys (Catmull-Rom), edits of about 2 "
                      "degrees per key"):0] = [
        "## the three figures of item 2 (median / worst over the edits)",
        "",
        "| run | load average | switched | edit to first transition sample (ms) | ticks "
        "missed while planning | loop CPU (ms) | transition CPU (ms) | planning CPU, both "
        "(ms) |",
        "|---|---|---|---|---|---|---|---|",
        *SUMMARY,
        "",
        "## where the time goes: ms after the edit (median over the edits)",
        "",
        "| run | " + " | ".join(SHOWN) + " | planned again |",
        "|---|" + "---|" * (len(SHOWN) + 1),
        *STAGE_ROWS,
        "",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    OUT.write_text(text)


if __name__ == "__main__":
    main()
