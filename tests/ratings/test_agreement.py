"""Agreement statistics against published worked examples, peer libraries and brute force."""

import itertools
import math
import warnings

import numpy as np
import pytest

from dmirl.ratings.agreement import (
    FewItemsWarning,
    Ratings,
    agreement_lines,
    agreement_summary,
    format_stat,
    icc,
    judge_bias,
    krippendorff_alpha,
    largest_crossed_subset,
    ratings_from_rows,
)

nan = np.nan

# Krippendorff (2011), "Computing Krippendorff's Alpha-Reliability", section C:
# 4 observers x 12 units with missing values; published interval alpha = 0.849.
KRIPPENDORFF_EXAMPLE = np.array([
    [1, 2, 3, 3, 2, 1, 4, 1, 2, nan, nan, nan],
    [1, 2, 3, 3, 2, 2, 4, 1, 2, 5, nan, 3],
    [nan, 3, 3, 3, 2, 3, 4, 2, 2, 5, 1, nan],
    [1, 2, 3, 3, 2, 4, 4, 1, 2, 5, 1, nan],
])

# Shrout & Fleiss (1979), Table 2: 6 targets x 4 judges; published Table 4:
# ICC(2,1) = .29, ICC(3,1) = .71, ICC(2,4) = .62, ICC(3,4) = .91.
SHROUT_FLEISS = np.array([
    [9, 2, 5, 8], [6, 1, 3, 2], [8, 4, 6, 8], [7, 1, 2, 6], [10, 5, 6, 9], [6, 2, 4, 7],
], dtype=float)


def _random_ratings(rng, nj, ni, p_missing):
    truth = rng.normal(5, 2, size=ni)
    X = truth[None] + rng.normal(0, 1, size=(nj, ni)) + rng.normal(0, 0.5, size=(nj, 1))
    X[rng.random((nj, ni)) < p_missing] = np.nan
    return X


def test_alpha_matches_krippendorffs_published_example():
    assert krippendorff_alpha(KRIPPENDORFF_EXAMPLE) == pytest.approx(0.849, abs=5e-4)


@pytest.mark.parametrize("seed", range(8))
def test_alpha_matches_krippendorff_package(seed):
    krippendorff = pytest.importorskip("krippendorff")
    rng = np.random.default_rng(seed)
    X = _random_ratings(rng, int(rng.integers(2, 7)), int(rng.integers(3, 40)), 0.4)
    # the package needs at least one pairable unit and some spread
    if (np.isfinite(X).sum(axis=0) >= 2).sum() < 2:
        X[:2, :2] = [[1.0, 2.0], [1.5, 3.0]]
    ours = krippendorff_alpha(X)
    ref = krippendorff.alpha(reliability_data=X, level_of_measurement="interval")
    assert ours == pytest.approx(ref, rel=1e-10, abs=1e-12)


def test_alpha_by_pairs_brute_force():
    # D_o and D_e written with explicit pairs, as in Krippendorff's definition
    rng = np.random.default_rng(3)
    X = _random_ratings(rng, 4, 15, 0.3)
    units = [X[:, i][np.isfinite(X[:, i])] for i in range(X.shape[1])]
    units = [u for u in units if u.size >= 2]
    n = sum(u.size for u in units)
    Do = sum(sum((a - b) ** 2 for a, b in itertools.permutations(u, 2)) / (u.size - 1)
             for u in units) / n
    allv = np.concatenate(units)
    De = sum((a - b) ** 2 for a, b in itertools.permutations(allv, 2)) / (n * (n - 1))
    assert krippendorff_alpha(X) == pytest.approx(1 - Do / De, rel=1e-12)


def test_alpha_undefined_cases_are_nan():
    assert math.isnan(krippendorff_alpha(np.array([[1.0, nan], [nan, 2.0]])))  # no overlap
    assert math.isnan(krippendorff_alpha(np.full((3, 4), 7.0)))  # no spread
    assert krippendorff_alpha(np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])) == 1.0


