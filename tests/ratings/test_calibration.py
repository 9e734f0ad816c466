"""Calibration: per-judge maps checked against hand computations and a known truth."""

import numpy as np
import pytest

from dmirl.ratings.calibration import calibrate, calibrate_scores


def _affine_judges(rng, n_items=12, slopes=(1.0, 0.5, 2.0), shifts=(0.0, 3.0, -1.0)):
    truth = rng.uniform(0, 10, size=n_items)
    rows = [(f"j{j}", f"t{i:02d}", a * truth[i] + b)
            for j, (a, b) in enumerate(zip(slopes, shifts)) for i in range(n_items)]
    return truth, rows


def test_raw_consensus_is_the_plain_mean():
    rows = [("a", "x", 1.0), ("b", "x", 4.0), ("a", "y", 2.0), ("c", "x", 7.0),
            ("a", "x", 3.0)]  # a judge may score an item twice: both rows count
    cal = calibrate(rows)
    assert cal.items == ("x", "y")
    np.testing.assert_allclose(cal.consensus, [(1 + 4 + 7 + 3) / 4, 2.0])
    np.testing.assert_array_equal(cal.counts, [4, 1])
    np.testing.assert_array_equal(cal.values, [1.0, 4.0, 2.0, 7.0, 3.0])
    assert set(cal.rule) == {"identity"}


def test_zscore_removes_affine_judge_differences():
    truth, rows = _affine_judges(np.random.default_rng(0))
    cal = calibrate(rows, method="zscore")
    v = np.array([r[2] for r in rows])
    m, s = v.mean(), v.std()
    z = (truth - truth.mean()) / truth.std()
    # every judge is an increasing affine map of the truth, so all z-scores agree
    np.testing.assert_allclose(cal.consensus, m + s * z, atol=1e-10)
    np.testing.assert_allclose(cal.values, np.tile(m + s * z, 3), atol=1e-10)
    assert cal.values.mean() == pytest.approx(m) and cal.values.std() == pytest.approx(s)
    for j, (a, b) in enumerate(zip((1.0, 0.5, 2.0), (0.0, 3.0, -1.0))):
        vj = a * truth + b
        assert cal.slope[j] == pytest.approx(s / vj.std())
        assert cal.intercept[j] == pytest.approx(m - s * vj.mean() / vj.std())


def test_zscore_fallbacks():
    rows = [("a", "x", 1.0), ("a", "y", 3.0), ("b", "x", 9.0),  # b: one score
            ("c", "x", 5.0), ("c", "y", 5.0)]  # c: no spread
    cal = calibrate(rows, method="zscore")
    m = np.mean([1, 3, 9, 5, 5])
    rules = dict(zip(cal.judges, cal.rule))
    assert rules["b"].startswith("identity") and rules["c"].startswith("shift")
    assert cal.values[2] == 9.0
    np.testing.assert_allclose(cal.values[3:], [m, m])


def test_gold_fit_recovers_the_reference_scale():
    rng = np.random.default_rng(1)
    truth, rows = _affine_judges(rng)
    gold = {f"t{i:02d}": truth[i] for i in (0, 3, 7)}
    cal = calibrate(rows, method="gold", gold=gold)
    np.testing.assert_allclose(cal.consensus, truth, atol=1e-9)
    np.testing.assert_allclose(cal.slope, [1.0, 2.0, 0.5])
    np.testing.assert_allclose(cal.intercept, [0.0, -6.0, 0.5])
    np.testing.assert_array_equal(cal.n_gold, [3, 3, 3])
    assert set(cal.rule) == {"gold fit"}


def test_gold_fallbacks_shift_identity_and_reversed_judges():
    rows = [("one", "g1", 4.0), ("one", "t", 6.0),  # 1 gold item: shift by ref - score
            ("none", "t", 2.0),  # no gold: identity
            ("flat", "g1", 5.0), ("flat", "g2", 5.0), ("flat", "t", 1.0),  # gold all alike
            ("rev", "g1", 8.0), ("rev", "g2", 2.0), ("rev", "t", 5.0)]  # reversed
    gold = {"g1": 1.0, "g2": 7.0}
    cal = calibrate(rows, method="gold", gold=gold)
    r = dict(zip(cal.judges, cal.rule))
    assert r["one"] == "shift: fewer than 2 gold items"
    assert r["none"] == "identity: no gold items"
    assert r["flat"] == "shift: gold scores all equal"
    assert r["rev"] == "gold fit (non-positive slope)"
    np.testing.assert_allclose(cal.values[:3], [1.0, 3.0, 2.0])
    np.testing.assert_allclose(cal.values[3:6], [5 - 1, 5 - 1, 1 - 1])  # mean(ref - x) = -1
    np.testing.assert_allclose(cal.values[6:], [1.0, 7.0, 4.0])  # line through both golds


