"""``dmirl demo`` and ``dmirl learn``: the main job and bring-your-own-data."""

from __future__ import annotations

import argparse
import sys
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


class _FormatsAction(argparse.Action):
    """``--formats``: print the file formats and exit (like ``--version``)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from ._common import formats_text

        sys.stdout.write(formats_text())
        parser.exit()


_METHOD_HELP = ("how to fit the weights to the scores: l2 least squares (default), linf "
                "minimax residual (an LP), or lasso (L1-penalised, sparse weights)")
_LEARN_METHOD_HELP = (
    "how to fit the weights to the scores: l2 least squares (minimum-norm), linf minimax "
    "residual (an LP), lasso (L1 penalty, sparse weights), ridge (L2 penalty) or enet "
    "(both); default auto: with more features than scores ridge with alpha by "
    "leave-one-out on std-scaled features, otherwise l2 (docs/experiments.md, "
    "'Defaults of dmirl learn')")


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
    demo.add_argument("--trajectories", type=int, default=30, metavar="N",
                      help="number of random trajectories the judge scores (default 30)")
    demo.add_argument("--length", type=int, default=50,
                      help="states per trajectory (default 50)")
    demo.add_argument("--gamma", type=float, default=0.95,
                      help="discount of the judge's scores and the MDP (default 0.95)")
    demo.add_argument("--eta", type=float, default=0.0,
                      help="judge noise level >= 0: each score is scaled by 1 + U/2, "
                           "U uniform in [-eta, eta] (default 0, a perfect judge)")
    demo.add_argument("--method", choices=("l2", "linf", "lasso"), default="l2",
                      help=_METHOD_HELP)
    demo.add_argument("--seed", type=int, default=0,
                      help="seed of the trajectories and the judge's noise (default 0)")
    demo.set_defaults(func=_demo)

    learn = sub.add_parser(
        "learn", help="learn a reward from your trajectories, scores and features",
        description="Fit DM-IRL to scored trajectories and write the weights, the reward "
                    "(and with --grid/--transitions the policy) and a report into --out. "
                    "'dmirl learn --formats' prints the file formats.")
    learn.add_argument("--formats", action=_FormatsAction,
                       help="print the input and output file formats and exit")
    learn.add_argument("--trajectories", required=True, type=Path,
                       help="CSV (trajectory_id,t,state[,action]) or NPZ")
    learn.add_argument("--scores", required=True, type=Path,
                       help="CSV (trajectory_id,score)")
    learn.add_argument("--features", required=True, type=Path,
                       help="Phi (S, k) as .npy, .npz or .csv")
    learn.add_argument("--gamma", type=float, default=0.95,
                       help="discount of the judge's scores, in [0, 1) (default 0.95)")
    learn.add_argument("--method", choices=("auto", "l2", "linf", "lasso", "ridge", "enet"),
                       default="auto", help=_LEARN_METHOD_HELP)
    learn.add_argument("--feature-scale", choices=("auto", "none", "max", "std"),
                       default="auto",
                       help="divide every feature by its largest absolute value (max) or "
                            "its standard deviation (std) over the states of --features "
                            "(never centred), or not at all (none); default auto: max for "
                            "lasso, std otherwise (the companion comparisons' ranking)")
    learn.add_argument("--scale-states", type=Path, metavar="FILE",
                       help="measure the feature scale over these states only: .npy "
                            "(integer states or a boolean mask) or CSV with a column "
                            "'state'")
    learn.add_argument("--alpha", type=float, default=None,
                       help="penalty of --method ridge, lasso or enet, > 0 (default 1e-3)")
    learn.add_argument("--cv", action="store_true",
                       help="choose the penalty by cross-validation on the scores: exact "
                            "leave-one-out for ridge, K-fold (--folds) for lasso and enet")
    learn.add_argument("--alphas", metavar="A1,A2,...",
                       help="candidate penalties for --cv, comma-separated (default: 16 on "
                            "a geometric grid from the largest useful penalty)")
    learn.add_argument("--folds", type=int, default=None, metavar="K",
                       help="folds of --cv (default 5 for lasso and enet; ridge uses exact "
                            "leave-one-out unless given)")
    learn.add_argument("--l1-ratio", type=float, default=None,
                       help="L1 share of --method enet's penalty, in [0, 1) (default 0.5)")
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
                       help="judge-noise level ||v_true - v||_inf >= 0 for --bounds")
    learn.add_argument("--out", type=Path, default=Path("dmirl-out"), metavar="DIR",
                       help="output directory (default ./dmirl-out), written all at once; "
                            "an existing one is replaced only if 'dmirl learn' wrote it")
    learn.add_argument("--force", "--overwrite", action="store_true",
                       help="replace --out even if it holds files dmirl learn did not write")
    learn.set_defaults(func=_learn)


# ---------------------------------------------------------------------------
# demo


def _demo_domain(args):
    """(mdp, true_reward, name) for the demo: a shipped terrain or a random grid."""
    from . import UsageError

    if args.terrain != "grid":
        names: tuple = ()
        try:
            from .. import terrain
        except ImportError:
            pass
        else:
            names = terrain.available()
        if args.terrain in names:
            t = terrain.load(args.terrain, gamma=args.gamma)
            return t.mdp, np.asarray(t.cell_reward, dtype=float), \
                f"terrain {args.terrain} ({t.height} x {t.width} cells, small features)"
        if args.terrain != "yell-road":
            raise UsageError(f"--terrain: unknown terrain {args.terrain!r}; choose one of "
                             f"{', '.join((*names, 'grid'))}")
    rng = np.random.default_rng(args.seed)
    H, W, k = 20, 30, 5
    Phi = rng.dirichlet(np.ones(k) * 0.3, size=H * W)
    w_true = np.array([10.0, 1.0, 0.0, -5.0, -10.0])
    R = Phi @ w_true + rng.normal(scale=0.5, size=H * W)
    return grid_mdp(H, W, Phi, args.gamma), R, f"random grid ({H} x {W}, k = {k})"


def _demo(args) -> int:
    from ._common import check_open_unit, check_positive

    check_positive(args.trajectories, "--trajectories", integer=True)
    check_positive(args.length, "--length", integer=True)
    check_open_unit(args.gamma, "--gamma", closed_low=True)
    check_positive(args.eta, "--eta", strict=False)
    check_positive(args.seed, "--seed", strict=False, integer=True)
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
    floor = policy_score(mdp, random_policy(mdp), R_true)
    roof = learning_score(mdp, R_true, linear_ceiling_reward(R_true, Phi))
    print(f"dmirl demo on {name}")
    print(f"  {args.trajectories} random trajectories of {args.length} states, gamma "
          f"{mdp.gamma}, judge noise eta = {args.eta}, method {args.method}")
    print(f"  learned weights: {np.array2string(est.coef_, precision=3)}")
    print(f"  fit residual ||M w - v||_inf = {est.residual_:.4g}, rank(M) = {est.rank_}")
    for w in caught:
        print(f"  warning: {_one_line(w.message)}")
    print(f"  f(w_hat) = {f:.3f}   (floor: random policy {floor:.3f}; roof: best "
          f"linear reward {roof:.3f})")
    print(f"  done in {time.perf_counter() - t0:.2f} s")
    return 0


def _one_line(text) -> str:
    return " ".join(str(text).split())


# ---------------------------------------------------------------------------
# learn


def _parse_grid(text: str):
    from . import UsageError

    try:
        h, w = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--grid: expected HEIGHTxWIDTH such as 30x45, got {text!r}") \
            from None
    if h < 1 or w < 1:
        raise UsageError(f"--grid: height and width must be >= 1, got {text!r}")
    return h, w


_PENALISED = ("ridge", "lasso", "enet")


def _parse_alphas(text: str):
    from . import UsageError

    try:
        alphas = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        alphas = None
    if not alphas or not all(np.isfinite(a) and a > 0 for a in alphas):
        raise UsageError(f"--alphas: expected comma-separated numbers > 0 such as "
                         f"1e-4,1e-2,1, got {text!r}")
    return np.asarray(alphas)


def _check_learn_options(args) -> None:
    """Every option of ``dmirl learn`` checked before any file is read."""
    from . import UsageError
    from ._common import check_open_unit, check_positive

    check_open_unit(args.gamma, "--gamma", closed_low=True)
    method = args.method
    if args.alpha is not None:
        if method not in _PENALISED:
            why = ("the default method, auto, chooses its own penalty" if method == "auto"
                   else f"got --method {method}")
            raise UsageError(f"--alpha: only used with --method ridge, lasso or enet ({why})")
        if args.cv:
            raise UsageError("--alpha: not used with --cv, which chooses alpha (give the "
                             "candidates with --alphas)")
        if not (np.isfinite(args.alpha) and args.alpha > 0):
            raise UsageError(f"--alpha: must be a finite number > 0, got {args.alpha!r} "
                             "(alpha = 0 is plain least squares: use --method l2)")
    if args.cv and method not in _PENALISED:
        if method == "auto":
            raise UsageError("--cv: needs --method ridge, lasso or enet (the default method "
                             "already chooses ridge's alpha by leave-one-out when there are "
                             "more features than scores)")
        raise UsageError(f"--cv: chooses the penalty of --method ridge, lasso or enet; "
                         f"--method {method} has none")
    for opt, value in (("--alphas", args.alphas), ("--folds", args.folds)):
        if value is not None and not args.cv:
            raise UsageError(f"{opt}: only used with --cv")
    args.alpha_grid = None if args.alphas is None else _parse_alphas(args.alphas)
    if args.folds is not None and args.folds < 2:
        raise UsageError(f"--folds: must be an integer >= 2, got {args.folds}")
    if args.l1_ratio is not None:
        if method != "enet":
            raise UsageError(f"--l1-ratio: only used with --method enet (got --method "
                             f"{method})")
        if not (0 <= args.l1_ratio < 1):
            raise UsageError(f"--l1-ratio: must lie in [0, 1), got {args.l1_ratio!r} (1 is "
                             "the lasso: use --method lasso)")
    if args.scale_states is not None and args.feature_scale == "none":
        raise UsageError("--scale-states: not used with --feature-scale none (there is no "
                         "scale to measure)")
    if args.delta is not None:
        if not args.bounds:
            raise UsageError("--delta: only used with --bounds")
        check_positive(args.delta, "--delta", strict=False)
    if args.bounds and not (args.grid or args.transitions):
        raise UsageError("--bounds: needs the learner's MDP (--grid or --transitions)")
    if args.grid:
        _parse_grid(args.grid)


def _fit_description(rec, est, args, n_scale_states, S) -> tuple[dict, list]:
    """The report's entries and text lines for the estimator, its scaling and its alpha."""
    states = (f"{n_scale_states} states of {args.scale_states}" if args.scale_states
              else f"all {S} states of the features")
    scaling = {"none": "not scaled", "max": f"divided by their max |phi_j| over {states}",
               "std": f"divided by their standard deviation over {states}"}[rec.feature_scale]
    entries = {"method": rec.method, "method_rule": rec.reason,
               "feature_scale": rec.feature_scale,
               "scale_states": None if args.scale_states is None else str(args.scale_states),
               "n_scale_states": None if rec.feature_scale == "none" else n_scale_states,
               "alpha": None, "cv": None}
    lines = []
    if rec.cv:
        scheme = "leave-one-out" if est.cv is None and rec.method == "ridge" else \
            f"{5 if est.cv is None else est.cv}-fold"
        entries["alpha"] = est.alpha_
        entries["cv"] = {"scheme": scheme, "alphas": est.alphas_.tolist(),
                         "mse": est.cv_mse_.tolist()}
        lines.append(f"  alpha = {est.alpha_:.4g}, chosen by {scheme} cross-validation "
                     f"from {est.alphas_.size} candidates ({est.alphas_.min():.3g} .. "
                     f"{est.alphas_.max():.3g})")
    elif rec.method in _PENALISED:
        entries["alpha"] = float(est.alpha)
        lines.append(f"  alpha = {est.alpha:.4g} (fixed)")
    if rec.method == "enet":
        entries["l1_ratio"] = float(est.l1_ratio)
    lines.insert(0, f"  method {rec.method}: {rec.reason}")
    lines.insert(1, f"  features {scaling} (--feature-scale {rec.feature_scale})")
    return entries, lines


