"""Ratings: what raters give and what their scores say, with no web stack.

Pure numpy, one floor below the doors (the judge app, the experiments, the CLI):

* :mod:`~dmirl.ratings.synthetic` -- synthetic raters: true discounted scores,
  multiplicative and Gaussian noise, quantisation, :class:`SyntheticJudge`
  (docs/design.md, "Scores and noise");
* :mod:`~dmirl.ratings.simulated` -- simulated raters with human failure modes
  ("B-Pref for scores"): affine bias, myopia, noise, mistakes, skips, ECDF
  ratings (:class:`SimulatedRater`), and panels of k raters per item;
* :mod:`~dmirl.ratings.agreement` -- agreement between raters: Krippendorff's
  alpha (:mod:`~dmirl.ratings.alpha`), ICC from every score by REML
  (:mod:`~dmirl.ratings.crossed`) and on a crossed block, per-rater bias and scale;
* :mod:`~dmirl.ratings.calibration` -- from many raters' scores to one
  consensus score per trajectory (raw, z-scored or gold-calibrated).
"""

from .agreement import (
    AlphaInterval,
    FewItemsWarning,
    ICCResult,
    JudgeBias,
    MixedICC,
    Ratings,
    agreement_lines,
    agreement_summary,
    alpha_interval,
    format_stat,
    icc,
    icc_reml,
    judge_bias,
    krippendorff_alpha,
    largest_crossed_subset,
    ratings_from_rows,
)
from .calibration import Calibration, calibrate, calibrate_scores
from .simulated import SimulatedRater, affine_panel, ecdf_rating, rate_panel
from .synthetic import (
    SyntheticJudge,
    gaussian_noise,
    multiplicative_noise,
    quantise,
    true_scores,
)

__all__ = [
    "AlphaInterval",
    "Calibration",
    "FewItemsWarning",
    "ICCResult",
    "JudgeBias",
    "MixedICC",
    "Ratings",
    "SimulatedRater",
    "SyntheticJudge",
    "affine_panel",
    "agreement_lines",
    "agreement_summary",
    "alpha_interval",
    "calibrate",
    "calibrate_scores",
    "ecdf_rating",
    "format_stat",
    "gaussian_noise",
    "icc",
    "icc_reml",
    "judge_bias",
    "krippendorff_alpha",
    "largest_crossed_subset",
    "multiplicative_noise",
    "quantise",
    "rate_panel",
    "ratings_from_rows",
    "true_scores",
]
