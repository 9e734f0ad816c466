"""One runner for every figure config: trials -> trajectories -> scores -> fits -> f.

The unit of work is a *trial* (:func:`run_trial`): it draws the trial's
trajectories, scores them at every level of the judge's corruption, fits one
DM-IRL reward per (level, trajectory count), solves the evaluation MDP for all
of them in one batched :func:`dmirl.solve` and returns one row per run. Trials
are independent and seeded from the config alone (:func:`trial_seed`), so the
CSV does not depend on ``jobs`` or the backend: a trial is computed the same
way wherever it runs.

Seeding (SPEC §6: every random routine takes a seed)
----------------------------------------------------
With ``trajectories.nested = true`` (the default, a learning curve) the seed of
trial ``t`` is derived by :class:`numpy.random.SeedSequence` from
``(trials.seed, figure, t)``. From it, the trial's trajectory stream draws
``max(counts)`` trajectories once; the run with ``n`` trajectories uses the
first ``n`` of them, at every level (common random numbers: the lines of a
figure differ by the judge's corruption only). The judge's noise at level
``l`` has its own stream, derived from ``(seed, condition, l)``, and is also
nested in ``n``. With ``nested = false`` every (condition, level, n, trial)
run gets its own seed from ``(trials.seed, figure, t, condition, level, n)``
and its own trajectories. Either way the CSV's ``seed`` column is the seed the
row's randomness was derived from, and :func:`run_trial` with that trial
recomputes it.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..estimators import DMIRL, DMIRLCV, RankDeficiencyWarning, ZeroWeightsWarning
from ..evaluation import learning_score, linear_ceiling_reward, policy_score, random_policy
from ..mdp import TabularMDP, solve
from ..ratings import multiplicative_noise, quantise
from ..scaling import feature_scale
from ..trajectories import discounted_visitation, rollout, visitation_feature_sums
from .config import ExperimentConfig

__all__ = [
    "COMPARISON_CSV_COLUMNS",
    "Demonstrator",
    "ExperimentContext",
    "ExperimentResult",
    "build_context",
    "context_feature_scale",
    "load_terrain",
    "run",
    "run_trial",
    "trial_seed",
]

CSV_COLUMNS = ("figure", "condition", "level", "n_trajectories", "trial", "seed", "f")
#: A comparison figure (``[[variants]]``) adds the estimator's label as a last column.
COMPARISON_CSV_COLUMNS = CSV_COLUMNS + ("estimator",)


# ---------------------------------------------------------------------------
# the data a figure runs on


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
        (round robin, SPEC §5).
    train_reward : (S_train,) ndarray
        The judge's hidden reward ``R_true`` on the training states.
    train_features : (S_train, k) array
        ``Phi`` of the training states (the rows of ``M`` are built from it).
    eval_mdp : TabularMDP
        The learner's MDP in which the learned reward is solved and scored.
    eval_reward : (S_eval,) ndarray
        ``R_true`` on the evaluation states (f's reference, SPEC §3).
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
    train_features: object
    eval_mdp: TabularMDP
    eval_reward: np.ndarray
    eval_features: object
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
            Compute floor and roof (SPEC §7) now.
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
    """Floor and roof of a figure (SPEC §7): f of the random policy and of the ceiling.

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
    f = learning_score(mdp, R, np.column_stack(rewards))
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


_DEMONSTRATOR_NAMES = ("stuck once in a tree cell", "escapes a tree cell w.p. 0.5",
                       "random direction w.p. 0.5")


def _transfer_demonstrators(train_terrain, gamma: float) -> tuple:
    """The three demonstrators of SPEC §5 on the training half.

    Dynamics from :func:`dmirl.terrain.dynamics.transfer_demonstrators`. Each
    demonstrator follows the true optimal policy -- optimal for the true
    reward in the learner's deterministic grid over the training half -- with
    probability 0.75 and the action 90 degrees clockwise of it with
    probability 0.25 (:func:`dmirl.terrain.dynamics.noisy_policy`).
    """
    from ..terrain import dynamics
    mdps = dynamics.transfer_demonstrators(train_terrain, gamma=gamma)
    grid = _with_gamma(train_terrain.mdp, gamma)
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
    train_mdp = _with_gamma(train_t.mdp, tc.gamma)
    eval_mdp = _with_gamma(eval_t.mdp, tc.gamma)
    Phi_train = train_t.features(tc.features)
    Phi_eval = Phi_train if eval_t is train_t else eval_t.features(tc.features)
    if config.trajectories.demonstrators == "random":
        demos = (Demonstrator(train_mdp, "random"),)
    else:
        demos = _transfer_demonstrators(train_t, tc.gamma)
    desc = f"{tc.name}, {tc.features} features (k = {Phi_train.shape[1]}), gamma {tc.gamma}"
    if tc.split == "halves":
        return ExperimentContext.from_arrays(demos, train_t.cell_reward, Phi_train, eval_mdp,
                                             eval_t.cell_reward, Phi_eval, desc)
    return ExperimentContext.from_arrays(demos, train_t.cell_reward, Phi_train,
                                         description=desc)


