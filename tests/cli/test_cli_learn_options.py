"""``dmirl learn``'s estimator options: --method, --feature-scale, --scale-states, --cv,
--alphas, --folds, --l1-ratio, and the defaults (docs/experiments.md, "Defaults of dmirl
learn"). Every fit is checked against an independent computation (closed forms,
scikit-learn, brute-force cross-validation)."""

import json

import numpy as np
import pytest
from sklearn.linear_model import LassoLars

import dmirl
from dmirl.cli import main


def _write(d, Phi, r, seed=1, T=6, gamma=0.9, noise=0.0):
    np.save(d / "phi.npy", Phi)
    mdp = dmirl.grid_mdp(4, 5, Phi, gamma)
    ts = dmirl.rollout(mdp, "random", r, T, rng=seed)
    rng = np.random.default_rng(seed + 7)
    v = dmirl.true_scores(ts, Phi @ rng.normal(size=Phi.shape[1]), gamma)
    v = v * (1 + noise * rng.uniform(-1, 1, size=v.size))
    (d / "traj.csv").write_text("trajectory_id,t,state\n" + "".join(
        f"T{i},{t},{s}\n" for i, tr in enumerate(ts) for t, s in enumerate(tr)))
    (d / "scores.csv").write_text("trajectory_id,score\n" + "".join(
        f"T{i},{float(x)!r}\n" for i, x in enumerate(v)))
    return dmirl.discounted_feature_sums(ts, Phi, gamma), v


@pytest.fixture
def wide(tmp_path):
    """A large pool: k = 30 features on a 4 x 5 grid, 8 noisy scores."""
    Phi = np.random.default_rng(0).random((20, 30)) * np.linspace(0.1, 5, 30)
    M, v = _write(tmp_path, Phi, 8, noise=0.3)
    return tmp_path, Phi, M, v


def _learn(d, *extra):
    out = d / "out"
    rc = main(["learn", "--trajectories", str(d / "traj.csv"), "--scores",
               str(d / "scores.csv"), "--features", str(d / "phi.npy"), "--gamma", "0.9",
               "--out", str(out), "--force", *[str(x) for x in extra]])
    assert rc == 0
    report = json.loads((out / "report.json").read_text())
    w = np.loadtxt(out / "weights.csv", delimiter=",", skiprows=1)[:, 1]
    return report, w, (out / "report.txt").read_text()


def _ridge(Ms, v, alpha):
    """argmin ||Ms u - v||^2 / (2 r) + alpha / 2 ||u||^2 by the normal equations (primal)."""
    k = Ms.shape[1]
    return np.linalg.solve(Ms.T @ Ms / len(v) + alpha * np.eye(k), Ms.T @ v / len(v))


def _std(Phi):
    return Phi.std(axis=0)


def _lasso(Ms, v, alpha):
    """The exact LASSO by scikit-learn's LARS (an independent homotopy)."""
    return LassoLars(alpha=alpha, fit_intercept=False, max_iter=10_000).fit(Ms, v).coef_


def _enet_kkt_violation(Ms, v, u, alpha, l1_ratio):
    """Largest violation of the elastic net's optimality conditions at ``u``."""
    lam1, lam2 = alpha * l1_ratio, alpha * (1 - l1_ratio)
    g = Ms.T @ (v - Ms @ u) / len(v) - lam2 * u  # must lie in lam1 * subdifferential |u|
    on = u != 0
    return max(np.abs(g[on] - lam1 * np.sign(u[on])).max(initial=0.0),
               (np.abs(g[~on]) - lam1).max(initial=0.0))


# ------------------------------------------------------------------ the defaults


def test_default_on_a_large_pool_is_ridge_with_loo_alpha_on_std_scaled_features(wide):
    d, Phi, M, v = wide
    report, w, text = _learn(d)
    assert report["method"] == "ridge" and report["feature_scale"] == "std"
    assert report["cv"]["scheme"] == "leave-one-out"
    assert "large pool (k = 30 features > r = 8 scores)" in report["method_rule"]
    # brute-force leave-one-out over the reported candidates picks the reported alpha
    s = _std(Phi)
    Ms = M / s
    alphas = np.array(report["cv"]["alphas"])
    # leaving one out keeps the penalty r alpha of ||Ms u - v||^2 + r alpha ||u||^2
    r = len(v)
    mse = [np.mean([(Ms[i] @ _ridge(np.delete(Ms, i, 0), np.delete(v, i), a * r / (r - 1))
                     - v[i]) ** 2 for i in range(r)]) for a in alphas]
    np.testing.assert_allclose(report["cv"]["mse"], mse, rtol=1e-6)
    assert report["alpha"] == alphas[int(np.argmin(mse))]
    np.testing.assert_allclose(w, _ridge(Ms, v, report["alpha"]) / s, rtol=1e-6, atol=1e-9)
    assert f"alpha = {report['alpha']:.4g}, chosen by leave-one-out" in text
    assert "standard deviation over all 20 states" in text


