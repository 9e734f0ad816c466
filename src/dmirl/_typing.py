"""Type aliases of the public API, for annotations.

``TrajectoriesLike`` is defined beside :class:`~dmirl.trajectories.TrajectorySet`
in :mod:`dmirl.trajectories`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

#: Anything :func:`dmirl._validation.check_rng` accepts.
RNGLike = np.random.Generator | np.random.SeedSequence | int | None
#: A feature matrix ``Phi (S, k)``: dense (float64 or float32) or scipy.sparse.
FeaturesLike = ArrayLike | sp.spmatrix | sp.sparray
#: ``"random"``, a deterministic ``(S,)`` int array or a stochastic ``(S, A)`` array.
PolicyLike = str | ArrayLike

__all__ = ["ArrayLike", "FeaturesLike", "PolicyLike", "RNGLike"]