def _with_gamma(mdp: TabularMDP, gamma: float) -> TabularMDP:
    return mdp if mdp.gamma == gamma else mdp.with_gamma(gamma)


# ---------------------------------------------------------------------------
# seeds


def _word(text: str) -> int:
    return zlib.crc32(text.encode("utf-8"))


def _level_word(level) -> int:
    return int(round(float(level) * 1_000_000))


def trial_seed(config: ExperimentConfig, trial: int, level=None, n=None) -> int:
    """The seed of a trial (nested design) or of one run (``nested = false``).

    A 32-bit integer from :class:`numpy.random.SeedSequence` over
    ``(trials.seed, figure, trial)`` and, for independent runs, ``(condition,
    level, n)``. It depends on the config only, never on the job layout.
    """
    words = [config.trials.seed, _word(config.figure), int(trial)]
    if not config.trajectories.nested:
        if level is None or n is None:
            raise ValueError("level, n: independent runs (nested = false) are seeded "
                             "per (level, n) as well")
        words += [_word(config.judge.condition), _level_word(level), int(n)]
    return int(np.random.SeedSequence(words).generate_state(1, np.uint32)[0])


# ---------------------------------------------------------------------------
# one trial


def _visitation(ctx: ExperimentContext, n: int, length: int, gamma: float,
                ss: np.random.SeedSequence) -> sp.csr_matrix:
    """(n, S_train) discounted visitation of n trajectories, demonstrators round robin."""
    demos = ctx.demonstrators
    D = len(demos)
    S = demos[0].mdp.n_states
    streams = ss.spawn(D)
    blocks = []
    for d, (demo, child) in enumerate(zip(demos, streams)):
        count = len(range(d, n, D))
        if count == 0:
            blocks.append(sp.csr_matrix((0, S)))
            continue
        traj = rollout(demo.mdp, demo.policy, count, length, rng=np.random.default_rng(child))
        blocks.append(discounted_visitation(traj, S, gamma))
    if D == 1:
        return blocks[0]
    Z = sp.vstack(blocks, format="csr")
    # Row j of block d is trajectory d + j * D: restore the round-robin order.
    order = np.concatenate([np.arange(d, n, D) for d in range(D)])
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = np.arange(n)
    return Z[inverse]


def _possible_score_range(ctx: ExperimentContext, length: int, gamma: float):
    horizon = (1.0 - gamma ** length) / (1.0 - gamma) if gamma < 1 else float(length)
    return float(ctx.train_reward.min()) * horizon, float(ctx.train_reward.max()) * horizon


def _judge(config, ctx, v_true, level, rng):
    """The judge's scores at one corruption level, nested in n (SPEC §2)."""
    if config.judge.condition == "eta":
        return multiplicative_noise(v_true, float(level), rng)
    return v_true  # quantisation depends on the prefix's range: done per run


def _quantised(config, ctx, v, bins):
    if config.judge.bin_range == "possible":
        lo, hi = _possible_score_range(ctx, config.trajectories.length,
                                       config.terrain.gamma)
        return quantise(v, int(bins), lo, hi)
    return quantise(v, int(bins))


def _estimator(est, ctx: ExperimentContext):
    """A :class:`dmirl.DMIRL` (or :class:`dmirl.DMIRLCV`) for one estimator config.

    One estimator per (trial, level) sequence: with ``warm_start`` each lasso
    fit starts from the fit with fewer trajectories (the optimum is the same).
    """
    scale = None
    if est.feature_scale is not None:
        scale = context_feature_scale(ctx, est.feature_scale, est.scale_states)
    if est.cv:
        return DMIRLCV(method=est.method, l1_ratio=est.l1_ratio, feature_scale=scale,
                       column_scaling=est.column_scaling, tol=est.tol,
                       max_iter=est.max_iter)
    return DMIRL(method=est.method, alpha=est.alpha, column_scaling=est.column_scaling,
                 tol=est.tol, max_iter=est.max_iter, warn_rank=False, warm_start=True,
                 l1_ratio=est.l1_ratio, feature_scale=scale)


