"""Input validation at the public boundary.

Every public function of the core validates its arguments once, here, and
then trusts them. Messages name the argument and the problem and, where
useful, the offending indices ("scores: 3 values are not finite (at 4, 7,
9)").

Estimators declare their parameters' constraints in the scikit-learn manner
(``_parameter_constraints = {"alpha": [Interval(numbers.Real, 0, None,
closed="left")], ...}``) and check them in ``fit`` with
:func:`validate_parameters`; the messages keep this module's form
("alpha: must be a finite number >= 0, got -1").
"""

from __future__ import annotations

import functools
import mmap
import numbers
import os
import weakref
from typing import Any, Literal, Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike


class _HasSizes(Protocol):
    """What the policy and reward checks read of an MDP."""

    @property
    def n_states(self) -> int: ...

    @property
    def n_actions(self) -> int: ...


class Constraint(Protocol):
    """A parameter constraint: :class:`Interval`, :class:`Options`, ... (below)."""

    def is_satisfied_by(self, value: Any) -> bool: ...

__all__ = [
    "Hidden",
    "InstanceOf",
    "Interval",
    "InvalidParameterError",
    "Options",
    "as_float_array",
    "as_features",
    "as_int_array",
    "as_policy",
    "as_reward",
    "check_finite",
    "check_finite_frozen",
    "check_gamma",
    "check_positive_int",
    "check_rng",
    "describe_indices",
    "is_frozen",
    "validate_parameters",
]


def describe_indices(mask_or_indices: ArrayLike, limit: int = 5) -> str:
    """Return ``"at 4, 7, 9"`` for the positions of a boolean mask or index list."""
    arr = np.asarray(mask_or_indices)
    if arr.dtype == bool:
        idx = np.flatnonzero(arr) if arr.ndim == 1 else np.argwhere(arr)
    else:
        idx = arr
    items = [
        str(tuple(int(v) for v in i)) if np.ndim(i) else str(int(i))
        for i in idx[:limit]
    ]
    more = f" and {len(idx) - limit} more" if len(idx) > limit else ""
    return "at " + ", ".join(items) + more


