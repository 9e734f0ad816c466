"""ICC from every score: a crossed random-effects model fitted by REML.

The judges of a real study score overlapping but different sets of items, so a
fully crossed block (every judge x every item) is small or absent, and the
ANOVA ICCs of Shrout & Fleiss (1979) on it rest on few scores. This module fits
the two-way random-effects model to *all* scores, with missing cells:

    ``y_ji = mu + a_i + b_j + e_ji``,
    ``a_i ~ N(0, s2_item)``, ``b_j ~ N(0, s2_judge)``, ``e_ji ~ N(0, s2_resid)``,

item (trajectory) effects ``a``, judge effects ``b`` (a judge's shift) and
residuals ``e``, all independent, by restricted maximum likelihood (REML;
Patterson & Thompson 1971; Searle, Casella & McCulloch, *Variance Components*,
1992, ch. 6). The REML deviance is evaluated in the profiled form of Bates,
Maechler, Bolker & Walker, "Fitting Linear Mixed-Effects Models Using lme4",
*J. Stat. Softw.* 67(1), 2015, eq. (42):

    ``d_R(theta) = log|L_theta|^2 + log|R_X|^2 + (N - 1) (1 + log(2 pi r2 / (N - 1)))``

with relative standard deviations ``theta = (s_item / s_resid, s_judge / s_resid)``,
``L_theta L_theta' = Lambda' Z'Z Lambda + I`` (``Z = [Z_item, Z_judge]``, the
0/1 incidence of each score's item and judge, ``Lambda = diag(theta_item I,
theta_judge I)``), ``R_X`` the fixed-effect (intercept) part of the Cholesky
factor of the penalised least-squares system and ``r2`` its penalised residual
sum of squares; ``s2_resid = r2 / (N - 1)``. The item block of ``Z'Z`` is
diagonal (one item per score), so it is eliminated in closed form and only a
``(n_judges + 1)`` square system is factored (or the item one, whichever group
is smaller), which keeps a deviance evaluation at ``O(N + min(n_items,
n_judges)^3)``.

On a complete design (every judge scored every item) the REML estimates are the
ANOVA ones, ``s2_item = (MSR - MSE) / k``, ``s2_judge = (MSC - MSE) / n``,
``s2_resid = MSE``, whenever those are not negative (Searle et al., sec. 6.7),
so the ICCs below equal Shrout & Fleiss's ICC(2,1) and ICC(3,1) there.

What the ICCs mean
------------------
``icc_a1`` (ICC(A,1), absolute agreement of one judge)
    ``s2_item / (s2_item + s2_judge + s2_resid)``: the correlation between two
    scores of the same item by two *different, randomly drawn* judges, i.e.
    how much of the spread of a single score is the item's. Judges' shifts
    count as disagreement. This is the number to read when every trajectory
    gets scores from a different subset of judges (with judges drawn at random
    per item it is also what the one-way ICC(1) estimates).
``icc_c1`` (ICC(C,1), consistency of one judge)
    ``s2_item / (s2_item + s2_resid)``: the same with each judge's shift
    removed (two judges who rank and space items alike but one scores 2 points
    higher agree perfectly). What per-judge calibration can reach at best.
``icc_ak``, ``icc_ck``
    The same for the mean of ``k`` judges' scores of an item (Spearman-Brown,
    ``k rho / (1 + (k - 1) rho)``), ``k`` the mean number of scores per scored
    item: the reliability of the consensus score a fit uses.

Intervals
---------
Profile-likelihood intervals on the REML deviance (e.g. Pawitan, *In All
Likelihood*, 2001, sec. 9.5; lme4's ``confint(method = "profile")``): the set of
ICC values ``rho`` whose profiled deviance ``min_{other} d_R`` is within the
``chi2_1`` quantile of the minimum. The model is reparametrised so that the ICC
is one coordinate (``s2_item : s2_judge : s2_resid = rho : (1 - rho) c :
(1 - rho)(1 - c)`` for ``icc_a1``; ``theta_item^2 = rho / (1 - rho)`` for
``icc_c1``), the other coordinate is minimised out, and the endpoints are
found by root finding. The interval is deterministic (no seed) and clipped to
``[0, 1]``; near 0 the variance sits on the boundary of its range, where the
chi-square calibration is approximate (conservative).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize, sparse, stats
from scipy.linalg.lapack import dpotrf, dpotrs

from ._matrix import MIN_ITEMS, FewItemsWarning, as_ratings

__all__ = ["MixedICC", "icc_reml", "reml_deviance"]

_EDGE = 1.0 - 1e-9  # largest share coordinate (a share of 1 puts s2_resid at 0)


# ---------------------------------------------------------------------------
# the design and its deviance


class _Design:
    """The observed cells of a ratings matrix, arranged for the profiled deviance.

    ``g`` is the larger grouping (items or judges), eliminated in closed form;
    ``h`` the smaller one, kept in the factored system.
    """

    def __init__(self, jj, ii, y, n_judges, n_items):
        self.N = int(y.size)
        self.items_big = n_items >= n_judges
        g, h = (ii, jj) if self.items_big else (jj, ii)
        ng, nh = (n_items, n_judges) if self.items_big else (n_judges, n_items)
        self.n_g = np.bincount(g, minlength=ng).astype(np.float64)
        self.n_h = np.bincount(h, minlength=nh).astype(np.float64)
        self.Y_g = np.bincount(g, weights=y, minlength=ng)
        self.Y_h = np.bincount(h, weights=y, minlength=nh)
        self.Y = float(y.sum())
        self.yy = float(y @ y)
        cross = sparse.csr_matrix((np.ones(self.N), (g, h)), shape=(ng, nh))
        self.dense = ng * nh <= 40000
        self.cross = cross.toarray() if self.dense else cross

    def _cwc(self, w):
        """``cross' diag(w) cross``: (nh, nh)."""
        if self.dense:
            return (self.cross * w[:, None]).T @ self.cross
        return (self.cross.multiply(w[:, None]).T @ self.cross).toarray()

    def deviance(self, t_item2: float, t_judge2: float, parts: bool = False):
        """Profiled REML deviance at ``theta^2 = (t_item2, t_judge2)`` (module docstring)."""
        tg2, th2 = (t_item2, t_judge2) if self.items_big else (t_judge2, t_item2)
        tg, th = math.sqrt(tg2), math.sqrt(th2)
        Dg = tg2 * self.n_g + 1.0
        w = 1.0 / Dg
        cg, ch = tg * self.n_g, th * self.n_h
        rg, rh = tg * self.Y_g, th * self.Y_h
        # eliminate the g block: Schur complement on [h, intercept]
        Shh = tg2 * th2 * -self._cwc(w)
        Shh.flat[::Shh.shape[0] + 1] += th2 * self.n_h + 1.0
        cross_t = self.cross.T
        v = ch - tg * th * (cross_t @ (w * cg))
        s = rh - tg * th * (cross_t @ (w * rg))
        s0 = self.Y - cg @ (w * rg)
        L, info = dpotrf(Shh, lower=1, clean=0, overwrite_a=1)
        if info != 0:
            return math.inf
        logdet_L = float(np.log(Dg).sum() + 2.0 * np.log(L.diagonal()).sum())
        sol, info = dpotrs(L, np.column_stack((v, s)), lower=1)
        Sv, Ss = sol[:, 0], sol[:, 1]
        s00 = self.N - cg @ (w * cg) - v @ Sv
        if not s00 > 0.0:
            return math.inf
        resid0 = s0 - v @ Ss
        quad = rg @ (w * rg) + s @ Ss + resid0 * resid0 / s00
        r2 = self.yy - quad
        if not r2 > 0.0:
            return math.inf
        dof = self.N - 1.0
        dev = logdet_L + math.log(s00) + dof * (1.0 + math.log(2.0 * math.pi * r2 / dof))
        if parts:
            return dev, r2 / dof, resid0 / s00
        return dev


