"""Reward estimators from scored trajectories, and the solvers under them.

The estimators regress the judges' scores ``v`` on the discounted feature
sums ``M`` (docs/design.md, "The method") and expose the learned state reward
``reward(Phi)``:

* :class:`DMIRL`, :class:`DMIRLCV` -- the paper's estimator in the l2, linf and
  lasso norms, ridge and elastic net, and the penalty chosen by
  cross-validation (:mod:`dmirl.estimators.dmirl`);
* :class:`BayesianDMIRL` -- a Gaussian posterior over the weights
  (:mod:`dmirl.estimators.bayes`);
* :class:`RaterDMIRL` -- the same with every judge's offset, scale and noise
  in the model (variational Bayes; :mod:`dmirl.estimators.raters`);
* :func:`lasso`, :func:`lasso_path` -- the exact LASSO for few rows and many
  columns, certified by its duality gap (:mod:`dmirl.estimators.lasso`);
  :func:`elastic_net`, :func:`ridge_dual` -- the same in the dual for the
  elastic net and ridge (:mod:`dmirl.estimators.enet`);
* :func:`recommended_estimator`, :func:`recommend` -- the estimator and feature
  scaling the measurements recommend for a data set's shape, which the doors
  (``dmirl learn``, the judge's refit) use by default
  (:mod:`dmirl.estimators.recommended`);
* :class:`RelaxedLasso`, :class:`AdaptiveLasso`, :class:`StabilitySelection`,
  :class:`GroupLasso` -- LASSO variants that choose a support and refit on it
  (:mod:`dmirl.estimators.support`);
* :class:`RewardMixin`, :func:`validate_scored` and the declared parameter
  constraints every estimator here and in :mod:`dmirl.baselines` shares
  (:mod:`dmirl.estimators.base`).
"""

from .base import RewardMixin, ScoreRegressorMixin, validate_scored
from .bayes import BayesianDMIRL, multiplicative_noise_var, posterior_learning_scores
from .dmirl import DMIRL, DMIRLCV, RankDeficiencyWarning, ZeroWeightsWarning
from .enet import ElasticNetResult, elastic_net, enet_duality_gap, ridge_dual
from .lasso import (
    LassoConvergenceWarning,
    LassoPathResult,
    LassoResult,
    alpha_max,
    duality_gap,
    lasso,
    lasso_path,
)
from .raters import RaterConvergenceWarning, RaterDMIRL, UnderdeterminedJudgeWarning
from .recommended import Recommendation, is_large_pool, recommend, recommended_estimator
from .support import AdaptiveLasso, GroupLasso, RelaxedLasso, StabilitySelection

__all__ = [
    "AdaptiveLasso",
    "BayesianDMIRL",
    "DMIRL",
    "DMIRLCV",
    "ElasticNetResult",
    "GroupLasso",
    "LassoConvergenceWarning",
    "LassoPathResult",
    "LassoResult",
    "RankDeficiencyWarning",
    "RaterConvergenceWarning",
    "RaterDMIRL",
    "Recommendation",
    "RelaxedLasso",
    "RewardMixin",
    "ScoreRegressorMixin",
    "StabilitySelection",
    "UnderdeterminedJudgeWarning",
    "ZeroWeightsWarning",
    "alpha_max",
    "duality_gap",
    "elastic_net",
    "enet_duality_gap",
    "is_large_pool",
    "lasso",
    "lasso_path",
    "multiplicative_noise_var",
    "posterior_learning_scores",
    "recommend",
    "recommended_estimator",
    "ridge_dual",
    "validate_scored",
]