def test_scores_for_lines_up_with_a_trajectory_order():
    cal = calibrate([("a", 2, 1.0), ("b", 2, 3.0), ("a", 0, 5.0)])
    np.testing.assert_array_equal(cal.scores_for([0, 1, 2]), [5.0, np.nan, 2.0])
    assert cal.judge_table()[0] == {"judge": "a", "slope": 1.0, "intercept": 0.0,
                                    "rule": "identity", "n_gold": 0}


@pytest.mark.parametrize("kwargs, rows, match", [
    ({"method": "median"}, [("a", "x", 1.0)], "method: must be one of"),
    ({"method": "gold"}, [("a", "x", 1.0)], "gold: method='gold' needs"),
    ({"method": "gold", "gold": {"x": "high"}}, [("a", "x", 1.0)], "not a number"),
    ({}, [], "no scores"),
    ({}, [("a", "x", "skip")], r"rows\[0\]: value must be a real number"),
    ({}, [("a", "x", float("nan"))], "finite"),
])
def test_bad_input_is_named(kwargs, rows, match):
    with pytest.raises(ValueError, match=match):
        calibrate(rows, **kwargs)


def test_calibrate_scores_on_parallel_arrays():
    from dmirl.ratings.calibration import calibrate_scores

    truth, rows = _affine_judges(np.random.default_rng(2))
    judges = [r[0] for r in rows]
    values = np.array([r[2] for r in rows])
    z, note = calibrate_scores(judges, values, "zscore", scale=(0.0, 1.0))
    np.testing.assert_allclose(z, calibrate(rows, method="zscore").values)
    assert note.startswith("zscore: 3 judges zscore") and "outside [0, 1]" in note
    ref = np.full(values.size, np.nan)
    gold_rows = [i for i, r in enumerate(rows) if r[1] in ("t00", "t05")]
    ref[gold_rows] = truth[[int(rows[i][1][1:]) for i in gold_rows]]
    g, note = calibrate_scores(judges, values, "gold", gold_reference=ref)
    np.testing.assert_allclose(g, np.tile(truth, 3), atol=1e-9)
    assert note == "gold: 3 judges gold fit"
    raw, note = calibrate_scores(judges, values, "gold", gold_reference=np.full(values.size,
                                                                                np.nan))
    np.testing.assert_array_equal(raw, values) and "no gold items" in note
    assert calibrate_scores([], [], "zscore")[0].size == 0
    with pytest.raises(ValueError, match="gold_reference: method='gold' needs"):
        calibrate_scores(judges, values, "gold")
    with pytest.raises(ValueError, match="values: expected one value per judge label"):
        calibrate_scores(judges[:3], values, "raw")


# -- the rater model --------------------------------------------------------------------


def _biased_panel(seed=0):
    """Three judges with their own offset and stretch; judge 2 sees only the better half."""
    rng = np.random.default_rng(seed)
    truth = rng.normal(size=40)
    order = np.argsort(truth)
    seen = {0: np.arange(40), 1: np.arange(40), 2: order[20:]}
    bias = {0: (0.0, 1.0), 1: (3.0, 2.0), 2: (-2.0, 0.5)}
    rows = []
    for j, items in seen.items():
        a, b = bias[j]
        for i in items:
            rows.append((f"j{j}", int(i), a + b * truth[i] + rng.normal(0, 0.02)))
    return rows, truth, bias


def test_model_calibration_undoes_offsets_and_stretches_zscore_cannot():
    from scipy.stats import pearsonr

    rows, truth, bias = _biased_panel()
    model = calibrate(rows, method="model")
    z = calibrate(rows, method="zscore")
    # every judge's calibrated values lie on one line against the truth
    cal = np.array(model.values)
    t = np.array([truth[r[1]] for r in rows])
    assert pearsonr(cal, t).statistic > 0.999
    assert pearsonr(np.array(z.values), t).statistic < 0.99  # judge 2 saw only good items
    # slopes undo the stretches (up to the common map)
    np.testing.assert_allclose(model.slope / model.slope[0],
                               [1.0, 1 / 2.0, 1 / 0.5], rtol=0.05)
    assert set(model.rule) == {"rater model"}


def test_calibrate_scores_model_needs_the_items():
    rows, _, _ = _biased_panel()
    judges = [r[0] for r in rows]
    values = [r[2] for r in rows]
    with pytest.raises(ValueError, match="items: method='model' needs the item"):
        calibrate_scores(judges, values, "model")
    out, note = calibrate_scores(judges, values, "model", items=[r[1] for r in rows])
    np.testing.assert_allclose(out, calibrate(rows, method="model").values)
    assert note.startswith("model: 3 judges rater model")
