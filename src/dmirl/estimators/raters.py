"""Rater-aware DM-IRL: every judge's offset, scale and noise inside the fit.

Model (docs/design.md, "The method" and "Scores and noise")
-----------------------------------------------------------
Score ``n`` is judge ``j = j(n)``'s score of a trajectory with discounted feature
sums ``psi_n`` (a row of ``M``)::

    v_n = a_j + b_j psi_n . w + e_n,     e_n ~ N(0, s2_j)

with the priors

* ``w ~ N(0, tau^2 I_k)`` (``prior_var``; "evidence": empirical Bayes);
* ``a_j ~ N(0, (offset_prior_std * rms(v))^2)``: the judge's offset;
* ``b_j ~ N(1, scale_prior_std^2)`` truncated to ``b_j > 0``: the judge's
  stretch of the scale (a judge never reads it backwards);
* ``s2_j ~ InvGamma(alpha0, beta0)`` with ``alpha0 = noise_prior_shape`` and
  ``beta0 = alpha0 * noise_prior_scale * var(v)`` (the prior's harmonic mean
  of a judge's noise variance is ``noise_prior_scale`` times the scores'
  variance), or one fixed ``noise_var`` for every judge.

Identifiability
---------------
The likelihood is unchanged by ``w -> c w``, ``b_j -> b_j / c`` (scale) and by
moving a constant between the ``a_j`` and a constant feature (origin). The
scale of ``w`` is fixed by the prior on the ``b_j``, centred at 1: the reward
is in the units of an average judge. The origin is fixed by the prior on the
``a_j``, centred at 0. ``reference=label`` fixes both exactly instead: that
judge has ``a = 0, b = 1`` and the reward is in its units.

Fit: variational Bayes, certified by a monotone bound
-----------------------------------------------------
The posterior is approximated by ``q(w) prod_j q(a_j, b_j) q(s2_j)`` and each
factor is set in turn to its optimum given the others (coordinate ascent),
so the evidence lower bound ``elbo_`` (``<= log p(v)``) never decreases;
``elbo_history_`` records it after every sweep (a test checks it). After
each sweep, parameter-expanded steps (Qi and Jaakkola 2007) move the whole
posterior along the ridges of the likelihood -- the scale (``w -> c w``,
``b_j -> b_j / c``) and, when some ``u`` has ``M u = 1``, the origin
(``w -> w + d u``, ``a_j -> a_j - b_j d``) -- to the best point of the bound
on them, in closed form; without them coordinate ascent crawls along those
ridges for hundreds of sweeps. The factors
are exact in closed form:

* ``q(w)`` is Gaussian: :class:`~dmirl.BayesianDMIRL`'s posterior (in its
  ``(n, n)`` dual form) for the *effective scores* ``y_n = (E[b] v_n -
  E[ab]) / E[b^2]`` with noise variances ``1 / (E[1/s2] E[b^2])``; with
  ``prior_var="evidence"``, ``tau^2`` maximises that posterior's evidence,
  which is the bound as a function of ``tau^2`` once ``q(w)`` is optimal;
* ``q(a_j, b_j)`` is a bivariate Gaussian truncated to ``b_j > 0`` (its
  moments and entropy: the truncated-normal marginal of ``b_j`` and the
  Gaussian ``a_j | b_j``);
* ``q(s2_j)`` is inverse-gamma.

The judges' uncertainty reaches the reward through ``E[b^2] > E[b]^2``, which
down-weights the scores of a judge whose scale is uncertain; being mean-field,
the approximation understates the posterior variance when a judge has few
scores. With one judge fixed at ``a = 0, b = 1`` (``reference``) and a fixed
``noise_var``, ``q(w)`` is the exact posterior of :class:`~dmirl.BayesianDMIRL`
and ``elbo_`` its log evidence.
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Iterable
from typing import Any

import numpy as np
import scipy.linalg as sla
from scipy.optimize import minimize_scalar
from scipy.special import digamma, erfcx, gammaln, log_ndtr
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted

from .._typing import ArrayLike, FeaturesLike, RNGLike
from .._validation import Interval, Options, describe_indices
from .base import ParameterConstraintsMixin, RewardMixin, fit_context, validate_scored
from .bayes import BayesianDMIRL, _log_evidence

__all__ = ["RaterConvergenceWarning", "RaterDMIRL", "UnderdeterminedJudgeWarning"]

_LOG2PI = float(np.log(2 * np.pi))


class RaterConvergenceWarning(UserWarning):
    """The variational fit stopped at ``max_iter`` before its tolerance."""


class UnderdeterminedJudgeWarning(UserWarning):
    """A judge gave fewer than 3 scores: its offset, scale and noise are the prior's."""


