"""Regret of the reward learned from biased raters: RaterDMIRL against its peers.

A small, seeded study (not the full benchmark): a random 10 x 10 grid task with
5 features, ``--budget`` random walks each scored by ``--k`` raters drawn from a
panel of 5 with affine biases (offset ~ N(0, 1) in units of the true scores'
standard deviation, scale log-uniform on [0.5, 2]: :func:`dmirl.ratings.affine_panel`)
plus Gaussian noise. Methods, all fitted on the same scores:

* ``bayes``: :class:`dmirl.BayesianDMIRL` on the pooled scores (one row per score);
* ``bayes+zscore``: the same after per-judge z-scoring (:func:`dmirl.ratings.calibrate_scores`);
* ``raters``: :class:`dmirl.RaterDMIRL` with the judges;
* ``bayes-oracle``: BayesianDMIRL on unbiased scores (the same noise), a floor.

Prints, per method, the median regret ``1 - f`` (docs/design.md, "The learning
score") over ``--seeds`` seeds with a bootstrap 95% interval, and the median
paired ratio against ``bayes`` with its interval, and the load average.

    python benchmarks/bench_raters.py [--seeds 20] [--budget 30] [--k 1] [--noise 0.1]
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

import dmirl
from dmirl.ratings import affine_panel, calibrate_scores, rate_panel

METHODS = ("bayes", "bayes+zscore", "raters", "bayes-oracle")


def _trial(seed, budget, k, noise):
    rng = np.random.default_rng(seed)
    Phi = rng.random((100, 5))
    w_true = rng.normal(size=5)
    gamma = 0.9
    mdp = dmirl.grid_mdp(10, 10, Phi, gamma)
    R = Phi @ w_true
    traj = dmirl.rollout(mdp, "random", budget, 20, rng=rng)
    M = dmirl.discounted_feature_sums(traj, Phi, gamma)
    sd = float(np.std(dmirl.true_scores(traj, R, gamma)))
    panel = affine_panel(R, gamma, 5, offset_sd=sd, rng=rng, noise_sd=noise * sd)
    items, judges, v = rate_panel(traj, panel, k=k, rng=rng)
    X = M[items]
    unbiased = dmirl.true_scores(traj, R, gamma)[items] + rng.normal(0, noise * sd, v.size)
    z, _ = calibrate_scores(judges, v, "zscore")
    fits = {
        "bayes": dmirl.BayesianDMIRL().fit(X, v),
        "bayes+zscore": dmirl.BayesianDMIRL().fit(X, z),
        "raters": dmirl.RaterDMIRL().fit(X, v, judges=judges),
        "bayes-oracle": dmirl.BayesianDMIRL().fit(X, unbiased),
    }
    R_hat = np.column_stack([fits[m].reward(Phi) for m in METHODS])
    return 1.0 - np.atleast_1d(dmirl.learning_score(mdp, R, R_hat))


def _boot(x, rng, stat=np.median, n=2000):
    idx = rng.integers(0, len(x), size=(n, len(x)))
    s = stat(x[idx], axis=1)
    return np.quantile(s, [0.025, 0.975])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--budget", type=int, default=30)
    ap.add_argument("--k", type=int, default=1)
    ap.add_argument("--noise", type=float, default=0.1)
    args = ap.parse_args(argv)
    load = os.getloadavg()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        regret = np.array([_trial(s, args.budget, args.k, args.noise)
                           for s in range(args.seeds)])
    wall = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    print(f"budget {args.budget} walks, {args.k} rater(s) per walk, noise {args.noise} sd, "
          f"{args.seeds} seeds; {wall:.1f} s; load {load[0]:.1f} -> {os.getloadavg()[0]:.1f}")
    print(f"{'method':14s} {'median regret':>14s} {'95% CI':>18s} {'ratio vs bayes':>15s} "
          f"{'95% CI':>16s}")
    base = np.maximum(regret[:, 0], 1e-12)
    for j, m in enumerate(METHODS):
        lo, hi = _boot(regret[:, j], rng)
        ratio = regret[:, j] / base
        rlo, rhi = _boot(ratio, rng)
        print(f"{m:14s} {np.median(regret[:, j]):14.3f} [{lo:7.3f}, {hi:7.3f}] "
              f"{np.median(ratio):15.2f} [{rlo:6.2f}, {rhi:6.2f}]")


if __name__ == "__main__":
    main()
