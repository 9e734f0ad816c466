"""The declarative parameter constraints of ``dmirl._validation``."""

import numbers

import numpy as np
import pytest

from dmirl._validation import (
    Hidden,
    InstanceOf,
    Interval,
    InvalidParameterError,
    Options,
    validate_parameters,
)


@pytest.mark.parametrize("constraint, good, bad, words", [
    (Interval(numbers.Real, 0, None, closed="left"), [0, 0.5, np.float32(2), 3],
     [-1e-300, np.inf, np.nan, True, "1", None], "a finite number >= 0"),
    (Interval(numbers.Real, 0, None, closed="neither"), [1e-300, 7], [0, 0.0, -1],
     "a finite number > 0"),
    (Interval(numbers.Real, 0, 1, closed="left"), [0, 0.999], [1, 1.0, -0.1],
     "a number in [0, 1)"),
    (Interval(numbers.Real, 0, 1, closed="right"), [1, 0.5], [0, 1.5], "a number in (0, 1]"),
    (Interval(numbers.Integral, 1, None), [1, np.int64(3)], [0, 2.0, True, np.float64(3)],
     "an integer >= 1"),
    (Interval(numbers.Integral, None, 3, closed="both"), [-5, 3], [4], "an integer <= 3"),
    (Options("a", "b"), ["a", "b"], ["c", None, 1], "one of ('a', 'b')"),
    (Options("auto", True, False), ["auto", True, False], [1, 0, 1.0, "True"],
     "one of ('auto', True, False)"),
    (Options("evidence"), ["evidence"], ["Evidence"], "'evidence'"),
    (InstanceOf(dict, "a mapping"), [{}], [[]], "a mapping"),
])
def test_constraints_accept_exactly_their_values_and_describe_them(constraint, good, bad,
                                                                   words):
    assert all(constraint.is_satisfied_by(x) for x in good)
    assert not any(constraint.is_satisfied_by(x) for x in bad)
    assert str(constraint) == words


def test_validate_parameters_names_the_first_bad_parameter_and_all_allowed_kinds():
    spec = {"a": [Interval(numbers.Real, 0, None, closed="left")],
            "b": [Options("x", "y"), "array-like", None],
            "c": [Hidden(Options("deprecated")), "boolean"],
            "d": "no_validation"}
    validate_parameters({"a": 1, "b": [1, 2], "c": "deprecated", "d": object()}, spec)
    validate_parameters({"a": 1, "b": None, "c": np.True_, "d": 1}, spec)
    with pytest.raises(InvalidParameterError,
                       match=r"^b: must be one of \('x', 'y'\) or an array or None, got 'z'$"):
        validate_parameters({"a": 0, "b": "z"}, spec)
    # the hidden sentinel is never offered in the message
    with pytest.raises(InvalidParameterError, match=r"^c: must be True or False, got 'no'$"):
        validate_parameters({"c": "no"}, spec)
    with pytest.raises(ValueError, match="e: has no declared constraint"):
        validate_parameters({"e": 1}, spec)


def test_long_values_are_cut_short_in_messages():
    with pytest.raises(InvalidParameterError) as info:
        validate_parameters({"a": "x" * 500}, {"a": [Options("y")]})
    assert len(str(info.value)) < 100 and str(info.value).endswith("...")