def test_icc_matches_shrout_fleiss_table():
    with pytest.warns(FewItemsWarning, match="6 items"):  # a block of 6 items is a rough guess
        res = icc(SHROUT_FLEISS.T)
    assert round(res.icc2_1, 2) == 0.29
    assert round(res.icc3_1, 2) == 0.71
    assert round(res.icc2_k, 2) == 0.62
    assert round(res.icc3_k, 2) == 0.91
    assert (res.n_judges, res.n_items) == (4, 6)


@pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::FutureWarning",
                            "ignore::dmirl.ratings.agreement.FewItemsWarning")
@pytest.mark.parametrize("seed", range(4))
def test_icc_matches_pingouin(seed):
    pg = pytest.importorskip("pingouin")
    import pandas as pd

    rng = np.random.default_rng(seed)
    X = _random_ratings(rng, int(rng.integers(2, 6)), int(rng.integers(3, 25)), 0.0)
    df = pd.DataFrame([(i, j, X[j, i]) for j in range(X.shape[0]) for i in range(X.shape[1])],
                      columns=["t", "r", "v"])
    ref = pg.intraclass_corr(df, targets="t", raters="r", ratings="v").set_index("Type")["ICC"]
    res = icc(X)
    assert res.icc2_1 == pytest.approx(ref["ICC(A,1)"], rel=1e-9)
    assert res.icc3_1 == pytest.approx(ref["ICC(C,1)"], rel=1e-9)
    assert res.icc2_k == pytest.approx(ref["ICC(A,k)"], rel=1e-9)
    assert res.icc3_k == pytest.approx(ref["ICC(C,k)"], rel=1e-9)


def _brute_force_block(have):
    nj = have.shape[0]
    best = (0, 0)
    for size in range(2, nj + 1):
        for J in itertools.combinations(range(nj), size):
            n_items = int(have[list(J)].all(axis=0).sum())
            if n_items >= 2:
                best = max(best, (size * n_items, n_items))
    return best


@pytest.mark.parametrize("seed", range(30))
def test_largest_crossed_subset_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    nj, ni = int(rng.integers(2, 7)), int(rng.integers(2, 25))
    X = np.where(rng.random((nj, ni)) < rng.uniform(0.3, 0.9), 1.0, nan)
    jj, ii, exact = largest_crossed_subset(X)
    cells, n_items = _brute_force_block(np.isfinite(X))
    assert exact
    assert (jj.size * ii.size, ii.size) == (cells, n_items)
    if cells:
        assert np.isfinite(X[np.ix_(jj, ii)]).all()


def test_icc_uses_the_crossed_block_and_none_without_one():
    X = _random_ratings(np.random.default_rng(0), 5, 12, 0.0)
    X[4, :] = nan
    X[4, 0] = 3.0  # a judge with one score cannot be in a 2-item block
    X[0, 5] = nan
    res = icc(X)
    assert 4 not in res.judges and (res.n_judges, res.n_items) == (4, 11)
    ref = icc(X[np.ix_(res.judges, res.items)])
    assert res.icc2_1 == ref.icc2_1
    assert icc(np.array([[1.0, nan], [nan, 2.0]])) is None
    with pytest.raises(ValueError, match="not fully crossed"):
        icc(X, block=([0, 4], [0, 1]))


def test_judge_bias_against_loops():
    rng = np.random.default_rng(5)
    X = _random_ratings(rng, 4, 20, 0.3)
    X[2] = 2.0 * X[2] + 1.0  # a judge on a stretched, shifted scale
    rows = judge_bias(X, judges=list("abcd"))
    for j, row in enumerate(rows):
        xs, cs = [], []
        for i in range(X.shape[1]):
            if not np.isfinite(X[j, i]):
                continue
            others = [X[o, i] for o in range(X.shape[0]) if o != j and np.isfinite(X[o, i])]
            if others:
                xs.append(X[j, i])
                cs.append(sum(others) / len(others))
        xs, cs = np.array(xs), np.array(cs)
        assert row.judge == "abcd"[j]
        assert row.n_scores == int(np.isfinite(X[j]).sum()) and row.n_shared == xs.size
        assert row.bias == pytest.approx(np.mean(xs - cs))
        assert row.spread == pytest.approx(np.std(xs - cs, ddof=1))
        assert row.scale == pytest.approx(np.polyfit(cs, xs, 1)[0])
        assert row.correlation == pytest.approx(np.corrcoef(cs, xs)[0, 1])
    assert rows[2].scale > 1.3 and rows[2].bias > 3


