"""dmirl.solve against mdpsolver (C++) on random sparse MDPs and on the terrain grids.

    python benchmarks/bench_solver_peers.py [--sizes 1e4,1e5,1e6] [--gammas 0.9,0.99]
                                            [--repeat 5] [--skip-grids]

Needs ``pip install "dmirl[bench]"`` (mdpsolver). Everything runs in one process,
one case after the other, so the peer is timed in the same run as dmirl; each
size's MDP is built once for dmirl and once as mdpsolver's nested lists, and the
lists are freed before the next case (at 10^6 states they take about 6 GB).

Random sparse MDPs: S states, 5 actions, 20 distinct successors per
state-action (uniformly placed), probabilities drawn from a pool of 4,096
Dirichlet(1) vectors (the pool lets mdpsolver's lists share their float objects,
which keeps its 10^6-state input within memory), state reward uniform on [0, 1)
(mdpsolver's reward r(s, a) = R(s) for every a, the same MDP).

Terrain grids: the 45 x 30 terrain grid with deterministic moves (the learner's
dynamics) and the slippery grids of ``bench_core.py`` (45 x 30 and 450 x 300;
the intended move w.p. 0.5, else one of 4 moves or staying), gamma 0.95, reward
``Phi @ (10, 1, 0, -5, -10)``.

Timing: ``solve`` alone for both, medians of ``--repeat`` runs. mdpsolver's
model is built once from the lists (not timed: its Python-list input dominates
at 10^5 states). Each of its methods ("mpi", "vi", "pi"), with ``parallel``
off and on, is timed at ``tolerance=1e-3`` (its default) from a cold start:
``initValueVector = min R / (1 - gamma)`` and policy 0, which reproduces the
iterations of a fresh model's first solve. Without them a repeated solve on the
same model starts from its previous answer and takes one iteration; that time
is shown in the last column, for reference only. dmirl's first call builds the
padded stack (reported apart), then ``dmirl.solve`` is timed; its values are
exact (greedy gap and evaluation residual printed, relative to ``max|R| / (1 -
gamma)``; the peer's max error is relative to the same scale). The ratio is
mdpsolver's fastest configuration over dmirl.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import time

import numpy as np
import scipy.sparse as sp

import dmirl
from dmirl.mdp import grid_mdp, stacked_transitions

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_core import W_TRUE, slippery_grid  # noqa: E402

A, K, POOL = 5, 20, 4096


def random_sparse(S, seed=0):
    """``(cols (S, A, K) int, pattern (S, A) int, pool (POOL, K), R (S,))`` of a random MDP."""
    rng = np.random.default_rng(seed)
    start = rng.integers(0, S, size=(S, A, 1))
    gaps = rng.integers(1, max(2, S // K), size=(S, A, K))
    cols = (start + np.cumsum(gaps, axis=2)) % S  # K distinct successors
    pool = rng.dirichlet(np.ones(K), size=POOL)
    pattern = rng.integers(0, POOL, size=(S, A))
    return cols, pattern, pool, rng.random(S)


def ours_from_random(cols, pattern, pool, R, gamma):
    S = cols.shape[0]
    mats = [sp.csr_matrix((pool[pattern[:, a]].ravel(), cols[:, a].ravel(),
                           np.arange(0, S * K + 1, K)), shape=(S, S)) for a in range(A)]
    return dmirl.TabularMDP(mats, np.zeros((S, 1)), gamma)


def peer_from_random(cols, pattern, pool, R, gamma):
    """mdpsolver's model; its nested lists share the pool's float objects."""
    import mdpsolver

    S = cols.shape[0]
    pool_lists = pool.tolist()
    pat = pattern.tolist()
    probs = [[pool_lists[p] for p in row] for row in pat]
    del pat
    columns = []
    for lo in range(0, S, 50_000):  # in chunks: one int64 copy at a time
        columns.extend(cols[lo:lo + 50_000].tolist())
    rewards = [[x] * A for x in R.tolist()]
    m = mdpsolver.model()
    m.mdp(discount=gamma, rewards=rewards, tranMatProbs=probs, tranMatColumns=columns)
    del probs, columns, rewards
    gc.collect()
    return m


def peer_from_mdp(mdp, R):
    """mdpsolver's model of any TabularMDP with state reward R (rows of the stack)."""
    import mdpsolver

    S, n_act = mdp.n_states, mdp.n_actions
    P = [m.tocsr() for m in mdp.P]
    probs = [[P[a].data[P[a].indptr[s]:P[a].indptr[s + 1]].tolist() for a in range(n_act)]
             for s in range(S)]
    columns = [[P[a].indices[P[a].indptr[s]:P[a].indptr[s + 1]].tolist()
                for a in range(n_act)] for s in range(S)]
    m = mdpsolver.model()
    m.mdp(discount=mdp.gamma, rewards=[[x] * n_act for x in R.tolist()], tranMatProbs=probs,
          tranMatColumns=columns)
    return m