def _theta2(kind: str, r: float, c: float):
    """``(theta_item^2, theta_judge^2)`` of the share coordinates ``(r, c)``."""
    if kind == "A":  # r = icc_a1, c = s2_judge / (s2_judge + s2_resid)
        return r / ((1.0 - r) * (1.0 - c)), c / (1.0 - c)
    return r / (1.0 - r), c / (1.0 - c)  # "C": r = icc_c1, c = s2_judge / (s2_judge + s2_resid)


def _coords(kind: str, t_item2: float, t_judge2: float):
    c = t_judge2 / (1.0 + t_judge2)
    if kind == "A":
        return t_item2 / (t_item2 + t_judge2 + 1.0), c
    return t_item2 / (t_item2 + 1.0), c


_HUGE = 1e15  # stands for an infinite deviance (a singular system) in the 1-d searches


def _dev(design, kind, r, c):
    d = design.deviance(*_theta2(kind, min(max(r, 0.0), _EDGE), min(max(c, 0.0), _EDGE)))
    return d if -_HUGE < d < _HUGE else _HUGE


def _fit(design):
    """REML optimum in the "A" share coordinates: (r, c, deviance).

    Nested bounded one-dimensional searches (the profile over ``c`` inside a
    search over ``r``): two bounded coordinates, boundary optima (a variance of
    0) found as easily as inner ones, and the same profile the interval uses.
    """
    def profile(r):
        return _argmin_1d(lambda c: _dev(design, "A", r, c))

    r, _ = _argmin_1d(lambda r: profile(r)[1])
    c, d = profile(r)
    return r, c, d


