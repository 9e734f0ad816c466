"""Comparison figures ([[variants]]): every estimator on the same trajectories and scores."""

import numpy as np
import pytest
from test_figures import StandInTerrain

from dmirl.estimators import DMIRL
from dmirl.experiments import (
    COMPARISON_CSV_COLUMNS,
    ConfigError,
    build_context,
    load_config,
    parse_config,
    read_csv,
    run,
    write_outputs,
)
from dmirl.experiments.context import context_feature_scale, trial_visitation
from dmirl.experiments.seeding import trial_seed
from dmirl.scaling import feature_scale
from dmirl.trajectories import visitation_feature_sums

VARIANTS = [
    {"label": "lasso M-max", "method": "lasso", "column_scaling": "max", "alpha": 1e-3},
    {"label": "lasso Phi-std", "method": "lasso", "feature_scale": "std", "alpha": 1e-3},
    {"label": "l2 Phi-std", "method": "l2", "feature_scale": "std"},
    {"label": "l2 Phi-std again", "method": "l2", "feature_scale": "std"},
    {"label": "ridge LOO", "method": "ridge", "feature_scale": "std", "cv": True},
    {"label": "l2 Phi-std (train+eval)", "method": "l2", "feature_scale": "std",
     "scale_states": "train+eval"},
]


def _config(split="none", demonstrators="random"):
    return parse_config({
        "figure": "cmp", "terrain": {"name": "stand-in", "gamma": 0.9, "split": split,
                                     "features": "expanded"},
        "trajectories": {"counts": [4, 9], "length": 10, "demonstrators": demonstrators},
        "judge": {"condition": "eta", "levels": [0.0, 1.0]},
        "trials": {"count": 2, "seed": 3}, "variants": VARIANTS})


@pytest.fixture(scope="module")
def terrain():
    return StandInTerrain()


def test_every_variant_is_fitted_on_the_same_trajectories_and_scores(terrain):
    cfg = _config()
    res = run(cfg, terrain=terrain, progress=False)
    assert len(res.rows) == cfg.n_runs == 6 * 2 * 2 * 2
    f = {(r[7], r[2], r[3], r[4]): r[6] for r in res.rows}
    # two identical estimators under two labels give identical f on every cell
    for (label, lv, n, t), value in f.items():
        if label == "l2 Phi-std":
            assert f[("l2 Phi-std again", lv, n, t)] == value
    # and a row recomputed by hand (trajectories of the trial seed, scaling from Phi)
    ctx = build_context(cfg, terrain)
    seed = trial_seed(cfg, 0)
    Z = trial_visitation(ctx, 9, 10, 0.9, np.random.SeedSequence([seed, 0]))
    M = visitation_feature_sums(Z, ctx.train_features)
    v = Z @ ctx.train_reward
    s = feature_scale(ctx.train_features, "std")
    np.testing.assert_allclose(context_feature_scale(ctx, "std"), s)
    w = DMIRL("l2", feature_scale=s, warn_rank=False).fit(M[:4], v[:4]).coef_
    import dmirl
    expected = dmirl.learning_score(ctx.eval_mdp, ctx.eval_reward,
                                    np.asarray(ctx.eval_features, np.float64) @ w)
    assert f[("l2 Phi-std", 0.0, 4, 0)] == pytest.approx(float(expected), abs=1e-9)


def test_scale_over_training_or_all_states_differs_only_with_transfer(terrain):
    same = run(_config(), terrain=terrain, progress=False)
    f = {(r[7], r[2], r[3], r[4]): r[6] for r in same.rows}
    for (label, lv, n, t), value in f.items():
        if label == "l2 Phi-std":
            assert f[("l2 Phi-std (train+eval)", lv, n, t)] == value
    ctx = build_context(_config("halves"), terrain)
    train = context_feature_scale(ctx, "std", "train")
    both = context_feature_scale(ctx, "std", "train+eval")
    np.testing.assert_allclose(train, feature_scale(ctx.train_features, "std"))
    np.testing.assert_allclose(both, feature_scale(
        np.vstack([ctx.train_features, ctx.eval_features]).astype(np.float64), "std"),
        rtol=1e-6)
    assert not np.allclose(train, both)


def test_outputs_have_the_estimator_column_and_read_back(terrain, tmp_path):
    cfg = _config()
    res = run(cfg, terrain=terrain, progress=False)
    paths = write_outputs(res, tmp_path)
    header = paths["csv"].read_text().splitlines()[0]
    assert tuple(header.split(",")) == COMPARISON_CSV_COLUMNS
    assert read_csv(paths["csv"]) == res.rows
    md = paths["md"].read_text()
    for v in VARIANTS:
        assert f"| {v['label']} |" in md
    assert paths["png"].stat().st_size > 0


def test_shipped_companions_and_bad_variants():
    for name, of in (("fig1d_estimators", "fig1d"), ("fig2c_estimators", "fig2c")):
        cfg = load_config(name)
        assert cfg.companion_of == of and len(cfg.variants) >= 8
        labels = [v.label for v in cfg.variants]
        assert any("M-max" in x for x in labels) and any("Phi-std" in x for x in labels)
    with pytest.raises(ConfigError, match="labels must be distinct"):
        parse_config({"figure": "x", "variants": [{"label": "a"}, {"label": "a"}]})
    with pytest.raises(ConfigError, match=r"\[\[variants\]\] #0: .*feature_scale"):
        parse_config({"figure": "x", "variants": [{"feature_scale": "centred"}]})
    with pytest.raises(ConfigError, match="cv: needs a penalised method"):
        parse_config({"figure": "x", "estimator": {"method": "l2", "cv": True}})
