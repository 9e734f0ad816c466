"""A Gaussian-process reward from return queries, IDRL's reward model.

Lindner, Turchetta, Tschiatschek, Ciosek and Krause, "Information directed
reward learning for reinforcement learning", NeurIPS 2021: the reward is a
Gaussian process over states, ``R ~ GP(0, c(phi(s), phi(s')))`` with a kernel
on their features, and a *return query* observes a trajectory's discounted
return with Gaussian noise, ``v_i = sum_t gamma^t R(s_t) + e_i`` (the paper's
judge, docs/design.md, "Scores and noise"). A return is a linear functional of
``R``, so the posterior is Gaussian: with ``Z (r, S)`` the discounted visitation
counts (:func:`dmirl.discounted_visitation`), ``C`` the kernel on the visited
states and ``K = s2 I + tau^2 Z C Z^T``,

    E[R(x)] = tau^2 c(x, X) Z^T K^{-1} v,
    Var[R(x)] = tau^2 c(x, x) - tau^4 c(x, X) Z^T K^{-1} Z c(X, x).

IDRL's contribution is the choice of the next query (information directed);
this module is its reward model only (query selection: :mod:`dmirl.active`).
With the linear kernel ``c(x, y) = x . y`` it is :class:`dmirl.BayesianDMIRL`
(``M = Z Phi``). ``tau^2`` and ``s2`` are given or maximise the evidence, as
there.

Unlike the linear estimators it needs the trajectories' states: ``fit(X, y)``
takes a TrajectorySet (or an (r, T) state array) and the scores, and the
features of the states at construction.
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.linalg as sla
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted

from .._validation import Interval, Options, as_features, as_float_array, check_finite, check_gamma
from ..estimators.base import ParameterConstraintsMixin, fit_context
from ..estimators.bayes import BayesianDMIRL
from ..trajectories import as_trajectory_set, discounted_visitation

__all__ = ["GPReward", "state_kernel"]

_KERNELS = ("rbf", "linear")


def state_kernel(A, B, kernel="rbf", length_scale=1.0) -> np.ndarray:
    """``(n, m)`` kernel ``c(a_i, b_j)`` between feature rows ``A (n, k)``, ``B (m, k)``.

    "rbf": ``exp(-||a - b||^2 / (2 l^2))``; "linear": ``a . b``.
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    if kernel == "linear":
        return A @ B.T
    d2 = (A * A).sum(1)[:, None] + (B * B).sum(1)[None, :] - 2 * A @ B.T
    return np.exp(-np.maximum(d2, 0.0) / (2.0 * length_scale ** 2))


