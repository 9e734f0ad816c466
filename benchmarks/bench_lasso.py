"""Benchmark: exact LASSO (``dmirl.lasso``) on 30 x 63,000 dense non-negative
problems against scikit-learn's ``Lasso`` (coordinate descent) and ``LassoLars``.

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_lasso.py [--runs 7] [--cd-budget 60]

Target: under 100 ms median at a relative duality gap <= 1e-6, and faster than both
peers reaching the same objective.  All relative gaps below are computed by the same
certificate (``dmirl.estimators.duality_gap``) for every solver.

Problems (n = 30 rows, p = 63,000 columns, each column divided by its maximum as
``DMIRL(method="lasso")`` does; y = X w_true + noise with 10 non-zero weights;
alpha = 1e-3):

- ``gamma``: i.i.d. Gamma(0.5) entries (skewed, like sparse histogram bins);
- ``uniform``: i.i.d. Uniform(0, 1) entries (strongly correlated columns after
  scaling: they all share a large positive mean);
- ``trajectory``: the DM-IRL structure itself.  Non-negative state features on a
  45 x 30 grid (exponentiated smooth random fields, so neighbouring features are
  correlated), 30 random-walk trajectories of length 50, gamma 0.95, and
  ``X = M`` with rows ``psi(tau_i) = sum_t gamma^t phi(s_t)`` (docs/design.md,
  "Conventions").

``--real`` instead times the fits of the paper's figures on their real matrices
(module function :func:`real_main`)::

    PYTHONPATH=src python benchmarks/bench_lasso.py --real [--figures fig1d,fig2c]
        [--trials 3] [--counts 5,10,15,20,25,30]

For each figure it rebuilds the experiment context (``dmirl.experiments``: the
expanded yell-road pool, ~63,000 features; cached in ``~/.cache/dmirl``), draws
each trial's 30 trajectories and scores exactly as the runner does, and fits
``DMIRL(method="lasso", alpha=1e-3, max_iter=50)`` to the first n of them for
every judge level, with ``warm_start`` along n as in the runner.  It reports the
median and worst time per fit, the homotopy path events (steps of
``HomotopyPath.run``), the working-set iterations and the fits that stopped above the
1e-6 relative gap.  The peer, on the first trial only, is scikit-learn's
``LassoLars`` on the same (max-scaled, zero columns dropped) problems, scored by
the same certificate.

The measured numbers are quoted in docs/performance.md ("The exact LASSO").

scikit-learn's ``Lasso`` is run twice: at its default settings, and continued with
``warm_start`` in blocks of 1,000 epochs at ``tol=0`` until its objective is within
1e-6 (relative) of ours or the time budget runs out; the table says how many epochs
and seconds that took.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import Lasso, LassoLars
from threadpoolctl import threadpool_limits

from dmirl.estimators import duality_gap, lasso, lasso_path

N, P, ALPHA = 30, 63_000, 1e-3


def _scaled(X):
    return X / X.max(axis=0)


def _targets(X, rng, k=10, noise=0.01):
    w = np.zeros(X.shape[1])
    w[rng.choice(X.shape[1], k, replace=False)] = rng.uniform(1, 10, k)
    y = X @ w
    return y + noise * np.std(y) * rng.standard_normal(X.shape[0])


def problem(kind, rng):
    """(X, y) for one of the benchmark problems (module docstring)."""
    if kind == "gamma":
        X = _scaled(rng.gamma(0.5, size=(N, P)))
    elif kind == "uniform":
        X = _scaled(rng.uniform(size=(N, P)))
    elif kind == "trajectory":
        X = _trajectory_features(rng)
    else:
        raise ValueError(kind)
    return X, _targets(X, rng)


def _trajectory_features(rng, height=45, width=30, length=50, gamma=0.95, chunk=7_000):
    S = height * width
    rows, cols = np.divmod(np.arange(S), width)
    # 24 smooth latent fields: random low-frequency cosines over the grid.
    L = 24
    fx, fy = rng.uniform(0, 3, L), rng.uniform(0, 3, L)
    ph = rng.uniform(0, 2 * np.pi, (2, L))
    F = np.cos(np.pi * fx * rows[:, None] / height + ph[0]) * np.cos(
        np.pi * fy * cols[:, None] / width + ph[1]
    )
    # Random walks (4-connected, moves into the border stay put), uniform starts.
    s = rng.integers(S, size=N)
    D = np.zeros((N, S))
    moves = np.array([[-1, 0], [0, 1], [1, 0], [0, -1]])
    for t in range(length):
        np.add.at(D, (np.arange(N), s), gamma**t)
        r, c = np.divmod(s, width)
        mv = moves[rng.integers(4, size=N)]
        r = np.clip(r + mv[:, 0], 0, height - 1)
        c = np.clip(c + mv[:, 1], 0, width - 1)
        s = r * width + c
    X = np.empty((N, P))
    for j in range(0, P, chunk):
        B = rng.standard_normal((L, min(chunk, P - j)))
        Phi = np.exp(F @ B / np.sqrt(L) + 0.3 * rng.standard_normal((S, B.shape[1])))
        X[:, j : j + B.shape[1]] = D @ Phi
    return _scaled(X)


CPU = {}  # name -> median CPU seconds of the process (robust when cores are shared)


def _median_time(fn, runs, name=None):
    fn()  # warm-up
    ts, cs = [], []
    for _ in range(runs):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    if name:
        CPU[name] = float(np.median(cs))
    return float(np.median(ts)), out


def _cd_until(X, y, target, budget):
    """Continue CD in blocks of 1,000 epochs until objective <= target."""
    m = Lasso(alpha=ALPHA, fit_intercept=False, tol=0.0, max_iter=1000, warm_start=True)
    epochs, spent = 0, 0.0
    while True:
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            m.fit(X, y)
        spent += time.perf_counter() - t
        epochs += m.n_iter_
        obj = duality_gap(X, y, m.coef_, ALPHA)[0]
        if obj <= target or spent > budget:
            return obj <= target, epochs, spent, m.coef_.copy()


def _real_problems(figure, trials, counts):
    """Yield ``(trial, level, n, M_n, v_n)`` of a figure, as its runner builds them."""
    from dmirl.experiments import build_context, load_config
    from dmirl.experiments import context as C
    from dmirl.experiments import seeding as R
    from dmirl.trajectories import visitation_feature_sums

    cfg = load_config(figure)
    ctx = build_context(cfg)
    length, gamma = cfg.trajectories.length, cfg.terrain.gamma
    for trial in range(trials):
        seed = R.trial_seed(cfg, trial)
        Z = C.trial_visitation(ctx, max(counts), length, gamma, R.trajectory_stream(seed))
        M = visitation_feature_sums(Z, ctx.train_features)
        v_true = Z @ ctx.train_reward
        for level in cfg.judge.levels:
            rng = R.judge_noise_rng(seed, cfg.judge.condition, level)
            v = C.judge_scores(cfg, v_true, level, rng)
            for n in counts:
                yield trial, level, n, M[:n], v[:n]


def _scaled_used(M):
    """The problem the estimator hands to the solver: max-scaled non-zero columns."""
    scale = np.abs(M).max(axis=0)
    used = scale > 0
    return M[:, used] / scale[used]


def real_main(args):
    """Time DMIRL lasso fits on the real Fig. 1d / Fig. 2c matrices (module docstring)."""
    from dmirl.estimators import DMIRL
    from dmirl.estimators._homotopy import HomotopyPath

    counter = {"steps": 0}
    run = HomotopyPath.run

    def counting_run(self, alpha, max_steps):
        steps = run(self, alpha, max_steps)
        counter["steps"] += steps
        return steps

    HomotopyPath.run = counting_run
    counts = [int(c) for c in args.counts.split(",")]
    print(f"real matrices: DMIRL(method='lasso', alpha=1e-3, max_iter=50, warm_start "
          f"along n), trials 0..{args.trials - 1}, n in {counts}")
    for figure in args.figures.split(","):
        t0 = time.perf_counter()
        rows, peer = [], []
        model, last = None, None
        for trial, level, n, M, v in _real_problems(figure, args.trials, counts):
            if (trial, level) != last:
                model = DMIRL(method="lasso", alpha=1e-3, max_iter=50, warm_start=True)
                last = (trial, level)
            counter["steps"] = 0
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                t = time.perf_counter()
                model.fit(M, v)
                dt = time.perf_counter() - t
            rows.append((n, dt, counter["steps"], model.n_iter_, model.converged_,
                         model.duality_gap_))
            if trial == 0 and args.peer_real:
                X = _scaled_used(M)
                scale = np.abs(M).max(axis=0)
                ours = duality_gap(X, v, (model.coef_ * scale)[scale > 0], ALPHA)[0]
                with warnings.catch_warnings(), threadpool_limits(1, user_api="blas"):
                    warnings.simplefilter("ignore", ConvergenceWarning)
                    t = time.perf_counter()
                    lars = LassoLars(alpha=ALPHA, fit_intercept=False).fit(X, v)
                    dl = time.perf_counter() - t
                obj, _, rel = duality_gap(X, v, lars.coef_, ALPHA)
                peer.append((dl, dt, obj <= ours * (1 + 1e-6), rel))
        wall = time.perf_counter() - t0
        n_arr = np.array([r[0] for r in rows])
        ms = np.array([r[1] for r in rows]) * 1e3
        steps = np.array([r[2] for r in rows])
        iters = np.array([r[3] for r in rows])
        bad = np.array([not r[4] for r in rows])
        gaps = np.array([r[5] for r in rows])
        print(f"\n== {figure}: {len(rows)} fits ({wall:.0f} s with context building)")
        print(f"  time per fit: median {np.median(ms):.1f} ms, p90 {np.percentile(ms, 90):.1f} ms,"
              f" max {ms.max():.0f} ms, total {ms.sum() / 1e3:.2f} s")
        print(f"  path events per fit: median {np.median(steps):.0f}, mean {steps.mean():.0f},"
              f" max {steps.max()}; working-set iterations: mean {iters.mean():.2f}, "
              f"max {iters.max()}")
        print(f"  not converged (rel. gap > 1e-6): {int(bad.sum())} of {len(rows)}; "
              f"max rel. gap {gaps.max():.1e}")
        print("  per n: " + ", ".join(
            f"n={n}: {np.median(ms[n_arr == n]):.0f} ms/{np.median(steps[n_arr == n]):.0f} ev"
            for n in counts))
        if peer:
            dl = np.array([p[0] for p in peer])
            do = np.array([p[1] for p in peer])
            print(f"  peer LassoLars (trial 0, 1 BLAS thread): median {np.median(dl) * 1e3:.0f} ms"
                  f" = {np.median(dl) / np.median(do):.1f}x ours; reached our objective "
                  f"(1e-6) in {sum(p[2] for p in peer)} of {len(peer)} fits; median rel. gap "
                  f"{np.median([p[3] for p in peer]):.1e}")
    HomotopyPath.run = run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real", action="store_true",
                    help="time fits on the real Fig. 1d / Fig. 2c matrices instead")
    ap.add_argument("--figures", default="fig1d,fig2c", help="with --real")
    ap.add_argument("--trials", type=int, default=3, help="with --real")
    ap.add_argument("--counts", default="5,10,15,20,25,30", help="with --real")
    ap.add_argument("--no-peer", dest="peer_real", action="store_false",
                    help="with --real: skip the LassoLars peer")
    ap.add_argument("--runs", type=int, default=7, help="timed runs of our solver")
    ap.add_argument("--peer-runs", type=int, default=3, help="timed runs of LassoLars")
    ap.add_argument("--cd-budget", type=float, default=60.0,
                    help="seconds allowed for CD to reach our objective")
    ap.add_argument("--problems", default="gamma,uniform,trajectory")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.real:
        real_main(args)
        return

    print(f"n = {N}, p = {P}, alpha = {ALPHA:g}; times are medians (ours over "
          f"{args.runs} runs, LassoLars over {args.peer_runs}); rel.gap = gap / objective")
    summary = []
    for kind in args.problems.split(","):
        rng = np.random.default_rng(args.seed)
        X, y = problem(kind, rng)
        print(f"\n== {kind}: X in [{X.min():.2g}, {X.max():.2g}], "
              f"alpha_max = {np.max(np.abs(X.T @ y)) / N:.3g}")
        rows = []

        t_ours, res = _median_time(lambda: lasso(X, y, ALPHA), args.runs, "ours")
        rows.append(("dmirl lasso (tol 1e-6)", t_ours, res.coef, f"{res.n_iter} ws-iter"))
        target = res.objective * (1 + 1e-6)

        t_lars, lars = _median_time(
            lambda: LassoLars(alpha=ALPHA, fit_intercept=False).fit(X, y), args.peer_runs,
            "lars",
        )
        rows.append(("sklearn LassoLars", t_lars, lars.coef_, f"{lars.n_iter_} steps"))

        def lars_1thread():
            # Same BLAS setting as ours (dmirl limits BLAS to 1 thread per solve).
            with threadpool_limits(1, user_api="blas"):
                return LassoLars(alpha=ALPHA, fit_intercept=False).fit(X, y)

        t_lars1, lars1 = _median_time(lars_1thread, args.peer_runs, "lars1")
        rows.append(("sklearn LassoLars (1 BLAS thread)", t_lars1, lars1.coef_,
                     f"{lars1.n_iter_} steps"))

        def cd_default():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                return Lasso(alpha=ALPHA, fit_intercept=False).fit(X, y)

        t0 = time.perf_counter()
        cd = cd_default()
        t_cd0 = time.perf_counter() - t0
        rows.append(("sklearn Lasso (defaults)", t_cd0, cd.coef_, f"{cd.n_iter_} epochs"))

        ok, epochs, t_cd, coef_cd = _cd_until(X, y, target, args.cd_budget)
        note = (f"reached after {epochs} epochs" if ok
                else f"NOT reached in {epochs} epochs / {t_cd:.0f} s budget")
        rows.append(("sklearn Lasso (tol=0, to our obj.)", t_cd, coef_cd, note))

        print(f"{'solver':38s} {'time':>10s} {'objective':>16s} {'rel.gap':>9s} "
              f"{'nnz':>5s} {'vs ours':>8s}  note")
        for name, t, coef, note in rows:
            obj, _, rel = duality_gap(X, y, coef, ALPHA)
            ratio = t / t_ours
            print(f"{name:38s} {t * 1e3:8.1f}ms {obj:16.10g} {rel:9.2e} "
                  f"{np.count_nonzero(coef):5d} {ratio:7.1f}x  {note}")
        alphas = np.max(np.abs(X.T @ y)) / N * np.logspace(0, np.log10(ALPHA * N / np.max(np.abs(X.T @ y))), 20)
        t_path, path = _median_time(lambda: lasso_path(X, y, alphas), max(3, args.runs // 2))
        print(f"{'dmirl lasso_path (20 alphas to 1e-3)':38s} {t_path * 1e3:8.1f}ms "
              f"max rel.gap {path.relative_gaps.max():.1e}")
        print(f"CPU time (process_time medians): ours {CPU['ours'] * 1e3:.1f} ms, "
              f"LassoLars {CPU['lars'] * 1e3:.1f} ms ({CPU['lars'] / CPU['ours']:.1f}x), "
              f"LassoLars 1 thread {CPU['lars1'] * 1e3:.1f} ms "
              f"({CPU['lars1'] / CPU['ours']:.1f}x)")
        summary.append((kind, t_ours, min(t_lars, t_lars1) / t_ours, t_cd / t_ours, ok))

    print("\nsummary: problem, ours (ms), best LassoLars / ours, CD-to-same-objective / ours")
    for kind, t, r1, r2, ok in summary:
        print(f"  {kind:10s} {t * 1e3:7.1f} ms   {r1:6.1f}x   {'>' if not ok else ''}{r2:.0f}x")


if __name__ == "__main__":
    main()
