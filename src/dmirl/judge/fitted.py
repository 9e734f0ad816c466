"""The latest fitted estimator as text in the study's database, so that every worker
process of the app assigns with the same, latest fit (docs/design.md, "The judge app").

An estimator is written as its class name (one of dmirl's estimators, never an
arbitrary import path), its constructor parameters and its learned attributes
(names ending in ``_``): numpy arrays in an ``.npz`` archive read without pickle,
numbers and strings as JSON. Attributes of other kinds (a nested estimator) are
left out. Nothing read back can run code.
"""

from __future__ import annotations

import base64
import io
import json

import numpy as np

__all__ = ["model_to_text", "model_from_text"]

_PLAIN = (bool, int, float, str, type(None))


def _estimators() -> dict:
    from .. import estimators

    return {name: getattr(estimators, name) for name in ("DMIRL", "BayesianDMIRL")
            if hasattr(estimators, name)}


def model_to_text(est) -> str | None:
    """``est`` as strict-JSON text, or None for an estimator of another class (or None)."""
    best = getattr(est, "best_estimator_", None)  # DMIRLCV: the refit it chose
    if best is not None and type(est).__name__ == "DMIRLCV":
        est = best
    if est is None or type(est).__name__ not in _estimators():
        return None
    arrays, plain, tuples = {}, {}, {}
    params = {}
    for name, v in est.get_params(deep=False).items():
        if isinstance(v, np.ndarray) and v.dtype != object:  # e.g. a measured feature_scale
            arrays[f"param:{name}"] = v
        elif isinstance(v, _PLAIN):
            params[name] = v
        else:
            return None  # a parameter this format cannot hold: not shared
    for name, v in vars(est).items():
        if not name.endswith("_") or name.startswith("_"):
            continue
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, np.ndarray) and v.dtype != object:
            arrays[name] = v
        elif isinstance(v, _PLAIN):
            plain[name] = v
        elif isinstance(v, tuple) and all(isinstance(x, (np.ndarray, *_PLAIN)) for x in v):
            # e.g. a Cholesky factor (matrix, lower)
            tuples[name] = [f"{name}.{i}" if isinstance(x, np.ndarray) else x
                            for i, x in enumerate(v)]
            arrays.update({f"{name}.{i}": x for i, x in enumerate(v)
                           if isinstance(x, np.ndarray)})
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]  # numpy stubs: allow_pickle overload
    return json.dumps({"class": type(est).__name__, "params": params,
                       "plain": plain, "tuples": tuples,
                       "arrays": base64.b64encode(buf.getvalue()).decode("ascii")})


def model_from_text(text: str | None):
    """The estimator :func:`model_to_text` wrote (fitted, ready for ``predict``), or None.

    Raises
    ------
    ValueError
        The text names a class that is not one of dmirl's estimators, or is not
        what :func:`model_to_text` writes.
    """
    if not text:
        return None
    try:
        d = json.loads(text)
        cls = _estimators()[d["class"]]
    except (ValueError, KeyError, TypeError):
        raise ValueError("fitted model: not a dmirl estimator written by model_to_text") \
            from None
    with np.load(io.BytesIO(base64.b64decode(d["arrays"])), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    params = dict(d["params"])
    for name in [k for k in arrays if k.startswith("param:")]:
        params[name[len("param:"):]] = arrays.pop(name)
    est = cls(**params)
    for name, v in d["plain"].items():
        setattr(est, name, v)
    for name, items in d["tuples"].items():
        setattr(est, name, tuple(arrays.pop(x) if isinstance(x, str) and x in arrays else x
                                 for x in items))
    for name, v in arrays.items():
        if "." not in name:
            setattr(est, name, v)
    return est
