"""Time to target mu = 0 on the 3-SAT reduction: exact deterministic search vs the LP.

For random 3-SAT formulas at the satisfiability threshold (clauses / variables
= 4.26, where random instances are hardest) and a growing number of
variables, time

* the exact search for a *deterministic* policy with mu = 0
  (``target_policy(..., deterministic=True)``: HiGHS MILP, NP-hard), and
* the occupancy LP for a *randomised* policy with mu = 0 (polynomial),

on the same MDPs in the same run, and print medians and their ratio; the
time of an independent SAT solver (pycosat) on the same formulas is printed
for reference. Writes ``docs/img/theory-hardness-time.png``.

Run::

    PYTHONPATH=src python benchmarks/bench_hardness.py            # full (minutes)
    PYTHONPATH=src python benchmarks/bench_hardness.py --quick    # seconds
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from dmirl.hardness import cnf_to_mdp, random_3sat, solve_sat, target_policy


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-vars", type=int, nargs="+",
                    default=[10, 20, 30, 40, 50, 60, 70, 80])
    ap.add_argument("--count", type=int, default=7, help="formulas per size")
    ap.add_argument("--ratio", type=float, default=4.26)
    ap.add_argument("--gamma", type=float, default=0.9)
    ap.add_argument("--time-limit", type=float, default=300.0,
                    help="seconds per exact search (timeouts are counted at the limit)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="n = 5, 10, 15 with 3 formulas")
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).resolve().parents[1] / "docs" / "img"
                    / "theory-hardness-time.png")
    args = ap.parse_args(argv)
    if args.quick:
        args.n_vars, args.count = [5, 10, 15], 3
    rng = np.random.default_rng(args.seed)
    rows = []
    print(f"{'n':>4} {'m':>5} {'S':>6} {'sat':>5} {'exact det [s]':>14} "
          f"{'LP [s]':>9} {'ratio':>8} {'pycosat [s]':>12} {'timeouts':>8}")
    for n in args.n_vars:
        m = int(round(args.ratio * n))
        t_det, t_lp, t_sat, n_sat, n_to = [], [], [], 0, 0
        for _ in range(args.count):
            clauses = random_3sat(n, m, rng)
            mdp, target = cnf_to_mdp(clauses, args.gamma)
            t0 = time.perf_counter()
            try:
                target_policy(mdp, target, deterministic=True,
                              time_limit=args.time_limit)
            except TimeoutError:
                n_to += 1
            t1 = time.perf_counter()
            rnd = target_policy(mdp, target)
            t2 = time.perf_counter()
            sat = solve_sat(clauses, n) is not None
            t3 = time.perf_counter()
            assert rnd is not None
            n_sat += sat
            t_det.append(t1 - t0)
            t_lp.append(t2 - t1)
            t_sat.append(t3 - t2)
        md, ml, ms = (float(np.median(x)) for x in (t_det, t_lp, t_sat))
        rows.append((n, m, mdp.n_states, n_sat, md, ml, ms, n_to, t_det, t_lp))
        print(f"{n:>4} {m:>5} {mdp.n_states:>6} {n_sat:>2}/{args.count:<2} {md:>14.4f} "
              f"{ml:>9.4f} {md / ml:>8.1f} {ms:>12.5f} {n_to:>8}", flush=True)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = np.array([r[0] for r in rows])
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, color, col in ([("exact deterministic search (MILP)",
                                             "tab:red", 8),
                                            ("randomised policy (occupancy LP)",
                                             "tab:blue", 9)]):
        med = np.array([np.median(r[col]) for r in rows])
        lo = np.array([np.percentile(r[col], 25) for r in rows])
        hi = np.array([np.percentile(r[col], 75) for r in rows])
        ax.plot(ns, med, "o-", color=color, label=label)
        ax.fill_between(ns, lo, hi, color=color, alpha=0.2)
        for r in rows:
            ax.scatter(np.full(len(r[col]), r[0]), r[col], s=6, color=color, alpha=0.4)
    ax.set_yscale("log")
    ax.set_xlabel(f"number of variables n (3-SAT, m = {args.ratio:.2f} n clauses)")
    ax.set_ylabel("time to target mu = 0 [s]")
    ax.set_title("Targeting a feature expectation: deterministic vs randomised")
    ax.legend(loc="upper left")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