def _steps(trajs):
    """``(a, b)``: the states of every consecutive pair within a trajectory."""
    s = np.asarray(trajs.states)
    keep = np.ones(max(s.size - 1, 0), dtype=bool)
    ends = np.asarray(trajs.offsets)[1:-1] - 1  # last state of a trajectory -> next one's first
    keep[ends[ends < keep.size]] = False
    return s[:-1][keep], s[1:][keep]


def _grid_misfits(a, b, h, w) -> int:
    ra, ca = np.divmod(a, w)
    rb, cb = np.divmod(b, w)
    ok = (a == b) | (np.abs(ra - rb) + np.abs(ca - cb) == 1)
    return int((~ok).sum())


def _dynamics_note(args, trajs, mdp, S) -> str | None:
    """A warning when the trajectories make moves the learner's MDP cannot make."""
    a, b = _steps(trajs)
    if a.size == 0:
        return None
    if args.grid:
        h, w = _parse_grid(args.grid)
        bad = _grid_misfits(a, b, h, w)
        if bad == 0:
            return None
        text = (f"--grid {h}x{w}: {bad} of {a.size} steps in the trajectories are not moves "
                f"between neighbouring (or equal) cells of a {h} x {w} grid, so the "
                "learner's MDP cannot follow them")
        if h != w:
            bad_t = _grid_misfits(a, b, w, h)
            if bad_t < bad:
                text += f"; under --grid {w}x{h} only {bad_t} are: is the grid transposed?"
                return text
        return text + "; check the grid size and the row-major state order"
    if mdp.is_deterministic:
        ok = (mdp.next_state[:, a] == b[None, :]).any(axis=0)
    else:
        ok = np.zeros(a.size, dtype=bool)
        for P in mdp.P:
            ok |= np.asarray(P[a, b]).ravel() > 0
    bad = int((~ok).sum())
    if bad == 0:
        return None
    return (f"--transitions {args.transitions}: {bad} of {a.size} steps in the trajectories "
            "have probability 0 under every action of the learner's MDP")