def _argmin_1d(f, x0=None, xatol=1e-10):
    """Minimum of ``f`` on ``[0, _EDGE]`` (bounded Brent, and the end points)."""
    res = optimize.minimize_scalar(f, bounds=(0.0, _EDGE), method="bounded",
                                   options={"xatol": xatol, "maxiter": 500})
    cands = [(float(res.fun), float(res.x)), (f(0.0), 0.0), (f(_EDGE), _EDGE)]
    if x0 is not None:
        cands.append((f(x0), float(x0)))
    fx, x = min(cands)
    return x, fx


def _profile(design, kind, r, c0):
    return _argmin_1d(lambda c: _dev(design, kind, r, c), c0, xatol=1e-6)[1]


def _interval(design, kind, r_hat, c_hat, d_min, confidence):
    """Profile-likelihood interval of the ICC of ``kind`` (module docstring)."""
    q = float(stats.chi2.ppf(confidence, 1))
    # measured from the profile at the optimum in these coordinates: d_min to rounding,
    # or above it when the optimum is beyond their reach (s2_resid 0 to working precision)
    base = _profile(design, kind, r_hat, c_hat)
    del d_min

    def excess(r):
        return _profile(design, kind, r, c_hat) - base - q

    lo = 0.0
    if r_hat > 0.0 and excess(0.0) > 0.0:
        lo = optimize.brentq(excess, 0.0, r_hat, xtol=1e-5)
    hi = 1.0
    if r_hat < _EDGE and excess(_EDGE) > 0.0:
        hi = optimize.brentq(excess, r_hat, _EDGE, xtol=1e-5)
    return float(lo), float(hi)


