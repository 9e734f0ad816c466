"""Wall time of ``dmirl compare`` (target: under 60 s on 2 cores) and per-method cost.

Runs the command in a fresh subprocess (``--jobs 2`` by default) and prints its
wall time, the machine's load average before and after (the machine may be
shared: quote the load with the time), and from ``compare.json`` the fits,
fitting wall time and CPU time of every method, so the methods can be compared
with each other in the same run. ``--repeat`` runs it several times and prints
the median wall time.

    python benchmarks/bench_compare.py [--jobs 2] [--quick] [--repeat 1] [--trials N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time


def _run(args, out):
    cmd = [sys.executable, "-m", "dmirl", "compare", "--jobs", str(args.jobs), "--out", out]
    if args.quick:
        cmd.append("--quick")
    if args.trials:
        cmd += ["--trials", str(args.trials)]
    load = os.getloadavg()
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    meta = json.loads(open(os.path.join(out, "compare.json"), encoding="utf-8").read())
    return wall, load, os.getloadavg(), meta


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--trials", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    walls = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            wall, before, after, meta = _run(args, os.path.join(tmp, f"run{i}"))
            walls.append(wall)
            print(f"run {i}: dmirl compare --jobs {args.jobs}"
                  f"{' --quick' if args.quick else ''}: {wall:.1f} s wall "
                  f"(inside: {meta['wall_time_s']:.1f} s; load average before "
                  f"{before[0]:.1f}, after {after[0]:.1f}, on {os.cpu_count()} cores)")
            cpu = meta["info"].get("method_cpu_seconds", {})
            print(f"  {'method':<18} {'fits':>5} {'wall s':>8} {'CPU s':>8} {'CPU ms/fit':>11}")
            for name, sec in meta["method_seconds"].items():
                nf = meta["method_fits"][name]
                c = cpu.get(name, float("nan"))
                per = 1000 * c / nf if nf else float("nan")
                print(f"  {name:<18} {nf:>5} {sec:>8.2f} {c:>8.2f} {per:>11.1f}")
            print(f"  scoring (learning_score): {meta['info']['evaluation_seconds']:.2f} s; "
                  f"setup (terrain, contexts): {meta['info']['setup_seconds']:.2f} s")
    if args.repeat > 1:
        print(f"median wall time over {args.repeat} runs: {statistics.median(walls):.1f} s")
    target = 60.0
    verdict = "under" if statistics.median(walls) < target else "OVER"
    print(f"target: {target:.0f} s on 2 cores -> {verdict} (median {statistics.median(walls):.1f} s)")


if __name__ == "__main__":
    main()
