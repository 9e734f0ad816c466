"""Core benchmarks: dmirl's solver and estimators against peers timed in the same run.

    python benchmarks/bench_core.py [--quick] [--skip-scale] [--only stochastic|deterministic]

Prints medians (ms) and ratios. Targets:
  * single solve on the 45 x 30 grid (gamma 0.95), values within 1e-8 of an
    exact solve: >= 100x faster than pymdptoolbox's ValueIteration.run();
  * 100 rewards in one batched call vs 100 sequential pymdptoolbox runs: >= 10x;
  * 1000 x 1000 grid: solve + feature_expectations + a DM-IRL fit on 1,000
    trajectories of length 100: < 30 s and < 4 GB peak memory;
  * DMIRL(lasso) on 30 x 63,000: < 100 ms at a relative duality gap <= 1e-6,
    faster than scikit-learn's Lasso and LassoLars reaching the same objective
    (see benchmarks/bench_lasso.py for the full comparison);
  * feature_expectations with Phi (1350, 63000): one adjoint solve, compared
    with solving for all 63,000 right-hand sides.

Stochastic section: slippery grids (each action moves as intended
w.p. 0.5, otherwise uniformly to one of the 4 neighbours or stays: 5 successors
per state-action), gamma 0.95, reward Phi @ w. Targets: 1,350 states <= 1 ms
and >= 10x pymdptoolbox ValueIteration; 135,000 states <= 0.3 s; 10^6 states
<= 3 s and <= 1.5 GB; 20 rewards batched <= 5x one solve;
feature_expectations at 135,000 states <= 80 ms; the
pure-numpy path (run in a child with DMIRL_NO_NUMBA=1) within 3x of numba.
The floor is a plain numpy value iteration over the stacked CSR matrix to a
MacQueen bound of 1e-8 (relative).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import dmirl
from dmirl.mdp import discounted_occupancy, grid_next_states, stacked_transitions


def median_time(fn, repeat=15, warmup=2):
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def row(name, ours, peer=None, peer_name=""):
    if peer is None:
        print(f"| {name} | {ours * 1e3:.3f} | | |")
    else:
        print(f"| {name} | {ours * 1e3:.3f} | {peer_name} {peer * 1e3:.3f} | "
              f"**{peer / ours:.1f}x** |")


def grid_problem(seed=0, H=30, W=45, k=5):
    rng = np.random.default_rng(seed)
    Phi = rng.dirichlet(np.ones(k) * 0.3, size=H * W)
    mdp = dmirl.grid_mdp(H, W, Phi, 0.95)
    return mdp, Phi, rng


def bench_solve(repeat):
    import mdptoolbox.mdp as mt

    mdp, Phi, rng = grid_problem()
    R = Phi @ np.array([10.0, 1.0, 0.0, -5.0, -10.0])
    P = list(mdp.P)
    V, pol = dmirl.solve(mdp, R)
    exact = spla.spsolve(sp.csc_matrix(sp.identity(mdp.n_states) - 0.95 *
                                       mdp.transition_matrix(pol)), R)
    err = np.abs(V - exact).max()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")

        def peer():
            vi = mt.ValueIteration(P, R, 0.95)
            t = time.perf_counter()
            vi.run()
            return time.perf_counter() - t, vi

        peer()
        peer_times = [peer()[0] for _ in range(repeat)]
        vi = peer()[1]
    t_ours = median_time(lambda: dmirl.solve(mdp, R), repeat)
    t_peer = statistics.median(peer_times)
    peer_err = np.abs(np.array(vi.V) - V).max()
    print(f"\nsolve, 45 x 30 grid, gamma 0.95: our max |V - exact solve| = {err:.1e}; "
          f"pymdptoolbox's V (its default span stop) is off by up to {peer_err:.2g}")
    row("solve, 1 reward", t_ours, t_peer, "pymdptoolbox run()")

    n = 100
    RR = Phi @ rng.normal(size=(5, n)) * 5
    VB, _ = dmirl.solve(mdp, RR)
    t_batch = median_time(lambda: dmirl.solve(mdp, RR), max(3, repeat // 3), 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tb = []
        for j in range(n):
            vi = mt.ValueIteration(P, RR[:, j], 0.95)
            t = time.perf_counter()
            vi.run()
            tb.append(time.perf_counter() - t)
    row(f"solve, {n} rewards batched vs {n} sequential runs", t_batch, sum(tb),
        "pymdptoolbox")


def bench_feature_expectations(repeat):
    mdp, _, rng = grid_problem(1)
    k = 63_000
    Phi = rng.random((mdp.n_states, k), dtype=np.float32).astype(np.float64)
    big = mdp.with_features(Phi)
    pol = rng.integers(0, 4, size=mdp.n_states)
    t_adj = median_time(lambda: dmirl.feature_expectations(big, pol), max(3, repeat // 3), 1)
    A = sp.csc_matrix(sp.identity(mdp.n_states) - 0.95 * mdp.transition_matrix(pol))

    def all_rhs():
        return mdp.start @ spla.splu(A).solve(Phi)

    t_all = median_time(all_rhs, 3, 1)
    np.testing.assert_allclose(dmirl.feature_expectations(big, pol), all_rhs(), rtol=1e-9)
    print("\nfeature_expectations, Phi (1350, 63000):")
    row("adjoint solve (ours)", t_adj, t_all, "63,000 right-hand sides")


def bench_lasso(repeat):
    from sklearn.linear_model import LassoLars

    rng = np.random.default_rng(0)
    r, p = 30, 63_000
    X = rng.gamma(0.5, size=(r, p))
    X /= X.max(axis=0)
    w = np.zeros(p)
    w[rng.choice(p, 8, replace=False)] = rng.normal(size=8) * 10
    y = X @ w + rng.normal(scale=0.1, size=r)
    est = dmirl.DMIRL(method="lasso", alpha=1e-3, tol=1e-6)
    t_ours = median_time(lambda: est.fit(X, y), repeat, 1)
    gap = est.duality_gap_
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ll = LassoLars(alpha=1e-3, fit_intercept=False)
        t_ll = median_time(lambda: ll.fit(X, y), max(3, repeat // 3), 1)

    def obj(c):
        return 0.5 / r * np.sum((y - X @ c) ** 2) + 1e-3 * np.abs(c).sum()

    print(f"\nDMIRL(lasso), 30 x 63,000 dense non-negative: relative gap {gap:.1e}, "
          f"objective {obj(est.coef_):.10g} vs LassoLars {obj(ll.coef_):.10g}")
    row("DMIRL(lasso) fit", t_ours, t_ll, "LassoLars")


def bench_scale():
    code = r"""
