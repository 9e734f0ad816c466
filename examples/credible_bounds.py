"""Credible bounds beside Theorems 1 and 2: coverage and tightness on the figures' protocols.

For every run, the learned policy is the one of the figure's estimator (least
squares DM-IRL, ``DMIRL("l2")``) and two sets of bounds are computed on the
same fit: Theorems 1 and 2 (:class:`dmirl.bounds.BoundReport`, with the true
delta) and the credible bounds of :meth:`BoundReport.credible` from a
``BayesianDMIRL`` posterior fitted on the same scores (homoscedastic noise,
evidence-maximised variances: the model of ``dmirl reproduce active``;
``--noise multiplicative`` for the judge's own noise form).
The true quantities are computed from the true reward:

* evaluation error ``|V_true(pi_hat) - w_hat . mu_hat|`` (Theorem 1's at mu_hat);
* suboptimality ``V_true(pi*) - V_true(pi_hat)`` (Theorem 2's);
* the learned policy's value ``V_true(pi_hat)`` (credible lower bound only);

values from the start distribution (uniform), discounted.

Protocols:

* ``linear``: the Figure 1c-like world of ``examples/bounds_report.py`` (20 x 20
  grid, 5 Dirichlet class-probability features, a truth *linear* in them, gamma
  0.9, random walks of 30 states): Theorems 1 and 2 hold here;
* ``fig1c``: the Figure 1(c) protocol on the shipped terrain (yell-road, small
  pool k = 5, gamma 0.95, uniform-random trajectories of 50 states, the paper's
  multiplicative judge): the truth is the hand-labelled cell reward, *not*
  linear in the features, so neither the theorems nor the posterior are
  guaranteed; coverage is what it is.

Run (docs/theory.md, "Credible bounds")::

    PYTHONPATH=src python examples/credible_bounds.py --trials 5
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dmirl import DMIRL, SyntheticJudge, discounted_feature_sums, grid_mdp, rollout, solve
from dmirl.bounds import BoundReport
from dmirl.estimators import BayesianDMIRL
from dmirl.mdp import policy_values

PROTOCOLS = {
    # name: (etas, trajectory counts)
    "linear": ((0.5, 2.0), (5, 15, 30)),
    "fig1c": ((0.0, 0.5, 2.0), (5, 9, 15, 30)),
}


def linear_world(seed=0):
    """The world of ``examples/bounds_report.py``: MDP, true cell reward, length."""
    rng = np.random.default_rng(seed)
    Phi = rng.dirichlet(np.full(5, 0.3), size=400)
    w_true = np.array([10.0, 1.0, 0.0, -5.0, -10.0])
    mdp = grid_mdp(20, 20, Phi, 0.9)
    return mdp, Phi @ w_true, 30


def fig1c_world():
    """Figure 1(c)'s learner: yell-road with the small pool, gamma 0.95; length 50."""
    from dmirl.terrain import load

    t = load("yell-road", 0.95)
    mdp = t.mdp.with_features(np.asarray(t.features("small"), dtype=np.float64))
    return mdp, np.asarray(t.cell_reward, dtype=np.float64), 50


def one_run(mdp, R, length, r, eta, rng, level, n_samples, noise="homoscedastic"):
    """Theorem 1/2 bounds, credible bounds and the true quantities of one fit."""
    traj = rollout(mdp, "random", r, length, rng)
    M = discounted_feature_sums(traj, mdp.features, mdp.gamma)
    judge = SyntheticJudge(R, mdp.gamma, eta=eta)
    v = judge.score(traj, rng)
    delta = float(np.abs(judge.true_scores(traj) - v).max())
    est = DMIRL("l2", warn_rank=False).fit(M, v)
    post = BayesianDMIRL(noise=noise).fit(M, v)
    rep = BoundReport.from_fit(est, M, v, mdp, delta=delta, posterior=post,
                               n_samples=n_samples, rng=rng)
    c = rep.credible(level)
    _, pol = solve(mdp, np.asarray(mdp.features @ est.coef_).ravel())
    V_star, _ = solve(mdp, R)
    start = np.asarray(mdp.start)
    value = float(start @ policy_values(mdp, pol, R))
    best = float(start @ V_star)
    return dict(
        thm_eval=rep.evaluation_bound, thm_sub=rep.suboptimality_bound,
        cred_eval=c.evaluation_bound, cred_sub=c.suboptimality_bound,
        cred_value=c.value_lower,
        true_eval=abs(value - float(est.coef_ @ rep.mu_hat)),
        true_sub=best - value, true_value=value, best=best)


def summarise(name, runs, level):
    """Coverage and tightness lines of one protocol (all its runs)."""
    a = {k: np.array([x[k] for x in runs], dtype=float) for k in runs[0]}
    fin = np.isfinite(a["thm_eval"])
    tiny = 1e-9 * np.abs(a["best"])
    out = [f"{name}: {len(runs)} runs, level {level:g}; Theorem 1/2 finite in {int(fin.sum())}"]

    def cover(bound, true, upper=True):
        ok = true <= bound + tiny if upper else true >= bound - tiny
        return f"{ok.mean():.0%}"

    def ratio(bound, true):
        keep = np.isfinite(bound) & (true > tiny)
        return f"{np.median(bound[keep] / true[keep]):.3g}" if keep.any() else "-"

    out.append(f"  evaluation error: coverage Theorem 1 {cover(a['thm_eval'][fin], a['true_eval'][fin])}, "
               f"credible {cover(a['cred_eval'], a['true_eval'])}; median bound / true: "
               f"Theorem 1 {ratio(a['thm_eval'], a['true_eval'])}, credible "
               f"{ratio(a['cred_eval'], a['true_eval'])}")
    out.append(f"  suboptimality:    coverage Theorem 2 {cover(a['thm_sub'][fin], a['true_sub'][fin])}, "
               f"credible {cover(a['cred_sub'], a['true_sub'])}; median bound: Theorem 2 "
               f"{np.median(a['thm_sub'][fin]):.3g}, credible {np.median(a['cred_sub']):.3g}, "
               f"true {np.median(a['true_sub']):.3g} (optimal value {np.median(a['best']):.3g}; "
               f"learned policy optimal in {int(np.sum(a['true_sub'] <= tiny))} runs)")
    out.append(f"  value:            credible lower bound coverage "
               f"{cover(a['cred_value'], a['true_value'], upper=False)}; median gap "
               f"true - bound {np.median(a['true_value'] - a['cred_value']):.3g}")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--level", type=float, default=0.95)
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", default="homoscedastic", choices=("homoscedastic", "multiplicative"),
                    help="the posterior's noise model (BayesianDMIRL(noise=...))")
    ap.add_argument("--protocols", nargs="+", default=list(PROTOCOLS), choices=PROTOCOLS)
    args = ap.parse_args(argv)
    for name in args.protocols:
        t0 = time.perf_counter()
        mdp, R, length = linear_world(args.seed) if name == "linear" else fig1c_world()
        etas, counts = PROTOCOLS[name]
        runs, by_eta = [], {}
        for i, eta in enumerate(etas):
            for r in counts:
                for t in range(args.trials):
                    rng = np.random.default_rng(np.random.SeedSequence(
                        [args.seed, i, r, t, len(name)]))
                    x = one_run(mdp, R, length, r, eta, rng, args.level, args.samples,
                                args.noise)
                    runs.append(x)
                    by_eta.setdefault(eta, []).append(x)
        for line in summarise(name, runs, args.level):
            print(line)
        for eta, xs in by_eta.items():
            for line in summarise(f"  {name}, eta {eta:g}", xs, args.level):
                print("  " + line)
        print(f"  ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
