"""Type aliases of the public API (annotations only; nothing here runs at import time)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Union

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # a forward reference: trajectories imports this module
    from .trajectories import TrajectorySet

#: Anything :func:`dmirl._validation.check_rng` accepts.
RNGLike = np.random.Generator | np.random.SeedSequence | int | None
#: A feature matrix ``Phi (S, k)``: dense (float64 or float32) or scipy.sparse.
FeaturesLike = ArrayLike | sp.spmatrix | sp.sparray
#: A TrajectorySet, an ``(r, T)`` int array or a list of 1-D int arrays.
TrajectoriesLike = Union["TrajectorySet", ArrayLike, Sequence[ArrayLike]]  # noqa: UP007
#: ``"random"``, a deterministic ``(S,)`` int array or a stochastic ``(S, A)`` array.
PolicyLike = str | ArrayLike

__all__ = ["ArrayLike", "FeaturesLike", "PolicyLike", "RNGLike", "TrajectoriesLike"]
