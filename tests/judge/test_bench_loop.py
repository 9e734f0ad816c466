"""benchmarks/bench_loop.py's pure parts: its intervals, and the loop arm's strategy as the
app's assignment calls it."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_loop.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_loop", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_t_interval_matches_scipys_one_sample_t_interval(bench):
    x = np.random.default_rng(0).normal(0.3, 0.1, size=10)
    m, lo, hi = bench.t_interval(x)
    ci = stats.ttest_1samp(x, 0.0).confidence_interval(0.95)
    assert m == pytest.approx(x.mean())
    assert (lo, hi) == pytest.approx((ci.low, ci.high))


def test_paired_interval_matches_scipys_paired_t_interval_and_drops_nan_pairs(bench):
    rng = np.random.default_rng(1)
    b = rng.uniform(0.5, 0.9, size=8)
    a = b + rng.normal(0.05, 0.02, size=8)  # correlated: the paired interval is narrow
    ci = stats.ttest_rel(a, b).confidence_interval(0.95)
    m, lo, hi = bench.paired_interval(a, b)
    assert m == pytest.approx(np.mean(a - b))
    assert (lo, hi) == pytest.approx((ci.low, ci.high))
    assert lo > 0  # the unpaired spread of b (0.4) would cover zero
    a2, b2 = np.append(a, np.nan), np.append(b, 0.7)
    assert bench.paired_interval(a2, b2) == pytest.approx((m, lo, hi))
    assert np.isnan(bench.t_interval([0.5])[1])
    with pytest.raises(ValueError, match="one value per seed"):
        bench.paired_interval(a, b[:3])


def test_newest_first_hands_out_the_newest_items_through_the_assigner(bench, tmp_path):
    """The app hands a strategy the claimable items in id order, then the scored ones;
    NewestFirst relies on it to serve the loop's items (the highest ids) first."""
    pytest.importorskip("sqlalchemy")
    from dmirl.judge.assignment import Assigner
    from dmirl.judge.study import Study

    from .conftest import make_study

    st = make_study(str(tmp_path / "s.sqlite"), n=8, k=1)
    study = Study(st)
    jid, _ = st.add_judge("j")
    a = Assigner(st, study.psi, 600.0, 8, strategy=bench.NewestFirst(), rng=0)
    got = []
    for i in range(4):
        claim = a.next_claim(jid, float(i)).claim
        got.append(claim.trajectory_id)
        st.submit_score(jid, claim.trajectory_id, 5.0, f"c{i}", float(i))
    assert got == [7, 6, 5, 4]
    st.close()
