"""The method comparison: same trajectories and judges as the figures, config, outputs."""

import csv
from pathlib import Path

import numpy as np
import pytest

import dmirl
from dmirl._outdir import MARKER, OutputError, read_marker
from dmirl.experiments import context, load_config, run, seeding
from dmirl.experiments.config import ConfigError
from dmirl.experiments.protocols import method_comparison as compare

DOCS = Path(__file__).resolve().parents[3] / "docs"


@pytest.fixture
def stand_in(install_stand_in):
    install_stand_in()


def _small_config(**proto_changes):
    raw = {
        "name": "test",
        "protocol": [
            dict(name="noise", figure="fig1c", levels=[0.0, 2.0], counts=[5, 8], trials=2),
            dict(name="bins", figure="fig1b", levels=[2, 5], counts=[8], trials=2),
            dict(name="transfer", figure="fig2c", features="small", levels=[0.0],
                 counts=[6, 9], trials=2),
        ],
        "method": [
            dict(name="DM-IRL l2", kind="dmirl", method="l2"),
            dict(name="MaxEnt", kind="maxent", l2=1e-2),
            dict(name="MaxEnt top half", kind="filtered_maxent", top_fraction=0.5, l2=1e-2),
            dict(name="BT", kind="bradley_terry"),
            dict(name="ordinal", kind="ordinal", n_classes=3),
        ],
    }
    return compare.parse_compare_config(raw)


