"""Figure configs are data: TOML files parsed into validated frozen dataclasses."""

import dataclasses

import pytest

from dmirl.experiments import (
    ConfigError,
    ExperimentConfig,
    available_figures,
    load_config,
    parse_config,
)

MINIMAL = """
figure = "figx"
[judge]
condition = "eta"
levels = [0.0, 1.0]
[trajectories]
counts = {start = 5, stop = 9, step = 2}
"""


def test_shipped_figures_are_the_papers_four():
    assert available_figures("paper") == ("fig1b", "fig1c", "fig1d", "fig2c")
    assert available_figures("companion") == ("fig1d_estimators", "fig2c_estimators")


def test_fig1c_follows_the_paper():
    cfg = load_config("fig1c")
    assert cfg.terrain.features == "small" and cfg.estimator.method == "l2"
    assert cfg.judge.levels == (0.0, 0.25, 0.5, 1.0, 2.0)
    assert cfg.trajectories.counts == tuple(range(5, 31))
    assert cfg.trials.count == 20
    assert cfg.terrain.gamma == 0.95 and cfg.trajectories.length == 50
    assert {(t.level, t.n_trajectories) for t in cfg.paper} == {(2.0, 9), (0.0, 30)}


def test_fig1b_fig1d_fig2c_follow_the_paper():
    b, d, c = load_config("fig1b"), load_config("fig1d"), load_config("fig2c")
    assert b.judge.condition == "bins" and b.trajectories.counts == (30,)
    assert b.trials.count == 10 and max(b.judge.levels) == 200 and 5 in b.judge.levels
    assert b.x == "level" and b.band == "sd"
    for cfg in (d, c):
        assert cfg.terrain.features == "expanded"
        assert cfg.estimator.method == "lasso" and cfg.estimator.alpha == 1e-3
        assert cfg.judge.levels == (0.0, 0.25, 0.5, 2.0)
    assert c.terrain.split == "halves" and c.trajectories.demonstrators == "transfer"


def test_configs_are_frozen():
    cfg = load_config("fig1c")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.figure = "other"
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.terrain.gamma = 0.5


def test_load_config_from_a_path_and_count_ranges(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(MINIMAL)
    cfg = load_config(path)
    assert cfg.figure == "figx"
    assert cfg.trajectories.counts == (5, 7, 9)
    assert cfg.n_runs == 2 * 3 * cfg.trials.count


@pytest.mark.parametrize("text, key", [
    ('figure = "f"\ncolour = 3', "colour"),
    ('figure = "f"\n[estimator]\nmethod = "huber"', "estimator.method"),
    ('figure = "f"\n[terrain]\ngamma = 1.0', "terrain.gamma"),
    ('figure = "f"\n[trajectories]\ncounts = [5, 5]', "trajectories.counts"),
    ('figure = "f"\n[judge]\ncondition = "bins"\nlevels = [2.5]', "judge.levels"),
    ('figure = "f"\n[trajectories]\ndemonstrators = "transfer"', "terrain.split"),
    ('title = "no figure"', "figure"),
    ('figure = "f"\n[trials]\ncount = 0', "trials.count"),
])
def test_bad_configs_name_the_offending_key(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(path)


def test_unknown_figure_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="fig1c"):
        load_config("fig9z")


def test_quick_version_is_a_small_subset():
    cfg = load_config("fig1c")
    q = cfg.quick_version()
    assert q.n_runs < 20
    assert set(q.trajectories.counts) <= set(cfg.trajectories.counts)
    assert set(q.judge.levels) <= set(cfg.judge.levels)
    assert q.terrain == cfg.terrain and q.estimator == cfg.estimator


def test_quick_version_without_a_quick_section_keeps_first_and_last():
    cfg = parse_config({"figure": "f", "judge": {"levels": [0.0, 0.5, 2.0]},
                        "trajectories": {"counts": [5, 10, 30]}})
    q = cfg.quick_version()
    assert q.trajectories.counts == (5, 30) and q.judge.levels == (0.0, 2.0)
    assert q.trials.count == 2


def test_overrides_replace_terrain_trials_and_seed_only():
    cfg = load_config("fig1d")
    o = cfg.with_overrides(terrain="yell-meadow", trials=3, seed=7)
    assert (o.terrain.name, o.trials.count, o.trials.seed) == ("yell-meadow", 3, 7)
    assert o.terrain.features == cfg.terrain.features and o.judge == cfg.judge
    assert cfg.with_overrides() == cfg


def test_paper_target_relations():
    cfg = parse_config({"figure": "f", "paper": [
        {"level": 0, "value": 0.8, "relation": ">"},
        {"level": 0, "value": 0.8, "relation": "~"}]})
    gt, about = cfg.paper
    assert gt.met(0.81) and not gt.met(0.8)
    assert about.met(0.79) and not about.met(0.7)


def test_config_equality_is_by_value():
    assert load_config("fig1c") == load_config("fig1c")
    assert isinstance(load_config("fig1c"), ExperimentConfig)
