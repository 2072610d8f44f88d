"""Planning compute of one 8-key loop at 500 Hz through the CLI's entry point.

Run from the repository root::

    PYTHONPATH=. .venv/bin/python bench/bench_plan.py [--repeats 21]

:func:`trajgen.pipeline.plan` on a keyframe file parsed once (spline + timing at the rate +
samples + their verification: what ``trajgen plan`` and every live edit run), for 8-key
closed loops: Catmull-Rom (no jerk limit) and the C2 B-spline through the keys with a jerk
limit. The keys are those of ``bench/bench_live.py`` (8 rotations about 0.25 rad from a
base, seed 1) and 8 random rotations (``Rotation.random(8, random_state=1)``, longer loops).
Reported: CPU time (``time.process_time``) and wall time, medians, and the split of the CPU
time (retime without the rate; sampling at 500 Hz; the samples' verification with the 10x
resampling) measured the same way, with the load average at the start and end (the machine
is shared). The markdown is printed and written to ``bench/results_plan.md``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from trajgen.keyfile import parse_keyframes
from trajgen.pipeline import build_spline, limits_of, plan
from trajgen.timing import retime

RATE = 500.0
OUT = Path(__file__).with_name("results_plan.md")


def keyfile(keys: Rotation, spline: str, jerk: float | None) -> str:
    rows = "\n".join(f"  - [{', '.join(f'{x:.17g}' for x in q)}]" for q in keys.as_quat())
    lim = "angular_velocity: 1.0, angular_acceleration: 2.0"
    if jerk is not None:
        lim += f", angular_jerk: {jerk}"
    return (f"spline: {spline}\nclosed: true\norientation: quat_xyzw\nrate: {RATE:g}\n"
            f"limits: {{{lim}}}\nkeys:\n{rows}\n")


def median(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median (CPU ms, wall ms) of ``repeats`` calls (after one warm-up call)."""
    fn()
    cpus, walls = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        cpus.append(time.process_time() - c0)
        walls.append(time.perf_counter() - w0)
    return 1e3 * statistics.median(cpus), 1e3 * statistics.median(walls)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=21)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(1)
    small = Rotation.from_rotvec(rng.normal(size=(8, 3)) * 0.25)
    big = Rotation.random(8, random_state=1)
    load0 = os.getloadavg()
    rows = []
    for keys_name, keys in (("bench_live keys (0.25 rad)", small),
                            ("Rotation.random(8, random_state=1)", big)):
        for spline, jerk in (("catmull-rom", None), ("b-spline", 10.0)):
            kf = parse_keyframes(keyfile(keys, spline, jerk), source="bench.yaml")
            p = plan(kf)
            assert p.report.ok
            cpu, wall = median(lambda kf=kf: plan(kf), args.repeats)
            path = build_spline(kf)
            lim = limits_of(kf)
            t_ret, _ = median(lambda p=path, li=lim: retime(p, li), args.repeats)
            timing = retime(path, lim, rate=RATE)

            def sample(timing=timing):  # type: ignore[no-untyped-def]
                timing._sampled.clear()  # the sampling retime shares, dropped to time it
                return timing.sample(RATE)

            t_s, _ = median(sample, args.repeats)
            traj = sample()

            def verify(traj=traj, lim=lim):  # type: ignore[no-untyped-def]
                traj._reports.clear()  # the cached report and finite differences
                traj._fd.clear()
                return traj.verify(lim)

            t_v, _ = median(verify, args.repeats)
            kind = spline + (", jerk 10" if jerk else "")
            rows.append(f"| {keys_name} | {kind} | {len(p.trajectory)} | {cpu:.1f} | {wall:.1f} "
                        f"| {t_ret:.1f} | {t_s:.1f} | {t_v:.1f} |")
            print(rows[-1], flush=True)
    load1 = os.getloadavg()
    text = "\n".join([
        "# Planning compute: trajgen.pipeline.plan, 8 keys, closed, 500 Hz",
        "",
        f"python {platform.python_version()}, numpy {np.__version__}; limits (1 rad/s, "
        f"2 rad/s^2[, 10 rad/s^3]); medians of {args.repeats} runs; load average "
        f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end, on {os.cpu_count()} CPUs "
        "(shared). The split is CPU time of each step alone (retime without the rate, the "
        "500 Hz sampling, the verification with the 10x resampling); the plan also rounds to "
        "whole ticks and checks its input.",
        "",
        "| keys | spline | samples | plan CPU (ms) | plan wall (ms) | retime (ms) "
        "| sample (ms) | verify (ms) |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
    ])
    print(text)
    OUT.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
