"""Calibration of Bayesian DM-IRL: do its intervals cover held-out trajectories' scores?

For every (feature pool, judge noise eta, truth) and many runs: score
``--train`` uniform-random trajectories with the judge of SPEC §2 (noise level
eta), fit :class:`dmirl.estimators.BayesianDMIRL` with the matching
multiplicative noise model -- its relative variance known (eta^2 / 12) or
found by evidence maximisation, the prior variance always by evidence -- and check on ``--test`` held-out random trajectories how often

* the central credible interval of the *true* score ``psi . w`` contains the
  true score (``predict(return_std=True)``), and
* the predictive interval of a *noisy* score contains the judge's noisy
  score of that trajectory (``include_noise=True``),

at nominal 50, 80, 90 and 95 %. Two truths: the terrain's cell reward (only
approximately linear in the features: model misfit adds to the noise) and
the best linear-in-features reward (the model's own assumption). A
homoscedastic model is run beside the multiplicative one for contrast.

    python examples/calibration.py --runs 50 --out docs/calibration_table.md

Prints a markdown table (and writes it with --out).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.stats import norm
from threadpoolctl import threadpool_limits

import dmirl
from dmirl._bayes import multiplicative_noise_var
from dmirl.estimators import BayesianDMIRL
from dmirl.evaluation import linear_ceiling_reward
from dmirl.experiments.protocols.active_selection import scaled_gram_factor
from dmirl.terrain import load

LEVELS = (0.0, 0.5, 2.0)
NOMINAL = (0.5, 0.8, 0.9, 0.95)


def coverage(model, Mt, v_true, v_noisy):
    """Observed coverage (credible of the true score, predictive of the noisy one)."""
    z = norm.ppf(0.5 + np.array(NOMINAL) / 2)
    m, sd = model.predict(Mt, return_std=True)
    _, sdp = model.predict(Mt, return_std=True, include_noise=True)
    cred = np.abs(v_true - m)[:, None] <= z[None, :] * sd[:, None]
    pred = np.abs(v_noisy - m)[:, None] <= z[None, :] * sdp[:, None]
    return cred.mean(0), pred.mean(0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--train", type=int, default=30)
    ap.add_argument("--test", type=int, default=200)
    ap.add_argument("--length", type=int, default=50)
    ap.add_argument("--pools", default="small,expanded")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    t = load("yell-road", gamma=0.95)
    mdp = t.mdp
    R = np.asarray(t.cell_reward, dtype=float)
    feats = {}
    for p in args.pools.split(","):
        feats[p] = np.asarray(t.features("small"), float) if p == "small" else \
            scaled_gram_factor(t.features("expanded"))
    lines = [f"Runs {args.runs} per row, {args.train} scored and {args.test} held-out "
             f"uniform-random trajectories of length {args.length} each (yell-road, gamma "
             "0.95); cells: observed coverage at nominal "
             + " / ".join(f"{q:.0%}" for q in NOMINAL) + ".", "",
             "| pool | truth | eta | model | credible (true score) | predictive (noisy score) |",
             "|---|---|---|---|---|---|"]
    with threadpool_limits(1):
        for p, F in feats.items():
            truths = {"cell reward": R, "linear in features": linear_ceiling_reward(R, F)}
            for tname, Rt in truths.items():
                for lv in LEVELS:
                    for noise, label, nv in (
                            ("multiplicative", "multiplicative, known sigma^2 = eta^2/12",
                             multiplicative_noise_var(lv)),
                            ("multiplicative", "multiplicative, evidence", "evidence"),
                            ("homoscedastic", "homoscedastic, evidence", "evidence")):
                        if nv == 0.0:
                            # "exact scores" is ill-posed when no linear reward fits them
                            continue
                        cred, pred = [], []
                        for run in range(args.runs):
                            ss = np.random.SeedSequence([args.seed, run, int(lv * 1000)])
                            r1, r2 = (np.random.default_rng(s) for s in ss.spawn(2))
                            traj = dmirl.rollout(mdp, "random", args.train + args.test,
                                                 args.length, rng=r1)
                            Z = dmirl.discounted_visitation(traj, mdp.n_states, 0.95)
                            M = np.asarray(Z @ F)
                            vt = np.asarray(Z @ Rt).ravel()
                            v = dmirl.multiplicative_noise(vt, lv, r2)
                            tr = slice(0, args.train)
                            te = slice(args.train, None)
                            model = BayesianDMIRL(noise=noise, noise_var=nv).fit(M[tr], v[tr])
                            c, q = coverage(model, M[te], vt[te], v[te])
                            cred.append(c)
                            pred.append(q)
                        c = np.mean(cred, 0)
                        q = np.mean(pred, 0)
                        lines.append(f"| {p} | {tname} | {lv:g} | {label} | "
                                     + " / ".join(f"{x:.2f}" for x in c) + " | "
                                     + " / ".join(f"{x:.2f}" for x in q) + " |")
                        print(lines[-1], flush=True)
    lines += ["", f"({time.perf_counter() - t0:.0f} s)"]
    text = "\n".join(lines) + "\n"
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text)
    print(text)


if __name__ == "__main__":
    main()
