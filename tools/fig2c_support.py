"""Fig. 2c with the paper's method: why the LASSO's support does not transfer, and remedies.

The trajectories and scores are Fig. 2c's own (the ``fig2c`` config's seeds, eta 0,
n = 30 trajectories from the three transfer demonstrators on the left half); only
the terrain and the estimator change. Three steps, kept apart so that nothing is
chosen on yell-road's right half (docs/RESULTS.md, "Fig. 2c with the paper's method"):

    python tools/fig2c_support.py diagnose --trials 10   # yell-road's LEFT half + yell-meadow
    python tools/fig2c_support.py select --trials 10     # yell-meadow's transfer: choose
    python tools/fig2c_support.py evaluate --trials 20   # yell-road's right half, once

``diagnose`` reads yell-road's training half only (which features the LASSO picks, by
family; how stable the support is across trials and from n = 25 to 30) and the
transfer on yell-meadow (how the picked features' distribution differs between the
halves; how well the fitted reward correlates with the truth on each half).
"""

from __future__ import annotations

import argparse
import itertools
import time
import warnings

import numpy as np

import dmirl
from dmirl.estimators import DMIRL, DMIRLCV
from dmirl.estimators.support import (
    AdaptiveLasso,
    GroupLasso,
    RelaxedLasso,
    StabilitySelection,
)
from dmirl.experiments import build_context, load_config, load_terrain
from dmirl.experiments.context import context_feature_scale, trial_visitation
from dmirl.experiments.seeding import trajectory_stream, trial_seed
from dmirl.terrain.expanded import expanded_feature_layout
from dmirl.trajectories import visitation_feature_sums

N, GAMMA, LENGTH = 30, 0.95, 50


def variants(ctx, chosen=None):
    """label -> unfitted estimator; ``chosen`` fixes the settings picked on yell-meadow
    (``select`` and ``select-more``: relax 1, gamma 1, threshold 0.2, groups by filter)."""
    smax = context_feature_scale(ctx, "max")
    sstd = context_feature_scale(ctx, "std")
    c = chosen or {}
    relax, gamma = c.get("relax", 1.0), c.get("gamma", 1.0)
    th, by = c.get("threshold", 0.3), c.get("groups", "filter")
    return {
        "lasso α=1e-3, Phi-max (Fig. 2c's method)":
            DMIRL("lasso", alpha=1e-3, feature_scale=smax, max_iter=50),
        "lasso, α by 5-fold CV, Phi-max":
            DMIRLCV("lasso", feature_scale=smax, max_iter=50),
        f"relaxed lasso α=1e-3 (relax {relax:g}), Phi-max":
            RelaxedLasso(alpha=1e-3, relax=relax, feature_scale=smax, max_iter=50),
        f"relaxed lasso, α by CV (relax {relax:g}), Phi-max":
            RelaxedLasso(alpha="cv", relax=relax, feature_scale=smax, max_iter=50),
        f"adaptive lasso γ={gamma:g}, ridge-LOO start, Phi-max":
            AdaptiveLasso(alpha=1e-3, gamma=gamma, feature_scale=smax, max_iter=50),
        f"adaptive lasso γ={gamma:g} + LS refit, Phi-max":
            AdaptiveLasso(alpha=1e-3, gamma=gamma, refit=True, feature_scale=smax,
                          max_iter=50),
        "adaptive lasso γ=2, ridge-LOO start, Phi-std":
            AdaptiveLasso(alpha=1e-3, gamma=2.0, feature_scale=sstd, max_iter=50),
        f"stability selection (threshold {th:g}) + LS, Phi-max":
            StabilitySelection(alpha=1e-3, n_subsamples=30, threshold=th, weakness=0.5,
                               feature_scale=smax, max_iter=50, rng=0),
        f"group lasso by family x {by} α=1e-3 + LS, Phi-max":
            GroupLasso(feature_groups(by), alpha=1e-3, refit=True, feature_scale=smax,
                       tol=1e-5, max_iter=2000),
        "elastic net l1=0.5, α by 5-fold CV, Phi-std":
            DMIRLCV("enet", l1_ratio=0.5, feature_scale=sstd),
        "elastic net l1=0.1, α by 5-fold CV, Phi-std":
            DMIRLCV("enet", l1_ratio=0.1, feature_scale=sstd),
        "least squares (min-norm), Phi-std (reference)":
            DMIRL("l2", feature_scale=sstd, warn_rank=False),
        "ridge α by LOO, Phi-std (reference)":
            DMIRLCV("ridge", feature_scale=sstd),
    }