def check_rng(rng: object) -> np.random.Generator:
    """Turn ``rng`` (Generator, int seed, SeedSequence or None) into a Generator."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (numbers.Integral, np.random.SeedSequence)):
        if isinstance(rng, numbers.Integral) and int(rng) < 0:
            raise ValueError(f"rng: a seed must be non-negative, got {rng}")
        return np.random.default_rng(None if rng is None else
                                     rng if isinstance(rng, np.random.SeedSequence) else int(rng))
    if isinstance(rng, np.random.RandomState):
        raise TypeError(
            "rng: legacy numpy.random.RandomState is not supported; pass a "
            "numpy.random.Generator (np.random.default_rng(seed)) or an int seed"
        )
    raise TypeError(
        f"rng: expected a numpy.random.Generator, an int seed or None, got "
        f"{type(rng).__name__}"
    )


def check_gamma(gamma: object, name: str = "gamma", allow_one: bool = False) -> float:
    """Validate a discount factor in [0, 1) (or [0, 1] with ``allow_one``)."""
    if isinstance(gamma, bool) or not isinstance(gamma, numbers.Real):
        raise TypeError(f"{name}: expected a real number, got {type(gamma).__name__}")
    g = float(gamma)
    upper_ok = g <= 1.0 if allow_one else g < 1.0
    if not (np.isfinite(g) and g >= 0.0 and upper_ok):
        interval = "[0, 1]" if allow_one else "[0, 1)"
        raise ValueError(f"{name}: must lie in {interval}, got {gamma!r}")
    return g


def check_positive_int(value: object, name: str) -> int:
    """Return ``value`` as an int after checking that it is an integer >= 1.

    Booleans and integral floats are rejected (``n=True`` or ``n=3.0`` is
    more likely a mistake than a count).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name}: must be a positive integer, got {value!r}")
    return int(value)


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise ``ValueError`` naming ``name`` and the positions of NaN or inf in ``arr``."""
    bad = ~np.isfinite(arr)
    if bad.any():
        n_bad = int(bad.sum())
        word = "value is" if n_bad == 1 else "values are"
        raise ValueError(f"{name}: {n_bad} {word} not finite (NaN or inf) "
                         f"({describe_indices(bad)})")


#: Read-only arrays already found finite: ``id -> weakref`` (an entry leaves with
#: its array). See :func:`check_finite_frozen`.
_FINITE_FROZEN: dict[int, weakref.ref[np.ndarray]] = {}
#: Regions of read-only memory-mapped files already found finite (the same
#: file mapped again, as joblib does for every task of a worker).
_FINITE_FILES: set[tuple[object, ...]] = set()


def is_frozen(arr: np.ndarray) -> bool:
    """Whether nothing can write ``arr``'s data through numpy.

    ``arr`` and every array it is a view of are read-only, and the buffer at the
    bottom (if any: a read-only ``np.memmap``'s mmap, bytes) is read-only too.
    A read-only view of a writable array is not frozen.
    """
    a: object = arr
    while isinstance(a, np.ndarray):
        if a.flags.writeable:
            return False
        a = a.base
    if a is None:
        return True
    try:
        return memoryview(a).readonly  # type: ignore[arg-type]
    except TypeError:
        return False


def _mapped_region(arr: np.ndarray) -> tuple[object, ...] | None:
    """``arr``'s place in a read-only memory-mapped file, or None if it is not one.

    The file (path, inode, size, modification time), the byte offset of
    ``arr``'s first element in it, and shape, strides and dtype.
    """
    root: object = arr
    while isinstance(root, np.ndarray) and isinstance(root.base, np.ndarray):
        root = root.base
    if not (isinstance(root, np.memmap) and getattr(root, "filename", None)
            and isinstance(root.base, mmap.mmap)):
        return None
    try:
        st = os.stat(root.filename)
    except OSError:
        return None
    start = int(root.offset) + (arr.ctypes.data - root.ctypes.data)
    return (root.filename, st.st_ino, st.st_size, st.st_mtime_ns, start, arr.shape,
            arr.strides, arr.dtype.str)


def check_finite_frozen(arr: np.ndarray, name: str) -> None:
    """:func:`check_finite`, once per frozen array (:func:`is_frozen`) and process.

    A frozen array found finite is remembered by identity (weakly), so that
    a feature pool checked by every trial of an experiment is read once: the
    expanded pool is 1,350 x 63,056. A read-only memory map is remembered by
    its file and place in it (:func:`_mapped_region`): joblib maps the pool
    anew for every task a worker runs. An array that is writable, or a view of
    one, is checked on every call. numpy lets the owner of an array switch
    writing back on: the cache trusts whoever froze an array not to thaw it,
    change it and freeze it again (it re-checks an array that is writable
    now), and a mapped file not to be changed in place by another process.
    """
    if not is_frozen(arr):
        check_finite(arr, name)
        return
    key = id(arr)
    ref = _FINITE_FROZEN.get(key)
    if ref is not None and ref() is arr:
        return
    region = _mapped_region(arr)
    if region is not None and region in _FINITE_FILES:
        return
    check_finite(arr, name)
    if region is not None:
        _FINITE_FILES.add(region)
    _FINITE_FROZEN[key] = weakref.ref(arr, functools.partial(_forget_frozen, key))


def _forget_frozen(key: int, _ref: object) -> None:
    """An array of :data:`_FINITE_FROZEN` died: its id may be reused, drop the entry."""
    _FINITE_FROZEN.pop(key, None)


def as_float_array(
    x: object,
    name: str,
    ndim: int | tuple[int, ...] | None = None,
    shape: tuple[int | None, ...] | None = None,
    finite: bool = True,
) -> np.ndarray:
    """Return ``x`` as a float64 ndarray after checking dtype, ndim, shape, finiteness.

    ``shape`` may contain None for free dimensions. The input is never
    modified; a copy is made only when a conversion is needed.
    """
    if sp.issparse(x):
        raise TypeError(f"{name}: expected a dense array, got a scipy.sparse matrix")
    try:
        arr = np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise TypeError(f"{name}: cannot be read as a numeric array ({exc})") from None
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or arr.dtype == bool
    ):
        raise TypeError(f"{name}: expected numeric values, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise TypeError(f"{name}: complex values are not supported")
    arr = arr.astype(np.float64, copy=False)
    _check_ndim_shape(arr, name, ndim, shape)
    if finite:
        check_finite(arr, name)
    return arr


def as_int_array(x: object, name: str, ndim: int | tuple[int, ...] | None = None,
                 shape: tuple[int | None, ...] | None = None, low: int | None = None,
                 high: int | None = None) -> np.ndarray:
    """Return ``x`` as an int64 ndarray with values in ``[low, high)``.

    Floats that are integral (e.g. read from a CSV) are accepted; other
    floats, NaN and booleans are rejected.
    """
    try:
        arr = np.asarray(x)
    except Exception as exc:
        raise TypeError(f"{name}: cannot be read as an integer array ({exc})") from None
    if arr.dtype == bool or arr.dtype == object:
        raise TypeError(f"{name}: expected integers, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: contains non-finite values "
                             f"({describe_indices(~np.isfinite(arr))})")
        if not np.all(arr == np.round(arr)):
            raise TypeError(f"{name}: expected integers, got non-integral floats "
                            f"({describe_indices(arr != np.round(arr))})")
    elif not np.issubdtype(arr.dtype, np.integer):
        raise TypeError(f"{name}: expected integers, got dtype {arr.dtype}")
    arr = arr.astype(np.int64, copy=False)
    _check_ndim_shape(arr, name, ndim, shape)
    if low is not None and arr.size and arr.min() < low:
        raise ValueError(f"{name}: values below {low} ({describe_indices(arr < low)})")
    if high is not None and arr.size and arr.max() >= high:
        raise ValueError(f"{name}: values must be < {high}, found {int(arr.max())} "
                         f"({describe_indices(arr >= high)})")
    return arr


def _check_ndim_shape(arr: np.ndarray, name: str, ndim: int | tuple[int, ...] | None,
                      shape: tuple[int | None, ...] | None) -> None:
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if arr.ndim not in allowed:
            want = " or ".join(f"{d}-D" for d in allowed)
            raise ValueError(f"{name}: expected a {want} array, got shape {arr.shape}")
    if shape is not None:
        if arr.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(arr.shape, shape)
        ):
            pretty = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise ValueError(f"{name}: expected shape {pretty}, got {arr.shape}")


def as_features(features: object, name: str = "features", n_states: int | None = None,
                keep_float32: bool = False) -> np.ndarray | sp.csr_matrix:
    """Validate a feature matrix ``Phi: (S, k)``, dense or scipy.sparse.

    A frozen dense array is checked for NaN and inf once per process
    (:func:`check_finite_frozen`). Returns a float64 ndarray, or a float64
    CSR matrix for sparse input; with
    ``keep_float32`` a dense float32 array is checked but not copied (callers
    that only read a few rows convert those).
    A 1-D array is rejected (ambiguous between one state and one feature).
    """
    if sp.issparse(features):
        mat = sp.csr_matrix(features, dtype=np.float64)
        if mat.ndim != 2:
            raise ValueError(f"{name}: expected a 2-D matrix")
        check_finite(mat.data, f"{name} (stored entries)")
    elif keep_float32 and isinstance(features, np.ndarray) and features.dtype == np.float32:
        mat = features
        _check_ndim_shape(mat, name, 2, None)
        check_finite_frozen(mat, name)
    else:
        mat = as_float_array(features, name, ndim=2, finite=False)
        check_finite_frozen(mat, name)
    if mat.shape[0] == 0 or mat.shape[1] == 0:
        raise ValueError(f"{name}: expected shape (S, k) with S, k >= 1, got {mat.shape}")
    if n_states is not None and mat.shape[0] != n_states:
        raise ValueError(
            f"{name}: has {mat.shape[0]} rows but the MDP has {n_states} states"
        )
    return mat


def as_feature_sums(M: object, name: str = "M") -> np.ndarray:
    """Validate ``M: (r, k)``, the discounted feature sums of r trajectories (dense or
    scipy.sparse, returned dense float64, finite, with r, k >= 1)."""
    dense = M.toarray() if isinstance(M, sp.spmatrix | sp.sparray) else M
    arr = as_float_array(dense, name, ndim=2)
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{name}: expected shape (r, k) with r, k >= 1, got {arr.shape}")
    return arr


def as_policy(mdp: _HasSizes, policy: object,
              name: str = "policy") -> tuple[Literal["det", "stoch"], np.ndarray]:
    """Classify and validate a policy of ``mdp`` (anything with ``n_states``, ``n_actions``).

    Returns
    -------
    ("det", (S,) int64 ndarray) or ("stoch", (S, A) float64 ndarray)
        A deterministic policy gives one action per state; a stochastic one
        has non-negative rows that sum to 1 (to 1e-9).
    """
    arr = np.asarray(policy)
    S, A = mdp.n_states, mdp.n_actions
    if arr.ndim == 1:
        return "det", as_int_array(arr, name, shape=(S,), low=0, high=A)
    if arr.ndim == 2:
        pol = as_float_array(arr, name, shape=(S, A))
        if np.any(pol < 0):
            raise ValueError(f"{name}: probabilities must be non-negative "
                             f"({describe_indices(pol < 0)})")
        bad = np.abs(pol.sum(axis=1) - 1.0) > 1e-9
        if bad.any():
            raise ValueError(f"{name}: rows of a stochastic (S, A) policy must sum to 1, "
                             f"{int(bad.sum())} do not ({describe_indices(bad)})")
        return "stoch", pol
    raise ValueError(f"{name}: expected a deterministic (S,) = ({S},) int array or a "
                     f"stochastic (S, A) = ({S}, {A}) array, got shape {arr.shape}")


def as_reward(mdp: _HasSizes, reward: object,
              name: str = "reward") -> tuple[np.ndarray, bool]:
    """Validate a reward ``(S,)`` or a batch ``(S, n)`` of ``mdp`` (anything with ``n_states``).

    Returns
    -------
    R : (S, n) float64 ndarray
    was_1d : bool
        Whether ``reward`` was a single ``(S,)`` reward.
    """
    R = as_float_array(reward, name, ndim=(1, 2))
    if R.shape[0] != mdp.n_states:
        raise ValueError(f"{name}: has {R.shape[0]} rows but the MDP has "
                         f"{mdp.n_states} states")
    if R.ndim == 1:
        return R[:, None], True
    if R.shape[1] == 0:
        raise ValueError(f"{name}: an (S, n) batch needs n >= 1 rewards")
    return R, False


# -- declarative parameter constraints ------------------------------------------------


class InvalidParameterError(ValueError, TypeError):
    """A parameter has a value none of its constraints accepts.

    Both a ``ValueError`` and a ``TypeError``, as scikit-learn's error of the same
    name: a wrong type and a wrong value are told apart by the message only.
    """


class Interval:
    """Numbers of one kind in a range: ``Interval(numbers.Real, 0, 1, closed="left")``.

    Parameters
    ----------
    kind : numbers.Real or numbers.Integral
        Booleans never qualify; a real number must also be finite.
    left, right : number or None
        Bounds; None is unbounded.
    closed : {"both", "left", "right", "neither"}
        Which bounds belong to the interval.
    """

    def __init__(self, kind: type, left: float | None, right: float | None, *,
                 closed: str = "both") -> None:
        if kind not in (numbers.Real, numbers.Integral):
            raise ValueError(f"kind: must be numbers.Real or numbers.Integral, got {kind!r}")
        if closed not in ("both", "left", "right", "neither"):
            raise ValueError(f"closed: must be 'both', 'left', 'right' or 'neither', got "
                             f"{closed!r}")
        self.kind, self.left, self.right, self.closed = kind, left, right, closed

    def is_satisfied_by(self, value: Any) -> bool:
        if isinstance(value, bool) or not isinstance(value, self.kind):
            return False
        # numbers.Real and numbers.Integral declare no comparisons: keep value as given
        value = value if isinstance(value, (int, float, np.number)) else float(value)
        if self.kind is numbers.Real and not np.isfinite(value):
            return False
        left_in = self.closed in ("both", "left")
        right_in = self.closed in ("both", "right")
        if self.left is not None and not (value >= self.left if left_in else value > self.left):
            return False
        return self.right is None or (value <= self.right if right_in else value < self.right)

    def __str__(self) -> str:
        noun = "an integer" if self.kind is numbers.Integral else "a finite number"
        left_in = self.closed in ("both", "left")
        right_in = self.closed in ("both", "right")
        if self.right is None and self.left is None:
            return noun
        if self.right is None:
            return f"{noun} {'>=' if left_in else '>'} {self.left:g}"
        if self.left is None:
            return f"{noun} {'<=' if right_in else '<'} {self.right:g}"
        noun = "an integer" if self.kind is numbers.Integral else "a number"
        return (f"{noun} in {'[' if left_in else '('}{self.left:g}, {self.right:g}"
                f"{']' if right_in else ')'}")


class Options:
    """A fixed set of allowed values: ``Options("l2", "linf", "lasso")``.

    Equality within the same type only, so that ``True`` does not pass for ``1``
    and ``1.0`` does not pass for ``True``.
    """

    def __init__(self, *values: object) -> None:
        self.values = values

    def is_satisfied_by(self, value: Any) -> bool:
        return any(type(value) is type(v) and value == v for v in self.values)

    def __str__(self) -> str:
        if len(self.values) == 1:
            return repr(self.values[0])
        return f"one of {self.values}"


class InstanceOf:
    """Instances of a type (or tuple of types), described as ``description``."""

    def __init__(self, kind: type | tuple[type, ...], description: str | None = None) -> None:
        self.kind = kind
        self.description = description or f"an instance of {getattr(kind, '__name__', kind)}"

    def is_satisfied_by(self, value: Any) -> bool:
        return isinstance(value, self.kind)

    def __str__(self) -> str:
        return self.description


class Hidden:
    """A constraint left out of error messages (the ``"deprecated"`` sentinel of a
    renamed parameter, which nobody should pass on purpose)."""

    def __init__(self, constraint: Constraint) -> None:
        self.constraint = constraint

    def is_satisfied_by(self, value: Any) -> bool:
        return bool(self.constraint.is_satisfied_by(value))


class _ArrayLike:
    def is_satisfied_by(self, value: Any) -> bool:
        return (isinstance(value, (np.ndarray, list, tuple)) or sp.issparse(value)
                or hasattr(value, "__array__"))

    def __str__(self) -> str:
        return "an array"


class _Boolean:
    def is_satisfied_by(self, value: Any) -> bool:
        return isinstance(value, (bool, np.bool_))

    def __str__(self) -> str:
        return "True or False"


class _NoneConstraint:
    def is_satisfied_by(self, value: Any) -> bool:
        return value is None

    def __str__(self) -> str:
        return "None"


_NAMED: dict[str, Constraint] = {"array-like": _ArrayLike(), "boolean": _Boolean()}


def _make_constraint(c: Constraint | str | None) -> Constraint:
    if c is None:
        return _NoneConstraint()
    if isinstance(c, str):
        if c not in _NAMED:
            raise ValueError(f"constraint: unknown name {c!r} (one of {tuple(_NAMED)})")
        return _NAMED[c]
    return c


def _short_repr(value: object, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def validate_parameters(params: dict[str, Any], constraints: dict[str, Any]) -> None:
    """Check every parameter against its declared constraints (any one may accept it).

    Parameters
    ----------
    params : dict
        Name to value, as ``estimator.get_params(deep=False)``.
    constraints : dict
        Name to a list of constraints: :class:`Interval`, :class:`Options`,
        :class:`InstanceOf`, :class:`Hidden`, ``"array-like"``, ``"boolean"``
        or ``None`` (the value None); ``"no_validation"`` instead of a list
        skips the parameter.

    Raises
    ------
    InvalidParameterError
        ``"alpha: must be a finite number >= 0, got -1"``: the first parameter
        (in ``params`` order) that no constraint accepts.
    """
    for name, value in params.items():
        spec = constraints.get(name)
        if spec is None:
            raise ValueError(f"{name}: has no declared constraint (declare one, or "
                             "'no_validation')")
        if spec == "no_validation":
            continue
        checks = [_make_constraint(c) for c in spec]
        if any(c.is_satisfied_by(value) for c in checks):
            continue
        words = [str(c) for c in checks if not isinstance(c, Hidden)]
        raise InvalidParameterError(f"{name}: must be {' or '.join(words)}, got "
                                    f"{_short_repr(value)}")