def _fit(model, M: np.ndarray, v: np.ndarray):
    """``(w_hat, converged)`` of ``model`` fitted to ``M (n, k)``, ``v (n,)``."""
    from .. import LassoConvergenceWarning

    with warnings.catch_warnings():
        # non-converged fits are counted and reported in FIG.md instead
        warnings.simplefilter("ignore", LassoConvergenceWarning)
        warnings.simplefilter("ignore", RankDeficiencyWarning)
        warnings.simplefilter("ignore", ZeroWeightsWarning)
        model.fit(M, v)
    return model.coef_.copy(), bool(model.converged_)


def _learned_rewards(Phi, W: np.ndarray) -> np.ndarray:
    """``Phi @ W`` (S, m) touching only the features some column of ``W`` uses."""
    used = np.flatnonzero(np.any(W != 0, axis=1))
    if used.size == 0:
        return np.zeros((Phi.shape[0], W.shape[1]))
    sub = Phi[:, used]
    sub = sub.toarray() if sp.issparse(sub) else np.asarray(sub, dtype=np.float64)
    return sub @ W[used]


def _trial_task(config: ExperimentConfig, context: ExperimentContext, trial: int):
    """``(rows, n_not_converged)`` of one trial: :func:`run_trial` plus a count
    of the LASSO fits that stopped before their duality-gap tolerance."""
    cfg, ctx = config, context
    gamma = cfg.terrain.gamma
    length = cfg.trajectories.length
    counts = cfg.trajectories.counts
    levels = cfg.judge.levels
    cond = cfg.judge.condition
    keys, seeds, W = [], [], []
    estimators = cfg.estimators
    failed = 0
    if cfg.trajectories.nested:
        seed = trial_seed(cfg, trial)
        traj_ss, noise_root = np.random.SeedSequence([seed, 0]), seed
        Z = _visitation(ctx, counts[-1], length, gamma, traj_ss)
        M = visitation_feature_sums(Z, ctx.train_features)
        v_true = Z @ ctx.train_reward
        for level in levels:
            rng = np.random.default_rng(
                np.random.SeedSequence([noise_root, 1, _word(cond), _level_word(level)]))
            v = _judge(cfg, ctx, v_true, level, rng)
            for est in estimators:
                model = _estimator(est, ctx)
                for n in counts:
                    vn = _quantised(cfg, ctx, v[:n], level) if cond == "bins" else v[:n]
                    w, ok = _fit(model, M[:n], vn)
                    W.append(w)
                    failed += not ok
                    keys.append((level, n, est.label))
                    seeds.append(seed)
    else:
        for level in levels:
            for n in counts:
                seed = trial_seed(cfg, trial, level, n)
                Z = _visitation(ctx, n, length, gamma, np.random.SeedSequence([seed, 0]))
                M = visitation_feature_sums(Z, ctx.train_features)
                v_true = Z @ ctx.train_reward
                rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
                v = _judge(cfg, ctx, v_true, level, rng)
                if cond == "bins":
                    v = _quantised(cfg, ctx, v, level)
                for est in estimators:
                    w, ok = _fit(_estimator(est, ctx), M, v)
                    W.append(w)
                    failed += not ok
                    keys.append((level, n, est.label))
                    seeds.append(seed)
    R_hat = _learned_rewards(ctx.eval_features, np.column_stack(W))
    f = np.atleast_1d(learning_score(ctx.eval_mdp, ctx.eval_reward, R_hat))
    if cfg.variants:
        rows = [(cfg.figure, cond, level, n, int(trial), int(s), float(fi), label)
                for (level, n, label), s, fi in zip(keys, seeds, f)]
    else:
        rows = [(cfg.figure, cond, level, n, int(trial), int(s), float(fi))
                for (level, n, _), s, fi in zip(keys, seeds, f)]
    return rows, failed


