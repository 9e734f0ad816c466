"""The live fit of the admin page, against dense linear algebra and value iteration."""

import io
import warnings

import numpy as np
import pytest
from PIL import Image

import dmirl
from dmirl.judge.live import fit_live, render_reward_png, study_reference

H, W, K, GAMMA = 6, 8, 3, 0.9


def _study(seed=0, n=12, length=10):
    rng = np.random.default_rng(seed)
    Phi = rng.random((H * W, K))
    w_true = np.array([4.0, -2.0, 1.0])
    mdp = dmirl.grid_mdp(H, W, Phi, GAMMA)
    traj = dmirl.rollout(mdp, "random", n, length, rng=rng)
    R = Phi @ w_true
    # true scores by an explicit loop over time steps
    v = np.array([sum(GAMMA ** t * R[s] for t, s in enumerate(tr)) for tr in traj])
    return mdp, traj, v, Phi, R


def _value_iteration(mdp, R, iters=2000):
    nxt = mdp.next_state
    V = np.zeros(mdp.n_states)
    for _ in range(iters):
        V = R + mdp.gamma * V[nxt].max(axis=0)
    return V, V[nxt]  # values and Q without the common R


def _policy_value(mdp, pol, R):
    P = np.zeros((mdp.n_states, mdp.n_states))
    P[np.arange(mdp.n_states), mdp.next_state[pol, np.arange(mdp.n_states)]] = 1.0
    return np.linalg.solve(np.eye(mdp.n_states) - mdp.gamma * P, R)


def test_fit_matches_least_squares_value_iteration_and_f():
    mdp, traj, v, Phi, R = _study()
    res = fit_live(mdp, traj, v, grid_shape=(H, W), true_reward=R, fit_number=7)
    assert res.status == "ok" and res.fit_number == 7 and res.n_scores == 12
    # M by explicit sums, w by a dense least-squares solve
    M = np.array([sum(GAMMA ** t * Phi[s] for t, s in enumerate(tr)) for tr in traj])
    w = np.linalg.lstsq(M, v, rcond=None)[0]
    np.testing.assert_allclose(res.coef, w, atol=1e-8)
    np.testing.assert_allclose(res.reward, Phi @ w, atol=1e-8)
    # the policy is optimal for the learned reward (value iteration, written here)
    V, Q = _value_iteration(mdp, res.reward)
    chosen = Q[res.policy, np.arange(mdp.n_states)]
    np.testing.assert_allclose(chosen, Q.max(axis=0), atol=1e-8)
    # f = true value of that policy / optimum, with the shifted true reward
    Rs = R - R.min()
    Vs, _ = _value_iteration(mdp, Rs)
    f = _policy_value(mdp, res.policy, Rs).mean() / Vs.mean()
    assert res.f == pytest.approx(f, rel=1e-8)
    assert res.f == pytest.approx(1.0)  # noise-free linear truth
    floor = _policy_value_random(mdp, Rs) / Vs.mean()
    assert res.floor == pytest.approx(floor, rel=1e-8) and res.roof == pytest.approx(1.0)
    assert res.bounds.eps == pytest.approx(np.abs(M @ w - v).max(), abs=1e-9)
    assert res.warnings == () and res.skipped == ()
    assert {"fit", "policy", "score", "bounds", "render", "total"} <= set(res.timings)
    assert res.png.startswith(b"\x89PNG") and "fit #7: 12 scores" in res.message
    d = res.to_dict()
    assert d["f"] == res.f and len(d["reward"]) == H * W and "png" not in d


def _policy_value_random(mdp, R):
    P = np.zeros((mdp.n_states, mdp.n_states))
    for a in range(4):
        P[np.arange(mdp.n_states), mdp.next_state[a]] += 0.25
    return np.linalg.solve(np.eye(mdp.n_states) - mdp.gamma * P, R).mean()


def test_unscored_trajectories_are_left_out():
    mdp, traj, v, Phi, R = _study()
    part = v.copy()
    part[[1, 4, 5]] = np.nan
    res = fit_live(mdp, traj, part, render=False)
    keep = np.isfinite(part)
    ref = fit_live(mdp, traj.subset(np.flatnonzero(keep)), v[keep], render=False)
    assert res.n_scores == 9 and res.n_trajectories == 12
    np.testing.assert_allclose(res.coef, ref.coef)


@pytest.mark.parametrize("n_scored", [0, 1])
def test_no_fit_before_two_scores(n_scored):
    mdp, traj, v, Phi, R = _study()
    part = np.full(len(traj), np.nan)
    part[:n_scored] = v[:n_scored]
    img = np.zeros((H * 10, W * 10, 3), dtype=np.uint8)
    res = fit_live(mdp, traj, part, grid_shape=(H, W), image=img, true_reward=R)
    assert res.status == "waiting" and res.coef is None and res.reward is None
    assert f"{2 - n_scored} more needed" in res.message
    assert Image.open(io.BytesIO(res.png)).size[0] > 100  # the bare image is still shown


def test_rank_deficiency_is_reported_not_raised():
    mdp, traj, v, Phi, R = _study(n=2)
    res = fit_live(mdp, traj, v, render=False)
    assert res.status == "ok"
    assert any("rank" in w for w in res.warnings)


