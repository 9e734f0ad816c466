"""Every protocol's CSV is written one way: exact bytes, quoting, float repr, statistics."""

import math
import statistics

import numpy as np
import pytest

from dmirl.experiments.result import Result, cell_stats, csv_field, write_csv


def test_fields_quote_only_what_needs_it_and_keep_every_float_digit():
    assert [csv_field(x) for x in ("eta", "lasso, M-max", 'say "x"', np.int64(7), 3,
                                   np.float64(0.1) + 0.2, 2.0)] == \
        ["eta", '"lasso, M-max"', '"say ""x"""', "7", "3", "0.30000000000000004", "2.0"]


def test_a_result_writes_its_columns_and_rows_as_exact_bytes(tmp_path):
    class Toy(Result):
        columns = ("name", "n", "f")

    Toy(None, [("a,b", 1, 0.5), ("c", 2, 1 / 3)], {}).to_csv(tmp_path / "t.csv")
    assert (tmp_path / "t.csv").read_bytes() == \
        b'name,n,f\n"a,b",1,0.5\nc,2,0.3333333333333333\n'
    write_csv(tmp_path / "e.csv", ("x",), [])
    assert (tmp_path / "e.csv").read_bytes() == b"x\n"


def test_cell_stats_are_the_sample_mean_sd_and_standard_error():
    x = [0.2, 0.5, 0.9, 0.4]
    s = cell_stats(x)
    assert s["count"] == 4 and s["mean"] == pytest.approx(statistics.fmean(x))
    assert s["sd"] == pytest.approx(statistics.stdev(x))
    assert s["se"] == pytest.approx(statistics.stdev(x) / 2)
    assert cell_stats([0.7]) == dict(mean=0.7, sd=0.0, se=0.0, count=1)
    empty = cell_stats([])
    assert empty["count"] == 0 and all(math.isnan(empty[k]) for k in ("mean", "sd", "se"))
