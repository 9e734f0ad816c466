"""The judge app's refit at 1,000 scores of the expanded pool (target: <= 1 s).

The admin page's refit is :func:`dmirl.judge.live.refit_summary`: the fit, the policy
solve, f with its floor and roof, the bound report and the reward picture. This times
it on yell-road with the expanded feature pool and ``--scores`` synthetic scores (each
of ``--trajectories`` random walks scored about ``scores / trajectories`` times, by a
noisy judge), after one warm-up refit that fills the per-study caches (the image, f's
floor and roof), as the server's refit thread does. Prints the median wall time and
the median of every stage, and the ratio of the total to the plain ``DMIRL.fit`` on
the same inputs (the refit's own estimator, cloned: the peer measured in the same run).

    python benchmarks/bench_refit.py [--scores 1000] [--trajectories 200] [--repeats 5]
                                     [--method l2] [--features expanded]
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import time
import warnings

import numpy as np


class _Study:
    """A study as the app's: hashable and weak-referenceable, so the per-study caches hold
    (a ``SimpleNamespace`` is neither, and every refit rebuilt them)."""

    def __init__(self, **attrs):
        self.__dict__.update(attrs)


def _study(features: str, n_traj: int, length: int, seed: int):
    from dmirl import terrain as T
    from dmirl.judge.live import terrain_inputs
    from dmirl.trajectories import discounted_feature_sums, rollout

    ter = T.load("yell-road")
    inputs = terrain_inputs(ter, features=features)
    mdp = inputs["mdp"]
    rng = np.random.default_rng(seed)
    trajs = rollout(mdp, "random", n_traj, length, rng=rng)
    psi = discounted_feature_sums(trajs, mdp.features, mdp.gamma)
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(inputs["image"], dtype=np.uint8)).save(buf, format="PNG")
    study = _Study(mdp=mdp, psi=psi, height=ter.height, width=ter.width,
                   true_reward=inputs["true_reward"], image_png=buf.getvalue())
    true_v = discounted_feature_sums(trajs, np.asarray(inputs["true_reward"])[:, None],
                                     mdp.gamma)[:, 0]
    return study, true_v


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scores", type=int, default=1000)
    p.add_argument("--trajectories", type=int, default=200)
    p.add_argument("--length", type=int, default=30)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--method", default="auto", help="the refit's method (default: the "
                   "judge app's, 'auto': dmirl learn's defaults)")
    p.add_argument("--features", default="expanded")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    from sklearn.base import clone

    from dmirl.judge.live import refit_summary

    study, true_v = _study(args.features, args.trajectories, args.length, args.seed)
    rng = np.random.default_rng(args.seed + 1)
    ids = rng.integers(0, args.trajectories, size=args.scores)
    values = true_v[ids] * np.exp(rng.normal(0.0, 0.1, size=ids.size))
    refit_summary(study, ids, values, method=args.method, fit_number=0)  # warm-up: caches

    totals, stages, fits = [], {}, []
    for r in range(args.repeats):
        t0 = time.perf_counter()
        out = refit_summary(study, ids, values, method=args.method, fit_number=r + 1)
        totals.append(time.perf_counter() - t0)
        for k, v in out["summary"]["timings"].items():
            stages.setdefault(k, []).append(v)
        peer = clone(out["model"])  # the refit's own estimator, fitted alone
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # rank deficiency: the refit records it too
            peer.fit(study.psi[ids], values)
        fits.append(time.perf_counter() - t0)
    S, k = study.mdp.features.shape
    mt, mf = statistics.median(totals), statistics.median(fits)
    print(f"refit_summary: yell-road, {args.features} pool (S = {S}, k = {k}), "
          f"{args.scores} scores of {args.trajectories} trajectories, method {args.method}, "
          f"{args.repeats} repeats, load average {os.getloadavg()[0]:.1f}")
    print(f"  total   median {mt * 1e3:8.1f} ms  (target <= 1000 ms)")
    for k_, v in stages.items():
        if k_ != "total":
            print(f"  {k_:<7} median {statistics.median(v) * 1e3:8.1f} ms")
    print(f"  {type(out['model']).__name__}.fit alone, same inputs: median {mf * 1e3:.1f} ms "
          f"(refit / fit = {mt / mf:.1f}x)")


if __name__ == "__main__":
    main()