def test_all_equal_scores_fit_with_a_warning():
    mdp, traj, v, Phi, R = _study()
    res = fit_live(mdp, traj, np.full(len(traj), 3.0), grid_shape=(H, W), true_reward=R)
    assert res.status == "ok" and res.policy.shape == (H * W,)
    assert any("all 12 scores are equal" in w for w in res.warnings)


def test_time_budget_skips_optional_stages():
    mdp, traj, v, Phi, R = _study()
    res = fit_live(mdp, traj, v, grid_shape=(H, W), true_reward=R, time_budget=0.0)
    assert res.skipped == ("score", "bounds", "render")
    assert res.coef is not None and res.policy is not None
    assert res.f is None and res.bounds is None and res.png is None


def test_reference_is_used_when_given():
    mdp, traj, v, Phi, R = _study()
    ref = study_reference(mdp, R)
    res = fit_live(mdp, traj, v, true_reward=R, reference=(0.125, 0.875), render=False)
    assert (res.floor, res.roof) == (0.125, 0.875)
    assert ref[0] < ref[1]


def _rgb(png):
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(float)


def test_heatmap_colours_follow_the_reward_and_blend_the_image():
    # reward high on the left half, low on the right: greener left, redder right
    reward = np.where(np.arange(W)[None, :] < W // 2, 1.0, -1.0).repeat(H, 0).ravel()
    img = np.zeros((H * 20, W * 20, 3), dtype=np.uint8)
    img[..., 2] = 255  # a blue image
    px = _rgb(render_reward_png(reward, (H, W), image=img))
    h, w = px.shape[:2]
    band = px[h // 3: 2 * h // 3]
    left, right = band[:, w // 8: 3 * w // 8], band[:, 4 * w // 8: 6 * w // 8]
    assert (left[..., 1] - left[..., 0]).mean() > 50
    assert (right[..., 0] - right[..., 1]).mean() > 50
    opaque = _rgb(render_reward_png(reward, (H, W)))
    assert band[..., 2].mean() > opaque[h // 3: 2 * h // 3, ..., 2].mean() + 30


def test_policy_arrows_are_drawn():
    reward = np.zeros(H * W)
    pol = np.full(H * W, 1)
    plain = _rgb(render_reward_png(reward, (H, W)))
    arrows = _rgb(render_reward_png(reward, (H, W), policy=pol))
    assert (arrows.sum(axis=2) < 100).sum() > (plain.sum(axis=2) < 100).sum() + 200
    with pytest.raises(ValueError, match="policy: expected 48 actions"):
        render_reward_png(reward, (H, W), policy=np.full(H * W, 4))


def test_no_arrows_for_non_grid_dynamics():
    # the same moves given as matrices: fit_live cannot know actions are grid moves
    mdp, traj, v, Phi, R = _study()
    stoch = dmirl.TabularMDP(list(mdp.P), Phi, GAMMA)
    assert not stoch.is_deterministic
    dark_grid = (_rgb(fit_live(mdp, traj, v, grid_shape=(H, W), time_budget=600).png).sum(axis=2) < 100).sum()
    dark_mat = (_rgb(fit_live(stoch, traj, v, grid_shape=(H, W), time_budget=600).png).sum(axis=2) < 100).sum()
    assert dark_grid > dark_mat + 200


@pytest.mark.parametrize("kwargs, match", [
    ({"scores": np.ones(5)}, r"scores: expected one score per trajectory, shape \(12,\)"),
    ({"scores": np.full(12, np.inf)}, "scores: contains infinite"),
    ({"grid_shape": (5, 5)}, "grid_shape: 5 x 5 = 25 cells, but the MDP has 48"),
    ({"method": "l3"}, "method: must be one of"),
    ({"true_reward": np.ones(3)}, "true_reward: expected 48"),
])
def test_bad_arguments_raise_clear_errors(kwargs, match):
    mdp, traj, v, Phi, R = _study()
    args = {"scores": v, **kwargs}
    scores = args.pop("scores")
    with pytest.raises(ValueError, match=match):
        fit_live(mdp, traj, scores, **args)


class _Study:
    """The attributes the judge app's Study exposes to refit_summary."""

    def __init__(self, mdp, psi, true_reward, image):
        self.mdp, self.psi, self.true_reward = mdp, psi, true_reward
        self.height, self.width = H, W
        buf = io.BytesIO()
        Image.fromarray(image).save(buf, format="PNG")
        self.image_png = buf.getvalue()


def test_refit_summary_fits_one_row_per_score():
    import json

    from dmirl.judge.live import _STUDY_CACHE, refit_summary

    mdp, traj, v, Phi, R = _study()
    psi = np.array([sum(GAMMA ** t * Phi[s] for t, s in enumerate(tr)) for tr in traj])
    img = np.full((H * 10, W * 10, 3), 90, dtype=np.uint8)
    study = _Study(mdp, psi, R, img)
    ids = np.array([0, 1, 2, 3, 4, 5, 0, 1, 2])  # three trajectories scored twice
    vals = v[ids] + np.array([0, 0, 0, 0, 0, 0, 0.5, -0.5, 0.25])
    out = refit_summary(study, ids, vals, fit_number=4)
    s = out["summary"]
    json.dumps(s, allow_nan=False)
    w = np.linalg.lstsq(psi[ids], vals, rcond=None)[0]
    np.testing.assert_allclose(s["weights"], w, atol=1e-8)
    assert s["fitted"] and s["fit_number"] == 4 and (s["n_scores"], s["n_trajectories"]) == (9, 6)
    # half the largest spread between two scores of one trajectory (estimate_delta)
    assert s["bounds"]["delta_source"] == "repeats" and s["bounds"]["delta"] == 0.25
    assert s["residual_inf"] == pytest.approx(np.abs(psi[ids] @ w - vals).max())
    assert s["floor"] < s["f"] <= 1.0 and out["model"].coef_.shape == (K,)
    assert out["png"].startswith(b"\x89PNG") and "reference" in _STUDY_CACHE[study]
    empty = refit_summary(study, np.zeros(0, dtype=int), np.zeros(0))
    assert not empty["summary"]["fitted"] and "2 more needed" in empty["summary"]["note"]
    assert empty["png"].startswith(b"\x89PNG") and empty["model"] is None
    with pytest.raises(ValueError, match=r"trajectory: ids must lie in \[0, 12\)"):
        refit_summary(study, np.array([12]), np.array([1.0]))


def test_default_refit_is_the_door_default_ridge_loo_on_a_wide_pool():
    # more features than scores: the same choice as dmirl learn (ridge, alpha by LOO, Phi-std)
    rng = np.random.default_rng(3)
    Phi = rng.random((H * W, 20))
    mdp = dmirl.grid_mdp(H, W, Phi, GAMMA)
    traj = dmirl.rollout(mdp, "random", 6, 10, rng=rng)
    v = dmirl.true_scores(traj, Phi @ rng.normal(size=20), GAMMA)
    res = fit_live(mdp, traj, v, render=False)
    assert res.method == "ridge" and "by leave-one-out" in res.message
    ref = dmirl.DMIRLCV("ridge", feature_scale=Phi.std(axis=0)).fit(
        dmirl.discounted_feature_sums(traj, Phi, GAMMA), v)
    np.testing.assert_allclose(res.coef, ref.coef_, rtol=1e-10)
    assert fit_live(mdp, traj, v, render=False, method="l2").method == "l2"


@pytest.mark.parametrize("method", ["auto", "l2"])
def test_refit_summary_on_a_wide_pool_equals_the_unshared_fit_and_report(method):
    """The refit shares one RowDesign (groups from the trajectory ids, one Gram matrix)
    between the fit and the bound report: the same weights and report as the estimator
    and BoundReport.from_fit called alone, two ids with the same walk grouped too."""
    from dmirl.bounds import BoundReport
    from dmirl.estimators import recommended_estimator
    from dmirl.judge.live import _design_from_ids, refit_summary
    from dmirl.linalg import repeated_rows

    rng = np.random.default_rng(6)
    Phi = rng.random((H * W, 40))
    mdp = dmirl.grid_mdp(H, W, Phi, GAMMA)
    traj = dmirl.rollout(mdp, "random", 8, 10, rng=rng)
    psi = dmirl.discounted_feature_sums(traj, Phi, GAMMA)
    psi[7] = psi[2]  # the same walk under two ids
    ids = np.array([0, 1, 2, 3, 4, 5, 6, 7, 0, 1, 7, 3, 0])
    vals = psi[ids] @ rng.normal(size=40) + 0.1 * rng.standard_normal(ids.size)
    # the unshared path groups rows by a random projection, which can miss a repeat
    # (rounding differs by position in M); with this seed it finds all of them
    assert all(repeated_rows(X)[0].size == 7 for X in (psi[ids], psi[ids] / Phi.std(axis=0)))
    design = _design_from_ids(psi[ids], ids, psi)
    assert design.repeats[0].tolist() == [0, 1, 2, 3, 4, 5, 6]
    assert design.repeats[1].tolist() == [0, 1, 2, 3, 4, 5, 6, 2, 0, 1, 2, 3, 0]
    study = _Study(mdp, psi, Phi @ rng.normal(size=40), np.zeros((H, W, 3), np.uint8))
    s = refit_summary(study, ids, vals, method=method)["summary"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # rank deficiency, as the refit records
        est = recommended_estimator(Phi, ids.size, method).fit(psi[ids], vals)
    np.testing.assert_allclose(s["weights"], est.coef_, rtol=1e-10,
                               atol=1e-10 * np.abs(est.coef_).max())
    assert s["rank"] == est.rank_ and s["residual_inf"] == pytest.approx(est.residual_)
    rep = BoundReport.from_fit(est, psi[ids], vals, mdp).to_dict()
    assert rep["delta_source"] == s["bounds"]["delta_source"] == "repeats"
    for key, value in rep.items():
        if isinstance(value, float):
            assert s["bounds"][key] == pytest.approx(value, rel=1e-9), key
        elif not isinstance(value, list):
            assert s["bounds"][key] == value, key
