"""Wall time of ``dmirl reproduce all`` (target: <= 20 s warm, <= 40 s cold on 2 cores).

Runs the command in fresh subprocesses: first with an empty feature cache
(``DMIRL_CACHE_DIR`` pointing to a new directory: "cold", the expanded pools are
computed), then again with that cache filled ("warm"). Prints the wall time of
each run, the per-figure times the command reports, and the ratio cold / warm.

    python benchmarks/bench_reproduce.py [--jobs 2] [--trials N] [--quick] [--repeat 1]

Each configuration is timed ``--repeat`` times and the median is printed.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time


def _run(args, cache, out):
    cmd = [sys.executable, "-m", "dmirl", "reproduce", "all", "--jobs", str(args.jobs),
           "--out", out, "--no-progress"]
    if args.trials:
        cmd += ["--trials", str(args.trials)]
    if args.quick:
        cmd.append("--quick")
    env = dict(os.environ, DMIRL_CACHE_DIR=cache)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    figs = dict(re.findall(r"^(fig\w+): \d+ runs in ([\d.]+) s", proc.stdout, re.M))
    return wall, {k: float(v) for k, v in figs.items()}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--trials", type=int, default=None)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--repeat", type=int, default=1)
    args = p.parse_args(argv)
    cold, warm, per_fig = [], [], []
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
            c, _ = _run(args, cache, out)
            w, figs = _run(args, cache, out)
            cold.append(c)
            warm.append(w)
            per_fig.append(figs)
    mc, mw = statistics.median(cold), statistics.median(warm)
    print(f"reproduce all, jobs={args.jobs}, trials={args.trials or 'paper'}"
          f"{', quick' if args.quick else ''}, {os.cpu_count()} cores")
    print(f"  cold cache: median {mc:7.1f} s  (target <= 40 s)")
    print(f"  warm cache: median {mw:7.1f} s  (target <= 20 s)")
    print(f"  cold / warm: {mc / mw:.2f}")
    for fig in sorted(per_fig[0]):
        print(f"  {fig}: median {statistics.median(f[fig] for f in per_fig):6.1f} s (warm, "
              "as reported by the command)")


if __name__ == "__main__":
    main()