def _judge_index(judges: ArrayLike | None, n: int) -> tuple[tuple[Any, ...], np.ndarray]:
    """``(labels, index)``: the sorted distinct judge labels and each score's judge."""
    if judges is None:
        return (0,), np.zeros(n, dtype=np.int64)
    if isinstance(judges, (str, bytes)):
        raise TypeError("judges: expected one label per score (a sequence), got a string")
    arr = np.asarray(judges)
    if arr.ndim != 1:
        raise ValueError(f"judges: expected a 1-D sequence of labels, got shape {arr.shape}")
    if arr.shape[0] != n:
        raise ValueError(f"judges: got {arr.shape[0]} labels for {n} scores (one judge "
                         f"label per score)")
    if arr.dtype.kind == "f":
        bad = ~np.isfinite(arr)
        if bad.any():
            raise ValueError(f"judges: {int(bad.sum())} labels are NaN or inf "
                             f"({describe_indices(bad)})")
    if arr.dtype == object and any(x is None for x in arr):
        raise ValueError(f"judges: missing labels (None) "
                         f"({describe_indices(np.array([x is None for x in arr]))})")
    try:
        labels, index = np.unique(arr, return_inverse=True)
    except TypeError:
        raise TypeError("judges: labels must be mutually comparable (all numbers or all "
                        "strings)") from None
    return tuple(labels.tolist()), index.astype(np.int64).ravel()


def _truncated_ab(mu_a: np.ndarray, mu_b: np.ndarray, S_aa: np.ndarray, S_ab: np.ndarray,
                  S_bb: np.ndarray) -> tuple[np.ndarray, ...]:
    """Moments and entropy of ``N((mu_a, mu_b), S)`` truncated to ``b > 0`` (per judge).

    Returns ``E a, E b, E a^2, E b^2, E ab, H``: ``b`` is a truncated normal, and
    ``a | b ~ N(mu_a + c (b - mu_b), V)`` with ``c = S_ab / S_bb``,
    ``V = S_aa - S_ab^2 / S_bb``.
    """
    sd = np.sqrt(S_bb)
    lo = -mu_b / sd
    # the inverse Mills ratio pdf(lo) / sf(lo), stable for every lo
    mills = np.sqrt(2.0 / np.pi) / erfcx(lo / np.sqrt(2.0))
    Eb = mu_b + sd * mills
    Vb = np.maximum(S_bb * (1.0 + lo * mills - mills ** 2), 1e-300 + 1e-16 * S_bb)
    # entropy of the truncated normal: log(sqrt(2 pi e) sd Z) + lo * mills / 2
    Hb = 0.5 * (_LOG2PI + 1.0) + np.log(sd) + log_ndtr(-lo) + 0.5 * lo * mills
    Eb2 = Vb + Eb ** 2
    c = S_ab / S_bb
    V = np.maximum(S_aa - S_ab * c, 1e-300)
    base = mu_a - c * mu_b  # E[a | b] = base + c b
    Ea = base + c * Eb
    Eab = base * Eb + c * Eb2
    Ea2 = V + base ** 2 + 2 * base * c * Eb + c ** 2 * Eb2
    H = Hb + 0.5 * (np.log(V) + _LOG2PI + 1.0)
    return Ea, Eb, Ea2, Eb2, Eab, H