def test_default_on_a_small_pool_is_least_squares(tmp_path):
    Phi = np.random.default_rng(0).random((20, 3))
    M, v = _write(tmp_path, Phi, 8)
    report, w, text = _learn(tmp_path)
    assert report["method"] == "l2" and report["alpha"] is None and report["cv"] is None
    assert "small pool" in report["method_rule"]
    np.testing.assert_allclose(M @ w, v, atol=1e-8)
    np.testing.assert_allclose(w, np.linalg.lstsq(M, v, rcond=None)[0], atol=1e-8)


def test_large_pool_with_two_scores_falls_back_to_min_norm_least_squares(wide):
    d, Phi, M, v = wide
    (d / "scores.csv").write_text(f"trajectory_id,score\nT0,{float(v[0])!r}\n"
                                 f"T1,{float(v[1])!r}\n")
    report, w, _ = _learn(d)
    assert report["method"] == "l2" and "fewer than 3 scores" in report["method_rule"]
    s = _std(Phi)
    np.testing.assert_allclose(w, np.linalg.pinv(M[:2] / s) @ v[:2] / s, atol=1e-9)


# ------------------------------------------------------------- --feature-scale


@pytest.mark.parametrize("scale, divisor", [
    ("none", lambda P: np.ones(P.shape[1])),
    ("max", lambda P: np.abs(P).max(axis=0)),
    ("std", _std),
])
def test_feature_scale_divides_by_the_named_statistic_of_phi(wide, scale, divisor):
    d, Phi, M, v = wide
    report, w, text = _learn(d, "--method", "ridge", "--alpha", "0.05", "--feature-scale",
                             scale)
    s = divisor(Phi)
    np.testing.assert_allclose(w, _ridge(M / s, v, 0.05) / s, rtol=1e-6, atol=1e-10)
    assert report["feature_scale"] == scale and report["alpha"] == 0.05
    assert f"(--feature-scale {scale})" in text


def test_lasso_defaults_to_phi_max_not_m_max(wide):
    d, Phi, M, v = wide
    report, w, _ = _learn(d, "--method", "lasso", "--alpha", "0.01")
    assert report["feature_scale"] == "max"
    s = np.abs(Phi).max(axis=0)
    np.testing.assert_allclose(w * s, _lasso(M / s, v, 0.01), atol=1e-6)
    m = np.abs(M).max(axis=0)
    assert np.abs(w * m - _lasso(M / m, v, 0.01)).max() > 1e-3  # M-max: another fit


def test_scale_states_restricts_where_the_scale_is_measured(wide):
    d, Phi, M, v = wide
    states = [0, 3, 4, 9, 12, 17]
    (d / "states.csv").write_text("state\n" + "".join(f"{s}\n" for s in states))
    report, w, text = _learn(d, "--method", "ridge", "--alpha", "0.05", "--scale-states",
                             d / "states.csv")
    s = _std(Phi[states])
    np.testing.assert_allclose(w, _ridge(M / s, v, 0.05) / s, rtol=1e-6, atol=1e-10)
    assert report["n_scale_states"] == 6 and report["scale_states"].endswith("states.csv")
    assert "over 6 states of" in text
    # a boolean mask in .npy names the same states
    mask = np.zeros(20, dtype=bool)
    mask[states] = True
    np.save(d / "mask.npy", mask)
    _, w2, _ = _learn(d, "--method", "ridge", "--alpha", "0.05", "--scale-states",
                      d / "mask.npy")
    np.testing.assert_allclose(w2, w, rtol=1e-12)


# -------------------------------------------------------------- --method, --cv


def test_enet_with_l1_ratio_matches_scikit_learn(wide):
    d, Phi, M, v = wide
    report, w, _ = _learn(d, "--method", "enet", "--alpha", "0.02", "--l1-ratio", "0.3",
                          "--feature-scale", "std")
    s = _std(Phi)
    assert _enet_kkt_violation(M / s, v, w * s, 0.02, 0.3) < 1e-6
    assert _enet_kkt_violation(M / s, v, w * s, 0.02, 0.5) > 1e-3  # the ratio was used
    assert report["method"] == "enet" and report["l1_ratio"] == 0.3