import resource, time, numpy as np, dmirl
rng = np.random.default_rng(0)
H = W = 1000
S = H * W
t0 = time.perf_counter()
Phi = rng.dirichlet(np.ones(5) * 0.3, size=S)
R = Phi @ np.array([10.0, 1.0, 0.0, -5.0, -10.0])
mdp = dmirl.grid_mdp(H, W, Phi, 0.95)
t1 = time.perf_counter(); V, pol = dmirl.solve(mdp, R); t_solve = time.perf_counter() - t1
t1 = time.perf_counter(); mu = dmirl.feature_expectations(mdp, pol); t_mu = time.perf_counter() - t1
t1 = time.perf_counter()
trajs = dmirl.rollout(mdp, "random", 1000, 100, rng=1)
M = dmirl.discounted_feature_sums(trajs, Phi, 0.95)
v = dmirl.true_scores(trajs, R, 0.95)
est = dmirl.DMIRL().fit(M, v)
t_fit = time.perf_counter() - t1
total = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"{t_solve:.2f} {t_mu:.2f} {t_fit:.2f} {total:.2f} {peak:.0f}")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    t_solve, t_mu, t_fit, total, peak = map(float, out)
    print("\n1000 x 1000 grid (10^6 states), in a fresh process:")
    print(f"| solve | {t_solve * 1e3:.0f} | | |")
    print(f"| feature_expectations | {t_mu * 1e3:.0f} | | |")
    print(f"| rollout 1,000 x 100 + psi + DMIRL fit | {t_fit * 1e3:.0f} | | |")
    print(f"| total wall (incl. building features and MDP) | {total * 1e3:.0f} | target "
          f"30000 | {'met' if total < 30 else 'NOT met'} |")
    print(f"| peak memory (MB) | {peak:.0f} | target 4096 | "
          f"{'met' if peak < 4096 else 'NOT met'} |")


def slippery_grid(H, W, k=5, seed=0, gamma=0.95, p_slip=0.5):
    """The slippery grid: intended move w.p. 1 - p_slip, else uniform over 4 moves + stay."""
    nxt = grid_next_states(H, W)
    S = H * W
    succ = np.vstack([nxt, np.arange(S)])
    mats = []
    for a in range(4):
        cols = np.vstack([nxt[a][None], succ]).T.ravel()
        vals = np.tile([1 - p_slip] + [p_slip / 5] * 5, S)
        mats.append(sp.csr_matrix((vals, (np.repeat(np.arange(S), 6), cols)), shape=(S, S)))
    rng = np.random.default_rng(seed)
    Phi = rng.dirichlet(np.ones(k) * 0.3, size=S)
    return dmirl.TabularMDP(mats, Phi, gamma), Phi, rng