def run_trial(config: ExperimentConfig, context: ExperimentContext, trial: int) -> list:
    """All runs of one trial: one row per (level, n_trajectories).

    Parameters
    ----------
    config : ExperimentConfig
    context : ExperimentContext
    trial : int

    Returns
    -------
    list of tuples ``(figure, condition, level, n_trajectories, trial, seed, f)``
        In config order: levels outer, counts inner. A comparison figure
        (``config.variants``) adds the estimator's label as an eighth field
        (levels outer, then estimators, then counts).
    """
    return _trial_task(config, context, trial)[0]


# ---------------------------------------------------------------------------
# the sweep


@dataclass(frozen=True, eq=False)
class ExperimentResult:
    """Rows of a figure's sweep plus its baselines and timing.

    Attributes
    ----------
    config : ExperimentConfig
    rows : list of tuples
        One per run, in the order of :data:`CSV_COLUMNS`, sorted by
        (level, n_trajectories, trial) in config order.
    baselines : dict
        ``floor``, ``roof`` (and ``roof_transfer``), see :class:`ExperimentContext`.
    wall_time : float
        Seconds spent in :func:`run` (context building included).
    info : dict
        Backend, jobs, terrain description.
    """

    config: ExperimentConfig
    rows: list
    baselines: dict
    wall_time: float = 0.0
    info: dict = field(default_factory=dict)

    def f_values(self, level, n, estimator=None) -> np.ndarray:
        """(trials,) f of every trial at one (level, n_trajectories).

        ``estimator``: the label of one line of a comparison figure (default:
        its first variant).
        """
        lv = float(level)
        if self.config.variants:
            label = self.config.variants[0].label if estimator is None else estimator
            return np.array([r[6] for r in self.rows
                             if float(r[2]) == lv and r[3] == n and r[7] == label])
        return np.array([r[6] for r in self.rows if float(r[2]) == lv and r[3] == n])

    def summary_by_estimator(self) -> list:
        """Per (estimator, level, n): ``dict(estimator, level, n, mean, sd, se, count)``.

        For a comparison figure, in config order; for an ordinary figure the
        one estimator's label and :meth:`summary`'s numbers.
        """
        out = []
        for est in self.config.estimators:
            for level in self.config.judge.levels:
                for n in self.config.trajectories.counts:
                    f = self.f_values(level, n, est.label if self.config.variants else None)
                    sd = float(f.std(ddof=1)) if f.size > 1 else 0.0
                    out.append(dict(estimator=est.label, level=level, n=n,
                                    mean=float(f.mean()) if f.size else float("nan"), sd=sd,
                                    se=sd / math.sqrt(f.size) if f.size else float("nan"),
                                    count=int(f.size)))
        return out

    def summary(self) -> list:
        """Per (level, n): ``dict(level, n, mean, sd, se, count)`` in config order.

        A cell without runs has ``count = 0`` and NaN statistics.
        """
        out = []
        for level in self.config.judge.levels:
            for n in self.config.trajectories.counts:
                f = self.f_values(level, n)
                if f.size == 0:  # no runs at this cell (yet): nothing to average
                    out.append(dict(level=level, n=n, mean=math.nan, sd=math.nan,
                                    se=math.nan, count=0))
                    continue
                sd = float(f.std(ddof=1)) if f.size > 1 else 0.0
                out.append(dict(level=level, n=n, mean=float(f.mean()), sd=sd,
                                se=sd / math.sqrt(f.size), count=int(f.size)))
        return out

    def to_csv(self, path) -> None:
        """Write the rows with the columns ``figure,condition,level,n_trajectories,trial,seed,f``."""
        cols = COMPARISON_CSV_COLUMNS if self.config.variants else CSV_COLUMNS
        lines = [",".join(cols)]
        for fig, cond, level, n, trial, seed, f, *label in self.rows:
            lv = str(int(level)) if cond == "bins" else repr(float(level))
            extra = "".join("," + _csv_field(x) for x in label)
            lines.append(f"{fig},{cond},{lv},{n},{trial},{seed},{f!r}{extra}")
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write("\n".join(lines) + "\n")


