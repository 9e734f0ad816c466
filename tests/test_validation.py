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


def test_a_frozen_pool_is_checked_once_and_anything_writable_every_time(monkeypatch, tmp_path):
    import dmirl._validation as V

    calls = []
    real = V.check_finite
    monkeypatch.setattr(V, "check_finite", lambda a, n: (calls.append(n), real(a, n)))
    Phi = np.ones((4, 3), dtype=np.float32)
    Phi.setflags(write=False)
    for _ in range(3):
        assert V.as_features(Phi, "Phi", keep_float32=True) is Phi
    assert calls == ["Phi"]  # frozen: read once
    # a read-only view of a writable array is not frozen: its base can change under it
    base = np.ones((4, 3))
    view = base.view()
    view.setflags(write=False)
    assert not V.is_frozen(view)
    V.as_features(view, "view")
    base[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"view: 1 value is not finite"):
        V.as_features(view, "view")
    # a frozen array with a NaN is refused every time, never remembered as checked
    bad = np.ones((4, 3))
    bad[0, 0] = np.inf
    bad.setflags(write=False)
    for _ in range(2):
        with pytest.raises(ValueError, match="not finite"):
            V.as_features(bad, "bad")
    # thawed and changed: checked again
    Phi.setflags(write=True)
    Phi[2, 1] = np.nan
    with pytest.raises(ValueError, match="Phi: 1 value is not finite"):
        V.as_features(Phi, "Phi", keep_float32=True)
    # a read-only memory map (how joblib ships the expanded pool to workers) is frozen
    path = tmp_path / "phi.npy"
    np.save(path, np.ones((4, 3)))
    assert V.is_frozen(np.load(path, mmap_mode="r"))
    assert not V.is_frozen(np.load(path, mmap_mode="r+"))
    over_writable = np.frombuffer(bytearray(24))  # read-only, but its buffer is not
    over_writable.setflags(write=False)
    assert not V.is_frozen(over_writable)


def test_a_read_only_memory_map_is_checked_once_per_file_region(monkeypatch, tmp_path):
    # joblib maps the pool anew for every task: the file, not the object, is remembered
    import dmirl._validation as V

    calls = []
    real = V.check_finite
    monkeypatch.setattr(V, "check_finite", lambda a, n: (calls.append(a.shape), real(a, n)))
    path = tmp_path / "phi.npy"
    np.save(path, np.ones((6, 4), dtype=np.float32))
    for _ in range(3):
        V.as_features(np.load(path, mmap_mode="r"), "Phi", keep_float32=True)
    assert calls == [(6, 4)]
    V.as_features(np.load(path, mmap_mode="r")[2:], "Phi", keep_float32=True)  # another region
    assert calls == [(6, 4), (4, 4)]
    bad = np.ones((6, 4), dtype=np.float32)
    bad[5, 3] = np.nan
    np.save(path, bad)  # the file rewritten: a new file, checked again
    with pytest.raises(ValueError, match=r"Phi: 1 value is not finite .*\(at \(5, 3\)\)"):
        V.as_features(np.load(path, mmap_mode="r"), "Phi", keep_float32=True)


def test_feature_sums_are_dense_finite_and_non_empty():
    import scipy.sparse as sp

    from dmirl._validation import as_feature_sums

    M = np.arange(6.0).reshape(2, 3)
    for given in (M, sp.csr_matrix(M), sp.csr_array(M), M.tolist()):
        out = as_feature_sums(given)
        assert isinstance(out, np.ndarray) and out.dtype == np.float64
        np.testing.assert_array_equal(out, M)
    with pytest.raises(ValueError, match=r"M: expected shape \(r, k\) with r, k >= 1"):
        as_feature_sums(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="psi: .*not finite"):
        as_feature_sums([[np.nan, 1.0]], "psi")
    with pytest.raises(ValueError, match="M"):
        as_feature_sums(np.ones(3))  # one trajectory must be a (1, k) row, not (k,)
