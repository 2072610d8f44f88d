"""C2 interpolation through keys: trajgen's CumulativeBSpline.interpolate against scipy.

Run from the repository root::

    PYTHONPATH=. python bench/bench_c2.py [--quick]

Peer, in the same process on the same keys: ``scipy.spatial.transform.RotationSpline``
(a C2 cubic in rotation vectors through the keys; open curves only, it has no
closed mode). Measured:

(a) success over many ``Rotation.random(N)`` key sets, open and closed (every
    pair of neighbours is then less than 180 degrees apart, almost surely);
(b) build time and peak memory (``tracemalloc``) for N keys, from 8 to 10,000, on
    random keys and on a smooth chain (steps of 0.3 rad about random axes).

Times are CPU time (``time.process_time``; the machine is shared, so wall time, also
given for (b), is noisy) with the load average at the start of the run. Each curve
is checked to pass through its keys (largest angle, rad) and to be C2 at its knots.
The markdown is printed and written to ``bench/results_c2.md`` (``--sets`` sets how
many key sets table (a) tries per row, 1000 by default).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
import tracemalloc
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import scipy
from scipy.spatial.transform import Rotation, RotationSpline

from trajgen.splines import CumulativeBSpline


def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, float, Any]:
    """Median CPU time and median wall time (s) of ``repeats`` calls after a warm-up."""
    out = fn()
    times, walls = [], []
    for _ in range(repeats):
        t0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        times.append(time.process_time() - t0)
        walls.append(time.perf_counter() - w0)
    return statistics.median(times), statistics.median(walls), out


def peak_memory(fn: Callable[[], Any]) -> float:
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def smooth_chain(n: int, step: float, seed: int) -> Rotation:
    rng = np.random.default_rng(seed)
    inc = rng.normal(size=(n, 3))
    inc *= step / np.linalg.norm(inc, axis=1, keepdims=True)
    rots = [Rotation.identity()]
    for k in range(n - 1):
        rots.append(rots[-1] * Rotation.from_rotvec(inc[k]))
    return Rotation.concatenate(rots)


def through(spline: CumulativeBSpline, keys: Rotation) -> float:
    s = spline.knots[:-1] if spline.closed else spline.knots
    return float(np.max((spline(s) * keys.inv()).magnitude()))


def c2_jump(spline: CumulativeBSpline) -> float:
    k = spline.knots[:-1] if spline.closed else spline.knots[1:-1]
    if len(k) == 0:
        return 0.0
    worst = 0.0
    for order in (1, 2):
        left, right = spline(k, order, side="left"), spline(k, order, side="right")
        scale = max(1e-300, float(np.max(np.linalg.norm(right, axis=1))))
        worst = max(worst, float(np.max(np.linalg.norm(left - right, axis=1))) / scale)
    return worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sets", type=int, default=None, help="key sets per row of table (a)")
    args = ap.parse_args(argv)
    n_sets = args.sets or (100 if args.quick else 1000)
    load = os.getloadavg()
    sizes = [8, 100, 1000] if args.quick else [8, 100, 1500, 3000, 10000]
    lines = [
        "# C2 interpolation through keys: CumulativeBSpline.interpolate vs scipy RotationSpline",
        "",
        f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}; "
        "times are CPU time (time.process_time: the machine is shared by other agents, so wall "
        f"time is noisy). Load average at the start: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} "
        "(2 cores).",
        "",
        f"## (a) Success on Rotation.random(N) keys ({n_sets} key sets each)",
        "",
        "| N | closed | passed | largest residual (rad) | largest C2 jump (rel.) "
        "| median build (ms) | slowest (ms) |",
        "|---|---|---|---|---|---|---|",
    ]
    for n in (4, 8, 12):
        for closed in (False, True):
            ok, res, jump, times = 0, 0.0, 0.0, []
            for seed in range(n_sets):
                keys = Rotation.random(n, random_state=seed)
                t0 = time.process_time()
                try:
                    spline = CumulativeBSpline.interpolate(keys, closed=closed)
                except ValueError:
                    continue
                times.append(time.process_time() - t0)
                ok += 1
                res = max(res, through(spline, keys))
                jump = max(jump, c2_jump(spline))
            lines.append(
                f"| {n} | {closed} | {ok}/{n_sets} | {res:.1e} | {jump:.1e} "
                f"| {1e3 * statistics.median(times):.1f} | {1e3 * max(times):.0f} |"
            )
            print(lines[-1])
    lines += [
        "",
        "## (b) Build time and peak memory for N keys",
        "",
        "| keys | N | closed | interpolate, CPU (ms) | wall (ms) | peak memory (MiB) "
        "| residual (rad) | largest C2 jump (rel.) | scipy RotationSpline, CPU (ms) "
        "| ratio (ours / scipy) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for kind in ("smooth chain (0.3 rad steps)", "Rotation.random"):
        for n in sizes:
            keys = smooth_chain(n, 0.3, 1) if kind.startswith("smooth") else Rotation.random(
                n, random_state=1
            )
            for closed in (False, True):
                reps = 3
                try:
                    build = partial(CumulativeBSpline.interpolate, keys, closed=closed)
                    t_ours, w_ours, spline = timed(build, reps)
                except ValueError as exc:
                    lines.append(f"| {kind} | {n} | {closed} | failed: {exc} | | | | | | |")
                    continue
                mem = peak_memory(build)
                if closed:
                    sc, ratio = "no closed mode", "-"
                else:
                    peer = partial(RotationSpline, np.arange(float(len(keys))), keys)
                    t_sc, _w, _ = timed(peer, reps)
                    sc, ratio = f"{1e3 * t_sc:.1f}", f"{t_ours / t_sc:.1f}"
                lines.append(
                    f"| {kind} | {n} | {closed} | {1e3 * t_ours:.1f} | {1e3 * w_ours:.1f} "
                    f"| {mem:.1f} | {through(spline, keys):.1e} | {c2_jump(spline):.1e} "
                    f"| {sc} | {ratio} |"
                )
                print(lines[-1])
    text = "\n".join(lines)
    print(text)
    if not args.quick:
        Path(__file__).with_name("results_c2.md").write_text(text + "\n")
    print(f"load average at the end: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
