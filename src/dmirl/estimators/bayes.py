"""Bayesian DM-IRL: Bayesian linear regression of scores on psi, in the r x r dual form.

Model (docs/design.md, "The method" and "Scores and noise")
-----------------------------------------------------------
The judge's score of trajectory i is ``v_i = psi_i . w + e_i`` with

* prior ``w ~ N(0, tau^2 I_k)`` (``prior_var = tau^2``, given or set by
  empirical Bayes: maximising the evidence ``p(v | tau^2, sigma^2)``);
* noise ``e_i ~ N(0, sigma^2 h_i)``, independent, with ``h_i = 1``
  (``noise="homoscedastic"``) or ``h_i = v_true_i^2`` (``noise="multiplicative"``,
  the paper's judge, ``v = v_true (1 + U / 2)``, ``U ~ Uniform(-eta, eta)``,
  whose relative variance is ``sigma^2 = eta^2 / 12``:
  :func:`multiplicative_noise_var`). The multiplicative weights use the
  posterior's own estimate of ``v_true_i^2`` (mean squared plus variance),
  found by a few fixed-point iterations starting from ``v_i^2``.

Dual form
---------
With ``M`` the ``(r, k)`` matrix of the scored trajectories' ``psi`` and
``N = sigma^2 diag(h)``, everything is expressed with the ``(r, r)`` matrix
``K = N + tau^2 M M^T`` (Woodbury), never a ``(k, k)`` one:

* posterior mean ``w_bar = tau^2 M^T K^{-1} v``;
* posterior covariance ``Sigma = tau^2 I - tau^4 M^T K^{-1} M``, applied as
  ``a^T Sigma b = tau^2 a.b - tau^4 (M a)^T K^{-1} (M b)``;
* log evidence ``log N(v; 0, K)``.

Fitting costs O(r^2 k) (the Gram matrix ``M M^T``), a prediction for n new
points O(n r k). With k = 63,000 and r = 30 nothing larger than ``(n, k)``
is formed. Under the isotropic prior the posterior of the reward ``Phi w``
depends on ``Phi`` only through ``Phi Phi^T``; :func:`dmirl.active.gram_features`
uses that to replace a 63,000-column pool by at most S exact columns.
"""

from __future__ import annotations

import numbers
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted

from .._typing import ArrayLike, FeaturesLike, RNGLike
from .._validation import Interval, Options, check_finite, check_rng
from ..evaluation import learning_score
from .base import ParameterConstraintsMixin, RewardMixin, fit_context, validate_scored

if TYPE_CHECKING:
    from ..mdp import TabularMDP

__all__ = ["BayesianDMIRL", "multiplicative_noise_var", "posterior_learning_scores"]

_NOISES = ("homoscedastic", "multiplicative")
_GRID41 = np.linspace(-1.0, 1.0, 41)
_GRID11 = np.linspace(-1.0, 1.0, 11)


def multiplicative_noise_var(eta: float) -> float:
    """Relative noise variance ``sigma^2 = eta^2 / 12`` of the paper's judge.

    The judge of docs/design.md, "Scores and noise" (the paper, caption of Fig. 1):
    ``v = v_true + 0.5 U v_true`` with ``U ~ Uniform(-eta, eta)`` has
    ``Var(v | v_true) = 0.25 * eta^2 / 3 * v_true^2``.
    """
    if isinstance(eta, bool) or not isinstance(eta, numbers.Real) or not eta >= 0:
        raise ValueError(f"eta: must be a number >= 0, got {eta!r}")
    return float(eta) ** 2 / 12.0


def _log_evidence(log_tau2: ArrayLike, log_s2: ArrayLike, lam: np.ndarray, y2: np.ndarray,
                  log_h_sum: float) -> np.ndarray:
    """Log evidence on the eigenbasis of the whitened Gram matrix.

    With ``D = diag(h)^{-1/2}``, ``D M M^T D = U diag(lam) U^T`` and ``y = U^T D v``:
    ``K = D^{-1} (s2 I + tau2 U lam U^T) D^{-1}``, so
    ``log N(v; 0, K) = -1/2 [sum log(s2 + tau2 lam) + sum y^2 / (s2 + tau2 lam)
    + sum log h + r log 2 pi]``. Vectorised over arrays of ``log_tau2, log_s2``.
    """
    tau2 = np.exp(np.asarray(log_tau2, dtype=float))[..., None]
    s2 = np.exp(np.asarray(log_s2, dtype=float))[..., None]
    d = s2 + tau2 * lam
    ll: np.ndarray = -0.5 * (np.log(d).sum(-1) + (y2 / d).sum(-1) + log_h_sum
                             + lam.size * np.log(2 * np.pi))
    return ll


