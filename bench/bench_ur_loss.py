"""How often a UR controller killed mid-stream crashes the client process (ur_rtde 1.6.5).

Run from the repository root::

    PYTHONPATH=. python bench/bench_ur_loss.py [--runs 60] [--phase loop] [--net 15]
        [--label "after"]

Each run is ``python tests/helpers/ur_loss_scenario.py PHASE kill HOST`` in a process of its
own (a fresh loopback address each): the real ``ur_rtde`` client streams to the simulated
controller, whose process is then killed. Counted: runs that ended with ``ConnectionLost`` (as
they should), runs the client library crashed (exit by SIGSEGV), and among the clean ends how
many had servoL sent into the dead link ("servoL failed" / "did not return") or stopped before
it ("not sent"). The children's CPU time (``RUSAGE_CHILDREN``), the wall time and the load
average are given, as the machine is shared. One row is appended to
``bench/results_ur_loss.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIO = REPO / "tests" / "helpers" / "ur_loss_scenario.py"
RESULTS = REPO / "bench" / "results_ur_loss.md"
HEADER = """# A UR controller killed mid-stream: client crashes

`PYTHONPATH=. python bench/bench_ur_loss.py --runs N --phase PHASE`: N runs of
`python tests/helpers/ur_loss_scenario.py PHASE kill HOST`, each in its own process (real
ur_rtde 1.6.5 client, simulated controller process killed mid-stream). "crashed": the process
died by SIGSEGV inside ur_rtde; "servoL into the dead link": clean ends whose error shows that
servoL was still sent after the controller was gone ("servoL failed", "did not return");
"not sent": the driver found the loss first and sent nothing more. CPU: the scenario processes'
user + system time (they share 2 cores with other work, hence the wall time and load).

"""
COLUMNS = ("label", "commit", "phase", "runs", "crashed (SIGSEGV)", "ConnectionLost",
           "servoL into the dead link", "not sent", "other", "wall (s)", "CPU (s)",
           "load at start / end")


def classify(code: int, stdout: str) -> str:
    if code == -signal.SIGSEGV:
        return "crashed"
    lines = stdout.strip().splitlines()
    try:
        result = json.loads(lines[-1]) if lines else {}
    except json.JSONDecodeError:
        return "other"
    if result.get("error") != "ConnectionLost":
        return "other"
    message = str(result.get("message", ""))
    if "servoL failed" in message or "servoL did not return" in message:
        return "dead-link"
    if "not sent" in message:
        return "not-sent"
    return "lost"  # found by the poll before the send (the interfaces or the data stream)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=60)
    parser.add_argument("--phase", default="loop")
    parser.add_argument("--net", type=int, default=int(os.environ.get("TRAJGEN_TEST_NET", "0")))
    parser.add_argument("--label", default="")
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO,
                            capture_output=True, text=True).stdout.strip() or "?"
    load0 = os.getloadavg()[0]
    wall0 = time.perf_counter()
    counts: Counter[str] = Counter()
    env = dict(os.environ, PYTHONFAULTHANDLER="1")
    for k in range(args.runs):
        host = f"127.{args.net}.0.{150 + k % 100}"
        proc = subprocess.run([sys.executable, str(SCENARIO), args.phase, "kill", host],
                              capture_output=True, text=True, timeout=120, env=env)
        outcome = classify(proc.returncode, proc.stdout)
        counts[outcome] += 1
        print(f"{k + 1:3d} {outcome}", flush=True)
    wall = time.perf_counter() - wall0
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = usage.ru_utime + usage.ru_stime
    lost = counts["lost"] + counts["dead-link"] + counts["not-sent"]
    row = (f"| {args.label} | {commit} | {args.phase} | {args.runs} | {counts['crashed']} | "
           f"{lost} | {counts['dead-link']} | {counts['not-sent']} | {counts['other']} | "
           f"{wall:.0f} | {cpu:.0f} | {load0:.1f} / {os.getloadavg()[0]:.1f} |")
    print(row)
    if not RESULTS.exists():
        RESULTS.write_text(HEADER + "| " + " | ".join(COLUMNS) + " |\n"
                           + "|---" * len(COLUMNS) + "|\n")
    with RESULTS.open("a") as f:
        f.write(row + "\n")


if __name__ == "__main__":
    main()
