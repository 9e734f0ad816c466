"""Paired comparisons of active selection against random (worked cases and the published run)."""

import dataclasses
import itertools
import re
from pathlib import Path

import numpy as np
import pytest

from dmirl.cli import main
from dmirl.experiments.protocols import active_paired as P
from dmirl.experiments.protocols import active_selection as A

DOCS = Path(__file__).resolve().parents[3] / "docs"


def test_paired_interval_is_the_exact_bootstrap_quantile_on_all_resamples():
    # three trials: all 27 resamples, each once, are the exact bootstrap distribution
    a = np.array([3.0, 5.0, 10.0])
    b = np.array([2.0, 3.0, 4.0])
    idx = np.array(list(itertools.product(range(3), repeat=3)))
    means = sorted(np.mean([a[i] - b[i] for i in row]) for row in idx)
    mean, lo, hi = P.paired_difference(a, b, idx, level=0.5)
    assert mean == pytest.approx(3.0)
    assert lo == pytest.approx(np.quantile(means, 0.25))
    assert hi == pytest.approx(np.quantile(means, 0.75))


def test_pairing_removes_the_spread_between_trials():
    # trials differ a lot, the rule is exactly 0.01 better in every one: paired, no doubt
    rng = np.random.default_rng(0)
    b = rng.uniform(0.5, 1.0, 20)
    mean, lo, hi = P.paired_difference(b + 0.01, b, P.bootstrap_indices(20, 500, rng=1))
    assert mean == pytest.approx(0.01) and lo == pytest.approx(0.01) and hi == pytest.approx(0.01)


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="one shape"):
        P.paired_difference([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="level"):
        P.paired_difference([1.0], [1.0], level=1.0)
    with pytest.raises(ValueError, match="finite"):
        P.paired_difference([np.inf], [1.0])


def _hand_result():
    """Two pools' worth of hand-made curves: 3 trials, schedule 2..15, 20."""
    cfg = dataclasses.replace(A.load_active_config(), pools=("small",), levels=(0.0,),
                              strategies=("random", "idrl"), initial=2, single_until=15,
                              batch=5, max_scored=20, targets=(0.9,), trials=3)
    sched = cfg.schedule
    assert sched == tuple(range(2, 16)) + (20,)
    # random reaches 0.9 at 10, at 15 and never; idrl at 4, 4 and 20
    reach_r, reach_i = (10, 15, None), (4, 4, 20)
    rows = []
    for s, reach, top in (("random", reach_r, (0.95, 0.93, 0.80)),
                          ("idrl", reach_i, (0.96, 0.95, 0.91))):
        for t in range(3):
            for n in sched:
                f = top[t] if reach[t] is not None and n >= reach[t] else 0.5 + 0.001 * n
                rows.append(("small", 0.0, s, n, t, 100 + t, f))
    return A.ActiveResult(cfg, rows, {"floor": 0.3})


def test_report_rows_match_a_hand_count():
    res = _hand_result()
    rows = {(r["comparison"], r["n"]): r for r in P.paired_rows(res, n_boot=2000)}
    q = rows[("queries saved", None)]
    # never counts as max_scored + 1 = 21: savings 10-4, 15-4, 21-20
    assert q["mean"] == pytest.approx((6 + 11 + 1) / 3)
    assert (q["random_never"], q["rule_never"], q["trials"]) == (1, 0, 3)
    assert q["low"] <= q["mean"] <= q["high"] and q["low"] >= 1 and q["high"] <= 11
    g = rows[("f: rule at 15 - random at 20", 15)]
    # rule at 15: 0.96, 0.95, 0.5 + 0.015 (reaches only at 20); random at 20: 0.95, 0.93, 0.52
    assert g["mean"] == pytest.approx(((0.96 - 0.95) + (0.95 - 0.93) + (0.515 - 0.52)) / 3)
    e = rows[("f at equal n", 20)]
    assert e["mean"] == pytest.approx(((0.96 - 0.95) + (0.95 - 0.93) + (0.91 - 0.52)) / 3)
    md = P.paired_markdown(res)
    assert md.index("## Queries to threshold") < md.index("## f: rule at 15")
    assert "+6.0" in md and "1 / 0" in md


def test_published_paired_tables_come_from_the_published_rows(tmp_path):
    res = A.load_active_result(DOCS / "results")
    files = P.paired_files(res, command="dmirl reproduce active --from-results docs/results "
                                        "--out docs/results")
    text = {}
    for name, write in files.values():
        write(tmp_path / name)
        text[name] = (tmp_path / name).read_text(encoding="utf-8")
    for name, got in text.items():
        assert got == (DOCS / "results" / name).read_text(encoding="utf-8"), name
    # docs/active.md quotes the generated tables, not hand-typed numbers
    page = (DOCS / "active.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^\| pool \| eta \|.*?(?=\n\n|\n\Z)", text["active_paired.md"],
                        flags=re.S | re.M)
    quoted = [b for b in blocks if b in page]
    assert len(quoted) >= 3, "docs/active.md must quote the paired tables verbatim"


def test_from_results_needs_an_active_run(tmp_path):
    # a usage error is exit code 2
    assert main(["reproduce", "active", "--from-results", str(tmp_path),
                 "--out", str(tmp_path / "o")]) == 2
    assert main(["reproduce", "fig1c", "--from-results", str(tmp_path),
                 "--out", str(tmp_path / "o")]) == 2
