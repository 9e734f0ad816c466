"""Every published CSV under docs/results/ and docs/results_compare/ comes back from
the command that wrote it (docs/RESULTS.md, docs/comparison.md, docs/active.md), byte
for byte: a change of seeding, order, formatting or arithmetic shows up here.

The paper's four figures and their two companions are regenerated whole (a companion's
sensitive LASSO fits show a change in the last bits of one trial's features). The
yell-meadow companion, the comparison and active selection cost minutes more on two
cores, so by default they run a subset of their trials (``--trials K``; a trial's rows
do not depend on how many trials run) and the test compares exactly those rows;
``DMIRL_REGENERATE_ALL=1`` regenerates every file whole.
"""

import csv
import os
from pathlib import Path

import pytest

from dmirl.cli import main

pytestmark = pytest.mark.slow

DOCS = Path(__file__).resolve().parents[2] / "docs"
FULL = os.environ.get("DMIRL_REGENERATE_ALL") == "1"

#: run -> (the command's arguments before --jobs/--out, trials of a subset run or None,
#: published CSVs (relative to docs/) -> the file the command writes)
RUNS = {
    "paper": (["reproduce", "all"], None,
              {f"results/{f}.csv": f"{f}.csv" for f in ("fig1b", "fig1c", "fig1d", "fig2c")}),
    "fig1d_estimators": (["reproduce", "fig1d_estimators"], None,
                         {"results/fig1d_estimators.csv": "fig1d_estimators.csv"}),
    "fig2c_estimators": (["reproduce", "fig2c_estimators"], None,
                         {"results/fig2c_estimators.csv": "fig2c_estimators.csv"}),
    "yell-meadow": (["reproduce", "fig1d_estimators", "--terrain", "yell-meadow"], 3,
                    {"results/yell-meadow/fig1d_estimators.csv": "fig1d_estimators.csv"}),
    "compare": (["compare", "--terrain", "yell-road"], 4,
                {"results_compare/compare.csv": "compare.csv"}),
    "active": (["reproduce", "active"], 3, {"results/active.csv": "active.csv"}),
}

def _rows(text: str, trials=None) -> tuple:
    """``(header, lines)`` of a CSV's text, the lines of the first ``trials`` trials only."""
    header, *lines = text.split("\n")
    assert lines and lines[-1] == "", "a CSV ends with one newline"
    lines = lines[:-1]
    if trials is not None:
        col = header.split(",").index("trial")
        lines = [line for line in lines if int(next(csv.reader([line]))[col]) < trials]
    return header, lines


@pytest.mark.parametrize("run", sorted(RUNS))
def test_published_csvs_are_regenerated_byte_for_byte(run, tmp_path):
    argv, trials, files = RUNS[run]
    trials = None if FULL else trials
    out = tmp_path / "out"
    extra = [] if trials is None else ["--trials", str(trials)]
    assert main([*argv, *extra, "--jobs", "2", "--out", str(out)]) == 0
    problems = []
    for published, written in files.items():
        want_header, want = _rows((DOCS / published).read_text(encoding="utf-8"), trials)
        text = (out / written).read_text(encoding="utf-8")
        got_header, got = _rows(text, None)
        assert want and got_header == want_header, published
        expected = "\n".join([want_header, *want]) + "\n"
        if text.encode() != expected.encode():
            bad = next((i for i, (a, b) in enumerate(zip(got + [""], want + [""]))
                        if a != b), 0)
            problems.append(f"{published}: {len(got)} rows vs {len(want)}; first "
                            f"difference at row {bad}:\n  got  {got[bad:bad + 1]}\n"
                            f"  want {want[bad:bad + 1]}")
    assert not problems, "\n".join(problems)
