"""Credible bounds: the Bayesian counterpart of Theorems 1 and 2 (docs/design.md, "Bounds").

Theorems 1 and 2 (the paper, Sec. "Learning from Noisy Scores") bound the
learned policy's evaluation error and suboptimality for *every* truth
consistent with a worst-case noise level delta, which makes them valid and
loose. Given a posterior over the reward weights (the Gaussian posterior of
:class:`dmirl.estimators.BayesianDMIRL`), the same quantities have a
distribution, and their quantiles are bounds that hold with a stated
posterior probability. For the learned policy ``pi_hat`` (optimal for the
fitted ``w_hat``) with feature expectation ``mu_hat`` and a weight vector ``w``
drawn from the posterior:

* evaluation error ``(w - w_hat) . mu_hat``: the error of Theorem 1 at
  ``mu_hat``. Under a Gaussian posterior ``N(w_bar, Sigma)`` it is
  ``N((w_bar - w_hat) . mu_hat, mu_hat^T Sigma mu_hat)`` exactly, so its
  credible bound (the smallest ``b`` with ``P(|error| <= b) = level``) is
  computed in closed form;
* value ``w . mu_hat`` of the learned policy: lower credible bound, the
  ``1 - level`` quantile, also in closed form;
* value loss ``max_pi w . mu(pi) - w . mu_hat >= 0``: the suboptimality of
  Theorem 2. It needs the optimal policy of every sample (one batched
  :func:`dmirl.solve`), so it is a Monte-Carlo quantile of ``n_samples``
  exact posterior samples (:meth:`BayesianDMIRL.sample_coef`).

What "holds with probability ``level``" means: over the posterior, i.e.
for a truth drawn from the prior, with scores from the model's likelihood
(linear truth, Gaussian noise of the fitted variance); then the bound covers
the true quantity in a fraction ``level`` of problems, exactly for the two
closed forms and up to the Monte-Carlo error of the quantile for the loss
(tested on a conjugate Gaussian case). For a fixed truth, a misspecified
noise model (the paper's multiplicative judge) or evidence-fitted variances,
the coverage is an empirical question: docs/theory.md, "Credible bounds",
measures it. Unlike Theorems 1 and 2, nothing here needs ``mu_hat`` to be
representable by the scored trajectories or delta to be known.
"""

from __future__ import annotations

import numbers
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq
from scipy.stats import norm

from ._validation import check_rng
from .mdp import TabularMDP, solve

__all__ = ["CredibleBound", "PosteriorDraws", "check_level", "credible_bound",
           "posterior_draws"]


def check_level(level) -> float:
    """``level`` as a float in the open interval (0, 1), or a ValueError naming it."""
    if isinstance(level, bool) or not isinstance(level, numbers.Real) or \
            not np.isfinite(float(level)) or not 0 < float(level) < 1:
        raise ValueError(f"level: must be a number strictly between 0 and 1 (e.g. 0.95), "
                         f"got {level!r}")
    return float(level)


class CredibleBound(NamedTuple):
    """Posterior credible bounds on the learned policy (module docstring).

    Attributes
    ----------
    level : float
        Posterior probability of each bound.
    evaluation_bound : float
        ``b`` with ``P(|(w - w_hat) . mu_hat| <= b) = level`` (Theorem 1's
        quantity at ``mu_hat``).
    suboptimality_bound : float
        The ``level`` quantile of the value loss ``max_pi w . mu(pi) - w .
        mu_hat`` (Theorem 2's quantity), over ``n_samples`` samples.
    value_lower : float
        ``l`` with ``P(w . mu_hat >= l) = level``: the learned policy's value
        (expected discounted reward from the start distribution).
    n_samples : int
        Posterior samples behind ``suboptimality_bound``.
    """

    level: float
    evaluation_bound: float
    suboptimality_bound: float
    value_lower: float
    n_samples: int


