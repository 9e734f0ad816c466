"""A-posteriori bounds in practice: a Figure 1c-like study on a random grid.

A 20 x 20 grid whose 5 features are class probabilities (Dirichlet rows, as
the terrain's per-cell class means), a true reward linear in them, random-walk
trajectories from uniform starts scored by a synthetic judge with
multiplicative noise eta (docs/design.md, "Scores and noise"), DM-IRL fits, and for every run the
bounds of Theorems 1 and 2 (with delta computed from the known true scores)
next to the true errors they bound.

Prints one :class:`dmirl.bounds.BoundReport`, the number of runs and bound
violations (must be 0), the l2 / linf residuals, and a small illustration of
:func:`dmirl.proposals.propose_policies`. Writes
``docs/img/theory-bounds.png`` (bound vs true error) and
``docs/img/theory-bounds-vs-r.png`` (median bound and true error vs the
number of trajectories).

Run::

    PYTHONPATH=src python examples/bounds_report.py [--trials 20] [--quick]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dmirl import (
    DMIRL,
    SyntheticJudge,
    discounted_feature_sums,
    grid_mdp,
    rollout,
)
from dmirl.bounds import BoundReport, propose_policies, representation_cost

ETAS = (0.0, 0.25, 0.5, 1.0, 2.0)
RS = (5, 9, 15, 20, 30)


def difference_basis(Phi, tol=1e-10):
    """Orthonormal basis (k, d) of span{phi(s) - phi(s')}: where feature expectations differ.

    Every occupancy measure has the same total mass, so two policies' feature
    expectations differ by ``Phi^T z`` with ``sum z = 0``.
    """
    C = Phi - Phi.mean(axis=0)
    _, s, Vt = np.linalg.svd(C, full_matrices=False)
    return Vt[s > tol * max(1.0, s.max())].T


def make_world(seed, height=20, width=20, k=5, gamma=0.9):
    rng = np.random.default_rng(seed)
    Phi = rng.dirichlet(np.full(k, 0.3), size=height * width)
    w_true = np.array([10.0, 1.0, 0.0, -5.0, -10.0])[:k]  # road .. tree (footnote 5)
    return grid_mdp(height, width, Phi, gamma), w_true


def one_run(mdp, w_true, r, eta, length, rng, method="l2"):
    traj = rollout(mdp, "random", r, length, rng)
    M = discounted_feature_sums(traj, mdp.features, mdp.gamma)
    judge = SyntheticJudge(mdp.features @ w_true, mdp.gamma, eta=eta)
    v = judge.score(traj, rng)
    delta = float(np.abs(judge.true_scores(traj) - v).max())
    est = DMIRL(method, warn_rank=False).fit(M, v)
    rep = BoundReport.from_fit(est, M, v, mdp, delta=delta, true_weights=w_true)
    return rep, M, v


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--length", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="3 trials, no figures")
    ap.add_argument("--img", type=Path,
                    default=Path(__file__).resolve().parents[1] / "docs" / "img")
    args = ap.parse_args(argv)
    trials = 3 if args.quick else args.trials
    mdp, w_true = make_world(args.seed)
    rng = np.random.default_rng(args.seed + 1)

    rep, M, v = one_run(mdp, w_true, 15, 0.5, args.length, rng)
    print("One fit (15 trajectories, eta = 0.5):")
    print(rep.to_text())
    print()

    records = []  # (eta, r, eval bound, true eval error, subopt bound, true subopt)
    eps_pairs = []
    for eta in ETAS:
        for r in RS:
            for _ in range(trials):
                seed = int(rng.integers(2**32))
                rep, M, v = one_run(mdp, w_true, r, eta, args.length,
                                    np.random.default_rng(seed))
                records.append((eta, r, rep.evaluation_bound, rep.true_evaluation_error,
                                rep.suboptimality_bound, rep.true_suboptimality,
                                rep.alpha_hat, rep.in_hull, rep.alpha_star,
                                representation_cost(M, rep.mu_hat, nonnegative_features=True)))
                eps_pairs.append((rep.eps, DMIRL("linf", warn_rank=False).fit(M, v)
                                  .residual_))
    rec = np.array(records, dtype=float)
    finite = np.isfinite(rec[:, 2])
    ev_viol = int(np.sum(rec[finite, 3] > rec[finite, 2] + 1e-9))
    sub_viol = int(np.sum(rec[finite, 5] > rec[finite, 4] + 1e-9))
    eps = np.array(eps_pairs)
    print(f"{len(rec)} runs ({len(ETAS)} noise levels x {len(RS)} trajectory counts x "
          f"{trials} trials), {int(finite.sum())} with finite bounds")
    print(f"  Theorem 1 violations (true evaluation error > bound): {ev_viol}")
    print(f"  Theorem 2 violations (true suboptimality > bound):    {sub_viol}")
    print(f"  median bound / true error: evaluation "
          f"{np.median(rec[finite, 2] / np.maximum(rec[finite, 3], 1e-12)):.3g}, "
          f"suboptimality "
          f"{np.median(rec[finite, 4] / np.maximum(rec[finite, 5], 1e-12)):.3g}")
    q = np.percentile(rec[finite, 6], [10, 50, 90])
    print(f"  alpha_hat (signed): 10/50/90% {q[0]:.3g} / {q[1]:.3g} / {q[2]:.3g}; "
          f"alpha* median {np.median(rec[finite, 8]):.3g}; learned mu in the hull of M's "
          f"rows in {int(rec[:, 7].sum())} of {len(rec)} runs")
    print(f"  sign-constrained (paper's) alpha_hat finite in "
          f"{int(np.isfinite(rec[:, 9]).sum())} of {len(rec)} runs")
    print(f"  eps: linf <= l2 in {int(np.sum(eps[:, 1] <= eps[:, 0] + 1e-9))} of "
          f"{len(eps)} fits; median eps l2 {np.median(eps[:, 0]):.3g}, "
          f"linf {np.median(eps[:, 1]):.3g}")

    # propose_policies: does aiming at the least-covered directions cover them?
    B = difference_basis(np.asarray(mdp.features))
    gains = []
    for t in range(trials):
        r0 = np.random.default_rng(1000 + t)
        base = rollout(mdp, "random", 6, args.length, r0)
        M0 = discounted_feature_sums(base, mdp.features, mdp.gamma)
        pols, _ = propose_policies(mdp, M0, 4, rng=r0)
        extra = np.vstack([discounted_feature_sums(rollout(mdp, p, 1, args.length, r0),
                                                   mdp.features, mdp.gamma) for p in pols])
        rand = discounted_feature_sums(rollout(mdp, "random", 4, args.length, r0),
                                       mdp.features, mdp.gamma)
        smin = [np.linalg.svd(np.vstack([M0, X]) @ B, compute_uv=False).min()
                for X in (extra, rand)]
        gains.append(smin)
    g = np.array(gains)
    print(f"  propose_policies: 6 random trajectories + 4 more; smallest singular value "
          f"of M in the feature-difference span, median over {trials} trials: "
          f"proposed {np.median(g[:, 0]):.3g}, random {np.median(g[:, 1]):.3g}")

    if args.quick:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args.img.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    noisy = ETAS[1:]  # eta = 0: bound and error are both round-off (~1e-13)
    colors = plt.cm.viridis(np.linspace(0.15, 0.9, len(noisy)))
    floor = 1e-4
    for ax, (b, t, title, what) in zip(axes, [
            (2, 3, "Theorem 1 at the learned policy's mu", "evaluation error"),
            (4, 5, "Theorem 2", "suboptimality")]):
        for eta, col in zip(noisy, colors):
            sel = finite & (rec[:, 0] == eta)
            ax.scatter(np.maximum(rec[sel, t], floor), rec[sel, b], s=8, color=col,
                       label=f"eta = {eta:g}", alpha=0.7)
        hi = np.nanmax(rec[finite, b]) * 2
        ax.plot([floor, hi], [floor, hi], "k--", lw=1, label="bound = true")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"true {what}")
        ax.set_ylabel(f"a-posteriori bound on the {what}")
        ax.set_title(title, fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="lower right")
    n_noisy = int(np.sum(finite & (rec[:, 0] > 0)))
    fig.suptitle(f"Bounds vs truth on a 20x20 grid, 5 features, l2 fits, {n_noisy} noisy "
                 "runs: every point lies above the diagonal\n(true values below "
                 f"{floor:g}, mostly exact zeros, are drawn at {floor:g})", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.img / "theory-bounds.png", dpi=120)

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for eta, col in zip(noisy, colors):
        med_b = [np.median(rec[(rec[:, 0] == eta) & (rec[:, 1] == r) & finite, 4])
                 for r in RS]
        med_t = [np.median(rec[(rec[:, 0] == eta) & (rec[:, 1] == r) & finite, 5])
                 for r in RS]
        ax.plot(RS, med_b, "o-", color=col, label=f"bound, eta = {eta:g}")
        ax.plot(RS, np.maximum(med_t, floor), "x:", color=col)
    ax.set_yscale("log")
    ax.set_xlabel("number of random trajectories r")
    ax.set_ylabel(f"suboptimality (median over trials, floored at {floor:g})")
    ax.set_title("Theorem 2 bound (solid) vs true suboptimality (dotted)", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.img / "theory-bounds-vs-r.png", dpi=120)
    print(f"wrote {args.img / 'theory-bounds.png'} and theory-bounds-vs-r.png")


if __name__ == "__main__":
    main()
