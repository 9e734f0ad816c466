"""Scales: parsing, the values they accept, and their errors."""

from __future__ import annotations

import pytest

from dmirl.judge.scale import Scale, parse_scale


def test_range_scale_values_and_checks():
    s = parse_scale("0:10:0.5")
    assert s.values == [i / 2 for i in range(21)]
    assert s.check(7.5) == 7.5 and s.check(10) == 10.0
    for bad, words in ((10.5, "outside"), (0.25, "step"), (float("nan"), "finite"),
                       ("5", "number"), (True, "number")):
        with pytest.raises(ValueError, match=words):
            s.check(bad)
    assert parse_scale("1:7").values == [1, 2, 3, 4, 5, 6, 7]
    assert parse_scale("0:1:0.1").check(0.3) == 0.3  # 3 * 0.1 in floating point


def test_labelled_points_and_likert():
    s = parse_scale("likert7")
    assert s.kind == "points" and s.values == [1, 2, 3, 4, 5, 6, 7]
    assert s.points[0][1] == "very bad"
    c = parse_scale("3=good,1=bad,2=fair")
    assert c.values == [1, 2, 3] and c.points[1] == (2.0, "fair")
    with pytest.raises(ValueError, match="points"):
        c.check(2.5)
    assert Scale.from_dict(c.to_dict()) == c


@pytest.mark.parametrize("text", ["", "10:0:1", "0:10:0", "0:10:3", "a:b", "1=x,1=y", "1=",
                                  "0:100000:1"])
def test_bad_scales_name_the_option(text):
    with pytest.raises(ValueError, match="--scale"):
        parse_scale(text)