def _rank_advice(est, Phi, n_scores: int, method: str) -> str:
    """Why M is rank deficient, and whether more trajectories can help (rank(Phi) vs rank(M))."""
    import scipy.sparse as sp

    S, k = Phi.shape
    rM = est.rank_
    if k > S:
        rPhi, why = None, f"there are more features (k = {k}) than states (S = {S})"
    else:
        if sp.issparse(Phi):
            dense = Phi.toarray() if S * k <= 20_000_000 else None
            rPhi = int(np.linalg.matrix_rank(dense if dense is not None else
                                             (Phi.T @ Phi).toarray()))
        else:
            rPhi = int(np.linalg.matrix_rank(np.asarray(Phi)))
        why = f"the features are collinear (rank(Phi) = {rPhi} < {k})"
    cap = min(S, k) if rPhi is None else rPhi
    if rPhi is not None and rM < rPhi:
        more = rPhi - rM
        text = (f"M has rank {rM} < {k} features: the {n_scores} score"
                f"{'s do' if n_scores != 1 else ' does'} not identify the reward; score at "
                f"least {more} more {'trajectories' if more != 1 else 'trajectory'} with "
                "linearly independent discounted feature sums")
        if rPhi < k:
            text += f" (beyond rank(Phi) = {rPhi} more trajectories do not help: {why})"
        return text
    if rPhi is None and rM < cap:
        return (f"M has rank {rM} < {k} features: {why}, so no number of trajectories "
                f"identifies the weights (rank(Phi) <= {S}); more trajectories raise rank(M) "
                f"to at most rank(Phi); use --method lasso or fewer features")
    text = (f"M has rank {rM} < {k} features, and no number of trajectories can help: "
            f"{why}. ")
    if method == "l2":
        text += ("The learned reward Phi w is the same for every weight vector that fits "
                 "(rank(M) = rank(Phi)); only the weights are not unique. ")
    return text + "Drop or merge dependent features, or use --method lasso"