def reml_deviance(ratings, s2_item: float, s2_judge: float, s2_resid: float) -> float:
    """The REML deviance ``-2 log L_R`` of the crossed model at given variances.

    Not profiled: the residual variance is given too, so this is the plain
    restricted likelihood (Searle et al. 1992, eq. 6.69) that the fit
    maximises; for tests and for checking an optimum.

    Parameters
    ----------
    ratings : (n_judges, n_items) array or Ratings
        NaN for missing scores.
    s2_item, s2_judge, s2_resid : float
        Variances (``s2_resid > 0``).

    Returns
    -------
    float
    """
    X = as_ratings(ratings)
    jj, ii = np.nonzero(np.isfinite(X))
    y = X[jj, ii]
    N = y.size
    Za = (ii[:, None] == np.unique(ii)[None, :]).astype(float)
    Zb = (jj[:, None] == np.unique(jj)[None, :]).astype(float)
    V = s2_item * Za @ Za.T + s2_judge * Zb @ Zb.T + s2_resid * np.eye(N)
    cf = linalg.cho_factor(V)
    one = np.ones(N)
    Vi1, Viy = linalg.cho_solve(cf, one), linalg.cho_solve(cf, y)
    xvx = one @ Vi1
    mu = (one @ Viy) / xvx
    r = y - mu
    quad = r @ linalg.cho_solve(cf, r)
    logdet = 2.0 * np.log(np.diag(cf[0])).sum()
    return float(logdet + math.log(xvx) + quad + (N - 1) * math.log(2.0 * math.pi))


# ---------------------------------------------------------------------------
# the result


@dataclass(frozen=True)
class MixedICC:
    """ICCs of the crossed random-effects model fitted by REML (module docstring).

    Attributes
    ----------
    icc_a1, icc_c1 : float
        Single-judge absolute agreement ``s2_item / (s2_item + s2_judge +
        s2_resid)`` and consistency ``s2_item / (s2_item + s2_resid)``.
    icc_a1_ci, icc_c1_ci : (float, float)
        Profile-likelihood intervals at ``confidence``.
    icc_ak, icc_ck : float
        The same for the mean of ``k`` judges (Spearman-Brown).
    icc_ak_ci, icc_ck_ci : (float, float)
        The single-judge intervals mapped through Spearman-Brown.
    k : float
        Mean number of scores per scored item.
    s2_item, s2_judge, s2_resid : float
        REML variance components, in the scores' units squared.
    mean : float
        The GLS estimate of ``mu``.
    n_judges, n_items, n_scores, n_pairable : int
        Judges and items with at least one score, scores used, items with 2+ scores.
    confidence : float
    deviance : float
        The REML deviance at the optimum (of the standardised scores).
    note : str
        Why the ICCs are NaN, or a caution; "" otherwise.
    method : str
        ``"REML"``.
    """

    icc_a1: float
    icc_c1: float
    icc_a1_ci: tuple
    icc_c1_ci: tuple
    icc_ak: float
    icc_ck: float
    icc_ak_ci: tuple
    icc_ck_ci: tuple
    k: float
    s2_item: float
    s2_judge: float
    s2_resid: float
    mean: float
    n_judges: int
    n_items: int
    n_scores: int
    n_pairable: int
    confidence: float
    deviance: float
    note: str = ""
    method: str = "REML"


def _spearman_brown(rho, k):
    if not math.isfinite(rho):
        return rho
    return float(k * rho / (1.0 + (k - 1.0) * rho))


def _undefined(note, nj, ni, n, npair, k, confidence, mean=float("nan")):
    nan = float("nan")
    return MixedICC(nan, nan, (nan, nan), (nan, nan), nan, nan, (nan, nan), (nan, nan),
                    k, nan, nan, nan, mean, nj, ni, n, npair, confidence, nan, note)