W_TRUE = np.array([10.0, 1.0, 0.0, -5.0, -10.0])


def plain_value_iteration(mdp, R, rel=1e-8):
    """The floor: numpy value iteration over the stacked CSR matrix, MacQueen stop."""
    P, g, S = stacked_transitions(mdp), mdp.gamma, mdp.n_states
    V, c = R.copy(), g / (1 - g)
    tol = rel * np.abs(R).max() / (1 - g)
    while True:
        Vn = R + g * (P @ V).reshape(-1, S).max(axis=0)
        d = Vn - V
        V = Vn
        if c * (d.max() - d.min()) <= tol:
            return V + c * (d.max() + d.min()) / 2


def certificate(mdp, R, V, pol):
    """Greedy gap and policy-evaluation residual relative to max|R| / (1 - gamma)."""
    S = mdp.n_states
    Q = R + mdp.gamma * (stacked_transitions(mdp) @ V).reshape(-1, S)
    gap = np.max(Q.max(axis=0) - Q[pol, np.arange(S)])
    res = np.abs(R + mdp.gamma * (mdp.transition_matrix(pol) @ V) - V).max()
    scale = np.abs(R).max() / (1 - mdp.gamma)
    return gap / scale, res / scale


def _stochastic_figures(repeat, big=True):
    """Times (s) of the stochastic tasks on this process's solver path, as a dict."""
    out = {}
    mdp, Phi, rng = slippery_grid(30, 45)
    R = Phi @ W_TRUE
    V, pol = dmirl.solve(mdp, R)
    out["cert_small"] = certificate(mdp, R, V, pol)
    out["solve_small"] = median_time(lambda: dmirl.solve(mdp, R), repeat, 2)
    if big:
        mdp, Phi, rng = slippery_grid(300, 450)
        R = Phi @ W_TRUE
        t = time.perf_counter()
        V, pol = dmirl.solve(mdp, R)
        out["first_big"] = time.perf_counter() - t
        out["cert_big"] = certificate(mdp, R, V, pol)
        out["solve_big"] = median_time(lambda: dmirl.solve(mdp, R), max(1, repeat // 2), 0)
        RR = Phi @ rng.normal(size=(5, 20)) * 5
        out["batch20_big"] = median_time(lambda: dmirl.solve(mdp, RR), 1, 0)
        out["fe_big"] = median_time(lambda: dmirl.feature_expectations(mdp, pol),
                                    repeat, 1)
        out["occ_big"] = median_time(lambda: discounted_occupancy(mdp, pol), repeat, 1)
    return out


def bench_stochastic(repeat, big=True):
    import json
    import os

    import mdptoolbox.mdp as mt

    print("\nstochastic slippery grids (p_slip 0.5, 5 successors, gamma 0.95):")
    ours = _stochastic_figures(repeat, big)
    code = ("import json, sys; sys.path.insert(0, sys.argv[1]); import bench_core as b; "
            "print(json.dumps(b._stochastic_figures(int(sys.argv[2]), sys.argv[3] == '1')))")
    env = dict(os.environ, DMIRL_NO_NUMBA="1")
    here = os.path.dirname(os.path.abspath(__file__))
    numpy_fig = json.loads(subprocess.run(
        [sys.executable, "-c", code, here, str(repeat), "1" if big else "0"],
        capture_output=True, text=True, check=True, env=env).stdout.splitlines()[-1])
    mdp, Phi, _ = slippery_grid(30, 45)
    R = Phi @ W_TRUE
    P = list(mdp.P)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")

        def peer():
            vi = mt.ValueIteration(P, R, 0.95)
            t = time.perf_counter()
            vi.run()
            return time.perf_counter() - t

        t_peer = statistics.median([peer() for _ in range(repeat)])
    t_floor = median_time(lambda: plain_value_iteration(mdp, R), max(1, repeat // 2), 1)
    print(f"exactness (greedy gap, evaluation residual; relative): numba "
          f"{ours['cert_small'][0]:.1e}, {ours['cert_small'][1]:.1e}; numpy "
          f"{numpy_fig['cert_small'][0]:.1e}, {numpy_fig['cert_small'][1]:.1e}")
    row("solve 45 x 30 (numba)", ours["solve_small"], t_peer, "pymdptoolbox VI")
    row("solve 45 x 30 (numpy path)", numpy_fig["solve_small"], t_peer, "pymdptoolbox VI")
    row("solve 45 x 30 (numba)", ours["solve_small"], t_floor, "plain numpy VI to 1e-8")
    print(f"numpy path / numba, 45 x 30: {numpy_fig['solve_small'] / ours['solve_small']:.1f}x")
    if not big:
        return
    mdp, Phi, _ = slippery_grid(300, 450)
    R = Phi @ W_TRUE
    t_floor = median_time(lambda: plain_value_iteration(mdp, R), 1, 0)
    print(f"exactness at 135,000 states: numba {ours['cert_big'][0]:.1e}, "
          f"{ours['cert_big'][1]:.1e}; numpy {numpy_fig['cert_big'][0]:.1e}, "
          f"{numpy_fig['cert_big'][1]:.1e}")
    for key, name in (("solve_big", "solve 450 x 300"), ("fe_big", "feature_expectations"),
                      ("occ_big", "discounted_occupancy")):
        peer_t, peer_n = (t_floor, "plain numpy VI") if key == "solve_big" else (None, "")
        row(f"{name} (numba)", ours[key], peer_t, peer_n)
        row(f"{name} (numpy path)", numpy_fig[key], peer_t, peer_n)
        print(f"numpy path / numba, {name}: {numpy_fig[key] / ours[key]:.1f}x")
    from dmirl.mdp import solver_threads

    print(f"(the numba path spreads a batch's rewards over {solver_threads()} threads; "
          f"DMIRL_SOLVER_THREADS sets it)")
    for fig, label in ((ours, "numba"), (numpy_fig, "numpy path")):
        print(f"| 20 rewards batched, 135,000 states ({label}) | {fig['batch20_big'] * 1e3:.0f} | "
              f"one solve {fig['solve_big'] * 1e3:.0f} | "
              f"**{fig['batch20_big'] / fig['solve_big']:.1f}x one solve** |")


def bench_stochastic_scale(vi_floor=False):
    code = r"""
import resource, time, sys, numpy as np
sys.path.insert(0, sys.argv[1])
import bench_core as b, dmirl
mdp, Phi, _ = b.slippery_grid(1000, 1000)
R = Phi @ b.W_TRUE
t = time.perf_counter(); V, pol = dmirl.solve(mdp, R); t_first = time.perf_counter() - t
peak_solve = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
t = time.perf_counter(); V, pol = dmirl.solve(mdp, R); t_solve = time.perf_counter() - t
gap, res = b.certificate(mdp, R, V, pol)
t_vi = -1.0
if sys.argv[2] == "1":
    t = time.perf_counter(); b.plain_value_iteration(mdp, R); t_vi = time.perf_counter() - t
print(t_first, t_solve, t_vi, peak_solve, gap, res)
"""
    here = __import__("os").path.dirname(__import__("os").path.abspath(__file__))
    out = subprocess.run([sys.executable, "-c", code, here, "1" if vi_floor else "0"],
                         capture_output=True, text=True, check=True).stdout.split()
    t_first, t_solve, t_vi, peak, gap, res = map(float, out)
    print(f"\nstochastic 1000 x 1000 (10^6 states), fresh process: gap {gap:.1e}, "
          f"residual {res:.1e}")
    row("solve (numba), first call: + padded stack build, kernel cache load", t_first)
    row("solve (numba), again", t_solve,
        t_vi if t_vi > 0 else None, "plain numpy VI" if t_vi > 0 else "")
    print(f"| peak memory after the first solve (MB, whole process incl. building the "
          f"MDP) | {peak:.0f} | target 1536 | {'met' if peak <= 1536 else 'NOT met'} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--skip-scale", action="store_true", help="skip the 10^6-state runs")
    ap.add_argument("--only", choices=["stochastic", "deterministic"],
                    help="run one section only (deterministic: the 45 x 30 solves)")
    ap.add_argument("--vi-floor-1e6", action="store_true",
                    help="also time plain value iteration at 10^6 stochastic states (slow)")
    args = ap.parse_args()
    repeat = 5 if args.quick else 21
    print(f"dmirl {dmirl.__version__}, numpy {np.__version__}, python "
          f"{sys.version.split()[0]}")
    print("| benchmark | ours (ms, median) | peer (ms, median) | ratio |")
    print("| --- | --- | --- | --- |")
    if args.only == "stochastic":
        if not args.skip_scale:
            bench_stochastic_scale(args.vi_floor_1e6)
        bench_stochastic(repeat)
        return
    if args.only == "deterministic":
        bench_solve(repeat)
        return
    if not args.skip_scale:
        # first: a child's peak RSS (ru_maxrss) starts from its parent's
        bench_scale()
        bench_stochastic_scale(args.vi_floor_1e6)
    bench_solve(repeat)
    bench_feature_expectations(repeat)
    bench_lasso(repeat)
    bench_stochastic(repeat)


if __name__ == "__main__":
    main()