def test_judge_bias_without_shared_items_is_nan():
    rows = judge_bias(np.array([[1.0, nan], [nan, 2.0]]))
    assert all(r.n_shared == 0 and math.isnan(r.bias) for r in rows)
    assert [r.n_scores for r in rows] == [1, 1]


def test_ratings_from_rows_layout_and_duplicates():
    rows = [("ann", "t2", 3.0), ("bob", "t1", 4), {"judge": "ann", "trajectory": "t1",
                                                    "value": 5.5}]
    R = ratings_from_rows(rows)
    assert R.judges == ("ann", "bob") and R.items == ("t1", "t2")
    np.testing.assert_array_equal(R.values, [[5.5, 3.0], [4.0, nan]])
    assert R.n_scores == 3
    dup = rows + [("ann", "t2", 5.0)]
    with pytest.raises(ValueError, match="'ann' scored item 't2' 2 times"):
        ratings_from_rows(dup)
    assert ratings_from_rows(dup, duplicates="last").values[0, 1] == 5.0
    assert ratings_from_rows(dup, duplicates="mean").values[0, 1] == 4.0


@pytest.mark.parametrize("row, match", [
    (("a", "t", None), "real number"),
    (("a", "t", float("inf")), "not finite"),
    (("a", "t", float("nan")), "not finite"),
    (("a", "t"), r"expected \(judge, item, value\)"),
    ({"judge": "a", "value": 1.0}, "'item'"),
])
def test_ratings_from_rows_rejects_bad_rows(row, match):
    with pytest.raises(ValueError, match=match):
        ratings_from_rows([("b", "t", 1.0), row])


def test_bad_matrices_rejected():
    with pytest.raises(ValueError, match="ratings: expected an"):
        krippendorff_alpha(np.zeros(3))
    with pytest.raises(ValueError, match="infinite"):
        krippendorff_alpha(np.array([[1.0, np.inf], [1.0, 2.0]]))


def test_summary_is_strict_json_with_labels():
    import json

    R = ratings_from_rows([(j, i, float(v)) for j, row in zip("ABCD", SHROUT_FLEISS.T)
                           for i, v in zip("uvwxyz", row)])
    s = agreement_summary(R)
    json.dumps(s, allow_nan=False)
    assert s["icc"]["judges"] == list("ABCD") and s["icc"]["items"] == list("uvwxyz")
    assert round(s["icc"]["icc2_1"], 2) == 0.29
    assert s["n_pairable_items"] == 6 and s["alpha_note"] == ""
    empty = agreement_summary(Ratings(np.array([[1.0, nan], [nan, 2.0]]), ("a", "b"),
                                      ("x", "y")))
    json.dumps(empty, allow_nan=False)
    assert empty["alpha"] is None and "two judges" in empty["alpha_note"]
    assert empty["icc"] is None and empty["judges"][0]["bias"] is None


def test_summary_accepts_long_form_rows():
    rows = [(j, i, float(v)) for j, row in enumerate(SHROUT_FLEISS.T) for i, v in enumerate(row)]
    assert agreement_summary(rows) == agreement_summary(ratings_from_rows(rows))
    assert agreement_summary(rows + [(0, 0, 1.0)])["n_scores"] == 24  # the last score counts
    with pytest.raises(ValueError, match="scored item 0 2 times"):
        agreement_summary(rows + [(0, 0, 1.0)], duplicates="error")


