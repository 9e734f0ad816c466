"""Deprecated alias of :mod:`dmirl.ratings.agreement`, kept for one release."""

import warnings

from ..ratings.agreement import *  # noqa: F403
from ..ratings.agreement import __all__  # noqa: F401

warnings.warn("dmirl.judge.agreement is deprecated and will be removed in the next release; "
              "import from dmirl.ratings.agreement instead", DeprecationWarning, stacklevel=2)
