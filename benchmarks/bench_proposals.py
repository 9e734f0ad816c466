"""Query design speed: ``propose_policies`` on yell-road, small and expanded pools.

    python benchmarks/bench_proposals.py           # 5 policies per pool
    python benchmarks/bench_proposals.py --full    # and the peer: one policy of the
                                                   # unprojected LP on the expanded pool

What the judge app's loop (``source=proposed``) pays per round of 5 walks. M is the
discounted feature sums of 20 random walks of 50 steps. The expanded pool is used
through its exact (S, S) Gram factor (1,350 columns), as ``dmirl reproduce active``
and the loop benchmark use it; there the occupancy LP matches the target along
``lp_directions`` (32) directions. The peer, measured in the same run with
``--full``, is the same call with ``lp_directions=None`` (all 1,350 coordinates),
for one policy: it takes minutes. Each pool also reports how far each policy moves
along its aimed direction, against the furthest any policy goes (an MDP solve).
The machine's load average is printed: the timings are only comparable at the same load.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from dmirl.experiments.protocols.active_selection import scaled_gram_factor
from dmirl.mdp import feature_expectations, solve
from dmirl.proposals import propose_policies
from dmirl.terrain import load
from dmirl.trajectories import discounted_visitation, rollout, visitation_feature_sums


def _reach(mdp, policies, dirs):
    """Per policy: its step along u from the random policy's mu, over the furthest step."""
    A = mdp.n_actions
    c = feature_expectations(mdp, np.full((mdp.n_states, A), 1.0 / A))
    out = []
    for pol, u in zip(policies, dirs):
        _, best = solve(mdp, mdp.features @ u)
        out.append(float((feature_expectations(mdp, pol) - c) @ u
                         / ((feature_expectations(mdp, best) - c) @ u)))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policies", type=int, default=5)
    ap.add_argument("--full", action="store_true",
                    help="also time one policy of the unprojected LP on the expanded pool")
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()}")
    t = load("yell-road", gamma=0.95)
    mdp = t.mdp
    Z = discounted_visitation(rollout(mdp, "random", 20, 50, rng=0), mdp.n_states, 0.95)
    feats = {"small": np.asarray(t.features("small"), float),
             "expanded": scaled_gram_factor(t.features("expanded"))}
    for name, F in feats.items():
        m = mdp.with_features(F)
        M = visitation_feature_sums(Z, F)
        t0 = time.perf_counter()
        pols, dirs = propose_policies(m, M, args.policies, rng=0)
        wall = time.perf_counter() - t0
        reach = _reach(m, pols, dirs)
        print(f"{name:9s} k = {F.shape[1]:5d}: {args.policies} policies in {wall:7.2f} s "
              f"({wall / args.policies:.2f} s each); step along u / furthest step: "
              + " ".join(f"{r:.2f}" for r in reach))
        if args.full and name == "expanded":
            t0 = time.perf_counter()
            propose_policies(m, M, 1, rng=0, lp_directions=None)
            peer = time.perf_counter() - t0
            print(f"{'':9s} peer, lp_directions=None: 1 policy in {peer:7.1f} s "
                  f"({peer / (wall / args.policies):.0f} x one projected policy)")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