class PosteriorDraws(NamedTuple):
    """What the credible bounds are computed from (:func:`posterior_draws`).

    Attributes
    ----------
    error_mean, error_sd : float
        Mean and standard deviation of the Gaussian evaluation error
        ``(w - w_hat) . mu_hat`` under the posterior.
    value_mean : float
        ``w_bar . mu_hat``, the posterior mean of the learned policy's value.
    loss : (n,) ndarray
        Value loss of the learned policy under each posterior sample, sorted.
    """

    error_mean: float
    error_sd: float
    value_mean: float
    loss: np.ndarray


def posterior_draws(posterior, mdp: TabularMDP, mu_hat, coef, n_samples: int = 1000,
                    rng=None) -> PosteriorDraws:
    """Sample the posterior's view of the learned policy (module docstring).

    Parameters
    ----------
    posterior : fitted BayesianDMIRL
        Anything with ``coef_`` (the posterior mean ``w_bar``, ``(k,)``),
        ``posterior_cov(A) -> (n, n)`` and ``sample_coef(n, rng) -> (n, k)``.
    mdp : TabularMDP
        The learner's MDP, features ``(S, k)``; values are from ``mdp.start``.
    mu_hat : (k,) array
        Feature expectation of the learned policy.
    coef : (k,) array
        ``w_hat``, the weights the learned policy is optimal for.
    n_samples : int >= 1
    rng : Generator, int or None

    Returns
    -------
    PosteriorDraws
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, numbers.Integral) or \
            n_samples < 1:
        raise ValueError(f"n_samples: must be a positive integer, got {n_samples!r}")
    w_bar = np.asarray(posterior.coef_, dtype=float).ravel()
    mu = np.asarray(mu_hat, dtype=float).ravel()
    w_hat = np.asarray(coef, dtype=float).ravel()
    if not (w_bar.shape == mu.shape == w_hat.shape == (mdp.n_features,)):
        raise ValueError(f"posterior: has {w_bar.size} weights, mu_hat {mu.size} and coef "
                         f"{w_hat.size} entries, but the MDP has {mdp.n_features} features")
    var = float(np.asarray(posterior.posterior_cov(mu[None, :])).ravel()[0])
    sd = float(np.sqrt(max(var, 0.0)))
    W = np.asarray(posterior.sample_coef(int(n_samples), rng=check_rng(rng)))  # (n, k)
    R = np.asarray(mdp.features @ W.T)  # (S, n)
    V, _ = solve(mdp, R)
    best = np.asarray(mdp.start) @ V  # (n,): max_pi w . mu(pi)
    loss = np.maximum(best - W @ mu, 0.0)  # >= 0 up to round-off
    return PosteriorDraws(float((w_bar - w_hat) @ mu), sd, float(w_bar @ mu), np.sort(loss))


def _abs_normal_quantile(mean: float, sd: float, level: float) -> float:
    """``b >= 0`` with ``P(|X| <= b) = level`` for ``X ~ N(mean, sd^2)``."""
    if sd == 0.0:
        return abs(mean)

    def cover(b):
        return norm.cdf((b - mean) / sd) - norm.cdf((-b - mean) / sd) - level

    hi = abs(mean) + sd * norm.ppf(0.5 + level / 2) + sd  # cover(hi) > 0
    return float(brentq(cover, 0.0, hi, xtol=1e-14 * max(hi, 1e-300), rtol=1e-12))


def credible_bound(draws: PosteriorDraws, level: float) -> CredibleBound:
    """The credible bounds at ``level`` from :func:`posterior_draws`.

    Parameters
    ----------
    draws : PosteriorDraws
    level : float in (0, 1)

    Returns
    -------
    CredibleBound
        Non-decreasing in ``level`` (``value_lower`` non-increasing).
    """
    lv = check_level(level)
    ev = _abs_normal_quantile(draws.error_mean, draws.error_sd, lv)
    # the inverted-CDF quantile is a sample value and monotone in the level
    sub = float(np.quantile(draws.loss, lv, method="inverted_cdf"))
    low = float(draws.value_mean - draws.error_sd * norm.ppf(lv))
    return CredibleBound(lv, ev, sub, low, int(draws.loss.size))
