"""``dmirl bench --quick``: runs, writes its three files, and the rater model wins on
biased raters where it should."""

import csv
import json

import numpy as np

from dmirl.cli import main
from dmirl.experiments.protocols.rating_bench import METHODS, BenchConfig, run_bench


def test_quick_bench_writes_csv_json_and_markdown(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main(["bench", "--quick", "--seeds", "1", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "bench.csv", encoding="utf-8")))
    assert len(rows) == 2 * 2 * len(METHODS)  # tasks x budgets x methods, one seed
    assert {r["method"] for r in rows} == set(METHODS)
    for r in rows:
        assert 0.0 <= float(r["regret"]) <= 1.0 + 1e-9
        assert 0.0 <= float(r["epic"]) <= 1.0
        assert -1.0 <= float(r["tau"]) <= 1.0
    meta = json.loads((out / "bench.json").read_text())
    assert meta["n_fits"] == len(rows)
    assert set(meta["fit_seconds_by_method"]) == set(METHODS)
    # the CSV depends on the seed only: a second run writes the same bytes
    again = tmp_path / "again"
    assert main(["bench", "--quick", "--seeds", "1", "--out", str(again)]) == 0
    assert (again / "bench.csv").read_bytes() == (out / "bench.csv").read_bytes()
    md = (out / "bench.md").read_text()
    assert "## Regret 1 - f" in md and "| grid | affine | 30 |" in md
    assert "wrote" in capsys.readouterr().out


def test_rater_model_beats_pooled_bayes_on_affine_raters_by_epic():
    rows = run_bench(BenchConfig(tasks=("grid",), raters=("affine",), budgets=(30,),
                                 methods=("bayes", "raters"), seeds=3))
    epic = {m: np.median([r["epic"] for r in rows if r["method"] == m])
            for m in ("bayes", "raters")}
    assert epic["raters"] < 0.5 * epic["bayes"]


def test_bad_seeds_are_a_usage_error(tmp_path, capsys):
    assert main(["bench", "--quick", "--seeds", "0", "--out", str(tmp_path / "b")]) == 2
    assert "--seeds: must be a positive integer" in capsys.readouterr().err
