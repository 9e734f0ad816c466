"""The active-selection protocol: config, determinism, summaries, outputs (stand-in terrain)."""

import csv
import dataclasses
import json

import numpy as np
import pytest

from dmirl.cli import main
from dmirl.experiments.config import available_figures
from dmirl.experiments.protocols import active_selection as A


@pytest.fixture
def stand_in(install_stand_in, monkeypatch, tmp_path):
    monkeypatch.setenv("DMIRL_CACHE_DIR", str(tmp_path / "cache"))
    install_stand_in(big=True)


def _cfg(**kw):
    base = dict(trials=2, n_random=20, n_policies=1, per_policy=5, length=8,
                levels=(0.0, 2.0), single_until=5, max_scored=9, batch=2, n_samples=3)
    base.update(kw)
    return dataclasses.replace(A.load_active_config(), **base)


def test_shipped_config_is_the_documented_protocol_and_not_a_figure():
    cfg = A.load_active_config()
    assert cfg.levels == (0.0, 0.5, 2.0) and cfg.pools == ("small", "expanded")
    assert cfg.trials >= 20 and "random" in cfg.strategies and len(cfg.strategies) == 5
    assert cfg.schedule == tuple(range(2, 16)) + (20, 25, 30)
    assert "active" not in available_figures()
    q = cfg.quick_version()
    assert q.trials == 2 and q.pools == ("small",)


def test_bad_config_keys_are_named(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text('[selection]\nstrategies = ["random"]\nbogus = 1\n')
    with pytest.raises(ValueError, match=r"\[selection\]: unknown key\(s\) \['bogus'\]"):
        A.load_active_config(p)
    p.write_text('[selection]\nstrategies = ["greedy", "random"]\n')
    with pytest.raises(ValueError, match="strategy: must be one of"):
        A.load_active_config(p)


def test_rows_do_not_depend_on_jobs_and_curves_share_their_start(stand_in):
    cfg = _cfg()
    r1 = A.run_active(cfg, jobs=1)
    r2 = A.run_active(cfg, jobs=2)
    assert r1.rows == r2.rows
    assert len(r1.rows) == 2 * 2 * 5 * len(cfg.schedule) * 2  # pools levels rules n trials
    for p in cfg.pools:
        for lv in cfg.levels:
            first = {tuple(r1.f(p, lv, s)[:, 0]) for s in cfg.strategies}
            assert len(first) == 1  # the same initial picks for every rule
    assert all(0.0 <= r[6] <= 1.0 for r in r1.rows)


def test_needed_and_goal_summaries_match_a_hand_count():
    cfg = _cfg(strategies=("random", "idrl"), pools=("small",), levels=(0.0,))
    sched = cfg.schedule  # (2, 3, 4, 5, 7, 9)
    rows = []
    curves = {"random": [[0.5, 0.6, 0.7, 0.8, 0.9, 0.91], [0.5, 0.5, 0.5, 0.5, 0.5, 0.95]],
              "idrl": [[0.5, 0.92, 0.93, 0.96, 0.96, 0.97], [0.5, 0.6, 0.6, 0.6, 0.6, 0.6]]}
    for s, trials in curves.items():
        for t, fs in enumerate(trials):
            rows += [("small", 0.0, s, n, t, 0, f) for n, f in zip(sched, fs)]
    res = A.ActiveResult(cfg, rows, {"floor": 0.3})
    np.testing.assert_array_equal(res.needed("small", 0.0, "random", 0.9), [7, 9])
    np.testing.assert_array_equal(res.needed("small", 0.0, "idrl", 0.9), [3, np.inf])
    # f must stay above the target: a lucky early fit does not count
    np.testing.assert_array_equal(res.needed("small", 0.0, "idrl", 0.95), [5, np.inf])
    g = res.goal("small", 0.0, at=5, random_at=9)
    assert g["random"] == pytest.approx(0.93)
    assert g["rules"]["idrl"]["mean"] == pytest.approx(0.78) and not g["rules"]["idrl"]["met"]
    assert "1 never" in A.format_needed(res.needed("small", 0.0, "idrl", 0.9))
    # quantiles are data values: a count or "never", never an interpolation
    assert A.format_needed(np.array([5.0, 7, np.inf, np.inf])) == "7 [5, >30] (2 never)"


def test_cli_reproduce_active_quick_writes_outputs(stand_in, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["reproduce", "active", "--quick", "--trials", "1", "--out", str(out)])
    assert code == 0
    with open(out / "active.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == list(A.CSV_COLUMNS)
    assert {r[2] for r in rows[1:]} == set(A.load_active_config().strategies)
    meta = json.loads((out / "active.json").read_text())
    assert meta["config"]["trials"] == 1 and "goal" in meta
    md = (out / "active.md").read_text()
    assert "n to f >= 0.9" in md and "IDRL" in md
    assert (out / "active.png").stat().st_size > 10_000
    paired = (out / "active_paired.md").read_text()
    assert "## Queries to threshold" in paired and "IDRL" in paired
    assert (out / "active_paired.csv").read_text().startswith("pool,level,strategy,comparison")
    assert "active:" in capsys.readouterr().out
    back = A.load_active_result(out)
    assert back.rows == [tuple(r) for r in back.rows] and len(back.rows) == len(rows) - 1
    assert A.markdown_report(back, "x") == A.markdown_report(back, "x")
    assert back.f("small", 0.0, "random").shape[1] == len(back.config.schedule)