def icc_reml(ratings, confidence: float = 0.95, interval: bool = True) -> MixedICC:
    """ICC(A,1) and ICC(C,1) from every score, by REML on the crossed model.

    The model ``y_ji = mu + a_i + b_j + e_ji`` (item, judge and residual
    effects, all random) is fitted to every score with missing cells by REML
    (Searle, Casella & McCulloch 1992, ch. 6; the profiled deviance of Bates et
    al. 2015, eq. 42; see :mod:`dmirl.ratings.crossed`). ``icc_a1 = s2_item /
    (s2_item + s2_judge + s2_resid)`` is the correlation of two random judges'
    scores of one item (absolute agreement: a judge's shift counts against
    it); ``icc_c1 = s2_item / (s2_item + s2_resid)`` removes the shifts
    (consistency); ``icc_ak``, ``icc_ck`` are the same for the mean of ``k``
    judges. On a complete design they equal Shrout & Fleiss's ICC(2,1),
    ICC(3,1), ICC(2,k), ICC(3,k) (when no ANOVA variance estimate is
    negative). The intervals are profile-likelihood intervals (deterministic).

    Parameters
    ----------
    ratings : (n_judges, n_items) array or Ratings
        NaN for missing scores; any missing pattern (judges and items without
        scores are left out).
    confidence : float in (0, 1)
        Level of the profile-likelihood intervals.
    interval : bool
        Compute the intervals (most of the time); False leaves them NaN.

    Returns
    -------
    MixedICC
        NaN ICCs (with ``note`` saying why) when the model cannot separate item
        from residual variance: fewer than 2 judges or 2 items, no item scored
        by two judges, or no spread at all.

    Warns
    -----
    FewItemsWarning
        When the ICCs are estimated from fewer than 10 items with 2+ scores
        (the estimate is then mostly noise, whatever its interval says).
    """
    if not (isinstance(confidence, float | int) and 0.0 < float(confidence) < 1.0):
        raise ValueError(f"confidence: must be a number in (0, 1), got {confidence!r}")
    confidence = float(confidence)
    X = as_ratings(ratings)
    have = np.isfinite(X)
    X = X[have.any(axis=1)][:, have.any(axis=0)]
    have = np.isfinite(X)
    nj, ni = X.shape
    per_item = have.sum(axis=0)
    npair = int((per_item >= 2).sum())
    n = int(have.sum())
    k = float(per_item.mean()) if ni else float("nan")
    if nj < 2:
        return _undefined("one judge only: judge and item effects cannot be told apart",
                          nj, ni, n, npair, k, confidence)
    if ni < 2:
        return _undefined("one item only: item variance is not estimable",
                          nj, ni, n, npair, k, confidence)
    if npair == 0:
        return _undefined("no item has been scored by two judges (no overlap)",
                          nj, ni, n, npair, k, confidence)
    jj, ii = np.nonzero(have)
    y = X[jj, ii]
    loc, scale = float(y.mean()), float(y.std())
    if scale <= 1e-12 * max(1.0, abs(loc)):
        return _undefined("all scores are equal: no variance to share out",
                          nj, ni, n, npair, k, confidence, mean=loc)
    if npair < MIN_ITEMS:
        warnings.warn(f"ICC: rests on {npair} item{'s' * (npair != 1)} with 2+ scores "
                      f"(fewer than {MIN_ITEMS}); treat it as a rough guess",
                      FewItemsWarning, stacklevel=2)
    design = _Design(jj, ii, (y - loc) / scale, nj, ni)
    r, c, d_min = _fit(design)
    t_a2, t_b2 = _theta2("A", r, c)
    dev, s2e, mu = design.deviance(t_a2, t_b2, parts=True)
    s2a, s2b = t_a2 * s2e, t_b2 * s2e
    a1 = s2a / (s2a + s2b + s2e)
    c1 = s2a / (s2a + s2e)
    nan2 = (float("nan"), float("nan"))
    a1_ci = c1_ci = nan2
    if interval:
        a1_ci = _interval(design, "A", r, c, d_min, confidence)
        rc, cc = _coords("C", t_a2, t_b2)
        c1_ci = _interval(design, "C", rc, cc, d_min, confidence)
    u2 = scale * scale
    return MixedICC(float(a1), float(c1), a1_ci, c1_ci, _spearman_brown(a1, k),
                    _spearman_brown(c1, k), tuple(_spearman_brown(x, k) for x in a1_ci),
                    tuple(_spearman_brown(x, k) for x in c1_ci), k,
                    float(s2a * u2), float(s2b * u2), float(s2e * u2), float(loc + scale * mu),
                    nj, ni, n, npair, confidence, float(dev), "")