def _expansion(Eb: np.ndarray, Eb2: np.ndarray, sb2: float, A_over_tau2: float | None,
               k: int) -> tuple[float, float]:
    """The rescaling ``c`` of the parameter-expanded step and the bound's gain.

    Moving ``q`` along ``w -> c w``, ``b_j -> b_j / c`` changes the bound by
    ``sum_j [log u - (u^2 E b_j^2 - 2 u E b_j - E b_j^2 + 2 E b_j) / (2 s_b^2)]``
    with ``u = 1 / c``, plus, for a fixed ``tau^2`` (``A_over_tau2 = E||w||^2 /
    tau^2``), ``k log c - (c^2 - 1) A_over_tau2 / 2``; with ``tau^2`` fitted it
    moves with ``w`` (``tau^2 c^2``) and that term vanishes. Qi & Jaakkola (2007),
    "Parameter expanded variational Bayesian methods".
    """
    J = Eb.size
    s1, s2 = float(Eb.sum()), float(Eb2.sum())

    def gain(log_c: float) -> float:
        u = np.exp(-log_c)
        g = -J * log_c - (u * u * s2 - 2 * u * s1 - s2 + 2 * s1) / (2 * sb2)
        if A_over_tau2 is not None:
            g += k * log_c - 0.5 * (np.exp(2 * log_c) - 1.0) * A_over_tau2
        return float(g)

    if A_over_tau2 is None:
        u = (s1 + np.sqrt(s1 * s1 + 4.0 * s2 * J * sb2)) / (2.0 * s2)
        log_c = -float(np.log(u))
    else:
        log_c = float(minimize_scalar(lambda t: -gain(t), bounds=(-5.0, 5.0),
                                      method="bounded", options=dict(xatol=1e-12)).x)
    return float(np.exp(log_c)), float(gain(log_c))