def _csv_field(text: str) -> str:
    if any(c in text for c in ',"\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _sort_rows(config, rows):
    lv = {float(l): i for i, l in enumerate(config.judge.levels)}
    nn = {n: i for i, n in enumerate(config.trajectories.counts)}
    ee = {e.label: i for i, e in enumerate(config.variants)}
    if config.variants:
        return sorted(rows, key=lambda r: (ee[r[7]], lv[float(r[2])], nn[r[3]], r[4]))
    return sorted(rows, key=lambda r: (lv[float(r[2])], nn[r[3]], r[4]))


def _progress(total: int, desc: str, enabled):
    from tqdm.auto import tqdm
    # disable=None: tqdm shows the bar only when stderr is a terminal.
    return tqdm(total=total, desc=desc, unit="run",
                disable=None if enabled is None else not enabled, leave=False)


def run(config: ExperimentConfig, context: ExperimentContext | None = None, *,
        jobs: int = 1, backend: str = "loky", scheduler=None, progress=None,
        terrain=None) -> ExperimentResult:
    """Run every trial of a figure config and collect its rows.

    Parameters
    ----------
    config : ExperimentConfig
    context : ExperimentContext, optional
        Prebuilt context (e.g. your own MDP); built from the config's terrain
        (:func:`build_context`) when omitted.
    jobs : int
        Worker processes for ``backend="loky"`` (1 = in this process, -1 =
        all cores), or local workers when ``backend="dask"`` and no
        ``scheduler`` is given.
    backend : {"loky", "dask"}
        ``"dask"`` runs the trials on a dask.distributed cluster (the
        optional ``dask`` extra).
    scheduler : str or distributed.Client, optional
        Address of an existing Dask scheduler (or a connected client).
    progress : bool or None
        Show a progress bar over runs; None = only when stderr is a terminal.
    terrain : object, optional
        A loaded terrain to build the context from.

    Returns
    -------
    ExperimentResult
        Its rows do not depend on ``jobs`` or ``backend``.
    """
    if backend not in ("loky", "dask"):
        raise ValueError(f"backend: must be 'loky' or 'dask', got {backend!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ValueError(f"jobs: must be a positive integer or -1, got {jobs!r}")
    t0 = time.perf_counter()
    ctx = build_context(config, terrain) if context is None else context
    for est in config.estimators:  # once here, not in every worker
        if est.feature_scale is not None:
            context_feature_scale(ctx, est.feature_scale, est.scale_states)
    trials = list(range(config.trials.count))
    per_trial = config.n_runs // config.trials.count
    bar = _progress(config.n_runs, config.figure, progress)
    rows = []
    try:
        if backend == "dask":
            results = _run_dask(config, ctx, trials, jobs, scheduler,
                                lambda: bar.update(per_trial))
        elif jobs == 1:
            results = []
            for t in trials:
                results.append(_trial_task(config, ctx, t))
                bar.update(per_trial)
        else:
            from joblib import Parallel, delayed

            from ..mdp import call_with_solver_threads, worker_solver_threads
            threads = worker_solver_threads(jobs)
            par = Parallel(n_jobs=jobs, backend="loky", return_as="generator")
            results = []
            for res in par(delayed(call_with_solver_threads)(threads, _trial_task, config,
                                                             ctx, t) for t in trials):
                results.append(res)
                bar.update(per_trial)
    finally:
        bar.close()
    failed = 0
    for res, n_failed in results:
        rows.extend(res)
        failed += n_failed
    info = dict(backend=backend, jobs=jobs, context=ctx.description,
                fits_not_converged=failed)
    return ExperimentResult(config, _sort_rows(config, rows), dict(ctx.baselines),
                            time.perf_counter() - t0, info)


def _run_dask(config, ctx, trials, jobs, scheduler, tick: Callable) -> list:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ModuleNotFoundError as exc:  # pragma: no cover - optional extra
        raise ModuleNotFoundError("backend 'dask' needs the optional extra: "
                                  "pip install 'dmirl[dask]'") from exc
    own_cluster = None
    if scheduler is None:
        own_cluster = LocalCluster(n_workers=max(jobs, 1), threads_per_worker=1,
                                   processes=True, dashboard_address=None)
        client = Client(own_cluster)
    elif isinstance(scheduler, str):
        client = Client(scheduler)
    else:
        client = scheduler
    try:
        ctx_future = client.scatter(ctx, broadcast=True)
        futures = client.map(_trial_task, [config] * len(trials), [ctx_future] * len(trials),
                             trials, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results = [None] * len(trials)
        for fut in as_completed(futures):
            results[index[fut.key]] = fut.result()
            tick()
        return results
    finally:
        if client is not scheduler:
            client.close()
        if own_cluster is not None:
            own_cluster.close()
