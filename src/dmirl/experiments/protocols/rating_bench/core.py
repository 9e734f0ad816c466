"""The benchmark of learning from ratings: methods x tasks x raters x budgets.

Every method learns a reward from the same rated walks
(:mod:`.tasks`) and is scored by

* ``regret``: ``1 - f``, the normalised regret of the policy optimal for the
  learned reward, exact on these tabular tasks (docs/design.md, "The learning
  score");
* ``epic``: the EPIC distance to the true reward (:func:`dmirl.epic_distance`);
* ``tau``: Kendall's tau between predicted and true returns of held-out walks;

and, from the budget curve, queries to reach a regret (:mod:`.summary`).

Rater panels (:mod:`dmirl.ratings.simulated`), offsets and noise in units of
the true scores' standard deviation on the task: ``affine`` (offsets N(0, 1),
scales log-uniform on [0.5, 2], noise 0.1), ``affine-k3`` (the same, every walk
rated by 3 of the 5 raters), ``ecdf`` (5-level ECDF ratings of Metz et al.,
noise 0.1), ``mistakes`` (affine plus random scores with probability 0.1),
``myopic`` (affine, each rater discounting with 0.7 and skipping 10% of the
walks). Each walk is rated by ``k`` raters of a panel of 5.

One trial is one (task, seed): it draws the task, the walks and the panels
and fits every method on every panel and budget (the budgets are nested:
budget 10 is the first 10 walks of budget 30), so the methods and budgets of a
trial see the same data and their differences are paired. Trials run through
:func:`dmirl.experiments.runner.run_trials` (``--jobs``, ``--backend dask``),
seeded by the config alone.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.stats import kendalltau

from .tasks import TASKS, make_task

__all__ = ["BenchConfig", "METHODS", "PANELS", "RATERS", "TASKS", "run_bench", "run_trial"]

#: name -> (kind, raters per walk)
PANELS = {"affine": ("affine", 1), "affine-k3": ("affine", 3), "ecdf": ("ecdf", 1),
          "mistakes": ("mistakes", 1), "myopic": ("myopic", 1)}
RATERS = tuple(PANELS)
METHODS = ("dmirl", "bayes", "raters", "bradley-terry", "rating-rl", "ranking", "gp")
#: The DM-IRL variants (the "best variant" of the targets is the best of these).
DMIRL_VARIANTS = ("dmirl", "bayes", "raters")


@dataclass(frozen=True)
class BenchConfig:
    """What one benchmark run covers (``quick``: a CI smoke run)."""

    tasks: tuple = TASKS
    raters: tuple = ("affine", "affine-k3", "ecdf", "mistakes")
    budgets: tuple = (5, 10, 30, 100)
    methods: tuple = METHODS
    seeds: int = 10
    #: the trials are seeds ``first_seed .. first_seed + seeds - 1`` (runs in chunks merge)
    first_seed: int = 0
    gamma: float = 0.9
    panel_size: int = 5
    #: RaterDMIRL's sweep cap (its default is 500; ``warned`` records fits that stop there)
    rater_max_iter: int = 100

    @classmethod
    def quick(cls, seeds: int = 2) -> BenchConfig:
        return cls(raters=("affine",), budgets=(10, 30), seeds=seeds)

    def check(self) -> BenchConfig:
        for name, values, known in (("tasks", self.tasks, TASKS), ("raters", self.raters, RATERS),
                                    ("methods", self.methods, METHODS)):
            bad = [v for v in values if v not in known]
            if bad or not values:
                raise ValueError(f"{name}: unknown {bad!r} (choose from {', '.join(known)})"
                                 if bad else f"{name}: empty")
        if not self.budgets or min(self.budgets) < 2:
            raise ValueError(f"budgets: need budgets >= 2, got {self.budgets!r}")
        if self.first_seed < 0:
            raise ValueError(f"first_seed: must be >= 0, got {self.first_seed}")
        if self.seeds < 1:
            raise ValueError(f"seeds: must be >= 1, got {self.seeds}")
        return self


def _panel(name, R, gamma, sd, rng, n):
    from ....ratings import affine_panel

    kind = PANELS[name][0]
    if kind == "affine":
        return affine_panel(R, gamma, n, offset_sd=sd, rng=rng, noise_sd=0.1 * sd)
    if kind == "ecdf":
        return affine_panel(R, gamma, n, offset_sd=0.0, scale_range=(1.0, 1.0), rng=rng,
                            noise_sd=0.1 * sd, ecdf_levels=5)
    if kind == "mistakes":
        return affine_panel(R, gamma, n, offset_sd=sd, rng=rng, noise_sd=0.1 * sd,
                            mistake_prob=0.1)
    return affine_panel(R, gamma, n, offset_sd=sd, rng=rng, noise_sd=0.1 * sd,
                        rater_gamma=0.7, skip_prob=0.1)


def _fit(method, X, v, judges, walks, Phi, gamma, rater_max_iter=500):
    import dmirl

    from ....baselines import BradleyTerry, GPReward, RankingLoss, RatingRL

    if method == "dmirl":
        return dmirl.DMIRL(method="l2").fit(X, v).reward(Phi)
    if method == "bayes":
        return dmirl.BayesianDMIRL().fit(X, v).reward(Phi)
    if method == "raters":
        return dmirl.RaterDMIRL(max_iter=rater_max_iter).fit(X, v, judges=judges).reward(Phi)
    if method == "bradley-terry":
        if X.shape[1] > X.shape[0]:
            # more features than walks: fit in the walks' row space (X = Z V^T, V
            # orthonormal). The L2-penalised optimum lies in that span (its gradient is
            # a combination of pair differences of rows of X), so the reward Phi V w' is
            # the same as the fit on X gives, at r columns instead of k.
            V = np.linalg.svd(X, full_matrices=False)[2].T
            return (Phi @ V) @ BradleyTerry().fit(X @ V, v).coef_
        return BradleyTerry().fit(X, v).reward(Phi)
    if method == "rating-rl":
        return RatingRL(n_classes=5).fit(X, v).reward(Phi)
    if method == "ranking":
        return RankingLoss(n_classes=5).fit(X, v).reward(Phi)
    if method == "gp":
        return GPReward(Phi, gamma=gamma).fit(walks, v).reward(Phi)
    raise ValueError(f"method: unknown {method!r} (one of {METHODS})")


def run_trial(inputs, trial):
    """One (task, seed): every panel, budget and method. ``inputs = (config, task, seed)``.

    Returns
    -------
    rows : list of dict
        ``task, raters, k, budget, method, seed, regret, epic, tau, n_scores,
        warned, seconds``; ``warned`` is 1 when RaterDMIRL stopped at its sweep
        cap before its tolerance.
    """
    import dmirl

    from ....ratings import rate_panel

    config, task_name, base_seed = inputs
    ti = TASKS.index(task_name)
    rng = np.random.default_rng([base_seed, ti, trial])
    task = make_task(task_name, rng, config.gamma)
    Phi, R, gamma = task.Phi, task.R, config.gamma
    n_max = max(config.budgets)
    walks = dmirl.rollout(task.mdp, "random", n_max + task.n_held_out, task.length, rng=rng)
    states = walks.states.reshape(len(walks), task.length)
    true = dmirl.true_scores(walks, R, gamma)
    M = dmirl.discounted_feature_sums(walks, Phi, gamma)
    held = np.arange(n_max, len(walks))
    sd = float(np.std(true[:n_max])) or 1.0
    rows = []
    for raters in config.raters:
        panel = _panel(raters, R, gamma, sd, rng, config.panel_size)
        k = PANELS[raters][1]
        # the budgets are nested: one rating of the largest, then its prefixes
        items_all, judges_all, v_all = rate_panel(states[:n_max], panel, k=k, rng=rng)
        for budget in config.budgets:
            keep = items_all < budget
            items, judges, v = items_all[keep], judges_all[keep], v_all[keep]
            X = M[items]
            R_hats, cells = [], []
            for method in config.methods:
                t0 = time.perf_counter()
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    R_hat = _fit(method, X, v, judges, states[items], Phi, gamma,
                                 config.rater_max_iter)
                sec = time.perf_counter() - t0
                R_hats.append(np.asarray(R_hat, dtype=float))
                cells.append((method, sec, sum(w.category.__name__ == "RaterConvergenceWarning"
                                               for w in caught)))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                f = np.atleast_1d(dmirl.learning_score(task.mdp, R, np.column_stack(R_hats)))
            for (method, sec, warned), R_hat, fi in zip(cells, R_hats, f):
                pred = dmirl.true_scores(states[held], R_hat, gamma)
                tau = kendalltau(pred, true[held]).statistic
                rows.append(dict(task=task_name, raters=raters, k=k, budget=budget,
                                 method=method, seed=trial,
                                 regret=max(0.0, 1.0 - float(fi)),
                                 epic=dmirl.epic_distance(R_hat, R, gamma),
                                 tau=float(tau) if np.isfinite(tau) else 0.0,
                                 n_scores=int(v.size), warned=warned, seconds=sec))
    return rows


def run_bench(config: BenchConfig, seed: int = 0, *, jobs: int = 1, backend: str = "loky",
              scheduler=None, progress=False):
    """Run every (task, raters, budget, method, seed) cell.

    Parameters
    ----------
    config : BenchConfig
    seed : int
        Base seed; trial ``s`` of task ``t`` draws from ``default_rng([seed, t, s])``.
    jobs, backend, scheduler, progress
        As :func:`dmirl.experiments.runner.run_trials`; the rows do not depend on them.

    Returns
    -------
    rows : list of dict
        One per fit, in (task, seed, raters, budget, method) order (see :func:`run_trial`).
    """
    from ...runner import run_trials

    config.check()
    seeds = range(config.first_seed, config.first_seed + config.seeds)
    work = [((config, task, seed), s) for task in config.tasks for s in seeds]
    # one tuple object per task: the Dask backend scatters each once
    by_task: dict[str, tuple] = {}
    work = [(by_task.setdefault(inp[1], inp), s) for inp, s in work]
    out = run_trials(run_trial, work, jobs=jobs, backend=backend, scheduler=scheduler,
                     progress=progress, desc="bench", blas_threads=1)
    return [row for rows in out for row in rows]