class RaterDMIRL(ParameterConstraintsMixin, RewardMixin, RegressorMixin, BaseEstimator):
    """DM-IRL with a model of every judge: ``v = a_j + b_j psi . w + noise_j``.

    ``X`` has one row per *score* (the ``psi`` of the trajectory scored, repeated
    when several judges scored it), ``y`` the scores and ``judges`` who gave
    each. See the module docstring for the model, its identifiability and the
    variational fit.

    Parameters
    ----------
    prior_var : float > 0 or "evidence"
        ``tau^2``, the prior variance of every weight.
    noise_var : "fit" or float > 0
        "fit": one noise variance per judge, with the inverse-gamma prior; a
        number: the same known variance for every judge.
    offset_prior_std : float > 0
        Prior standard deviation of the offsets ``a_j``, in units of the
        scores' root mean square.
    scale_prior_std : float > 0
        Prior standard deviation of the scales ``b_j`` around 1 (truncated to
        ``b_j > 0``).
    noise_prior_shape, noise_prior_scale : float > 0
        ``alpha0`` of the noise prior, and its harmonic mean relative to the
        scores' variance.
    reference : judge label or None
        A judge fixed at ``a = 0, b = 1`` (its units are the reward's).
    max_iter : int
        Coordinate-ascent sweeps.
    tol : float
        Stop when a sweep raises the bound by less than ``tol * max(1, |elbo|)``.

    Attributes
    ----------
    coef_ : (k,) ndarray
        Mean of ``q(w)``.
    judges_ : tuple
        Judge labels, sorted; the order of the per-judge arrays.
    offset_, scale_ : (J,) ndarray
        Posterior means of ``a_j`` and ``b_j``.
    offset_std_, scale_std_ : (J,) ndarray
        Their posterior standard deviations (0 for the reference judge).
    noise_ : (J,) ndarray
        Every judge's noise variance ``1 / E[1 / s2_j]`` (the given
        ``noise_var`` when fixed).
    n_scores_ : (J,) int ndarray
        Scores per judge.
    prior_var_ : float
    elbo_ : float
        The evidence lower bound at the end.
    elbo_history_ : ndarray, one value per sweep
        The bound after every sweep (non-decreasing).
    n_iter_ : int
    converged_ : bool
    posterior_ : BayesianDMIRL
        ``q(w)``, a fitted :class:`~dmirl.BayesianDMIRL` (effective scores and
        noise as above): ``reward_std``, ``predict`` and ``sample_coef`` use it.
    n_features_in_ : int
    """

    _parameter_constraints = {
        "prior_var": [Interval(numbers.Real, 0, None, closed="neither"), Options("evidence")],
        "noise_var": [Interval(numbers.Real, 0, None, closed="neither"), Options("fit")],
        "offset_prior_std": [Interval(numbers.Real, 0, None, closed="neither")],
        "scale_prior_std": [Interval(numbers.Real, 0, None, closed="neither")],
        "noise_prior_shape": [Interval(numbers.Real, 0, None, closed="neither")],
        "noise_prior_scale": [Interval(numbers.Real, 0, None, closed="neither")],
        "reference": "no_validation",  # any judge label, checked against the judges in fit
        "max_iter": [Interval(numbers.Integral, 1, None)],
        "tol": [Interval(numbers.Real, 0, None, closed="neither")],
    }

    def __init__(self, prior_var: float | str = "evidence", noise_var: float | str = "fit",
                 offset_prior_std: float = 1.0, scale_prior_std: float = 0.5,
                 noise_prior_shape: float = 1.0, noise_prior_scale: float = 0.01,
                 reference: Any = None, max_iter: int = 500, tol: float = 1e-9):
        self.prior_var = prior_var
        self.noise_var = noise_var
        self.offset_prior_std = offset_prior_std
        self.scale_prior_std = scale_prior_std
        self.noise_prior_shape = noise_prior_shape
        self.noise_prior_scale = noise_prior_scale
        self.reference = reference
        self.max_iter = max_iter
        self.tol = tol

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.input_tags.sparse = True  # M is densified: one row per score, few rows
        return tags

    # -- fitting --------------------------------------------------------------
    @fit_context
    def fit(self, X: Any, y: ArrayLike, judges: ArrayLike | None = None) -> RaterDMIRL:
        """Fit ``q(w)`` and every judge's ``q(a, b)``, ``q(s2)``; returns self.

        Parameters
        ----------
        X : (n, k) array or sparse
            ``psi`` of the trajectory behind every score (rows may repeat).
        y : (n,) array
            The scores.
        judges : (n,) sequence of labels, optional
            Who gave each score (ints or strings); None: one judge.
        """
        M, v = validate_scored(self, X, y, accept_sparse=True)
        n = M.shape[0]
        labels, jid = _judge_index(judges, n)
        J = len(labels)
        ref = None
        if self.reference is not None:
            if self.reference not in labels:
                raise ValueError(f"reference: judge {self.reference!r} gave no score "
                                 f"(judges: {list(labels)[:10]})")
            ref = labels.index(self.reference)
        counts = np.bincount(jid, minlength=J)
        few = counts < 3
        if ref is not None:
            few[ref] = False
        if few.any():
            names = [labels[i] for i in np.flatnonzero(few)[:5]]
            warnings.warn(f"judges: {int(few.sum())} judges gave fewer than 3 scores "
                          f"({', '.join(map(repr, names))}); their offset, scale and noise "
                          f"come from the prior", UnderdeterminedJudgeWarning, stacklevel=3)

        ms = max(float(np.mean(v ** 2)), np.finfo(float).tiny)
        var_v = float(np.var(v)) if np.var(v) > 1e-12 * ms else ms
        sa2 = (float(self.offset_prior_std) ** 2) * ms
        sb2 = float(self.scale_prior_std) ** 2
        mu_b = 1.0
        fixed_noise = not isinstance(self.noise_var, str)
        alpha0 = float(self.noise_prior_shape)
        beta0 = alpha0 * float(self.noise_prior_scale) * var_v
        tau2_fixed = None if isinstance(self.prior_var, str) else float(self.prior_var)

        G = M @ M.T
        dG = np.diag(G).copy()
        # a direction u with M u = 1 (a constant feature, or one-hot items) makes the
        # origin a ridge of the bound too: u = M^T z with G z = 1
        z_const, uu = None, 0.0
        if ref is None:
            z = np.linalg.lstsq(G, np.ones(n), rcond=None)[0]
            if np.abs(G @ z - 1.0).max() < 1e-8:
                z_const, uu = z, float(z.sum())  # ||u||^2 = z^T G z = z . 1
        stats = dict(
            n=counts.astype(float),
            Sv=np.bincount(jid, v, J), Sv2=np.bincount(jid, v * v, J))
        # judge moments: start every judge at a = 0, b = 1 exactly
        Ea, Eb = np.zeros(J), np.ones(J)
        Ea2, Eb2, Eab = np.zeros(J), np.ones(J), np.zeros(J)
        H_ab = np.zeros(J)
        if fixed_noise:
            lam = np.full(J, 1.0 / float(self.noise_var))
            Elog = np.full(J, np.log(float(self.noise_var)))
        else:
            lam = np.full(J, 1.0 / (float(self.noise_prior_scale) * var_v))
            Elog = -np.log(lam)
        alpha_q = beta_q = None
        tau2: float | None = tau2_fixed
        history: list[float] = []
        converged = False
        for _ in range(int(self.max_iter)):
            # q(w) (and tau^2): the Gaussian posterior for the effective scores
            D = lam[jid] * Eb2[jid]
            yeff = (Eb[jid] * v - Eab[jid]) / Eb2[jid]
            h = 1.0 / D
            tau2 = self._best_tau2(G, yeff, h, tau2) if tau2_fixed is None else tau2_fixed
            # a relative floor of 1e-12 of tau^2 G's diagonal keeps K numerically
            # positive definite (as BayesianDMIRL's); it binds only for near-exact scores
            h = np.maximum(h, 1e-12 * tau2 * float(dG.max(initial=0.0)))
            D = 1.0 / h
            K = tau2 * G + np.diag(h)
            L = sla.cho_factor(K, lower=True)
            dual = sla.cho_solve(L, yeff)
            Ef = tau2 * (G @ dual)
            B = sla.solve_triangular(L[0], G, lower=True)
            Cf = np.maximum(tau2 * dG - tau2 ** 2 * (B ** 2).sum(0), 0.0)
            Ef2 = Ef ** 2 + Cf
            KinvG_tr = float(np.trace(sla.cho_solve(L, G)))
            kl_w = 0.5 * (-tau2 * KinvG_tr + tau2 * float(dual @ G @ dual)
                          + 2 * float(np.log(np.diag(L[0])).sum()) + float(np.log(D).sum()))
            Sf = np.bincount(jid, Ef, J)
            Sf2 = np.bincount(jid, Ef2, J)
            Svf = np.bincount(jid, v * Ef, J)
            # q(a_j, b_j): the Gaussian of a linear regression of v on (1, E f), b > 0
            P00 = 1.0 / sa2 + lam * stats["n"]
            P01 = lam * Sf
            P11 = 1.0 / sb2 + lam * Sf2
            h0 = lam * stats["Sv"]
            h1 = mu_b / sb2 + lam * Svf
            det = P00 * P11 - P01 ** 2
            S00, S01, S11 = P11 / det, -P01 / det, P00 / det
            m_a = S00 * h0 + S01 * h1
            m_b = S01 * h0 + S11 * h1
            Ea, Eb, Ea2, Eb2, Eab, H_ab = _truncated_ab(m_a, m_b, S00, S01, S11)
            kl_ab = -H_ab + 0.5 * (np.log(2 * np.pi * sa2) + Ea2 / sa2) \
                + 0.5 * np.log(2 * np.pi * sb2) + log_ndtr(mu_b / np.sqrt(sb2)) \
                + (Eb2 - 2 * mu_b * Eb + mu_b ** 2) / (2 * sb2)
            if ref is not None:
                Ea[ref], Eb[ref], Ea2[ref], Eb2[ref], Eab[ref] = 0.0, 1.0, 0.0, 1.0, 0.0
                kl_ab[ref] = 0.0
            sse = (stats["Sv2"] + stats["n"] * Ea2 + Eb2 * Sf2 - 2 * Ea * stats["Sv"]
                   - 2 * Eb * Svf + 2 * Eab * Sf)
            # q(s2_j): inverse-gamma
            if fixed_noise:
                kl_s = np.zeros(J)
            else:
                alpha_q = alpha0 + 0.5 * stats["n"]
                beta_q = beta0 + 0.5 * sse
                lam = alpha_q / beta_q
                Elog = np.log(beta_q) - digamma(alpha_q)
                kl_s = ((alpha_q - alpha0) * digamma(alpha_q) - gammaln(alpha_q)
                        + gammaln(alpha0) + alpha0 * (np.log(beta_q) - np.log(beta0))
                        + alpha_q * (beta0 - beta_q) / beta_q)
            elbo = float(-0.5 * n * _LOG2PI - 0.5 * (stats["n"] * Elog).sum()
                         - 0.5 * (lam * sse).sum() - kl_w - kl_ab.sum() - kl_s.sum())
            if ref is None:
                A = (M.shape[1] * tau2 - tau2 ** 2 * KinvG_tr
                     + tau2 ** 2 * float(dual @ G @ dual))
                if z_const is not None:
                    # parameter expansion along the origin: w -> w + d u, a_j -> a_j - b_j d
                    mu = tau2 * float(dual.sum())  # E[w] . u, as M u = 1
                    num = float(Eab.sum()) / sa2 - mu / tau2
                    den = uu / tau2 + float(Eb2.sum()) / sa2
                    d = num / den
                    if 0.5 * num * num / den > 0:
                        Ea2 = Ea2 - 2 * d * Eab + d * d * Eb2
                        Ea, Eab = Ea - d * Eb, Eab - d * Eb2
                        A += 2 * d * mu + d * d * uu
                        elbo += 0.5 * num * num / den
                # parameter expansion along the scale: w -> c w, b -> b / c
                # (the likelihood is invariant; only the priors and entropies change)
                c, gain = _expansion(Eb, Eb2, sb2, None if tau2_fixed is None else A / tau2,
                                     M.shape[1])
                if gain > 0:
                    Eb, Eb2, Eab = Eb / c, Eb2 / c ** 2, Eab / c
                    if tau2_fixed is None:
                        tau2 = tau2 * c ** 2
                    elbo += gain
            history.append(elbo)
            if len(history) > 1 and history[-1] - history[-2] < \
                    float(self.tol) * max(1.0, abs(elbo)):
                converged = True
                break
        if not converged:
            warnings.warn(f"RaterDMIRL: stopped after max_iter={self.max_iter} sweeps; the "
                          f"last raised the bound by {history[-1] - history[-2]:.3g}",
                          RaterConvergenceWarning, stacklevel=3)
        assert tau2 is not None  # set by the first sweep (max_iter >= 1)
        # the final q(w), for the judges' final moments
        D = lam[jid] * Eb2[jid]
        yeff = (Eb[jid] * v - Eab[jid]) / Eb2[jid]
        post = BayesianDMIRL(prior_var=tau2, noise_var=1.0)
        post.n_features_in_ = M.shape[1]
        if hasattr(self, "feature_names_in_"):
            post.feature_names_in_ = self.feature_names_in_
        post._set_posterior(M, G, yeff, 1.0 / D, tau2, 1.0, np.finfo(float).tiny)
        self.posterior_ = post
        self.coef_ = post.coef_
        self.prior_var_ = float(tau2)
        self.judges_ = labels
        self.n_scores_ = counts
        self.offset_, self.scale_ = Ea.copy(), Eb.copy()
        self.offset_std_ = np.sqrt(np.maximum(Ea2 - Ea ** 2, 0.0))
        self.scale_std_ = np.sqrt(np.maximum(Eb2 - Eb ** 2, 0.0))
        self.noise_ = 1.0 / lam
        self.elbo_ = history[-1]
        self.elbo_history_ = np.asarray(history)
        self.n_iter_ = len(history)
        self.converged_ = converged
        return self

    @staticmethod
    def _best_tau2(G: np.ndarray, y: np.ndarray, h: np.ndarray,
                   current: float | None) -> float:
        """``tau^2`` maximising ``log N(y; 0, diag(h) + tau^2 G)`` (never worse than ``current``)."""
        d = 1.0 / np.sqrt(h)
        lam, U = np.linalg.eigh(G * d[:, None] * d[None, :])
        lam = np.clip(lam, 0.0, None)
        y2 = (U.T @ (y * d)) ** 2
        log_h = float(np.log(h).sum())
        ys = max(float(np.mean(y2)), np.finfo(float).tiny)
        lam_mean = max(float(lam.mean()), np.finfo(float).tiny)
        c = np.log(ys / lam_mean)
        grid = c + np.linspace(-25.0, 25.0, 201)
        ll = _log_evidence(grid, 0.0, lam, y2, log_h)
        i = int(np.argmax(ll))
        step = grid[1] - grid[0]
        res = minimize_scalar(lambda t: -float(_log_evidence(t, 0.0, lam, y2, log_h)),
                              bounds=(grid[i] - step, grid[i] + step), method="bounded",
                              options=dict(xatol=1e-10))
        best, val = (res.x, -res.fun) if -res.fun >= ll[i] else (grid[i], ll[i])
        if current is not None and float(_log_evidence(np.log(current), 0.0, lam, y2,
                                                       log_h)) >= val:
            return current
        return float(np.exp(best))

    # -- the posterior --------------------------------------------------------
    def predict(self, X: Any,
                return_std: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Posterior mean (and std) of ``psi . w`` for rows ``X (n, k)``: scores on the
        reward's scale (a judge with ``a = 0, b = 1``)."""
        check_is_fitted(self, "coef_")
        return self.posterior_.predict(X, return_std=return_std)

    def predict_judge(self, X: Any, judges: Iterable[Any]) -> np.ndarray:
        """Mean score ``E[a_j] + E[b_j] psi . E[w]`` of each row by its judge: (n,)."""
        check_is_fitted(self, "coef_")
        f = self.posterior_.predict(X)
        labels = list(self.judges_)
        idx = np.empty(len(f), dtype=np.int64)
        judges = list(judges)
        if len(judges) != len(f):
            raise ValueError(f"judges: got {len(judges)} labels for {len(f)} rows of X")
        for i, lab in enumerate(judges):
            try:
                idx[i] = labels.index(lab)
            except ValueError:
                raise ValueError(f"judges: {lab!r} (at {i}) was not in the fit") from None
        mean: np.ndarray = self.offset_[idx] + self.scale_[idx] * f
        return mean

    def reward_std(self, features: FeaturesLike) -> np.ndarray:
        """Posterior standard deviation of the reward of every state: (S,) for
        ``features = Phi (S, k)`` (of ``q(w)``, see :meth:`BayesianDMIRL.reward_std`)."""
        check_is_fitted(self, "coef_")
        return self.posterior_.reward_std(features)

    def sample_coef(self, n: int, rng: RNGLike = None) -> np.ndarray:
        """``(n, k)`` samples of ``w`` from ``q(w)``."""
        check_is_fitted(self, "coef_")
        return self.posterior_.sample_coef(n, rng)