def certificate(mdp, R, V, pol):
    """Greedy gap and evaluation residual relative to ``max|R| / (1 - gamma)``."""
    S = mdp.n_states
    Q = R + mdp.gamma * (stacked_transitions(mdp) @ V).reshape(-1, S)
    gap = np.max(Q.max(axis=0) - Q[pol, np.arange(S)])
    res = np.abs(R + mdp.gamma * (mdp.transition_matrix(pol) @ V) - V).max()
    scale = np.abs(R).max() / (1 - mdp.gamma)
    return gap / scale, res / scale


def median_time(fn, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def run_case(label, mdp, R, make_peer, repeat):
    """Time dmirl on ``mdp``, free it, then time mdpsolver; print one table row."""
    t = time.perf_counter()
    V, pol = dmirl.solve(mdp, R)
    first = time.perf_counter() - t
    gap, res = certificate(mdp, R, V, pol)
    ours = median_time(lambda: dmirl.solve(mdp, R), repeat)
    gamma = mdp.gamma
    mdp = pol = None  # the caller passes its only reference: at 10^6 states memory is tight
    gc.collect()
    peer = make_peer()
    S = len(R)
    cold = {"initValueVector": [float(R.min()) / (1 - gamma)] * S, "initPolicy": [0] * S}
    times, errs = {}, {}
    scale = np.abs(R).max() / (1 - gamma)
    for alg in ("mpi", "vi", "pi"):
        for parallel in (False, True):
            times[alg, parallel] = median_time(
                lambda alg=alg, parallel=parallel: peer.solve(
                    algorithm=alg, tolerance=1e-3, criterion="discounted", parallel=parallel,
                    **cold), repeat)
            errs[alg, parallel] = np.abs(np.asarray(peer.getValueVector()) - V).max() / scale
    # as a repeated solve on one model runs: from the previous answer (one iteration)
    warm = median_time(lambda: peer.solve(algorithm="pi", tolerance=1e-3,
                                          criterion="discounted", parallel=False), repeat)
    peer = None
    gc.collect()
    best = min(times, key=times.get)
    peer_cols = " | ".join(
        f"{min(times[a, False], times[a, True]) * 1e3:.1f} "
        f"({errs[a, times[a, True] < times[a, False]]:.0e})" for a in ("mpi", "vi", "pi"))
    print(f"| {label} | {ours * 1e3:.1f} | {first * 1e3:.0f} | {gap:.0e}, {res:.0e} | "
          f"{peer_cols} | **{times[best] / ours:.2f}x** ({best[0]}"
          f"{', parallel' if best[1] else ''}) | {warm * 1e3:.1f} ({warm / ours:.2f}x) |",
          flush=True)
    return times[best] / ours


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1e4,1e5,1e6")
    ap.add_argument("--gammas", default="0.9,0.99")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip-grids", action="store_true")
    args = ap.parse_args(argv)
    import mdpsolver  # noqa: F401  (fail early without the bench extra)

    load = os.getloadavg()[0]
    print(f"dmirl {dmirl.__version__}, numpy {np.__version__}, load average {load:.1f}, "
          f"solver threads {dmirl.mdp.solver_threads()}")
    print("| case | dmirl solve (ms) | dmirl first call (ms) | dmirl gap, residual | "
          "mdpsolver mpi (ms, max rel. error) | vi | pi | fastest peer / dmirl | "
          "mdpsolver pi from its last answer (ms, / dmirl) |")
    print("| --- | ---: | ---: | --- | ---: | ---: | ---: | --- | --- |")
    if not args.skip_grids:
        rng = np.random.default_rng(0)
        Phi = rng.dirichlet(np.ones(5) * 0.3, size=1350)
        det = grid_mdp(30, 45, Phi, 0.95)
        R = Phi @ W_TRUE
        run_case("terrain grid 45 x 30, deterministic, gamma 0.95", det, R,
                 lambda: peer_from_mdp(det, R), max(args.repeat, 21))
        for H, W in ((30, 45), (300, 450)):
            mdp, Phi, _ = slippery_grid(H, W)
            R = Phi @ W_TRUE
            run_case(f"slippery grid {W} x {H}, gamma 0.95", mdp, R,
                     lambda mdp=mdp, R=R: peer_from_mdp(mdp, R),
                     max(args.repeat, 21) if H * W < 10_000 else args.repeat)
    for size in args.sizes.split(","):
        S = int(float(size))
        arrays = random_sparse(S)
        for gamma in (float(g) for g in args.gammas.split(",")):
            run_case(f"random, S = {S:,}, A = {A}, {K} successors, gamma {gamma}",
                     ours_from_random(*arrays, gamma), arrays[3],
                     lambda gamma=gamma: peer_from_random(*arrays, gamma),
                     args.repeat if S < 10**6 else max(1, args.repeat // 2))
        arrays = None
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