def _given(value: Any) -> float | None:
    """A variance given as a number, or None for "evidence" (fit it)."""
    return None if isinstance(value, str) else float(value)


class BayesianDMIRL(ParameterConstraintsMixin, RewardMixin, RegressorMixin, BaseEstimator):
    """Bayesian DM-IRL: a Gaussian posterior over ``w`` from scored trajectories.

    ``X`` is the ``(r, k)`` matrix ``M`` of discounted feature sums
    ``psi(tau_i)`` (docs/design.md, "Conventions") and ``y`` the scores ``v``. The posterior mean
    ``coef_`` plays the role of DMIRL's ``w_hat`` (it is the ridge solution
    with penalty ``sigma^2 / tau^2``); the posterior covariance says how sure
    each prediction is. See the module docstring for the model and the dual
    form.

    Parameters
    ----------
    prior_var : float > 0 or "evidence"
        ``tau^2``, the prior variance of every weight; "evidence" maximises
        the marginal likelihood (empirical Bayes).
    noise_var : float >= 0 or "evidence"
        ``sigma^2``: the score noise variance (homoscedastic) or the relative
        variance ``Var(v_i) / v_true_i^2`` (multiplicative; ``eta^2 / 12`` for
        the paper's judge, :func:`multiplicative_noise_var`). 0 means exact
        scores (a floor of ``jitter`` times the mean squared score on every
        noise variance keeps ``K`` invertible).
    noise : {"homoscedastic", "multiplicative"}
    n_reweight : int >= 1
        Fixed-point iterations of the multiplicative noise weights.
    jitter : float >= 0
        Relative floor on the noise variances (see ``noise_var``).

    Attributes
    ----------
    coef_ : (k,) ndarray
        Posterior mean of ``w``.
    prior_var_ : float
        ``tau^2`` used (fitted or given).
    noise_var_ : float
        ``sigma^2`` used.
    noise_weights_ : (r,) ndarray
        ``h_i`` (ones when homoscedastic).
    log_evidence_ : float
        ``log p(v | tau^2, sigma^2)``.
    X_fit_ : (r, k) ndarray
        The ``M`` fitted on (kept for the dual form).
    n_features_in_ : int

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> rng = np.random.default_rng(0)
    >>> M = rng.random((30, 3))                        # discounted feature sums
    >>> v = M @ np.array([1.0, -2.0, 0.5]) + 0.05 * rng.standard_normal(30)
    >>> model = dmirl.BayesianDMIRL().fit(M, v)
    >>> mean, sd = model.predict(M[:2], return_std=True)   # credible, true score
    >>> mean.shape, bool(np.all(sd > 0))
    ((2,), True)
    >>> model.sample_coef(5, rng=0).shape               # posterior draws of w
    (5, 3)
    """

    _parameter_constraints = {
        "prior_var": [Interval(numbers.Real, 0, None, closed="neither"), Options("evidence")],
        "noise_var": [Interval(numbers.Real, 0, None, closed="left"), Options("evidence")],
        "noise": [Options(*_NOISES)],
        "n_reweight": [Interval(numbers.Integral, 1, None)],
        "jitter": [Interval(numbers.Real, 0, None, closed="left")],
    }

    def __init__(self, prior_var: float | str = "evidence", noise_var: float | str = "evidence",
                 noise: str = "homoscedastic", n_reweight: int = 3, jitter: float = 1e-10):
        self.prior_var = prior_var
        self.noise_var = noise_var
        self.noise = noise
        self.n_reweight = n_reweight
        self.jitter = jitter

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.input_tags.sparse = True  # M is densified: it is r x k with r small
        return tags

    # -- fitting --------------------------------------------------------------
    @fit_context
    def fit(self, X: Any, y: ArrayLike) -> BayesianDMIRL:
        """Posterior of ``w`` given ``M = X (r, k)`` and scores ``y (r,)``; returns self.

        A scipy.sparse ``M`` is densified (``M`` is r x k with r small).
        """
        tau2_fixed, s2_fixed = _given(self.prior_var), _given(self.noise_var)
        M, v = validate_scored(self, X, y, accept_sparse=True)
        r = M.shape[0]
        G = M @ M.T
        # absolute floor on every noise variance, on the scale of the scores
        scale_G = self.jitter * max(float(np.mean(v ** 2)), np.finfo(float).tiny)
        multiplicative = self.noise == "multiplicative"
        if multiplicative:
            floor = max(float(np.mean(v ** 2)), np.finfo(float).tiny) * 1e-6
            h = np.maximum(v ** 2, floor)
        else:
            h = np.ones(r)
        for it in range(int(self.n_reweight) if multiplicative else 1):
            tau2, s2 = self._hyper(G, v, h, tau2_fixed, s2_fixed, scale_G,
                                   start=getattr(self, '_hyper_start', None) if it else None)
            self._set_posterior(M, G, v, h, tau2, s2, scale_G)
            if multiplicative and it + 1 < self.n_reweight:
                mean = M @ self.coef_
                var = self._cov_diag_train(G)
                h = np.maximum(mean ** 2 + var, floor)
        return self

    def _hyper(self, G: np.ndarray, v: np.ndarray, h: np.ndarray, tau2: float | None,
               s2: float | None, scale_G: float,
               start: tuple[float, float] | None = None) -> tuple[float, float]:
        """``(tau^2, sigma^2)``: the given ones, or those maximising the evidence."""
        if tau2 is not None and s2 is not None:
            return tau2, s2
        d = 1.0 / np.sqrt(h)
        lam, U = np.linalg.eigh(G * d[:, None] * d[None, :])
        lam = np.clip(lam, 0.0, None)
        y2 = (U.T @ (v * d)) ** 2
        log_h = float(np.log(h).sum())
        # natural scales: the whitened scores' variance split between prior and noise
        ys = max(float(np.mean(y2)), np.finfo(float).tiny)
        lam_mean = max(float(lam.mean()), np.finfo(float).tiny)
        lo_t, hi_t = np.log(ys / lam_mean) - 25, np.log(ys / lam_mean) + 25
        lo_s, hi_s = np.log(ys) - 30, np.log(ys) + 10
        jit = np.log(max(scale_G / float(h.max()), np.finfo(float).tiny))
        lo_s = max(lo_s, jit)
        fix_t = None if tau2 is None else np.log(tau2)
        fix_s = None if s2 is None else np.log(max(s2, np.exp(jit)))
        # The evidence is cheap on the eigenbasis: maximise it on a grid, then
        # on finer grids around the best point (vectorised, deterministic). A
        # refit (the multiplicative reweighting) starts from the last optimum.
        if start is None:
            ct, cs = (lo_t + hi_t) / 2, (lo_s + hi_s) / 2
            ht, hs = (hi_t - lo_t) / 2, (hi_s - lo_s) / 2
            base, rounds = _GRID41, 7
        else:
            ct, cs = start
            ht = hs = 3.0
            base, rounds = _GRID11, 6
        for _ in range(rounds):
            gt = np.array([fix_t]) if fix_t is not None else \
                np.clip(ct + ht * base, lo_t, hi_t)
            gs = np.array([fix_s]) if fix_s is not None else \
                np.clip(cs + hs * base, lo_s, hi_s)
            ll = _log_evidence(gt[:, None], gs[None, :], lam, y2, log_h)
            i, j = np.unravel_index(np.argmax(ll), ll.shape)
            ct, cs = gt[i], gs[j]
            # the next grid spans two steps either side of the best point
            ht, hs = ht * 4 / (base.size - 1), hs * 4 / (base.size - 1)
            base = _GRID11
        self._hyper_start = (ct, cs)
        return (float(np.exp(ct)) if tau2 is None else tau2,
                float(np.exp(cs)) if s2 is None else s2)

    def _set_posterior(self, M: np.ndarray, G: np.ndarray, v: np.ndarray, h: np.ndarray,
                       tau2: float, s2: float, scale_G: float) -> None:
        r = M.shape[0]
        noise = s2 * h
        # plus a relative 1e-12 of tau^2 G's diagonal: keeps K numerically positive definite
        floor = max(scale_G, 1e-12 * tau2 * float(np.max(np.diag(G), initial=0.0)))
        self.noise_diag_ = np.maximum(noise, floor)
        K = tau2 * G + np.diag(self.noise_diag_)
        self.chol_ = sla.cho_factor(K, lower=True)
        self.dual_coef_ = sla.cho_solve(self.chol_, v)
        self.coef_ = tau2 * (M.T @ self.dual_coef_)
        self.prior_var_ = float(tau2)
        self.noise_var_ = float(s2)
        self.noise_weights_ = h.copy()
        self.X_fit_ = M
        self.y_fit_ = v
        L = self.chol_[0]
        self.log_evidence_ = float(-0.5 * (v @ self.dual_coef_)
                                   - np.log(np.abs(np.diag(L))).sum()
                                   - 0.5 * r * np.log(2 * np.pi))

    def _cov_diag_train(self, G: np.ndarray) -> np.ndarray:
        """Posterior variances of ``psi_i . w`` at the training rows, from their Gram matrix."""
        tau2 = self.prior_var_
        B = sla.solve_triangular(self.chol_[0], G, lower=True)
        var: np.ndarray = np.maximum(tau2 * np.diag(G) - tau2 ** 2 * (B ** 2).sum(0), 0.0)
        return var

    # -- the posterior --------------------------------------------------------
    def _rows(self, X: Any, name: str = "X") -> Any:
        check_is_fitted(self, "coef_")
        if sp.issparse(X):
            A = sp.csr_matrix(X, dtype=np.float64)
        else:
            A = np.asarray(X, dtype=np.float64)
            if A.ndim == 1:
                A = A[None, :]
            if A.ndim != 2:
                raise ValueError(f"{name}: expected a 2-D array (n, k), got shape {A.shape}")
            check_finite(A, name)
        if A.shape[1] != self.n_features_in_:
            raise ValueError(f"{name}: has {A.shape[1]} columns, but BayesianDMIRL was "
                             f"fitted with {self.n_features_in_} features")
        return A

    def _cross(self, A: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(M A^T)``: (r, n), and the squared norms of A's rows (n,)."""
        MA = np.asarray(self.X_fit_ @ A.T) if not sp.issparse(A) else \
            np.asarray((A @ self.X_fit_.T).T)
        sq = np.asarray(A.multiply(A).sum(1)).ravel() if sp.issparse(A) else \
            np.einsum("ij,ij->i", A, A)
        return MA, sq

    def posterior_cov(self, A: Any, B: Any = None) -> np.ndarray:
        """Posterior covariance ``A Sigma B^T`` of linear functionals of w.

        Parameters
        ----------
        A : (n, k) array or sparse
        B : (m, k) array or sparse, optional (defaults to A)

        Returns
        -------
        (n, m) ndarray
            ``tau^2 A B^T - tau^4 (M A^T)^T K^{-1} (M B^T)``.
        """
        A = self._rows(A, "A")
        B = A if B is None else self._rows(B, "B")
        tau2 = self.prior_var_
        MA, _ = self._cross(A)
        MB = MA if B is A else self._cross(B)[0]
        AB = A @ B.T
        AB = AB.toarray() if sp.issparse(AB) else np.asarray(AB)
        cov: np.ndarray = tau2 * AB - tau2 ** 2 * (MA.T @ sla.cho_solve(self.chol_, MB))
        return cov

    def _mean_var(self, A: Any) -> tuple[np.ndarray, np.ndarray]:
        if not sp.issparse(A) and A.dtype != np.float64:
            # float32 pools (the expanded terrain): float64 a block of rows at a time,
            # so the prior-minus-data cancellation keeps its digits and no copy of
            # the whole pool is made
            parts = [self._mean_var(np.asarray(A[i:i + 256], dtype=np.float64))
                     for i in range(0, A.shape[0], 256)]
            return (np.concatenate([p[0] for p in parts]),
                    np.concatenate([p[1] for p in parts]))
        tau2 = self.prior_var_
        MA, sq = self._cross(A)
        Bt = sla.solve_triangular(self.chol_[0], MA, lower=True)
        mean = np.asarray(A @ self.coef_).ravel()
        var = np.maximum(tau2 * sq - tau2 ** 2 * (Bt ** 2).sum(0), 0.0)
        return mean, var

    @overload
    def predict(self, X: Any, return_std: Literal[False] = False,
                include_noise: bool = False) -> np.ndarray: ...
    @overload
    def predict(self, X: Any, return_std: Literal[True],
                include_noise: bool = False) -> tuple[np.ndarray, np.ndarray]: ...
    @overload
    def predict(self, X: Any, return_std: bool,
                include_noise: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]: ...
    def predict(self, X: Any, return_std: bool = False, include_noise: bool = False
                ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Posterior mean (and std) of the score of trajectories with ``psi = X``.

        Parameters
        ----------
        X : (n, k) array
            Rows ``psi(tau)`` of new trajectories.
        return_std : bool
            Also return the standard deviation.
        include_noise : bool
            False: the credible std of the *true* score ``psi . w``. True: the
            predictive std of a judge's *noisy* score (adds ``sigma^2`` or,
            multiplicative, ``sigma^2 E[(psi . w)^2]``).

        Returns
        -------
        mean : (n,) ndarray
        std : (n,) ndarray, if ``return_std``
        """
        check_is_fitted(self, "coef_")
        M = validate_scored(self, X, reset=False, accept_sparse=True)[0]
        mean, var = self._mean_var(M)
        if not return_std:
            return mean
        if include_noise:
            var = var + self.noise_var_ * (mean ** 2 + var if self.noise == "multiplicative"
                                           else 1.0)
        return mean, np.sqrt(var)

    def reward_std(self, features: FeaturesLike) -> np.ndarray:
        """Posterior standard deviation of the reward of every state.

        Parameters
        ----------
        features : (S, k) array or sparse
            ``Phi`` (rows ``phi(s)``).

        Returns
        -------
        (S,) ndarray
            ``sqrt(phi(s)^T Sigma phi(s))``, in the dual form (O(S r k)).
        """
        std: np.ndarray = np.sqrt(self._mean_var(self._reward_features(features))[1])
        return std

    def sample_coef(self, n: int, rng: RNGLike = None) -> np.ndarray:
        """``n`` exact posterior samples of w by Matheron's rule (no (k, k) matrix).

        ``w = w0 + tau^2 M^T K^{-1} (v - M w0 - e0)`` with ``w0 ~ N(0, tau^2 I)``
        and ``e0 ~ N(0, N)`` is distributed as the posterior.

        Parameters
        ----------
        n : int >= 1
        rng : Generator, int or None

        Returns
        -------
        W : (n, k) ndarray
        """
        check_is_fitted(self, "coef_")
        if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
            raise ValueError(f"n: must be a positive integer, got {n!r}")
        rng = check_rng(rng)
        M = self.X_fit_
        tau2 = self.prior_var_
        W0 = rng.normal(scale=np.sqrt(tau2), size=(int(n), M.shape[1]))
        E0 = rng.normal(size=(int(n), M.shape[0])) * np.sqrt(self.noise_diag_)
        resid = self.y_fit_ - W0 @ M.T - E0  # (n, r)
        return W0 + tau2 * sla.cho_solve(self.chol_, resid.T).T @ M

    def sample_reward(self, features: FeaturesLike, n: int, rng: RNGLike = None) -> np.ndarray:
        """``(S, n)`` posterior samples of the state reward ``Phi w``."""
        Phi = self._reward_features(features)
        W = self.sample_coef(n, rng)
        return np.asarray(Phi @ W.T)


def posterior_learning_scores(model: BayesianDMIRL, mdp: TabularMDP, true_reward: ArrayLike,
                              n_samples: int = 100, features: FeaturesLike | None = None,
                              rng: RNGLike = None) -> np.ndarray:
    """The posterior of the learning score f (docs/design.md, "The learning score").

    Each posterior sample ``w`` gives a reward ``Phi w``, its optimal policy
    in ``mdp`` and that policy's f against ``true_reward``; all samples are
    solved in one batched :func:`dmirl.solve`.

    Parameters
    ----------
    model : BayesianDMIRL
        Fitted.
    mdp : TabularMDP
        The learner's MDP (f is measured there).
    true_reward : (S,) array
    n_samples : int
    features : (S, k) array, optional
        ``Phi`` of ``mdp``; defaults to ``mdp.features``.
    rng : Generator, int or None

    Returns
    -------
    f : (n_samples,) ndarray
        In [0, 1]; summarise with its mean or quantiles.
    """
    Phi = mdp.features if features is None else features
    R = model.sample_reward(Phi, n_samples, rng)
    return np.atleast_1d(learning_score(mdp, true_reward, R))