def _sparse_study(seed=0, nj=21, ni=60, k=3):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(0, 1.5, ni), rng.normal(0, 0.7, nj)
    return [(int(j), int(i), float(np.clip(np.round(a[i] + b[j] + rng.normal() + 5), 0, 10)))
            for i in range(ni) for j in rng.choice(nj, k, replace=False)]


def test_summary_gives_icc_from_every_score_and_alpha_with_intervals():
    import json

    from dmirl.ratings.agreement import alpha_interval, icc_reml

    R = ratings_from_rows(_sparse_study())
    s = agreement_summary(R, n_boot=300, rng=5)
    json.dumps(s, allow_nan=False)
    m = icc_reml(R)
    assert s["icc_reml"]["icc_a1"] == m.icc_a1 and s["icc_reml"]["icc_a1_ci"] == list(m.icc_a1_ci)
    assert s["icc_reml"]["n_scores"] == 180 and s["icc_reml_note"] == ""
    rng = np.random.default_rng(5)  # the summary draws interval, then ordinal, from one seed
    ai = alpha_interval(R, "interval", n_boot=300, rng=rng)
    ao = alpha_interval(R, "ordinal", n_boot=300, rng=rng)
    assert s["alpha_ci"] == list(ai.ci) and s["alpha_ordinal_ci"] == list(ao.ci)
    assert s["alpha_ordinal"] == krippendorff_alpha(R, "ordinal")  # 11 values: discrete
    # 60 items with 3 scores each: the model's estimates are fine, the crossed block is not
    assert s["warnings"] == [f"ICC of the crossed block: rests on {s['icc']['n_items']} items "
                             "(fewer than 10); treat it as a rough guess (icc_reml uses every "
                             "score)"]
    assert agreement_summary(R, n_boot=300, rng=5) == s  # seeded: the same page twice
    cont = agreement_summary(R.values + np.random.default_rng(1).normal(0, 1e-3, R.values.shape),
                             n_boot=50)
    assert cont["alpha_ordinal"] is None  # continuous scores: no ordinal level


def test_summary_lists_few_item_warnings_instead_of_raising():
    rows = [("a", "x", 1.0), ("b", "x", 2.0), ("a", "y", 4.0), ("b", "y", 4.5),
            ("a", "z", 2.0), ("c", "z", 2.5), ("c", "w", 7.0)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = agreement_summary(rows, n_boot=50)
    assert any("3 items with 2+ scores" in w for w in s["warnings"])
    assert "warning: " in "\n".join(agreement_lines(s))


def test_format_stat_prints_dust_as_zero():
    assert format_stat(1.84e-16) == "0" and format_stat(-9e-13) == "0"
    assert format_stat(2e-12) == "2e-12" and format_stat(0.12345) == "0.123"
    assert format_stat(None) == "–" and format_stat(float("nan")) == "–" and format_stat(7) == "7"


def test_agreement_lines_show_intervals_and_zero_for_dust():
    s = agreement_summary(ratings_from_rows(_sparse_study(1)), n_boot=100)
    s["icc_reml"]["icc_a1_ci"][0] = 1.84e-16  # dust in a stored summary
    text = "\n".join(agreement_lines(s))
    lo, hi = s["icc_reml"]["icc_a1_ci"]
    assert f"ICC(A,1) {format_stat(s['icc_reml']['icc_a1'])} [0, {format_stat(hi)}]" in text
    assert f"interval {format_stat(s['alpha'])} [{format_stat(s['alpha_ci'][0])}," in text
    assert "e-16" not in text and "REML on all 180 scores" in text
    assert agreement_lines({}) == ["agreement: none yet"]


def test_summary_of_one_judge_says_why_and_shows_no_numbers():
    s = agreement_summary([("a", "x", 1.0), ("a", "y", 2.0), ("a", "z", 4.0)], n_boot=20)
    assert s["icc_reml"]["icc_a1"] is None and "one judge" in s["icc_reml_note"]
    assert s["alpha"] is None and s["warnings"] == []
    text = "\n".join(agreement_lines(s))
    assert "ICC: one judge only" in text and "alpha: no item has been scored by two" in text