@pytest.mark.parametrize("figure", ["fig1c", "fig2c"])
def test_trial_trajectories_come_round_robin_from_the_demonstrators_streams(stand_in, figure):
    cfg = load_config(figure)
    if figure == "fig2c":
        import dataclasses
        cfg = cfg.replace(terrain=dataclasses.replace(cfg.terrain, features="small"))
    ctx = context.build_context(cfg)
    ss = np.random.SeedSequence([seeding.trial_seed(cfg, 3), 0])
    traj = compare.trial_trajectories(ctx, 10, 7, ss)
    # by hand: demonstrator d draws its share from child d; trajectory j is its j // D-th
    demos = ctx.demonstrators
    D = len(demos)
    streams = np.random.SeedSequence(ss.entropy).spawn(D)
    per_demo = [dmirl.rollout(d.mdp, d.policy, len(range(i, 10, D)), 7,
                              rng=np.random.default_rng(streams[i])).to_padded()
                for i, d in enumerate(demos)]
    np.testing.assert_array_equal(traj.to_padded(),
                                  np.stack([per_demo[j % D][j // D] for j in range(10)]))
    # and the figures' visitation is theirs (up to the order of summing repeated states)
    Z = dmirl.discounted_visitation(traj, demos[0].mdp.n_states, 0.95)
    Z_ref = context.trial_visitation(ctx, 10, 7, 0.95, np.random.SeedSequence(ss.entropy))
    np.testing.assert_allclose(Z.toarray(), Z_ref.toarray(), rtol=1e-13)
    assert traj.actions is not None and len(traj) == 10


@pytest.mark.parametrize("proto", ["noise", "bins", "transfer"])
def test_dmirl_rows_equal_the_figure_runners_rows(stand_in, proto):
    """Same trajectories, same judges: DM-IRL l2 in compare gives the figures' f."""
    cfg = _small_config().select(protocols=[proto], methods=["DM-IRL l2"])
    res = compare.run_compare(cfg)
    exp = res.experiments[proto]
    ref = run(exp.replace(estimator=load_config("fig1c").estimator))
    mine = {(r[3], r[4], r[5]): r[7] for r in res.rows}
    theirs = {(r[2], r[3], r[4]): r[6] for r in ref.rows}
    assert mine.keys() == theirs.keys()
    for key, f in theirs.items():
        assert mine[key] == pytest.approx(f, abs=1e-12)


def test_every_method_runs_and_score_free_maxent_ignores_the_judge(stand_in):
    res = compare.run_compare(_small_config())
    methods = {r[1] for r in res.rows}
    assert methods == {"DM-IRL l2", "MaxEnt", "MaxEnt top half", "BT", "ordinal"}
    assert all(0.0 <= r[7] <= 1.0 for r in res.rows)
    # MaxEnt ignores scores: the same f at every level of a trial
    f0 = res.f_values("noise", "MaxEnt", 0.0, 8)
    f2 = res.f_values("noise", "MaxEnt", 2.0, 8)
    np.testing.assert_array_equal(f0, f2)
    # 3 protocols: 2 x 2 x 2 + 2 x 1 x 2 + 1 x 2 x 2 cells per method
    assert len(res.rows) == 5 * (8 + 4 + 4)
    assert res.method_fits["MaxEnt"] == 2 * 2 + 2 * 1 + 2 * 2


def test_filtered_maxent_rows_equal_a_direct_fit(stand_in):
    """The cache of kept sets changes nothing: refit one cell directly."""
    cfg = _small_config().select(protocols=["noise"], methods=["MaxEnt top half"])
    res = compare.run_compare(cfg)
    exp = res.experiments["noise"]
    ctx = context.build_context(exp)
    seed = seeding.trial_seed(exp, 1)
    traj = compare.trial_trajectories(ctx, 8, exp.trajectories.length,
                                      np.random.SeedSequence([seed, 0]))
    v_true = dmirl.true_scores(traj, ctx.train_reward, 0.95)
    v = dmirl.multiplicative_noise(v_true, 2.0, seeding.judge_noise_rng(seed, "eta", 2.0))[:5]
    from dmirl.baselines import ScoreFilteredMaxEnt
    est = ScoreFilteredMaxEnt(ctx.demonstrators[0].mdp, features=ctx.train_features,
                              top_fraction=0.5, alpha=1e-2).fit(traj.subset(np.arange(5)), v)
    f = dmirl.learning_score(ctx.eval_mdp, ctx.eval_reward, est.reward(ctx.eval_features))
    got = [r[7] for r in res.rows if r[3] == 2.0 and r[4] == 5 and r[5] == 1]
    assert got == [pytest.approx(f, abs=1e-6)]


@pytest.mark.slow
def test_jobs_do_not_change_the_rows(stand_in):
    cfg = _small_config().select(protocols=["bins"])
    a = compare.run_compare(cfg, jobs=1)
    b = compare.run_compare(cfg, jobs=2)
    assert a.rows == b.rows


def test_outputs_are_written_all_or_nothing(stand_in, tmp_path, monkeypatch):
    cfg = _small_config().select(protocols=["bins"], methods=["DM-IRL l2", "BT"])
    res = compare.run_compare(cfg)
    out = tmp_path / "cmp"
    paths = compare.write_compare_outputs(res, out, command="dmirl compare")
    with open(paths["csv"], newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == compare.COMPARE_COLUMNS
    assert len(rows) - 1 == len(res.rows)
    assert (out / "bins.png").stat().st_size > 0
    md = (out / "compare.md").read_text()
    assert "Bradley-Terry" not in md and "BT" in md and "dmirl compare" in md
    before = sorted(p.name for p in out.iterdir())

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(compare, "plot_protocol", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        compare.write_compare_outputs(res, out)
    assert sorted(p.name for p in out.iterdir()) == before
    assert [p.name for p in tmp_path.iterdir()] == ["cmp"]  # no temporary left over
    other = tmp_path / "other"
    other.mkdir()
    (other / "keep.txt").write_text("x")
    with pytest.raises(OutputError, match="not empty.*--force"):
        compare.write_compare_outputs(res, other)
    assert (other / "keep.txt").exists()


def _tree(root):
    """Every path under ``root`` (hidden ones too) -> its bytes, or None for a directory."""
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes())
            for p in sorted(root.rglob("*"))}


@pytest.fixture
def small_result(stand_in):
    cfg = _small_config().select(protocols=["bins"], methods=["DM-IRL l2", "BT"])
    return compare.run_compare(cfg)


@pytest.mark.parametrize("error", [RuntimeError("plot failed"),
                                   OSError(28, "No space left on device", "bins.png")])
def test_failed_write_leaves_the_tree_byte_for_byte(small_result, tmp_path, monkeypatch, error):
    out = tmp_path / "a" / "cmp"
    compare.write_compare_outputs(small_result, out, command="dmirl compare")
    assert read_marker(out) == {"command": "compare", "files": sorted(
        ["compare.csv", "compare.md", "compare.json", "bins.png"])}
    before = _tree(tmp_path)

    def boom(*a, **k):
        raise error

    monkeypatch.setattr(compare, "plot_protocol", boom)
    for target in (out, tmp_path / "new" / "nested" / "cmp"):  # replaced, and created
        with pytest.raises((RuntimeError, OutputError)) as info:
            compare.write_compare_outputs(small_result, target)
        if isinstance(error, OSError):
            assert info.type is OutputError and "nothing was changed" in str(info.value)
        assert _tree(tmp_path) == before  # no partial file, no temporary, no new parent


def test_unmarked_previous_output_is_replaced_anything_else_refused(small_result, tmp_path):
    old = tmp_path / "old"
    compare.write_compare_outputs(small_result, old)
    (old / MARKER).unlink()  # as written before compare marked its directory
    (old / "noise.png").write_bytes(b"stale")
    compare.check_output_dir(old)
    compare.write_compare_outputs(small_result, old)
    assert sorted(p.name for p in old.iterdir()) == sorted(
        [MARKER, "compare.csv", "compare.md", "compare.json", "bins.png"])
    (old / MARKER).unlink()
    (old / "notes.txt").write_text("mine")  # not only a comparison's files any more
    with pytest.raises(OutputError, match="not written by dmirl"):
        compare.check_output_dir(old)
    compare.write_compare_outputs(small_result, old, force=True)
    assert not (old / "notes.txt").exists()
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "compare.json").write_text("[1, 2]")  # a compare.json that is not one
    with pytest.raises(OutputError, match="not written by dmirl"):
        compare.check_output_dir(bad)
    with pytest.raises(OutputError, match="is a file"):
        compare.check_output_dir(bad / "compare.json")


def test_shipped_comparison_directory_may_be_regenerated(tmp_path):
    import shutil

    here = DOCS / "results_compare"
    marker = read_marker(here)
    assert marker["command"] == "compare"
    assert {p.name for p in here.iterdir() if p.name != MARKER} == set(marker["files"])
    compare.check_output_dir(here)  # accepted without --force
    copy = tmp_path / "results_compare"
    shutil.copytree(here, copy)
    (copy / MARKER).unlink()  # the directory as it was committed before the marker
    compare.check_output_dir(copy)


def test_shipped_config_parses_and_covers_the_protocols():
    cfg = compare.load_compare_config()
    assert [p.name for p in cfg.protocols] == ["noise", "bins", "transfer"]
    kinds = {m.kind for m in cfg.methods}
    assert kinds == {"dmirl", "maxent", "filtered_maxent", "bradley_terry", "ordinal"}
    noise = cfg.protocols[0].experiment()
    assert noise.figure == "fig1c" and noise.judge.levels == (0.0, 0.5, 2.0)
    assert noise.trajectories.counts[0] == 5 and noise.trajectories.counts[-1] == 30
    q = cfg.quick_version()
    assert all(p.trials == 2 for p in q.protocols)


@pytest.mark.parametrize("raw,msg", [
    ({"protocol": [], "method": []}, "missing required key 'name'"),
    ({"name": "x", "method": [{"name": "a", "kind": "dmirl"}]}, "at least one protocol"),
    ({"name": "x", "protocol": [{"name": "p", "figure": "fig1c"}],
      "method": [{"name": "a", "kind": "svm"}]}, "kind must be one of"),
    ({"name": "x", "protocol": [{"name": "p", "figure": "fig1c"}],
      "method": [{"name": "a", "kind": "maxent", "C": 1}]}, "unknown key"),
    ({"name": "x", "protocol": [{"name": "p", "figure": "fig1c", "bins": 3}],
      "method": [{"name": "a", "kind": "maxent"}]}, "unknown key"),
    ({"name": "x", "protocol": [{"name": "p", "figure": "fig1c"}],
      "method": [{"name": "a", "kind": "maxent", "protocols": ["q"]}]}, "unknown protocol"),
])
def test_bad_configs_name_the_key(raw, msg):
    with pytest.raises(ConfigError, match=msg):
        compare.parse_compare_config(raw)


def test_select_rejects_unknown_names():
    cfg = _small_config()
    with pytest.raises(ConfigError, match="unknown"):
        cfg.select(protocols=["nope"])
    with pytest.raises(ConfigError, match="unknown"):
        cfg.select(methods=["nope"])


def test_f_train_is_in_domain_f_for_the_transfer_protocol(stand_in):
    cfg = _small_config().select(protocols=["transfer", "bins"], methods=["DM-IRL l2"])
    res = compare.run_compare(cfg)
    exp = res.experiments["transfer"]
    ctx = context.build_context(exp)
    learner = context.learner_mdp(exp, ctx)
    assert learner.n_states == ctx.train_features.shape[0]
    assert learner is not ctx.eval_mdp
    seed = seeding.trial_seed(exp, 0)
    traj = compare.trial_trajectories(ctx, 9, exp.trajectories.length,
                                      np.random.SeedSequence([seed, 0]))
    M = dmirl.discounted_feature_sums(traj, ctx.train_features, 0.95)
    v = dmirl.true_scores(traj, ctx.train_reward, 0.95)
    w = dmirl.DMIRL(warn_rank=False).fit(M, v).coef_
    want = dmirl.learning_score(learner, ctx.train_reward, ctx.train_features @ w)
    row = [r for r in res.rows if r[0] == "transfer" and r[4] == 9 and r[5] == 0][0]
    assert row[8] == pytest.approx(want, abs=1e-9)
    assert all(r[7] == r[8] for r in res.rows if r[0] == "bins")


def test_published_comparison_records_the_directory_it_lives_in():
    """docs/results_compare's compare.md and compare.json name ``--out docs/results_compare``
    (where the files are), and docs/comparison.md quotes that command."""
    import json
    import shlex

    here = DOCS / "results_compare"
    command = json.loads((here / "compare.json").read_text(encoding="utf-8"))["command"]
    argv = shlex.split(command)
    assert argv[:2] == ["dmirl", "compare"]
    assert argv[argv.index("--out") + 1] == "docs/results_compare"
    assert f"Command: `{command}`" in (here / "compare.md").read_text(encoding="utf-8")
    page = (DOCS / "comparison.md").read_text(encoding="utf-8")
    assert f"\n{command}\n" in page and "--out docs/results/compare" not in page
