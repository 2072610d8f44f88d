"""Benchmark trajgen.retime against toppra 0.6 on the same paths and constraints.

Run from the repository root::

    PYTHONPATH=. python bench/bench_retime.py [--repeats 21] [--seeds 1 3]

Both solvers get the same path, the same grid (1000 points including every
knot) and the same per-axis limits (toppra's ``JointVelocityConstraint`` /
``JointAccelerationConstraint`` on a 3-"joint" path whose first derivative
with respect to s is the spline's world angular velocity g and whose second is
g'). For closed paths toppra is given our periodic seam speed as ``sd_start``
and ``sd_end`` (it has no periodic mode). toppra's result is evaluated as the
constant-``sddot``-per-interval profile its discretisation assumes (what
``ParametrizeConstAccel`` does), with our closed-form path derivatives.

Peak ratios are measured by resampling at 500 Hz (the controller rate) and
5 kHz: analytic values (``g sdot``, ``g' sdot^2 + g sddot``) and finite
differences of the resampled orientations. The markdown table is printed and
written to ``bench/results_retime.md``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import toppra
import toppra.algorithm as ta_algo
import toppra.constraint as ta_con
from scipy.spatial.transform import Rotation

from trajgen.limits import Limits
from trajgen.splines import CatmullRom, CumulativeBSpline, KochanekBartels, QuaternionSpline
from trajgen.timing import retime
from trajgen.trajectory import Trajectory

GRID_POINTS = 1000
LIMITS = Limits(1.0, 2.0, per_axis=True)


class SplineAsToppraPath(toppra.interpolator.AbstractGeometricPath):  # type: ignore[misc]
    """A quaternion spline as a toppra path of 3 joints.

    Order 0 returns rotation vectors (only used for toppra's own output, never
    for constraints); order 1 the world angular velocity per unit s (g) and
    order 2 its derivative (g'), evaluated on the right-hand side at knots, as
    toppra would see any piecewise path.
    """

    def __init__(self, spline: QuaternionSpline) -> None:
        self.spline = spline

    def __call__(self, path_positions: float | np.ndarray, order: int = 0) -> np.ndarray:
        ss = np.asarray(path_positions, dtype=float)
        scalar = ss.ndim == 0
        s1 = np.atleast_1d(ss)
        if order == 0:
            out = self.spline(s1).as_rotvec()
        else:
            out = self.spline(s1, order)
        return out[0] if scalar else out

    @property
    def dof(self) -> int:
        return 3

    @property
    def path_interval(self) -> np.ndarray:
        return np.array(self.spline.domain)


def grid_for(path: QuaternionSpline) -> np.ndarray:
    """The grid both solvers use: uniform in s, plus every knot."""
    s0, s1 = path.domain
    return np.union1d(np.linspace(s0, s1, GRID_POINTS), path.knots)


class Unrolled(toppra.interpolator.AbstractGeometricPath):  # type: ignore[misc]
    """``loops`` consecutive traversals of a closed spline (s wraps)."""

    def __init__(self, spline: QuaternionSpline, loops: int) -> None:
        self.inner = SplineAsToppraPath(spline)
        self.loops = loops
        self.spline = spline

    def __call__(self, path_positions: float | np.ndarray, order: int = 0) -> np.ndarray:
        return self.inner(path_positions, order)

    @property
    def dof(self) -> int:
        return 3

    @property
    def path_interval(self) -> np.ndarray:
        s0, _ = self.spline.domain
        return np.array([s0, s0 + self.loops * self.spline.period])


def toppra_solve(
    path: QuaternionSpline, grid: np.ndarray, sd_bound: float, loops: int = 0
) -> np.ndarray:
    """toppra's parameterization with ``sd = sd_bound`` at both ends (sdot per grid point).

    ``loops > 0`` solves over that many traversals of a closed path (``grid``
    must span them).
    """
    w = LIMITS.max_angular_velocity
    a = LIMITS.max_angular_acceleration
    vel = ta_con.JointVelocityConstraint(np.array([[-w, w]] * 3))
    acc = ta_con.JointAccelerationConstraint(np.array([[-a, a]] * 3))
    tpath = Unrolled(path, loops) if loops else SplineAsToppraPath(path)
    inst = ta_algo.TOPPRA([vel, acc], tpath, gridpoints=grid)
    _, sd, _ = inst.compute_parameterization(sd_bound, sd_bound)
    if sd is None:
        raise RuntimeError("toppra found no parameterization")
    return np.asarray(sd, dtype=float)


def toppra_boundary(path: QuaternionSpline, grid: np.ndarray, sd_seam: float) -> float:
    """Largest boundary speed <= our seam speed that toppra accepts (it is at the edge)."""
    for f in (1.0, 1 - 1e-9, 1 - 1e-6, 1 - 1e-4, 0.999, 0.99, 0.95, 0.9, 0.8, 0.5, 0.0):
        try:
            toppra_solve(path, grid, sd_seam * f)
        except RuntimeError:
            continue
        return sd_seam * f
    raise RuntimeError("toppra found no parameterization even from rest")


def const_accel_eval(
    grid: np.ndarray, sd: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """s, sdot, sddot at times t of the constant-sddot-per-interval profile through (grid, sd)."""
    ds = np.diff(grid)
    dt = 2.0 * ds / (sd[:-1] + sd[1:])
    tk = np.concatenate([[0.0], np.cumsum(dt)])
    u = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(dt) - 1)
    d = t - tk[i]
    return grid[i] + sd[i] * d + u[i] * d * d / 2, sd[i] + u[i] * d, u[i], float(tk[-1])


def toppra_ratios(
    path: QuaternionSpline, grid: np.ndarray, sd: np.ndarray, rate: float, t_range: tuple
) -> dict:
    t = t_range[0] + np.arange(int((t_range[1] - t_range[0]) * rate) + 1) / rate
    s, sdot, sddot, _ = const_accel_eval(grid, sd, t)
    if not path.closed:
        s = np.clip(s, *path.domain)
    q, g, gp = path.evaluate(s, 2)
    omega = g * sdot[:, None]
    alpha = gp * sdot[:, None] ** 2 + g * sddot[:, None]
    traj = Trajectory(t, q, omega, alpha, None, rate, False)
    return ratios(traj.verify(LIMITS, oversample=None))


def ratios(report: object) -> dict:
    out = {}
    for c in report.checks:  # type: ignore[attr-defined]
        out[(c.quantity, c.method)] = c.ratio
    return out


def median_time(fn: object, repeats: int) -> float:
    return median_times(fn, repeats)[0]


def median_times(fn: object, repeats: int) -> tuple[float, float]:
    """Median CPU time and median wall time (s)."""
    cpus, walls = [], []
    for _ in range(repeats):
        w0, t0 = time.perf_counter(), time.process_time()
        fn()  # type: ignore[operator]
        cpus.append(time.process_time() - t0)
        walls.append(time.perf_counter() - w0)
    return statistics.median(cpus), statistics.median(walls)


def paths(seed: int) -> list[tuple[str, QuaternionSpline]]:
    rng = np.random.default_rng(seed)
    keys = [Rotation.random(8, random_state=int(rng.integers(1 << 31))) for _ in range(3)]
    return [
        ("closed Catmull-Rom, 8 random keys", CatmullRom(keys[0], closed=True)),
        (
            "open Kochanek-Bartels (t=0.2, b=0.1), 8 random keys",
            KochanekBartels(keys[1], tension=0.2, bias=0.1),
        ),
        ("closed cumulative B-spline, 8 random controls", CumulativeBSpline(keys[2], closed=True)),
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 3])
    args = ap.parse_args(argv)
    toppra.setup_logging("WARNING")
    rows = []
    load0 = os.getloadavg()[0]
    for seed, name, path in ((sd, n, p) for sd in args.seeds for n, p in paths(sd)):
        grid = grid_for(path)
        ours0 = retime(path, LIMITS, grid=grid, margin=0.0)
        ours = retime(path, LIMITS, grid=grid, rate=500)  # what a 500 Hz user gets
        sd_seam = float(ours0.s_of_t(0.0)[1][0]) if path.closed else 0.0
        sd_b = toppra_boundary(path, grid, sd_seam)
        if path.closed:
            # like-for-like periodic duration: the middle loop of a 3-loop rest-to-rest solve
            per = path.period
            grid3 = np.concatenate([grid, grid[1:] + per, grid[1:] + 2 * per])
            sd3 = toppra_solve(path, grid3, 0.0, loops=3)
            tk = np.concatenate([[0.0], np.cumsum(2 * np.diff(grid3) / (sd3[:-1] + sd3[1:]))])
            n = len(grid) - 1
            t_mid = (float(tk[n]), float(tk[2 * n]))
            dur_t = t_mid[1] - t_mid[0]
            eval_grid, eval_sd = grid3, sd3
        else:
            sd_t = toppra_solve(path, grid, 0.0)
            _, _, _, dur_t = const_accel_eval(grid, sd_t, np.zeros(1))
            t_mid = (0.0, dur_t)
            eval_grid, eval_sd = grid, sd_t
        t_ours = median_time(lambda p=path, g=grid: retime(p, LIMITS, grid=g), args.repeats)
        t_ours_rate = median_times(
            lambda p=path, g=grid: retime(p, LIMITS, grid=g, rate=500), max(3, args.repeats // 3)
        )
        t_top = median_time(lambda p=path, g=grid, b=sd_b: toppra_solve(p, g, b), args.repeats)
        tr500 = ours.sample(500)
        rep500 = ratios(tr500.verify(LIMITS, oversample=10))
        rep5k = ratios(ours.sample(5000).verify(LIMITS, oversample=None))
        top500 = toppra_ratios(path, eval_grid, eval_sd, 500.0, t_mid)
        top5k = toppra_ratios(path, eval_grid, eval_sd, 5000.0, t_mid)
        rows.append(
            {
                "name": f"{name} (seed {seed})",
                "grid": len(grid),
                "boundary": sd_b / sd_seam if sd_seam > 0 else None,
                "dur_ours": ours.duration,
                "dur_ours0": ours0.duration,
                "dur_top": dur_t,
                "t_ours": t_ours,
                "t_ours_rate": t_ours_rate,
                "t_top": t_top,
                "ours500": rep500,
                "ours5k": rep5k,
                "top500": top500,
                "top5k": top5k,
            }
        )
    args.load = (load0, os.getloadavg()[0])
    text = render(rows, args)
    print(text)
    out = Path(__file__).with_name("results_retime.md")
    out.write_text(text + "\n")
    return 0


def peak(r: dict, quantity: str) -> float:
    return max(v for (q, _m), v in r.items() if q == quantity)


def render(rows: list[dict], args: argparse.Namespace) -> str:
    lines = [
        "# retime vs toppra 0.6",
        "",
        f"Limits: {LIMITS.describe('angular_velocity')}, "
        f"{LIMITS.describe('angular_acceleration')}; grid {GRID_POINTS} points incl. knots; "
        "compute time = CPU time (time.process_time; the machine is shared), "
        f"median of {args.repeats} runs (rate=500: CPU / wall, median of "
        f"{max(3, args.repeats // 3)}); load average {args.load[0]:.1f} at the start, "
        f"{args.load[1]:.1f} at the end, on {os.cpu_count()} CPUs; "
        f"python {sys.version.split()[0]}, numpy {np.__version__}, "
        f"toppra {importlib.metadata.version('toppra')}.",
        "",
        "Durations: *ours* uses the default margin (0.1%) at rate=500 (whole ticks, verified "
        "at 500 Hz: what a user gets); *ours m=0* solves with the exact limits "
        "(the like-for-like comparison with toppra, which has no margin). toppra has no "
        "periodic mode: for a closed path its duration (and peaks) are those of the middle "
        "loop of a 3-loop rest-to-rest solve; its compute time is one loop (1000 points) "
        "with our seam speed as sd_start = sd_end (scaled by the factor in the last column "
        "where toppra rejects the exact value).",
        "Peak ratios are max(analytic, finite differences) of |component| / limit; "
        "500 Hz is the controller rate, 5 kHz the resampling.",
        "",
        "| path | duration ours (s) | ours m=0 (s) | toppra (s) | ours vs toppra "
        "| m=0 vs toppra | "
        "time ours (ms) | ours rate=500 (ms CPU / wall) | toppra (ms) | ours/toppra | "
        "ours vel/acc @500 Hz | ours vel/acc @5 kHz | toppra vel/acc @500 Hz | "
        "toppra vel/acc @5 kHz | toppra boundary factor |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rel = (r["dur_ours0"] / r["dur_top"] - 1.0) * 100.0
        rel_ours = (r["dur_ours"] / r["dur_top"] - 1.0) * 100.0

        def va(d: dict) -> str:
            return f"{peak(d, 'angular_velocity'):.4f} / {peak(d, 'angular_acceleration'):.4f}"

        lines.append(
            f"| {r['name']} | {r['dur_ours']:.4f} | {r['dur_ours0']:.4f} | {r['dur_top']:.4f} | "
            f"{rel_ours:+.2f}% | {rel:+.2f}% | {r['t_ours'] * 1e3:.2f} | "
            f"{r['t_ours_rate'][0] * 1e3:.2f} / {r['t_ours_rate'][1] * 1e3:.1f} | "
            f"{r['t_top'] * 1e3:.2f} | {r['t_ours'] / r['t_top']:.2f}x | {va(r['ours500'])} | "
            f"{va(r['ours5k'])} | {va(r['top500'])} | {va(r['top5k'])} | "
            f"{'-' if r['boundary'] is None else format(r['boundary'], '.4g')} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
