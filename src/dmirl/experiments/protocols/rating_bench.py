"""The benchmark of learning from ratings: methods x tasks x raters x budgets.

A minimal version of the benchmark of docs/raters.md: every method learns a
reward from the same rated walks and is scored by

* ``regret``: ``1 - f``, the normalised regret of the policy optimal for the
  learned reward, exact on these tabular tasks (docs/design.md, "The learning
  score");
* ``epic``: the EPIC distance to the true reward (:func:`dmirl.epic_distance`);
* ``tau``: Kendall's tau between predicted and true returns of held-out walks.

Tasks (all tabular, built by :func:`dmirl.grid_mdp`): ``chain``, a 1 x 12 chain
(IDRL's chain shape: reward at the far end) with 4 Gaussian-bump features, and
``grid``, a random 8 x 8 grid with 5 random features. Raters
(:mod:`dmirl.ratings.simulated`): ``affine`` (offsets N(0, 1) and scales
log-uniform on [0.5, 2], in true-score units, plus noise of 0.1), ``ecdf``
(5-level ECDF ratings of Metz et al., noise 0.1), ``mistakes`` (affine plus
random scores with probability 0.1). Each walk is rated by ``k`` raters of a
panel of 5.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.stats import kendalltau

__all__ = ["BenchConfig", "METHODS", "RATERS", "TASKS", "run_bench", "summary_table"]

TASKS = ("chain", "grid")
RATERS = ("affine", "ecdf", "mistakes")
METHODS = ("dmirl", "bayes", "raters", "bradley-terry", "rating-rl", "ranking", "gp")


@dataclass(frozen=True)
class BenchConfig:
    """What one benchmark run covers (``quick``: a CI smoke run)."""

    tasks: tuple = TASKS
    raters: tuple = RATERS
    budgets: tuple = (5, 10, 30, 100)
    methods: tuple = METHODS
    seeds: int = 10
    k: int = 1
    n_held_out: int = 100
    gamma: float = 0.9
    length: int = 15

    @classmethod
    def quick(cls, seeds: int = 2) -> BenchConfig:
        return cls(raters=("affine",), budgets=(10, 30), seeds=seeds)


def _task(name, rng, gamma):
    import dmirl

    if name == "chain":
        n = 12
        x = np.arange(n) / (n - 1)
        centres = np.linspace(0, 1, 4)
        Phi = np.exp(-((x[:, None] - centres[None, :]) ** 2) / (2 * 0.15 ** 2))
        w = np.array([0.0, 0.1, 0.3, 1.0]) + 0.05 * rng.normal(size=4)
        mdp = dmirl.grid_mdp(1, n, Phi, gamma)
    elif name == "grid":
        Phi = rng.random((64, 5))
        w = rng.normal(size=5)
        mdp = dmirl.grid_mdp(8, 8, Phi, gamma)
    else:
        raise ValueError(f"task: unknown {name!r} (one of {TASKS})")
    return mdp, Phi, Phi @ w


def _panel(name, R, gamma, sd, rng):
    from ...ratings import affine_panel

    if name == "affine":
        return affine_panel(R, gamma, 5, offset_sd=sd, rng=rng, noise_sd=0.1 * sd)
    if name == "ecdf":
        return affine_panel(R, gamma, 5, offset_sd=0.0, scale_range=(1.0, 1.0), rng=rng,
                            noise_sd=0.1 * sd, ecdf_levels=5)
    if name == "mistakes":
        return affine_panel(R, gamma, 5, offset_sd=sd, rng=rng, noise_sd=0.1 * sd,
                            mistake_prob=0.1)
    raise ValueError(f"raters: unknown {name!r} (one of {RATERS})")


def _fit(method, X, v, judges, walks, Phi, gamma):
    import dmirl

    from ...baselines import BradleyTerry, GPReward, RankingLoss, RatingRL

    if method == "dmirl":
        return dmirl.DMIRL(method="l2").fit(X, v).reward(Phi)
    if method == "bayes":
        return dmirl.BayesianDMIRL().fit(X, v).reward(Phi)
    if method == "raters":
        return dmirl.RaterDMIRL().fit(X, v, judges=judges).reward(Phi)
    if method == "bradley-terry":
        return BradleyTerry().fit(X, v).reward(Phi)
    if method == "rating-rl":
        return RatingRL(n_classes=5).fit(X, v).reward(Phi)
    if method == "ranking":
        return RankingLoss(n_classes=5).fit(X, v).reward(Phi)
    if method == "gp":
        return GPReward(Phi, gamma=gamma).fit(walks, v).reward(Phi)
    raise ValueError(f"method: unknown {method!r} (one of {METHODS})")


def run_bench(config: BenchConfig, seed: int = 0):
    """Run every (task, raters, budget, method, seed) cell.

    Returns
    -------
    rows : list of dict
        ``task, raters, budget, method, seed, regret, epic, tau, seconds``.
    """
    import dmirl

    from ...ratings import rate_panel

    rows = []
    for ti, task in enumerate(config.tasks):
        for s in range(config.seeds):
            rng = np.random.default_rng([seed, ti, s])
            mdp, Phi, R = _task(task, rng, config.gamma)
            n_max = max(config.budgets)
            walks = dmirl.rollout(mdp, "random", n_max + config.n_held_out, config.length,
                                  rng=rng)
            states = walks.states.reshape(len(walks), config.length)
            true = dmirl.true_scores(walks, R, config.gamma)
            M = dmirl.discounted_feature_sums(walks, Phi, config.gamma)
            held = np.arange(n_max, len(walks))
            sd = float(np.std(true[:n_max])) or 1.0
            for raters in config.raters:
                panel = _panel(raters, R, config.gamma, sd, rng)
                for budget in config.budgets:
                    items, judges, v = rate_panel(states[:budget], panel, k=config.k, rng=rng)
                    X = M[items]
                    for method in config.methods:
                        t0 = time.perf_counter()
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore")
                            R_hat = _fit(method, X, v, judges, states[items], Phi,
                                         config.gamma)
                        sec = time.perf_counter() - t0
                        f = float(dmirl.learning_score(mdp, R, R_hat))
                        pred = dmirl.true_scores(states[held], R_hat, config.gamma)
                        tau = kendalltau(pred, true[held]).statistic
                        rows.append(dict(task=task, raters=raters, budget=budget,
                                         method=method, seed=s, regret=1.0 - f,
                                         epic=dmirl.epic_distance(R_hat, R, config.gamma),
                                         tau=float(tau), seconds=sec))
    return rows


def _boot_ci(x, rng, n=1000):
    idx = rng.integers(0, len(x), size=(n, len(x)))
    return np.quantile(np.median(x[idx], axis=1), [0.025, 0.975])


def summary_table(rows, metric="regret") -> str:
    """A Markdown table: median ``metric`` [bootstrap 95% interval] per cell and method."""
    rng = np.random.default_rng(0)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    cells = list(dict.fromkeys((r["task"], r["raters"], r["budget"]) for r in rows))
    head = "| task | raters | budget | " + " | ".join(methods) + " |"
    lines = [head, "|" + " --- |" * (3 + len(methods))]
    for task, raters, budget in cells:
        out = []
        for m in methods:
            x = np.array([r[metric] for r in rows if (r["task"], r["raters"], r["budget"],
                                                      r["method"]) == (task, raters, budget, m)])
            lo, hi = _boot_ci(x, rng)
            out.append(f"{np.median(x):.3f} [{lo:.3f}, {hi:.3f}]")
        lines.append(f"| {task} | {raters} | {budget} | " + " | ".join(out) + " |")
    return "\n".join(lines)
