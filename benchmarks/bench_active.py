"""Active selection speed: one selection step over 1,000 candidates, and `reproduce active`.

    python benchmarks/bench_active.py            # selection steps + the full protocol
    python benchmarks/bench_active.py --no-full  # selection steps only

Targets: one step < 50 ms with the small pool (k = 5), < 500 ms with
the expanded pool (k ~ 63,000, used through its exact (S, S) Gram factor, see
dmirl.active.gram_features); ``dmirl reproduce active`` < 60 s on 2 cores.
Each rule is timed as the median of repeated single picks (b = 1) from a pool of
1,000 candidates with 15 scored (wall clock, and the process's CPU time,
which a loaded machine inflates less); the peer timed in the same run is the same
max-variance pick computed densely in the primal (a (k, k) posterior
covariance; only for the small pool). The machine's load average is printed:
the timings are only comparable at the same load.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from dmirl.active import CandidatePool, make_strategy
from dmirl.estimators import BayesianDMIRL
from dmirl.experiments.protocols.active_selection import scaled_gram_factor
from dmirl.terrain import load
from dmirl.trajectories import discounted_visitation, rollout, visitation_feature_sums


def _median_time(fn, repeat, clock=time.perf_counter):
    times = []
    for _ in range(repeat):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return float(np.median(times))


def _dense_max_variance(X, scored, model):
    M = X[scored]
    k = X.shape[1]
    S = np.linalg.inv(M.T @ np.diag(1 / model.noise_diag_) @ M + np.eye(k) / model.prior_var_)
    var = np.einsum("ij,jk,ik->i", X, S, X)
    var[scored] = -np.inf
    return int(np.argmax(var))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--candidates", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--no-full", action="store_true")
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()}")
    t = load("yell-road", gamma=0.95)
    mdp = t.mdp
    Z = discounted_visitation(rollout(mdp, "random", args.candidates, 50, rng=0),
                              mdp.n_states, 0.95)
    v = np.asarray(Z @ t.cell_reward).ravel()
    scored = np.arange(15)
    feats = {"small": np.asarray(t.features("small"), float),
             "expanded": scaled_gram_factor(t.features("expanded"))}
    limits = {"small": 0.050, "expanded": 0.500}
    with threadpool_limits(1):
        for pool_name, F in feats.items():
            pool = CandidatePool(visitation_feature_sums(Z, F), mdp.with_features(F), Z)
            model = BayesianDMIRL(noise="multiplicative").fit(pool.psi[scored], v[scored])
            print(f"\n{pool_name} pool: {args.candidates} candidates, d = {F.shape[1]}, "
                  f"15 scored; target < {limits[pool_name] * 1e3:.0f} ms per step")
            peer = None
            if pool_name == "small":
                peer = _median_time(lambda: _dense_max_variance(pool.psi, scored, model),
                                    args.repeat)
                print(f"  {'peer: dense primal max-variance':34s} {peer * 1e3:8.2f} ms")
            for name in ("random", "d-optimal", "max-variance", "epd", "idrl"):
                strat = make_strategy(name)
                rng = np.random.default_rng(0)
                strat.select(pool, scored, model, 1, rng)  # warm-up (numba, caches)
                med = _median_time(lambda: strat.select(pool, scored, model, 1, rng),
                                   args.repeat)
                cpu = _median_time(lambda: strat.select(pool, scored, model, 1, rng),
                                   args.repeat, time.process_time)
                ratio = f"  ({med / peer:6.2f} x peer)" if peer else ""
                verdict = "ok" if med < limits[pool_name] else "OVER"
                print(f"  {name:34s} {med * 1e3:8.2f} ms wall {cpu * 1e3:8.2f} ms cpu  "
                      f"{verdict}{ratio}")
    if not args.no_full:
        print(f"\nload average before the full run: {os.getloadavg()}")
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "dmirl", "reproduce", "active", "--jobs",
                              "2", "--out", os.path.join("results", "bench_active")],
                             capture_output=True, text=True)
        wall = time.perf_counter() - t0
        print(out.stdout[-2000:], out.stderr[-2000:])
        print(f"dmirl reproduce active --jobs 2: {wall:.1f} s wall (target < 60 s); "
              f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
