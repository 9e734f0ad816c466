"""Deprecated alias of :mod:`dmirl.ratings.synthetic`, kept for one release."""

import warnings

from .ratings.synthetic import *  # noqa: F403
from .ratings.synthetic import __all__  # noqa: F401

warnings.warn("dmirl.judges is deprecated and will be removed in the next release; "
              "import from dmirl.ratings.synthetic instead", DeprecationWarning, stacklevel=2)
