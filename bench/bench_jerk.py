"""Jerk-limited timing against ruckig (the exact optimum on single-axis paths).

Run from the repository root (after ``pip install -e '.[bench]'``)::

    PYTHONPATH=. python bench/bench_jerk.py [--repeats 5] [--quick]

Single-axis paths: :class:`trajgen.CumulativeBSpline` curves of rotations about
one fixed axis from 0 to 180 degrees, open, rest to rest. There the timing
problem is one-dimensional in the rotation angle, and ruckig's rest-to-rest
profile for the same (velocity, acceleration, jerk) limits is the exact time
optimum. Compared, in the same process:

- ``ruckig``: ``Ruckig(1).calculate`` from 0 to pi (the reference);
- ``SCurve``: :class:`trajgen.jerk_optimal.SCurve`, the closed form (a check);
- ``retime``: :func:`trajgen.retime` with the jerk limit, margin 0 and the default
  (0.1%), at 500 Hz; it times a single-axis path in its rotation angle;
- ``retime (s)``: the same solve on the path parameter ``s`` (what retime did before:
  forced here by passing the grid explicitly).

General C2 loops (closed ``CumulativeBSpline.interpolate`` through random keys):
``retime`` with the jerk limit against a lower bound: the no-jerk time optimum
(``retime`` without the jerk limit, margin 0; a jerk limit can only add time).

Peaks are max(analytic, finite differences) / limit on samples at 5 kHz (the finite
difference of the jerk at 5 kHz resolves ~0.01 rad/s^3 only: double precision);
compute times are medians of CPU time (``time.process_time``: the machine is shared,
wall time is noisy), for ``retime(path, limits)`` and for ``retime(..., rate=500)``
(which also verifies the samples at 500 Hz, oversampled 10x, as
``Trajectory.verify`` does). The markdown is printed and written to
``bench/results_jerk.md``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import ruckig
from scipy.spatial.transform import Rotation

from trajgen.jerk_optimal import SCurve
from trajgen.limits import Limits
from trajgen.splines import CumulativeBSpline, QuaternionSpline
from trajgen.timing import retime
from trajgen.timing.grid import make_grid
from trajgen.trajectory import Trajectory

LIMIT_SETS = [(1.0, 2.0, 10.0), (1.0, 2.0, 4.0), (0.5, 1.0, 20.0)]
AXIS = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)


def median_time(fn: Callable[[], Any], repeats: int) -> float:
    """Median CPU time (s) of ``repeats`` calls after a warm-up call."""
    return median_times(fn, repeats)[0]


def median_times(fn: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """Median CPU time and median wall time (s) of ``repeats`` calls after a warm-up call."""
    fn()
    cpus, walls = [], []
    for _ in range(repeats):
        w0, t0 = time.perf_counter(), time.process_time()
        fn()
        cpus.append(time.process_time() - t0)
        walls.append(time.perf_counter() - w0)
    return statistics.median(cpus), statistics.median(walls)


def ms(t: tuple[float, float]) -> str:
    """``CPU / wall`` in ms."""
    return f"{1e3 * t[0]:.1f} / {1e3 * t[1]:.1f}"


def fd_jerk_excess(traj: Trajectory, limits: Limits) -> float:
    """(finite-difference jerk peak / analytic jerk peak - 1) on the same samples: the
    finite differences' read-out error (round-off of the positions, ~1e-16 of them at 5 kHz
    is ~1e-5 of a jerk limit of 10 rad/s^3)."""
    rep = traj.verify(limits, oversample=None)
    fd = rep.ratio("angular_jerk", "finite_difference")
    return fd / rep.ratio("angular_jerk", "analytic") - 1.0


def ruckig_solve(distance: float, v: float, a: float, j: float) -> float:
    inp = ruckig.InputParameter(1)
    inp.current_position = [0.0]
    inp.target_position = [distance]
    inp.max_velocity = [v]
    inp.max_acceleration = [a]
    inp.max_jerk = [j]
    traj = ruckig.Trajectory(1)
    if ruckig.Ruckig(1).calculate(inp, traj) != ruckig.Result.Working:
        raise RuntimeError("ruckig failed")
    return float(traj.duration)


def single_axis_paths() -> list[tuple[str, QuaternionSpline]]:
    out: list[tuple[str, QuaternionSpline]] = []
    for angles in ([0, 60, 120, 180], [0, 10, 60, 150, 180], [0, 30, 45, 120, 180]):
        keys = Rotation.from_rotvec(np.radians(angles)[:, None] * AXIS)
        label = "/".join(str(a) for a in angles)
        out.append((f"controls {label} deg", CumulativeBSpline(keys)))
        out.append((f"through keys {label} deg", CumulativeBSpline.interpolate(keys)))
    return out


def peaks(traj: Trajectory, limits: Limits) -> dict[str, float]:
    rep = traj.verify(limits, oversample=None)
    out: dict[str, float] = {}
    for c in rep.checks:
        key = c.quantity.split("_")[1]
        out[key] = max(out.get(key, 0.0), float(c.ratio))
    return out


def fmt_peaks(p: dict[str, float]) -> str:
    return " / ".join(f"{p[k]:.4f}" for k in ("velocity", "acceleration", "jerk") if k in p)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--quick", action="store_true", help="fewer paths and repeats")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    args = ap.parse_args(argv)
    repeats = 3 if args.quick else args.repeats
    load0 = os.getloadavg()[0]
    lines = [
        "# Jerk-limited timing vs ruckig",
        "",
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"ruckig {importlib.metadata.version('ruckig')}; norm limits (w, a, j) in rad/s, "
        f"rad/s^2, rad/s^3; compute = CPU / wall time (time.process_time / perf_counter, ms), "
        f"medians of {repeats} runs, on {os.cpu_count()} CPUs shared with other work (load "
        "average LOAD); peaks = max(analytic, finite differences) / limit on samples at 5 kHz; "
        "FD jerk excess = finite-difference jerk peak / analytic jerk peak - 1 on those "
        "samples (the finite differences' read-out error).",
        "",
        "## Single-axis paths (open, rest to rest, 0 to 180 deg about (1, 2, 3)/sqrt(14)), 500 Hz",
        "",
        "| path | (w, a, j) | ruckig (s) | SCurve | retime m=0 (s) | / ruckig "
        "| retime default (s) | / ruckig | retime (s) m=0, before | / ruckig "
        "| retime (ms) | retime rate=500 (ms) | ruckig (ms) | retime m=0 peaks v/a/j @5 kHz "
        "| FD jerk excess @5 kHz |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    paths = single_axis_paths()[: 2 if args.quick else None]
    limit_sets = LIMIT_SETS[:1] if args.quick else LIMIT_SETS
    for name, path in paths:
        for w, a, j in limit_sets:
            lim = Limits(w, a, j)
            best = ruckig_solve(np.pi, w, a, j)
            closed_form = SCurve.optimal(np.pi, w, a, j).duration
            new0 = retime(path, lim, margin=0.0, rate=500)
            new = retime(path, lim, rate=500)
            old0 = retime(path, lim, margin=0.0, rate=500, grid=make_grid(path, None))
            t_new = median_times(lambda p=path, li=lim: retime(p, li), repeats)
            t_rate = median_times(lambda p=path, li=lim: retime(p, li, rate=500), repeats)
            t_rk = median_time(lambda w=w, a=a, j=j: ruckig_solve(np.pi, w, a, j), repeats)
            fine = new0.sample(5000)
            p_new = peaks(fine, lim)
            lines.append(
                f"| {name} | ({w:g}, {a:g}, {j:g}) | {best:.5f} | {closed_form / best:.9f} "
                f"| {new0.duration:.5f} | {new0.duration / best:.5f} | {new.duration:.5f} "
                f"| {new.duration / best:.5f} | {old0.duration:.5f} | {old0.duration / best:.4f} "
                f"| {ms(t_new)} | {ms(t_rate)} | {1e3 * t_rk:.3f} "
                f"| {fmt_peaks(p_new)} | {100 * fd_jerk_excess(fine, lim):+.4f}% |"
            )
            print(lines[-1], file=sys.stderr)
    lines += [
        "",
        "## General C2 loops (closed CumulativeBSpline.interpolate through 8 random keys)",
        "",
        "Lower bound: the no-jerk time optimum (margin 0); a jerk limit can only add time.",
        "",
        "| keys | (w, a, j) | no-jerk optimum (s) | retime jerk m=0 (s) | vs bound "
        "| retime jerk default (s) | vs bound | retime jerk (ms) | retime jerk rate=500 (ms) "
        "| peaks v/a/j @5 kHz (m=0) | FD jerk excess @5 kHz |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for seed in args.seeds[: 1 if args.quick else None]:
        path = CumulativeBSpline.interpolate(Rotation.random(8, random_state=seed), closed=True)
        for w, a, j in limit_sets:
            lim = Limits(w, a, j)
            bound = retime(path, Limits(w, a), margin=0.0).duration
            r0 = retime(path, lim, margin=0.0)
            r1 = retime(path, lim)
            t_r = median_times(lambda p=path, li=lim: retime(p, li), max(3, repeats // 3))
            t_r5 = median_times(lambda p=path, li=lim: retime(p, li, rate=500),
                                max(3, repeats // 3))
            fine = r0.sample(5000)
            lines.append(
                f"| Rotation.random(8, random_state={seed}) | ({w:g}, {a:g}, {j:g}) "
                f"| {bound:.4f} | {r0.duration:.4f} | {r0.duration / bound:.4f} "
                f"| {r1.duration:.4f} | {r1.duration / bound:.4f} | {ms(t_r)} "
                f"| {ms(t_r5)} "
                f"| {fmt_peaks(peaks(fine, lim))} | {100 * fd_jerk_excess(fine, lim):+.4f}% |"
            )
            print(lines[-1], file=sys.stderr)
    load1 = os.getloadavg()[0]
    text = "\n".join(lines).replace("LOAD", f"{load0:.1f} at the start, {load1:.1f} at the end")
    print(text)
    if not args.quick:
        Path(__file__).with_name("results_jerk.md").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
