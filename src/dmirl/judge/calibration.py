"""Deprecated alias of :mod:`dmirl.ratings.calibration`, kept for one release."""

import warnings

from ..ratings.calibration import *  # noqa: F403
from ..ratings.calibration import __all__  # noqa: F401

warnings.warn("dmirl.judge.calibration is deprecated and will be removed in the next release; "
              "import from dmirl.ratings.calibration instead", DeprecationWarning, stacklevel=2)