def test_lasso_cv_is_k_fold_over_the_given_alphas(wide):
    d, Phi, M, v = wide
    report, w, text = _learn(d, "--method", "lasso", "--cv", "--alphas", "0.001,0.1,0.01,1",
                             "--folds", "4")
    assert report["cv"]["scheme"] == "4-fold" and report["cv"]["alphas"] == [1, 0.1, 0.01,
                                                                               0.001]
    s = np.abs(Phi).max(axis=0)
    Ms = M / s
    mse = []
    for a in report["cv"]["alphas"]:
        err = 0.0
        for test in np.array_split(np.arange(8), 4):  # KFold(4) without shuffling
            train = np.setdiff1d(np.arange(8), test)
            err += ((Ms[test] @ _lasso(Ms[train], v[train], a) - v[test]) ** 2).sum()
        mse.append(err / 8)
    np.testing.assert_allclose(report["cv"]["mse"], mse, rtol=1e-4)
    assert report["alpha"] == report["cv"]["alphas"][int(np.argmin(mse))]
    assert "chosen by 4-fold cross-validation from 4 candidates" in text


def test_ridge_cv_with_folds_is_k_fold_not_loo(wide):
    d, Phi, M, v = wide
    report, _, _ = _learn(d, "--method", "ridge", "--cv", "--folds", "2", "--alphas",
                          "0.01,1")
    s = _std(Phi)
    Ms = M / s
    mse = []
    for a in (1.0, 0.01):
        err = 0.0
        for test in (np.arange(4), np.arange(4, 8)):
            train = np.setdiff1d(np.arange(8), test)
            err += ((Ms[test] @ _ridge(Ms[train], v[train], a) - v[test]) ** 2).sum()
        mse.append(err / 8)
    assert report["cv"]["scheme"] == "2-fold"
    np.testing.assert_allclose(report["cv"]["mse"], mse, rtol=1e-6)


# ------------------------------------------------------------ bad combinations


@pytest.mark.parametrize("extra, expected", [
    (["--cv"], "--cv: needs --method ridge, lasso or enet"),
    (["--method", "l2", "--cv"], "--cv: chooses the penalty of --method ridge, lasso or "
                                 "enet; --method l2 has none"),
    (["--method", "linf", "--alpha", "1"], "--alpha: only used with --method ridge, lasso "
                                           "or enet (got --method linf)"),
    (["--method", "ridge", "--cv", "--alpha", "1"], "--alpha: not used with --cv"),
    (["--method", "ridge", "--alphas", "1,2"], "--alphas: only used with --cv"),
    (["--method", "lasso", "--folds", "3"], "--folds: only used with --cv"),
    (["--method", "lasso", "--cv", "--folds", "1"], "--folds: must be an integer >= 2"),
    (["--method", "ridge", "--cv", "--alphas", "1,x"], "--alphas: expected comma-separated "
                                                       "numbers > 0"),
    (["--method", "ridge", "--cv", "--alphas", "1,-2"], "--alphas: expected"),
    (["--method", "lasso", "--l1-ratio", "0.5"], "--l1-ratio: only used with --method enet"),
    (["--method", "enet", "--l1-ratio", "1"], "--l1-ratio: must lie in [0, 1)"),
    (["--feature-scale", "none", "--scale-states", "s.csv"],
     "--scale-states: not used with --feature-scale none"),
    (["--method", "ridge", "--alpha", "0"], "--alpha: must be a finite number > 0"),
])
def test_bad_option_combinations_name_the_option(learn_inputs, fails, tmp_path, extra,
                                                 expected):
    d, argv = learn_inputs
    fails(argv + extra + ["--out", tmp_path / "o"], expected)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("body, problem", [
    ("state\n3\n25\n", "1 states outside [0, 20) (line 3)"),
    ("state\n3\nx\n", "column state has non-numeric values"),
    ("where\n3\n", "missing column(s) state"),
])
def test_bad_scale_states_file_is_named(learn_inputs, fails, tmp_path, body, problem):
    d, argv = learn_inputs
    (tmp_path / "s.csv").write_text(body)
    fails(argv + ["--scale-states", tmp_path / "s.csv", "--out", tmp_path / "o"], "s.csv",
          problem)


@pytest.mark.parametrize("array, problem", [
    (np.zeros(7, dtype=bool), "a boolean mask must have one entry per state (20), got 7"),
    (np.array([0.5, 1.0]), "expected integer states or a boolean mask"),
    (np.array([[1, 2]]), "expected a 1-D array of states"),
    (np.array([1, -1]), "1 states outside [0, 20) (at 1)"),
])
def test_bad_scale_states_npy_is_named(learn_inputs, fails, tmp_path, array, problem):
    d, argv = learn_inputs
    np.save(tmp_path / "s.npy", array)
    fails(argv + ["--scale-states", tmp_path / "s.npy", "--out", tmp_path / "o"], "s.npy",
          problem)
