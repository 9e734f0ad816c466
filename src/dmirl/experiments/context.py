"""What the trials of a protocol run on: MDPs, rewards, features, demonstrators, judges.

:class:`ExperimentContext` is built once per run (:func:`build_context` from a
figure config and a terrain, or :meth:`ExperimentContext.from_arrays` from any
MDP) and shipped to the workers. The functions below are the steps every
protocol's trial shares, so that the figures, the method comparison and any
new protocol draw the same trajectories and the same judge's scores from the
same seeds (:mod:`dmirl.experiments.seeding`):

* :func:`trial_trajectories` / :func:`trial_visitation` -- ``n`` trajectories,
  demonstrators round robin;
* :func:`judge_scores` / :func:`judged_prefix` -- the judge's corruption
  (docs/design.md, "Scores and noise").
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..evaluation import learning_score, linear_ceiling_reward, policy_score, random_policy
from ..mdp import TabularMDP, solve
from ..ratings import multiplicative_noise, quantise
from ..scaling import feature_scale
from ..trajectories import TrajectorySet, discounted_visitation, rollout
from .config import ExperimentConfig

__all__ = [
    "Demonstrator",
    "ExperimentContext",
    "build_context",
    "compute_baselines",
    "context_feature_scale",
    "judge_scores",
    "judged_prefix",
    "learner_mdp",
    "load_terrain",
    "possible_score_range",
    "transfer_demonstrators",
    "trial_trajectories",
    "trial_visitation",
    "with_gamma",
]


@dataclass(frozen=True, eq=False)
class Demonstrator:
    """Who produces trajectories: an MDP (its own dynamics) and a policy.

    Attributes
    ----------
    mdp : TabularMDP
        The demonstrator's dynamics over the training states.
    policy : "random", (S,) int array or (S, A) array
        As accepted by :func:`dmirl.rollout`.
    name : str
    """

    mdp: TabularMDP
    policy: object = "random"
    name: str = "uniform-random"


@dataclass(frozen=True, eq=False)
class ExperimentContext:
    """Everything a figure's trials need, built once and shipped to the workers.

    Attributes
    ----------
    demonstrators : tuple of Demonstrator
        Trajectory ``i`` of a trial comes from ``demonstrators[i % D]``
        (round robin, docs/design.md, "Experiments").
    train_reward : (S_train,) ndarray
        The judge's hidden reward ``R_true`` on the training states.
    train_features : (S_train, k) array
        ``Phi`` of the training states (the rows of ``M`` are built from it).
    eval_mdp : TabularMDP
        The learner's MDP in which the learned reward is solved and scored.
    eval_reward : (S_eval,) ndarray
        ``R_true`` on the evaluation states (f's reference, docs/design.md,
        "The learning score").
    eval_features : (S_eval, k) array
        ``Phi`` of the evaluation states (``R_hat = Phi_eval @ w_hat``).
    baselines : dict
        ``floor`` (the uniform-random policy's f), ``roof`` (f of the best
        linear-in-features reward fitted on the evaluation states) and, when
        training and evaluation states differ, ``roof_transfer`` (that reward
        fitted on the training states).
    description : str
    feature_scales : dict
        Cache of :func:`context_feature_scale`: ``(method, states)`` -> (k,) scale.
    """

    demonstrators: tuple
    train_reward: np.ndarray
    train_features: np.ndarray | sp.csr_matrix
    eval_mdp: TabularMDP
    eval_reward: np.ndarray
    eval_features: np.ndarray | sp.csr_matrix
    baselines: dict = field(default_factory=dict)
    description: str = ""
    feature_scales: dict = field(default_factory=dict)

    @classmethod
    def from_arrays(cls, demonstrators, train_reward, train_features, eval_mdp=None,
                    eval_reward=None, eval_features=None, description="",
                    baselines=True) -> ExperimentContext:
        """Build a context from arrays (any MDP, not only a terrain).

        Parameters
        ----------
        demonstrators : Demonstrator or sequence of Demonstrator
        train_reward : (S_train,) array
        train_features : (S_train, k) array
        eval_mdp : TabularMDP, optional
            Defaults to the first demonstrator's MDP (no transfer).
        eval_reward, eval_features : arrays, optional
            Default to the training ones (no transfer).
        baselines : bool
            Compute floor and roof (docs/design.md, "The learning score") now.
        """
        if isinstance(demonstrators, Demonstrator):
            demonstrators = (demonstrators,)
        demonstrators = tuple(demonstrators)
        if not demonstrators:
            raise ValueError("demonstrators: at least one demonstrator is required")
        R_train = np.asarray(train_reward, dtype=np.float64)
        S_train = demonstrators[0].mdp.n_states
        for d in demonstrators:
            if d.mdp.n_states != S_train:
                raise ValueError("demonstrators: all demonstrators must act on the same "
                                 f"{S_train} training states, {d.name} has {d.mdp.n_states}")
        if R_train.shape != (S_train,):
            raise ValueError(f"train_reward: expected shape ({S_train},), got {R_train.shape}")
        if train_features.shape[0] != S_train:
            raise ValueError(f"train_features: expected {S_train} rows, got "
                             f"{train_features.shape[0]}")
        transfer = eval_mdp is not None
        eval_mdp = demonstrators[0].mdp if eval_mdp is None else eval_mdp
        R_eval = R_train if eval_reward is None else np.asarray(eval_reward, dtype=np.float64)
        Phi_eval = train_features if eval_features is None else eval_features
        if R_eval.shape != (eval_mdp.n_states,):
            raise ValueError(f"eval_reward: expected shape ({eval_mdp.n_states},), got "
                             f"{R_eval.shape}")
        if Phi_eval.shape != (eval_mdp.n_states, train_features.shape[1]):
            raise ValueError(f"eval_features: expected shape ({eval_mdp.n_states}, "
                             f"{train_features.shape[1]}), got {Phi_eval.shape}")
        ctx = cls(demonstrators, R_train, train_features, eval_mdp, R_eval, Phi_eval,
                  {}, description)
        if baselines:
            ctx.baselines.update(compute_baselines(ctx, transfer=transfer))
        return ctx

    @property
    def n_features(self) -> int:
        return int(self.train_features.shape[1])


def context_feature_scale(ctx: ExperimentContext, method: str, states: str = "train"):
    """The per-feature divisor of a scaling method over a context's states (cached).

    Parameters
    ----------
    ctx : ExperimentContext
    method : {"none", "max", "std"}
        See :mod:`dmirl.scaling`.
    states : {"train", "train+eval"}
        ``"train"``: over the training states (those the trajectories cross);
        ``"train+eval"``: over the training and the evaluation states (the
        learner knows ``phi`` on both; the same as ``"train"`` without transfer).

    Returns
    -------
    (k,) ndarray
    """
    transfer = ctx.eval_features is not ctx.train_features
    key = (method, states if transfer else "train")
    if key not in ctx.feature_scales:
        mats = [ctx.train_features]
        if key[1] == "train+eval":
            mats.append(ctx.eval_features)
        ctx.feature_scales[key] = feature_scale(mats, method)
    return ctx.feature_scales[key]


def compute_baselines(ctx: ExperimentContext, transfer: bool = False) -> dict:
    """Floor and roof of a figure: f of the random policy and of the linear ceiling.

    See docs/design.md, "The learning score".

    Returns
    -------
    dict with ``floor``, ``roof`` and, if ``transfer``, ``roof_transfer``.
    """
    mdp, R = ctx.eval_mdp, ctx.eval_reward
    out = {"floor": policy_score(mdp, random_policy(mdp), R)}
    rewards = [linear_ceiling_reward(R, ctx.eval_features)]
    if transfer:
        rewards.append(linear_ceiling_reward(ctx.train_reward, ctx.train_features,
                                             ctx.eval_features))
    f = np.asarray(learning_score(mdp, R, np.column_stack(rewards)))  # (2,) or (1,)
    out["roof"] = float(f[0])
    if transfer:
        out["roof_transfer"] = float(f[1])
    return out


@functools.lru_cache(maxsize=4)
def load_terrain(name: str, gamma: float):
    """Load a terrain by name (cached per process: ``reproduce all`` loads it once).

    Parameters
    ----------
    name : str
        A shipped terrain for :func:`dmirl.terrain.load` (``yell-road``,
        ``yell-meadow``), or ``procedural:SEED`` (optionally
        ``procedural:SEED:HEIGHTxWIDTH``) for a seeded synthetic terrain of
        :mod:`dmirl.terrain.procedural` (45 x 30 cells by default): held-out
        terrains for choosing parameters without looking at the test image.
    gamma : float
    """
    from .. import terrain as _terrain  # the floor below; imported lazily (heavy)
    if name.startswith("procedural:"):
        from ..terrain.procedural import procedural_terrain
        parts = name.split(":")
        try:
            seed = int(parts[1])
            height, width = (30, 45) if len(parts) < 3 else map(int, parts[2].lower().split("x"))
        except (ValueError, IndexError):
            raise ValueError(f"terrain: expected 'procedural:SEED' or "
                             f"'procedural:SEED:HEIGHTxWIDTH', got {name!r}") from None
        return procedural_terrain(height, width, rng=seed, gamma=gamma)
    return _terrain.load(name, gamma=gamma)


def with_gamma(mdp: TabularMDP, gamma: float) -> TabularMDP:
    """``mdp`` itself if it already discounts by ``gamma``, else a copy that does."""
    return mdp if mdp.gamma == gamma else mdp.with_gamma(gamma)


_DEMONSTRATOR_NAMES = ("stuck once in a tree cell", "escapes a tree cell w.p. 0.5",
                       "random direction w.p. 0.5")


def transfer_demonstrators(train_terrain, gamma: float) -> tuple:
    """The three demonstrators of the transfer figure on the training half.

    Dynamics from :func:`dmirl.terrain.dynamics.transfer_demonstrators`. Each
    demonstrator follows the true optimal policy -- optimal for the true
    reward in the learner's deterministic grid over the training half -- with
    probability 0.75 and the action 90 degrees clockwise of it with
    probability 0.25 (:func:`dmirl.terrain.dynamics.noisy_policy`;
    docs/design.md, "Experiments").
    """
    from ..terrain import dynamics
    mdps = dynamics.transfer_demonstrators(train_terrain, gamma=gamma)
    grid = with_gamma(train_terrain.mdp, gamma)
    _, optimal = solve(grid, np.asarray(train_terrain.cell_reward, dtype=np.float64))
    policy = dynamics.noisy_policy(optimal, n_actions=grid.n_actions, p_follow=0.75)
    return tuple(Demonstrator(m, policy, name) for m, name in zip(mdps, _DEMONSTRATOR_NAMES))


def build_context(config: ExperimentConfig, terrain=None) -> ExperimentContext:
    """Build the context of a figure from its terrain (loaded unless given).

    Parameters
    ----------
    config : ExperimentConfig
    terrain : object, optional
        A terrain with ``mdp``, ``cell_reward``, ``features(pool)`` and
        ``split_halves()`` (see :mod:`dmirl.terrain`); loaded from
        ``config.terrain.name`` when omitted.
    """
    tc = config.terrain
    t = load_terrain(tc.name, tc.gamma) if terrain is None else terrain
    if tc.split == "halves":
        train_t, eval_t = t.split_halves()
    else:
        train_t = eval_t = t
    train_mdp = with_gamma(train_t.mdp, tc.gamma)
    eval_mdp = with_gamma(eval_t.mdp, tc.gamma)
    Phi_train = train_t.features(tc.features)
    Phi_eval = Phi_train if eval_t is train_t else eval_t.features(tc.features)
    if config.trajectories.demonstrators == "random":
        demos = (Demonstrator(train_mdp, "random"),)
    else:
        demos = transfer_demonstrators(train_t, tc.gamma)
    desc = f"{tc.name}, {tc.features} features (k = {Phi_train.shape[1]}), gamma {tc.gamma}"
    if tc.split == "halves":
        return ExperimentContext.from_arrays(demos, train_t.cell_reward, Phi_train, eval_mdp,
                                             eval_t.cell_reward, Phi_eval, desc)
    return ExperimentContext.from_arrays(demos, train_t.cell_reward, Phi_train,
                                         description=desc)


def learner_mdp(config: ExperimentConfig, ctx: ExperimentContext, terrain=None) -> TabularMDP:
    """The learner's own MDP over the training states (where MaxEnt's soft VI runs).

    Without a split it is the demonstrator's MDP; with ``split = "halves"``
    the deterministic grid of the training half (loaded unless ``terrain`` is
    given), whatever the demonstrators' own dynamics.
    """
    if config.terrain.split == "halves":
        t = load_terrain(config.terrain.name, config.terrain.gamma) if terrain is None \
            else terrain
        mdp = t.split_halves()[0].mdp
    else:
        mdp = ctx.demonstrators[0].mdp
    return with_gamma(mdp, config.terrain.gamma)


# ---------------------------------------------------------------------------
# one trial's trajectories and scores


def trial_trajectories(ctx: ExperimentContext, n: int, length: int,
                       ss: np.random.SeedSequence) -> TrajectorySet:
    """The n trajectories of a trial, demonstrators round robin.

    Trajectory ``i`` comes from ``demonstrators[i % D]``; child ``d`` of
    ``ss.spawn(D)`` drives demonstrator ``d``. A nested trial draws
    ``max(counts)`` trajectories once and fits on their prefixes.

    Parameters
    ----------
    ctx : ExperimentContext
    n, length : int
        Number of trajectories and states per trajectory.
    ss : numpy.random.SeedSequence
        Usually :func:`dmirl.experiments.seeding.trajectory_stream` of the trial seed.

    Returns
    -------
    TrajectorySet
        ``n`` trajectories with their actions, in round-robin order.
    """
    demos = ctx.demonstrators
    D = len(demos)
    streams = ss.spawn(D)
    parts: list[TrajectorySet | None] = []
    for d, (demo, child) in enumerate(zip(demos, streams)):
        count = len(range(d, n, D))
        if count:
            parts.append(rollout(demo.mdp, demo.policy, count, length,
                                 rng=np.random.default_rng(child)))
        else:
            parts.append(None)
    if D == 1 and parts[0] is not None:
        return parts[0]
    # Block d holds trajectories d, d + D, ...: restore the round-robin order.
    order = np.concatenate([np.arange(d, n, D) for d in range(D)])
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = np.arange(n)
    used = [p for p in parts if p is not None]
    states = np.concatenate([p.states for p in used])
    actions = np.concatenate([p.actions for p in used])
    lengths = np.concatenate([p.lengths for p in used])
    joined = TrajectorySet(states, np.concatenate([[0], np.cumsum(lengths)]), actions,
                           demos[0].mdp.n_states)
    return joined.subset(inverse)


def trial_visitation(ctx: ExperimentContext, n: int, length: int, gamma: float,
                     ss: np.random.SeedSequence) -> sp.csr_matrix:
    """(n, S_train) discounted visitation of :func:`trial_trajectories`' trajectories.

    Built per demonstrator and stacked, the way the figures were computed:
    :func:`dmirl.discounted_visitation` of the joined set sums a trajectory's
    repeated states in another order, so its last bits may differ.
    """
    demos = ctx.demonstrators
    D = len(demos)
    S = demos[0].mdp.n_states
    blocks = []
    for d, (demo, child) in enumerate(zip(demos, ss.spawn(D))):
        count = len(range(d, n, D))
        if count == 0:
            blocks.append(sp.csr_matrix((0, S)))
            continue
        traj = rollout(demo.mdp, demo.policy, count, length, rng=np.random.default_rng(child))
        blocks.append(discounted_visitation(traj, S, gamma))
    if D == 1:
        return blocks[0]
    # Row j of block d is trajectory d + j * D: restore the round-robin order.
    order = np.concatenate([np.arange(d, n, D) for d in range(D)])
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = np.arange(n)
    return sp.vstack(blocks, format="csr")[inverse]


def possible_score_range(ctx: ExperimentContext, length: int, gamma: float) -> tuple:
    """``(lo, hi)``: every score a trajectory of ``length`` states can have."""
    horizon = (1.0 - gamma ** length) / (1.0 - gamma) if gamma < 1 else float(length)
    return float(ctx.train_reward.min()) * horizon, float(ctx.train_reward.max()) * horizon


def judge_scores(config: ExperimentConfig, v_true: np.ndarray, level,
                 rng: np.random.Generator) -> np.ndarray:
    """The judge's scores of all of a trial's trajectories at one level.

    Noise (``condition = "eta"``) is drawn once for all trajectories, so the
    scores of the first ``n`` are the same for every ``n``; quantisation
    depends on the scored prefix's range and is left to :func:`judged_prefix`.
    See docs/design.md, "Scores and noise".
    """
    if config.judge.condition == "eta":
        return multiplicative_noise(v_true, float(level), rng)
    return v_true


def judged_prefix(config: ExperimentConfig, ctx: ExperimentContext, v: np.ndarray, level,
                  n: int) -> np.ndarray:
    """The scores the judge gives the first ``n`` trajectories.

    ``v`` is :func:`judge_scores`'s output; under ``condition = "bins"`` the
    prefix is quantised into ``level`` bins over the possible scores
    (``bin_range = "possible"``) or over the prefix's own range.
    """
    if config.judge.condition != "bins":
        return v[:n]
    if config.judge.bin_range == "possible":
        lo, hi = possible_score_range(ctx, config.trajectories.length, config.terrain.gamma)
        return quantise(v[:n], int(level), lo, hi)
    return quantise(v[:n], int(level))
