"""dmirl: Distance Minimization IRL — learn state rewards from scored trajectories.

The core (this package's top level) is pure numpy/scipy/scikit-learn:

* :class:`TabularMDP`, :func:`grid_mdp`, :func:`solve`, :func:`policy_values`,
  :func:`feature_expectations` — the tabular MDP engine (``dmirl.mdp``);
* :class:`TrajectorySet`, :func:`rollout`, :func:`discounted_feature_sums` —
  trajectories and their discounted accrued features (``dmirl.trajectories``);
* :class:`DMIRL`, :class:`DMIRLCV`, :class:`BayesianDMIRL`, :class:`RaterDMIRL` — the
  estimators, and
  :func:`lasso`, :func:`lasso_path`, :func:`elastic_net` — their exact solvers
  for wide ``M`` (``dmirl.estimators``);
* :class:`FeatureScaler`, :func:`feature_scale` — feature scaling from Phi
  (``dmirl.scaling``);
* :class:`SyntheticJudge`, :class:`SimulatedRater` and friends — scores
  (``dmirl.ratings``);
* :func:`learning_score` — the paper's f (``dmirl.evaluation``);
  :func:`epic_distance` — EPIC between two rewards (``dmirl.distances``);
* ``dmirl.bounds`` — the a-posteriori bounds of Theorems 1 and 2;
* ``dmirl.targeting`` — a policy aimed at a feature expectation (occupancy LP / MILP);
* ``dmirl.hardness`` — the 3-SAT reduction;
* ``dmirl.linalg`` — the shared numerical rank and blocked float64 products.

Warnings a user may filter: :class:`RankDeficiencyWarning` (M does not
identify the reward), :class:`LassoConvergenceWarning` (the lasso stopped at
``max_iter``), :class:`ScoreRangeWarning` (f left [0, 1]: the optimum is not
optimal), :class:`SolverConvergenceWarning` (``solve`` stopped at ``max_iter``).

The terrain domain is ``dmirl.terrain`` (images and features, built on the core).
"""

from . import bounds, distances, hardness, linalg, targeting  # noqa: F401  (dmirl.bounds, ...)
from .distances import epic_distance
from .estimators import (
    DMIRL,
    DMIRLCV,
    BayesianDMIRL,
    LassoConvergenceWarning,
    RankDeficiencyWarning,
    RaterDMIRL,
    ZeroWeightsWarning,
    elastic_net,
    lasso,
    lasso_path,
    multiplicative_noise_var,
)
from .evaluation import (
    ScoreRangeWarning,
    learning_score,
    linear_ceiling_reward,
    policy_score,
    random_policy,
)
from .mdp import (
    SolverConvergenceWarning,
    TabularMDP,
    discounted_occupancy,
    feature_expectations,
    grid_mdp,
    grid_next_states,
    policy_values,
    random_mdp,
    solve,
)
from .ratings import (
    SimulatedRater,
    SyntheticJudge,
    multiplicative_noise,
    quantise,
    true_scores,
)
from .scaling import FeatureScaler, feature_scale
from .trajectories import (
    TrajectorySet,
    discounted_feature_sums,
    discounted_visitation,
    rollout,
)

__version__ = "0.1.0"

__all__ = [
    "BayesianDMIRL",
    "DMIRL",
    "DMIRLCV",
    "FeatureScaler",
    "LassoConvergenceWarning",
    "RankDeficiencyWarning",
    "RaterDMIRL",
    "ScoreRangeWarning",
    "SimulatedRater",
    "SolverConvergenceWarning",
    "SyntheticJudge",
    "TabularMDP",
    "TrajectorySet",
    "discounted_feature_sums",
    "discounted_occupancy",
    "discounted_visitation",
    "elastic_net",
    "epic_distance",
    "feature_expectations",
    "feature_scale",
    "grid_mdp",
    "grid_next_states",
    "lasso",
    "lasso_path",
    "learning_score",
    "linear_ceiling_reward",
    "multiplicative_noise",
    "multiplicative_noise_var",
    "policy_score",
    "policy_values",
    "quantise",
    "random_mdp",
    "random_policy",
    "rollout",
    "solve",
    "true_scores",
    "ZeroWeightsWarning",
]
