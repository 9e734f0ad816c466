"""``dmirl demo`` and ``dmirl learn``: the main job and bring-your-own-data."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

from .. import (
    DMIRL,
    SyntheticJudge,
    TabularMDP,
    discounted_feature_sums,
    grid_mdp,
    learning_score,
    linear_ceiling_reward,
    policy_score,
    random_policy,
    rollout,
    solve,
)
from .. import io as dio

__all__ = ["register"]


def register(sub) -> None:
    demo = sub.add_parser(
        "demo", help="run DM-IRL end to end on the built-in default data and print f",
        description="Score random trajectories with a synthetic judge, learn a reward "
                    "with DM-IRL, and print the learning score f of its policy beside "
                    "the floor (a uniform-random policy) and the roof (the best "
                    "linear-in-features reward).")
    demo.add_argument("--terrain", default="yell-road",
                      help="shipped terrain to use (default yell-road); 'grid' for a "
                           "small random grid that needs no terrain data")
    demo.add_argument("--trajectories", type=int, default=30, metavar="N")
    demo.add_argument("--length", type=int, default=50)
    demo.add_argument("--gamma", type=float, default=0.95)
    demo.add_argument("--eta", type=float, default=0.0, help="judge noise level")
    demo.add_argument("--method", choices=("l2", "linf", "lasso"), default="l2")
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_demo)

    learn = sub.add_parser(
        "learn", help="learn a reward from your trajectories, scores and features",
        description="Fit DM-IRL to scored trajectories. File formats: docs/formats.md.")
    learn.add_argument("--trajectories", required=True, type=Path,
                       help="CSV (trajectory_id,t,state[,action]) or NPZ")
    learn.add_argument("--scores", required=True, type=Path,
                       help="CSV (trajectory_id,score)")
    learn.add_argument("--features", required=True, type=Path,
                       help="Phi (S, k) as .npy, .npz or .csv")
    learn.add_argument("--gamma", type=float, default=0.95,
                       help="discount of the judge's scores (default 0.95)")
    learn.add_argument("--method", choices=("l2", "linf", "lasso"), default="l2")
    learn.add_argument("--alpha", type=float, default=1e-3, help="lasso L1 weight")
    dyn = learn.add_mutually_exclusive_group()
    dyn.add_argument("--grid", metavar="HEIGHTxWIDTH",
                     help="the learner's MDP is a 4-connected grid (row-major states); "
                          "writes the learned policy too")
    dyn.add_argument("--transitions", type=Path,
                     help="the learner's MDP as NPZ (next_state (A, S) or P (A, S, S)); "
                          "writes the learned policy too")
    learn.add_argument("--bounds", action="store_true",
                       help="also report the a-posteriori bounds (Theorems 1 and 2); "
                            "needs --grid or --transitions")
    learn.add_argument("--delta", type=float, default=None,
                       help="judge-noise level ||v_true - v||_inf for the bounds")
    learn.add_argument("--out", type=Path, default=Path("dmirl-out"),
                       help="output directory (default ./dmirl-out)")
    learn.set_defaults(func=_learn)


# ---------------------------------------------------------------------------
# demo


def _demo_domain(args):
    """(mdp, true_reward, name) for the demo: a shipped terrain or a random grid."""
    if args.terrain != "grid":
        try:
            from .. import terrain
        except ImportError:
            terrain = None
        if terrain is not None and args.terrain in terrain.available():
            t = terrain.load(args.terrain, gamma=args.gamma)
            return t.mdp, np.asarray(t.cell_reward, dtype=float), \
                f"terrain {args.terrain} ({t.height} x {t.width} cells, small features)"
        if args.terrain != "yell-road":
            raise ValueError(f"--terrain: unknown terrain {args.terrain!r}")
    rng = np.random.default_rng(args.seed)
    H, W, k = 20, 30, 5
    Phi = rng.dirichlet(np.ones(k) * 0.3, size=H * W)
    w_true = np.array([10.0, 1.0, 0.0, -5.0, -10.0])
    R = Phi @ w_true + rng.normal(scale=0.5, size=H * W)
    return grid_mdp(H, W, Phi, args.gamma), R, f"random grid ({H} x {W}, k = {k})"


def _demo(args) -> int:
    t0 = time.perf_counter()
    mdp, R_true, name = _demo_domain(args)
    Phi = mdp.features
    trajs = rollout(mdp, "random", args.trajectories, args.length, rng=args.seed)
    judge = SyntheticJudge(R_true, mdp.gamma, eta=args.eta)
    v = judge.score(trajs, rng=args.seed + 1)
    M = discounted_feature_sums(trajs, Phi, mdp.gamma)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est = DMIRL(method=args.method).fit(M, v)
    f = learning_score(mdp, R_true, est.reward(Phi))
    floor = policy_score(mdp, R_true, random_policy(mdp))
    roof = learning_score(mdp, R_true, linear_ceiling_reward(R_true, Phi))
    print(f"dmirl demo on {name}")
    print(f"  {args.trajectories} random trajectories of {args.length} states, gamma "
          f"{mdp.gamma}, judge noise eta = {args.eta}, method {args.method}")
    print(f"  learned weights: {np.array2string(est.coef_, precision=3)}")
    print(f"  fit residual ||M w - v||_inf = {est.residual_:.4g}, rank(M) = {est.rank_}")
    for w in caught:
        print(f"  warning: {w.message}")
    print(f"  f(w_hat) = {f:.3f}   (floor: random policy {floor:.3f}; roof: best "
          f"linear reward {roof:.3f})")
    print(f"  done in {time.perf_counter() - t0:.2f} s")
    return 0


# ---------------------------------------------------------------------------
# learn


def _parse_grid(text: str):
    try:
        h, w = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--grid: expected HEIGHTxWIDTH such as 30x45, got {text!r}") \
            from None
    return h, w


def _learn(args) -> int:
    Phi = dio.read_features(args.features)
    S, k = Phi.shape
    trajs, ids = dio.read_trajectories(args.trajectories, n_states=S)
    rows, v, unscored = dio.read_scores(args.scores, ids)
    notes = []
    if unscored:
        notes.append(f"{len(unscored)} of {len(ids)} trajectories have no score and were "
                     f"not used: {', '.join(unscored[:5])}" +
                     (" ..." if len(unscored) > 5 else ""))
    mdp = None
    if args.grid:
        h, w = _parse_grid(args.grid)
        if h * w != S:
            raise ValueError(f"--grid: {h} x {w} = {h * w} cells, but the features have "
                             f"{S} rows (states)")
        mdp = grid_mdp(h, w, Phi, args.gamma)
    elif args.transitions:
        mdp = TabularMDP(dio.read_transitions(args.transitions), Phi, args.gamma)
    if args.bounds and mdp is None:
        raise ValueError("--bounds: needs the learner's MDP (--grid or --transitions)")

    M_traj = discounted_feature_sums(trajs, Phi, args.gamma)
    M = M_traj[rows]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est = DMIRL(method=args.method, alpha=args.alpha).fit(M, v)
    notes += [str(w.message) for w in caught]
    reward = est.reward(Phi)

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    dio.write_csv_columns(out / "weights.csv", {"feature": np.arange(k), "weight": est.coef_})
    dio.write_csv_columns(out / "reward.csv", {"state": np.arange(S), "reward": reward})
    report = {
        "method": args.method,
        "alpha": args.alpha if args.method == "lasso" else None,
        "gamma": args.gamma,
        "n_trajectories": len(ids),
        "n_scores": int(v.size),
        "n_states": S,
        "n_features": k,
        "rank_M": est.rank_,
        "fit_residual_inf": est.residual_,
        "fit_residual_rms": float(np.sqrt(np.mean((M @ est.coef_ - v) ** 2))),
        "nonzero_weights": int(np.count_nonzero(est.coef_)),
        "warnings": notes,
    }
    lines = [
        f"dmirl learn: {args.method} on {v.size} scores of {len(ids)} trajectories, "
        f"{S} states, {k} features, gamma {args.gamma}",
        f"  rank(M) = {est.rank_} of {k} features",
        f"  fit residual ||M w - v||_inf = {est.residual_:.6g} "
        f"(rms {report['fit_residual_rms']:.6g})",
        f"  non-zero weights: {report['nonzero_weights']}",
    ]
    if mdp is not None:
        values, policy = solve(mdp, reward)
        dio.write_csv_columns(out / "policy.csv", {"state": np.arange(S), "action": policy,
                                                   "value": values})
        lines.append("  learned policy written to policy.csv")
        if args.bounds:
            from ..bounds import BoundReport
            br = BoundReport.from_fit(est, M, v, mdp, delta=args.delta)
            report["bounds"] = br.to_dict()
            lines += ["  " + ln for ln in br.to_text().splitlines()]
    lines += [f"  warning: {n}" for n in notes]
    lines.append(f"  wrote {out}/weights.csv, reward.csv"
                 + (", policy.csv" if mdp is not None else "") + ", report.json")
    dio.write_json(out / "report.json", report)
    (out / "report.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0