def feature_groups(by):
    """(63056,) group labels of the expanded pool: one group per family and region
    (``by="region"``: every filter or bin of one window) or per family and filter/bin
    (``by="filter"``: one filter or bin over every window); GIST by block or by filter."""
    labels = np.empty(63056, dtype=np.int64)
    base = 0
    for b in expanded_feature_layout(25).values():
        idx = np.arange(b.size).reshape(b.shape)
        if b.name == "gist":  # axes (scale, orientation, block_row, block_col)
            lab = (idx // (b.shape[2] * b.shape[3])) if by == "filter" else \
                (idx % (b.shape[2] * b.shape[3]))
        else:
            axis = b.axes.index("region")
            reg = np.moveaxis(np.indices(b.shape)[axis], 0, 0)
            lab = reg if by == "region" else \
                np.ravel_multi_index(tuple(np.delete(np.indices(b.shape), axis, 0)),
                                     tuple(np.delete(b.shape, axis)))
        labels[b.columns] = base + lab.ravel()
        base += int(lab.max()) + 1
    return labels


def trial_data(cfg, ctx, t):
    """(M (30, k), v (30,)) of trial t of Fig. 2c at eta 0 (the figure's own streams)."""
    seed = trial_seed(cfg, t)
    Z = trial_visitation(ctx, N, LENGTH, GAMMA, trajectory_stream(seed))
    return visitation_feature_sums(Z, ctx.train_features), Z @ ctx.train_reward


def context(name):
    cfg = load_config("fig2c").with_overrides(terrain=name)
    return cfg, build_context(cfg, load_terrain(name, GAMMA))


def fit_all(ests, M, v):
    W = {}
    for label, est in ests.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            W[label] = est.fit(M, v).coef_.copy()
    return W


def f_eval(ctx, W):
    labels = list(W)
    R = np.column_stack([ctx.eval_features @ W[x] for x in labels])
    f = np.atleast_1d(dmirl.learning_score(ctx.eval_mdp, ctx.eval_reward, R))
    return dict(zip(labels, f))


def table(rows, trials, sizes=None):
    labels = list(rows[0])
    extra = " non-zero weights (median) |" if sizes else ""
    print(f"| estimator | f, eta 0, n 30 (mean ± s.e., {trials} trials) |{extra}")
    print("|---|---|" + ("---|" if sizes else ""))
    for x in labels:
        f = np.array([r[x] for r in rows])
        n = f" {np.median(sizes[x]):.0f} |" if sizes else ""
        print(f"| {x} | {f.mean():.3f} ± {f.std(ddof=1) / np.sqrt(f.size):.3f} |{n}")


def family_of(cols):
    layout = expanded_feature_layout(25)
    names = np.empty(63056, dtype=object)
    for b in layout.values():
        names[b.columns] = b.name
    return names[cols]


def jaccard(a, b):
    a, b = set(a.tolist()), set(b.tolist())
    return len(a & b) / max(1, len(a | b))


def diagnose(trials):
    # yell-road: the training half only (no right-half feature, reward or f is read)
    cfg, ctx = context("yell-road")
    smax = context_feature_scale(ctx, "max")
    supports, fam = [], {}
    nested = []
    Phi_L = ctx.train_features
    for t in range(trials):
        M, v = trial_data(cfg, ctx, t)
        w30 = DMIRL("lasso", feature_scale=smax, max_iter=50).fit(M, v).coef_
        w25 = DMIRL("lasso", feature_scale=smax, max_iter=50).fit(M[:25], v[:25]).coef_
        s = np.flatnonzero(w30)
        supports.append(s)
        nested.append(jaccard(s, np.flatnonzero(w25)))
        for f, c in zip(*np.unique(family_of(s), return_counts=True)):
            fam[f] = fam.get(f, 0) + c
    sizes = [s.size for s in supports]
    pair = [jaccard(a, b) for a, b in itertools.combinations(supports, 2)]
    allsel = np.concatenate(supports)
    uniq, cnt = np.unique(allsel, return_counts=True)
    print(f"yell-road, training half, {trials} trials, LASSO alpha 1e-3 Phi-max, n = 30:")
    print(f"  support size: median {np.median(sizes):.0f} (min {min(sizes)}, max {max(sizes)})")
    print(f"  features picked, by family (all trials): {fam}")
    print(f"  distinct features over all trials: {uniq.size} of {allsel.size} picks; "
          f"picked in >= 2 trials: {(cnt >= 2).sum()}, in >= half: {(cnt >= trials / 2).sum()}")
    print(f"  support overlap (Jaccard) between trials: mean {np.mean(pair):.3f}")
    print(f"  support overlap n = 25 -> 30 within a trial: mean {np.mean(nested):.3f}")
    # how much of the training states' variation the picked features span
    cols = uniq[np.argsort(-cnt)][:30]
    Pl = np.asarray(Phi_L[:, cols], dtype=float)
    frac_zero = float(np.mean(Pl == 0))
    print(f"  the 30 most picked features are 0 on {100 * frac_zero:.0f} % of the left-half "
          "cells (the trajectories' cells vary, the features are local)")

    # yell-meadow: the transfer, both halves
    cfg, ctx = context("yell-meadow")
    smax = context_feature_scale(ctx, "max")
    sstd = context_feature_scale(ctx, "std")
    Phi_L, Phi_R = ctx.train_features, ctx.eval_features
    stats = {"lasso": [], "l2": []}
    shift_sel, shift_all, corr = [], [], {"lasso": [], "l2": []}
    rng = np.random.default_rng(0)
    rand_cols = rng.choice(Phi_L.shape[1], 2000, replace=False)

    def shift(cols):
        a = np.asarray(Phi_L[:, cols], dtype=float) / smax[cols]
        b = np.asarray(Phi_R[:, cols], dtype=float) / smax[cols]
        spread = np.sqrt(0.5 * (a.var(axis=0) + b.var(axis=0))) + 1e-12
        return np.abs(a.mean(axis=0) - b.mean(axis=0)) / spread

    for t in range(trials):
        M, v = trial_data(cfg, ctx, t)
        for key, est in (("lasso", DMIRL("lasso", feature_scale=smax, max_iter=50)),
                         ("l2", DMIRL("l2", feature_scale=sstd, warn_rank=False))):
            w = est.fit(M, v).coef_
            rl = np.asarray(Phi_L @ w).ravel()
            rr = np.asarray(Phi_R @ w).ravel()
            corr[key].append((np.corrcoef(rl, ctx.train_reward)[0, 1],
                              np.corrcoef(rr, ctx.eval_reward)[0, 1]))
            if key == "lasso":
                s = np.flatnonzero(w)
                shift_sel.append(np.median(shift(s)))
                stats[key].append(s.size)
        shift_all.append(np.median(shift(rand_cols)))
    print(f"yell-meadow transfer, {trials} trials, n = 30:")
    for key in corr:
        c = np.array(corr[key])
        print(f"  {key}: corr(learned reward, true reward) left half {c[:, 0].mean():.3f}, "
              f"right half {c[:, 1].mean():.3f}")
    print(f"  shift of a feature between halves, |mean_L - mean_R| / pooled s.d. (median): "
          f"LASSO's picks {np.mean(shift_sel):.3f}, 2000 random features "
          f"{np.mean(shift_all):.3f}")


def select(trials):
    cfg, ctx = context("yell-meadow")
    # relax 1, gamma 1 and threshold 0.3 are in variants(); the others beside them
    grid = {"relax": (0.5,), "gamma": (0.5, 2.0), "threshold": (0.2, 0.5)}
    ests = {}
    smax = context_feature_scale(ctx, "max")
    for r in grid["relax"]:
        ests[f"relax {r}"] = RelaxedLasso(alpha=1e-3, relax=r, feature_scale=smax,
                                          max_iter=50)
    for g in grid["gamma"]:
        ests[f"gamma {g}"] = AdaptiveLasso(alpha=1e-3, gamma=g, feature_scale=smax,
                                           max_iter=50)
    ests.update(variants(ctx))
    stab = next(x for x in ests if x.startswith("stability"))
    rows = []
    for t in range(trials):
        M, v = trial_data(cfg, ctx, t)
        W = fit_all(ests, M, v)
        freq = ests[stab].frequency_
        for th in grid["threshold"]:  # the same subsample fits, other thresholds
            sel = np.flatnonzero(freq >= th)
            sel = sel[np.argsort(-freq[sel], kind="stable")[:N - 1]]
            w = np.zeros(M.shape[1])
            if sel.size:
                w[sel] = np.linalg.pinv(M[:, sel] / smax[sel]) @ v / smax[sel]
            W[f"threshold {th}"] = w
        rows.append(f_eval(ctx, W))
    print(f"yell-meadow, Fig. 2c protocol (left -> right half), eta 0, n = 30, {trials} trials")
    table(rows, trials)


def select_more(trials):
    """The second round on yell-meadow: the group penalties, the adaptive LASSO on
    Phi-std and the elastic net with alpha by cross-validation."""
    cfg, ctx = context("yell-meadow")
    smax = context_feature_scale(ctx, "max")
    sstd = context_feature_scale(ctx, "std")
    ests = {
        "group lasso family x region + LS": GroupLasso(
            feature_groups("region"), alpha=1e-3, refit=True, feature_scale=smax, tol=1e-5,
            max_iter=2000),
        "group lasso family x filter + LS": GroupLasso(
            feature_groups("filter"), alpha=1e-3, refit=True, feature_scale=smax, tol=1e-5,
            max_iter=2000),
        "adaptive lasso γ=1, Phi-std": AdaptiveLasso(alpha=1e-3, feature_scale=sstd,
                                                     max_iter=50),
        "adaptive lasso γ=2, Phi-std": AdaptiveLasso(alpha=1e-3, gamma=2.0,
                                                     feature_scale=sstd, max_iter=50),
        "enet l1=0.5, α by CV, Phi-std": DMIRLCV("enet", l1_ratio=0.5, feature_scale=sstd),
        "enet l1=0.1, α by CV, Phi-std": DMIRLCV("enet", l1_ratio=0.1, feature_scale=sstd),
    }
    rows, sizes = [], {x: [] for x in ests}
    for t in range(trials):
        M, v = trial_data(cfg, ctx, t)
        W = fit_all(ests, M, v)
        for x in W:
            sizes[x].append(int(np.count_nonzero(W[x])))
        rows.append(f_eval(ctx, W))
        print(f"  trial {t} done", flush=True)
    print(f"yell-meadow, Fig. 2c protocol, second round, eta 0, n = 30, {trials} trials")
    table(rows, trials)
    print({x: float(np.median(s)) for x, s in sizes.items()})


def evaluate(trials, chosen):
    cfg, ctx = context("yell-road")
    ests = variants(ctx, chosen)
    rows, sizes = [], {x: [] for x in ests}
    for t in range(trials):
        M, v = trial_data(cfg, ctx, t)
        W = fit_all(ests, M, v)
        for x in W:
            sizes[x].append(int(np.count_nonzero(W[x])))
        rows.append(f_eval(ctx, W))
        print(f"  trial {t} done", flush=True)
    print(f"yell-road, Fig. 2c (right half), eta 0, n = 30, {trials} trials "
          "(the figure's trial seeds)")
    table(rows, trials, sizes)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("step", choices=("diagnose", "select", "select-more", "evaluate"))
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--relax", type=float, default=1.0)
    p.add_argument("--gamma", type=float, default=1.0)
    p.add_argument("--threshold", type=float, default=0.2)
    p.add_argument("--groups", choices=("region", "filter"), default="filter")
    a = p.parse_args()
    t0 = time.perf_counter()
    if a.step == "diagnose":
        diagnose(a.trials)
    elif a.step == "select":
        select(a.trials)
    elif a.step == "select-more":
        select_more(a.trials)
    else:
        evaluate(a.trials, {"relax": a.relax, "gamma": a.gamma, "threshold": a.threshold,
                                "groups": a.groups})
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
