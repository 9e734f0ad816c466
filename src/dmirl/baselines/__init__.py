"""Baselines: what a user would run instead of DM-IRL on the same trajectories.

All of them learn a linear state reward ``R = Phi @ coef_`` on the same
features as :class:`dmirl.DMIRL` and expose ``reward(Phi)``
(:class:`dmirl.estimators.RewardMixin`), so that the same learning score f
compares them (docs/design.md, "The learning score"); they validate their input
and declared parameters as the estimators do (:mod:`dmirl.estimators.base`):

* :class:`MaxEntIRL` — maximum causal entropy IRL (discounted) on the
  learner's MDP, the trajectories as demonstrations, the scores ignored
  (:mod:`dmirl.baselines.maxent`);
* :class:`ScoreFilteredMaxEnt` — MaxEnt on the top-q fraction by score;
* :class:`BradleyTerry` — every pair of differently scored trajectories as a
  comparison, logistic regression on differences of discounted feature sums
  (:mod:`dmirl.baselines.preferences`);
* :class:`OrdinalRegression` — scores as ordered ratings, a cumulative-link
  logistic model (:mod:`dmirl.baselines.ordinal`);
* :class:`RatingRL` — Rating-based RL's n-class loss on normalised returns
  (White et al. 2024; :mod:`dmirl.baselines.rating_rl`);
* :class:`RankingLoss` — an R4-style ranking loss through a soft sort
  (:mod:`dmirl.baselines.ranking`);
* :class:`GPReward` — a GP reward over states from return queries, IDRL's
  model (Lindner et al. 2021; :mod:`dmirl.baselines.gp`).

The score-based ones take ``fit(M, scores)`` like :class:`dmirl.DMIRL`; the
MaxEnt ones take ``fit(trajectories, scores=None)`` and :class:`GPReward`
``fit(trajectories, scores)`` because they need the
trajectories' states and actions, not only ``M``.
"""

from .gp import GPReward, state_kernel
from .maxent import (
    MaxEntConvergenceWarning,
    MaxEntIRL,
    ScoreFilteredMaxEnt,
    demonstration_statistics,
    soft_values,
    top_fraction_indices,
)
from .ordinal import OrdinalConvergenceWarning, OrdinalRegression, rating_classes
from .preferences import BradleyTerry, pairwise_comparisons
from .ranking import RankingLoss, rank_intervals, ranking_loss, soft_rank
from .rating_rl import RatingRL, class_boundaries, rating_rl_loss

__all__ = [
    "BradleyTerry",
    "GPReward",
    "MaxEntConvergenceWarning",
    "MaxEntIRL",
    "OrdinalConvergenceWarning",
    "OrdinalRegression",
    "RankingLoss",
    "RatingRL",
    "ScoreFilteredMaxEnt",
    "class_boundaries",
    "demonstration_statistics",
    "pairwise_comparisons",
    "rank_intervals",
    "ranking_loss",
    "rating_classes",
    "rating_rl_loss",
    "soft_rank",
    "soft_values",
    "state_kernel",
    "top_fraction_indices",
]