class GPReward(ParameterConstraintsMixin, RegressorMixin, BaseEstimator):
    """GP reward over states from noisy returns (IDRL's model; module docstring).

    Parameters
    ----------
    features : (S, k) array
        ``Phi``: the kernel's inputs, one row per state.
    gamma : float in [0, 1]
        Discount of the returns.
    kernel : {"rbf", "linear"}
    length_scale : float > 0 or "median"
        RBF length scale; "median": the median distance between the visited
        states' features.
    prior_var : float > 0 or "evidence"
        ``tau^2``, the kernel's amplitude.
    noise_var : float >= 0 or "evidence"
        ``s2``.

    Attributes
    ----------
    support_ : (n_s,) int ndarray
        The visited states (the posterior's inducing inputs).
    dual_coef_ : (n_s,) ndarray
        ``tau^2 Z^T K^{-1} v`` on the support: ``E[R(x)] = c(x, support) @ dual_coef_``.
    length_scale_ : float
    prior_var_, noise_var_ : float
    log_evidence_ : float
    """

    _parameter_constraints = {
        "features": [None, "array-like"],
        "gamma": [Interval(numbers.Real, 0, 1, closed="both")],
        "kernel": [Options(*_KERNELS)],
        "length_scale": [Interval(numbers.Real, 0, None, closed="neither"), Options("median")],
        "prior_var": [Interval(numbers.Real, 0, None, closed="neither"), Options("evidence")],
        "noise_var": [Interval(numbers.Real, 0, None, closed="left"), Options("evidence")],
    }

    def __init__(self, features=None, gamma=0.9, kernel="rbf", length_scale="median",
                 prior_var="evidence", noise_var="evidence"):
        self.features = features
        self.gamma = gamma
        self.kernel = kernel
        self.length_scale = length_scale
        self.prior_var = prior_var
        self.noise_var = noise_var

    @fit_context
    def fit(self, X, y):
        """Posterior of the reward given trajectories ``X`` and their scores ``y (r,)``."""
        if self.features is None:
            raise ValueError("features: GPReward needs the (S, k) features of the states")
        Phi = as_features(self.features, "features")
        Phi = Phi.toarray() if hasattr(Phi, "toarray") else Phi
        gamma = check_gamma(self.gamma, allow_one=True)
        traj = as_trajectory_set(X, n_states=Phi.shape[0])
        v = as_float_array(y, "scores", ndim=1)
        check_finite(v, "scores")
        if v.size != len(traj):
            raise ValueError(f"scores: got {v.size} scores for {len(traj)} trajectories")
        Z = discounted_visitation(traj, Phi.shape[0], gamma)
        support = np.unique(traj.states)
        Zs = Z[:, support].toarray()  # (r, n_s)
        Xs = Phi[support]
        if self.kernel == "rbf" and self.length_scale == "median":
            sq = (Xs * Xs).sum(1)
            d = np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2 * Xs @ Xs.T, 0.0))
            off = d[np.triu_indices(len(support), 1)]
            ls = float(np.median(off[off > 0])) if np.any(off > 0) else 1.0
        else:
            ls = 1.0 if self.length_scale == "median" else float(self.length_scale)
        C = state_kernel(Xs, Xs, self.kernel, ls)
        # BayesianDMIRL on the (r, r) Gram matrix Z C Z^T: the same evidence and algebra
        L = _psd_root(C)
        post = BayesianDMIRL(prior_var=self.prior_var, noise_var=self.noise_var)
        post.fit(Zs @ L, v)  # M = Z L with L L^T = C: M M^T = Z C Z^T
        tau2 = post.prior_var_
        alpha = post.dual_coef_
        self.support_ = support
        self.support_features_ = Xs
        self.Z_support_ = Zs
        self.dual_coef_ = tau2 * (Zs.T @ alpha)
        self.length_scale_ = ls
        self.prior_var_ = tau2
        self.noise_var_ = post.noise_var_
        self.log_evidence_ = post.log_evidence_
        self._chol = post.chol_
        self.n_features_in_ = Phi.shape[1]
        return self

    def _kx(self, features):
        check_is_fitted(self, "dual_coef_")
        F = as_features(features, "features")
        F = F.toarray() if hasattr(F, "toarray") else F
        if F.shape[1] != self.n_features_in_:
            raise ValueError(f"features: has {F.shape[1]} columns, but GPReward was fitted "
                             f"with {self.n_features_in_}")
        return F, state_kernel(F, self.support_features_, self.kernel, self.length_scale_)

    def reward(self, features) -> np.ndarray:
        """Posterior mean reward ``(S,)`` of states with ``features (S, k)``."""
        return self._kx(features)[1] @ self.dual_coef_

    def reward_std(self, features) -> np.ndarray:
        """Posterior standard deviation ``(S,)`` of the reward of every state."""
        F, Kx = self._kx(features)
        tau2 = self.prior_var_
        diag = np.ones(F.shape[0]) if self.kernel == "rbf" else (F * F).sum(1)
        B = sla.solve_triangular(self._chol[0], self.Z_support_ @ Kx.T, lower=True)
        return np.sqrt(np.maximum(tau2 * diag - tau2 ** 2 * (B ** 2).sum(0), 0.0))

    def predict(self, X) -> np.ndarray:
        """Posterior mean returns ``(r,)`` of trajectories ``X`` (on the fitted states' MDP)."""
        check_is_fitted(self, "dual_coef_")
        Phi = as_features(self.features, "features")
        Phi = Phi.toarray() if hasattr(Phi, "toarray") else Phi
        Z = discounted_visitation(as_trajectory_set(X, n_states=Phi.shape[0]), Phi.shape[0],
                                  self.gamma)
        return np.asarray(Z @ self.reward(Phi)).ravel()


def _psd_root(C):
    """``L`` with ``L L^T = C`` for a positive semi-definite ``C`` (eigen-decomposition)."""
    lam, U = np.linalg.eigh(C)
    return U * np.sqrt(np.clip(lam, 0.0, None))
