"""``dmirl bench``: a tiny run writes every file, and the rater model wins on biased
raters where it should. (The whole ``--quick`` run takes a minute or more on 2 cores:
these use two small tasks.)"""

import csv
import json

import numpy as np

from dmirl.cli import main
from dmirl.experiments.protocols.rating_bench import METHODS, BenchConfig, run_bench

TINY = ["bench", "--quick", "--seeds", "1", "--tasks", "chain,junction"]


def test_tiny_bench_writes_csv_json_markdown_and_figures(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main(TINY + ["--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "bench.csv", encoding="utf-8")))
    assert len(rows) == 2 * 2 * len(METHODS)  # tasks x budgets x methods, one seed
    assert {r["method"] for r in rows} == set(METHODS)
    for r in rows:
        assert 0.0 <= float(r["regret"]) <= 1.0 + 1e-9
        assert 0.0 <= float(r["epic"]) <= 1.0
        assert -1.0 <= float(r["tau"]) <= 1.0
    thr = list(csv.DictReader(open(out / "bench_thresholds.csv", encoding="utf-8")))
    assert len(thr) == 2 * len(METHODS) and {"q0.1", "q0.05"} <= set(thr[0])
    paired = list(csv.DictReader(open(out / "bench_paired.csv", encoding="utf-8")))
    assert {p["method"] for p in paired} == set(METHODS) - {"dmirl"}
    meta = json.loads((out / "bench.json").read_text())
    assert meta["n_fits"] == len(rows)
    assert set(meta["fit_seconds_by_method"]) == set(METHODS)
    assert set(meta["targets"]["ratio"]) == {"bayes", "dmirl"}
    for png in ("bench_regret_affine.png", "bench_ranks.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    # the CSVs depend on the seed only: a second run writes the same bytes
    again = tmp_path / "again"
    assert main(TINY + ["--no-figures", "--out", str(again)]) == 0
    for name in ("bench.csv", "bench_thresholds.csv", "bench_paired.csv"):
        assert (again / name).read_bytes() == (out / name).read_bytes()
    assert not (again / "bench_ranks.png").exists()
    md = (out / "bench.md").read_text()
    assert "## Regret 1 - f" in md and "| junction | affine | 30 |" in md
    assert "## Rated walks to reach regret 0.05" in md and "## Targets" in md
    assert "wrote" in capsys.readouterr().out


def test_rater_model_beats_pooled_bayes_on_affine_raters_by_epic():
    rows = run_bench(BenchConfig(tasks=("chain",), raters=("affine",), budgets=(30,),
                                 methods=("bayes", "raters"), seeds=3))
    epic = {m: np.median([r["epic"] for r in rows if r["method"] == m])
            for m in ("bayes", "raters")}
    assert epic["raters"] < 0.5 * epic["bayes"]


def test_bad_options_are_usage_errors(tmp_path, capsys):
    assert main(["bench", "--quick", "--seeds", "0", "--out", str(tmp_path / "b")]) == 2
    assert "--seeds: must be a positive integer" in capsys.readouterr().err
    assert main(["bench", "--tasks", "chain,moon", "--out", str(tmp_path / "b")]) == 2
    assert "--tasks: unknown moon" in capsys.readouterr().err
    assert main(["bench", "--jobs", "0", "--out", str(tmp_path / "b")]) == 2
    assert "--jobs" in capsys.readouterr().err
    assert main(["bench", "--scheduler", "tcp://x:1", "--out", str(tmp_path / "b")]) == 2
    assert "--scheduler" in capsys.readouterr().err


def test_chunks_merge_into_the_run_of_all_seeds(tmp_path, capsys):
    tiny = ["bench", "--quick", "--tasks", "junction", "--no-figures"]
    assert main(tiny + ["--seeds", "2", "--out", str(tmp_path / "all")]) == 0
    assert main(tiny + ["--seeds", "1", "--out", str(tmp_path / "a")]) == 0
    assert main(tiny + ["--seeds", "1", "--first-seed", "1", "--out", str(tmp_path / "b")]) == 0
    merged = tmp_path / "merged"
    assert main(["bench", "--no-figures", "--from-results",
                 f"{tmp_path / 'a'},{tmp_path / 'b'}", "--out", str(merged)]) == 0
    for name in ("bench_thresholds.csv", "bench_paired.csv"):
        assert (merged / name).read_bytes() == (tmp_path / "all" / name).read_bytes()
    assert sorted(open(merged / "bench.csv").readlines()) == \
        sorted(open(tmp_path / "all" / "bench.csv").readlines())
    assert main(["bench", "--from-results", f"{tmp_path / 'a'},{tmp_path / 'a'}",
                 "--out", str(tmp_path / "x")]) == 2
    assert "repeats (raters, seed) [('affine', 0)]" in capsys.readouterr().err