_LEARN_STAGES = ("read features", "read trajectories", "read scores", "feature sums",
                 "fit", "policy", "write")


def _learn(args) -> int:
    from .._outdir import OutputDir
    from ..estimators import RankDeficiencyWarning, recommend, recommended_estimator
    from ._common import Stages

    _check_learn_options(args)
    out = OutputDir(args.out, "learn", force=args.force)
    with Stages("learn", _LEARN_STAGES) as stages:
        stages.next("read features")
        Phi = dio.read_features(args.features)
        S, k = Phi.shape
        scale_states = None if args.scale_states is None else \
            dio.read_states(args.scale_states, S)
        stages.next("read trajectories")
        trajs, ids = dio.read_trajectories(args.trajectories, n_states=S)
        stages.next("read scores")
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
                raise ValueError(f"--grid: {h} x {w} = {h * w} cells, but the features "
                                 f"have {S} rows (states)")
            mdp = grid_mdp(h, w, Phi, args.gamma)
        elif args.transitions:
            try:
                mdp = TabularMDP(dio.read_transitions(args.transitions), Phi, args.gamma)
            except dio.FormatError:
                raise
            except (TypeError, ValueError) as exc:
                raise dio.FormatError(f"{args.transitions}: {_one_line(exc)}") from None
        if mdp is not None:
            note = _dynamics_note(args, trajs, mdp, S)
            if note:
                notes.append(note)

        stages.next("feature sums")
        M_traj = discounted_feature_sums(trajs, Phi, args.gamma)
        M = M_traj[rows]
        stages.next("fit")
        rec = recommend(k, int(v.size), args.method, args.feature_scale,
                        True if args.cv else None)
        est = recommended_estimator(Phi, int(v.size), args.method,
                                    feature_scale=args.feature_scale, states=scale_states,
                                    cv=True if args.cv else None, alpha=args.alpha,
                                    alphas=args.alpha_grid, folds=args.folds,
                                    l1_ratio=0.5 if args.l1_ratio is None else args.l1_ratio)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            est.fit(M, v)
        for w_ in caught:
            if issubclass(w_.category, RankDeficiencyWarning):
                notes.append(_rank_advice(est, Phi, int(v.size), rec.method))
            else:
                notes.append(_one_line(w_.message))
        reward = est.reward(Phi)
        fit_entries, fit_lines = _fit_description(
            rec, est, args, S if scale_states is None else int(scale_states.size), S)

        report = {
            **fit_entries,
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
            f"dmirl learn: {rec.method} on {v.size} scores of {len(ids)} trajectories, "
            f"{S} states, {k} features, gamma {args.gamma}",
            *fit_lines,
            f"  rank(M) = {est.rank_} of {k} features",
            f"  fit residual ||M w - v||_inf = {est.residual_:.6g} "
            f"(rms {report['fit_residual_rms']:.6g})",
            f"  non-zero weights: {report['nonzero_weights']}",
        ]
        policy_cols = None
        if mdp is not None:
            stages.next("policy")
            values, policy = solve(mdp, reward)
            policy_cols = {"state": np.arange(S), "action": policy, "value": values}
            if args.bounds:
                from ..bounds import BoundReport
                br = BoundReport.from_fit(est, M, v, mdp, delta=args.delta)
                report["bounds"] = br.to_dict()
                lines += ["  " + ln for ln in br.to_text().splitlines()]
        lines += [f"  warning: {n}" for n in notes]
        files = ["weights.csv", "reward.csv"] + (["policy.csv"] if mdp is not None else []) \
            + ["report.json", "report.txt"]
        lines.append(f"  wrote {', '.join(files)} to {out.path}")

        stages.next("write")
        with out.writing() as tmp:
            dio.write_csv_columns(tmp / "weights.csv",
                                  {"feature": np.arange(k), "weight": est.coef_})
            dio.write_csv_columns(tmp / "reward.csv", {"state": np.arange(S), "reward": reward})
            if policy_cols is not None:
                dio.write_csv_columns(tmp / "policy.csv", policy_cols)
            dio.write_json(tmp / "report.json", report)
            (tmp / "report.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0
