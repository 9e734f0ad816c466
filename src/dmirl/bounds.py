"""A-posteriori error bounds of DM-IRL (the paper, Theorems 1 and 2).

The derivation and its choices are in docs/design.md, "Bounds". Notation
(docs/design.md, "Conventions"): ``M`` is the ``(r, k)`` matrix of discounted
feature sums of the scored trajectories, ``v`` the judge's scores, ``v_true = M
w_true`` the noise-free scores of a reward that is linear in the features,
``w_hat`` the fitted weights, ``e_true(p) = w_true . p`` and ``e_hat(p) =
w_hat . p`` the true and learned evaluations of a point ``p`` of feature
space, ``delta = ||v_true - v||_inf`` the judge's noise and ``eps = ||M w_hat
- v||_inf`` the fit residual.

Theorem 1 (evaluation error)
    If ``p = sum_i alpha_i m_i`` with ``alpha_i >= 0``, then
    ``|e_true(p) - e_hat(p)| <= (sum_i alpha_i) (delta + eps)``; the smallest
    such sum is :func:`representation_cost`, the linear program of the
    paper's Eq. 8.

Theorem 2 (suboptimality)
    With ``p* = mu(pi*_{w_true})``, ``p_hat = mu(pi*_{w_hat})`` (optimal
    policies of the learner's MDP for the true and the learned reward),
    ``e_true(p*) - e_true(p_hat) <= (alpha(p*) + alpha(p_hat)) (delta +
    eps)``. Proof: add and subtract ``e_hat(p*)`` and ``e_hat(p_hat)``, use
    Theorem 1 twice and ``e_hat(p*) <= e_hat(p_hat)`` (p_hat is optimal for
    w_hat). Inside the convex hull of the rows of M each alpha is at most 1,
    so the bound is at most ``2 (delta + eps)``.

Negated rows
    The sign constraint ``alpha_i >= 0`` is what the paper's LP states. When
    features can be negative, the paper adds every trajectory a second time
    with its feature sum *and its score* negated, ``(-m_i, -v_i)``: the
    negated row has the same true score error ``|-v_true_i + v_i|`` and the
    same residual ``|-m_i w_hat + v_i|``, so delta and eps (and the fitted
    ``w_hat`` of the l2 and linf fits) are unchanged, and the bound holds with
    ``alpha = min sum_i |alpha_i|`` over *signed* representations ``p = sum_i
    alpha_i m_i``. That signed program is always valid and never larger than
    the sign-constrained one; it is finite for every p in the row space of
    M. It is the default of every function here (:func:`representation_cost`,
    :func:`evaluation_bound`, :func:`suboptimality_bound` and
    :meth:`BoundReport.from_fit`: ``nonnegative_features=False``);
    ``nonnegative_features=True`` asks for the paper's sign-constrained
    program, and ``None`` for the sign-constrained one exactly when every
    entry of ``M`` is non-negative (docs/theory.md, "Which alpha").

Both theorems assume the truth is linear in the features (``v_true = M
w_true``); with a non-linear truth the representation error adds to delta.

Credible bounds
    With a Bayesian posterior over the weights (``BoundReport.from_fit(...,
    posterior=BayesianDMIRL(...).fit(M, v))``), :meth:`BoundReport.credible`
    gives the probabilistic counterpart of both theorems: bounds on the same
    two quantities that hold with a stated posterior probability
    (:mod:`dmirl.credible`).
"""

from __future__ import annotations

import numbers
import warnings
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from scipy.optimize import linprog

from ._typing import ArrayLike
from ._validation import as_feature_sums, as_float_array, check_finite
from .credible import CredibleBound, PosteriorDraws, credible_bound, posterior_draws
from .linalg import (
    RowDesign,
    numerical_rank,
    rank_tolerance,
    repeated_rows,
    single_threaded_blas,
)
from .mdp import TabularMDP, feature_expectations, solve

__all__ = [
    "BoundReport",
    "CredibleBound",
    "Representation",
    "alpha",
    "estimate_delta",
    "evaluation_bound",
    "in_convex_hull",
    "propose_policies",
    "representation_cost",
    "representation_weights",
    "suboptimality_bound",
]

#: Relative tolerance on ``||M^T alpha - p||_inf`` accepted from the LP solver.
_REP_RTOL = 1e-7
#: A point farther than this (relative, 2-norm, times sqrt(k)) from the row space of M
#: is not representable: ten times what HiGHS's feasibility tolerance lets through.
_SPAN_RTOL = 1e-6


def _as_point(p: ArrayLike, k: int, name: str = "p") -> np.ndarray:
    return as_float_array(p, name, shape=(k,))


class Representation(NamedTuple):
    """The cheapest representation of a point by the rows of M (Theorem 1's alpha).

    Attributes
    ----------
    cost : float
        ``sum_i |alpha_i|``, the paper's alpha; ``inf`` when the point is
        not reachable.
    weights : (r,) ndarray or None
        The ``alpha_i``; a negative entry uses the negated row; None when
        ``cost`` is infinite.
    """

    cost: float
    weights: np.ndarray | None


def representation_weights(M: ArrayLike, p: ArrayLike, nonnegative_features: bool | None = False) -> Representation:
    """The smallest total weight representing ``p`` by the rows of ``M``, and the weights.

    Solves the paper's LP (Eq. 8, with HiGHS)::

        minimise  sum_i alpha_i   s.t.  p = sum_i alpha_i m_i,  alpha_i >= 0

    or, with negated rows (module docs), ``minimise sum_i |alpha_i|`` over
    signed ``alpha``.

    Parameters
    ----------
    M : (r, k) array
        Row i is ``m_i = psi(tau_i)``.
    p : (k,) array
        A point of feature space, e.g. ``mu`` of a policy.
    nonnegative_features : bool or None
        False (default): add the negated rows (signed weights), valid for
        any M and never larger than the sign-constrained value. True: the
        paper's sign-constrained LP. None: True iff every entry of ``M`` is
        non-negative.

    Returns
    -------
    Representation
        ``(cost, weights)``: ``cost = sum_i |alpha_i|`` (``inf`` when p is
        not reachable: outside the cone of the rows, or outside the row
        space of M) and the ``(r,)`` weights (None when the cost is
        infinite).

    Examples
    --------
    >>> import numpy as np
    >>> from dmirl.bounds import representation_weights
    >>> M = np.array([[1.0, 0.0], [0.0, 1.0]])
    >>> representation_weights(M, [2.0, -1.0])    # a negative weight: the negated row
    Representation(cost=3.0, weights=array([ 2., -1.]))
    """
    A = as_feature_sums(M)
    r, k = A.shape
    q = _as_point(p, k)
    if nonnegative_features is None:
        nonnegative_features = bool(np.all(A >= 0))
    # a row repeated (a trajectory scored again) is the same LP column: one copy
    # carries the weight, at the same cost
    groups = repeated_rows(A)
    if groups is not None:
        first = groups[0]
        rep = _distinct_representation(A[first], q, nonnegative_features)
        if rep.weights is None:
            return rep
        w = np.zeros(r)
        w[first] = rep.weights
        return Representation(rep.cost, w)
    return _distinct_representation(A, q, nonnegative_features)


def _distinct_representation(A: np.ndarray, q: np.ndarray, nonnegative_features: bool,
                             eig: tuple[np.ndarray, np.ndarray] | None = None,
                             a_max: float | None = None) -> Representation:
    """:func:`representation_weights` for distinct rows ``A (r, k)`` and a point ``q (k,)``;
    ``eig``: the eigendecomposition of ``A A^T`` and ``a_max`` the largest ``|A_ij|``,
    when already made."""
    r = A.shape[0]
    a_max = float(np.abs(A).max()) if a_max is None else a_max
    scale = max(1.0, float(np.abs(q).max()), a_max)
    if _outside_row_space(A, q, scale, eig):
        return Representation(np.inf, None)
    rows = A if nonnegative_features else np.vstack([A, -A])
    res = linprog(np.ones(rows.shape[0]), A_eq=rows.T / scale, b_eq=q / scale,
                  bounds=(0, None), method="highs")
    if res.status == 0:
        a = res.x
        w = a if nonnegative_features else a[:r] - a[r:]
        # HiGHS works to absolute tolerances: reject representations that miss p.
        miss = np.abs(A.T @ w - q).max()
        if miss <= _REP_RTOL * scale * max(1.0, float(np.abs(w).sum())):
            return Representation(float(np.abs(w).sum()), w)
    elif res.status != 2:
        raise RuntimeError(f"representation_weights: the LP solver failed ({res.message})")
    return Representation(np.inf, None)


def representation_cost(M: ArrayLike, p: ArrayLike, nonnegative_features: bool | None = False) -> float:
    """The paper's alpha of Theorem 1: the smallest total weight representing ``p``.

    ``min sum_i |alpha_i|`` over ``p = sum_i alpha_i m_i`` (signed, or
    ``alpha_i >= 0``); the weights themselves are :func:`representation_weights`.

    Parameters
    ----------
    M : (r, k) array
        Row i is ``m_i = psi(tau_i)``.
    p : (k,) array
        A point of feature space, e.g. ``mu`` of a policy.
    nonnegative_features : bool or None
        See :func:`representation_weights`.

    Returns
    -------
    float
        ``inf`` when p is not reachable by the rows of M.

    Examples
    --------
    >>> import numpy as np
    >>> from dmirl.bounds import representation_cost
    >>> M = np.array([[1.0, 0.0], [0.0, 1.0]])         # two scored walks' psi
    >>> round(representation_cost(M, [0.5, 0.5]), 9)   # halfway between them
    1.0
    >>> round(representation_cost(M, [2.0, 0.0]), 9)   # twice the first one
    2.0
    """
    return representation_weights(M, p, nonnegative_features).cost


def alpha(M: ArrayLike, p: ArrayLike, return_weights: bool = False,
          nonnegative_features: bool | None = False
          ) -> float | tuple[float, np.ndarray | None]:
    """Deprecated: :func:`representation_cost`, or :func:`representation_weights` for the weights.

    Returns ``cost`` or, with ``return_weights``, ``(cost, weights)``, as
    before; warns ``FutureWarning``. To be removed in the next release.
    """
    new = "representation_weights" if return_weights else "representation_cost"
    warnings.warn(f"dmirl.bounds.alpha is deprecated: use dmirl.bounds.{new}",
                  FutureWarning, stacklevel=2)
    rep = representation_weights(M, p, nonnegative_features)
    return (rep.cost, rep.weights) if return_weights else rep.cost


def in_convex_hull(M: ArrayLike, p: ArrayLike) -> bool:
    """Whether ``p`` lies in the convex hull of the rows of ``M`` (an LP feasibility test).

    Parameters
    ----------
    M : (r, k) array
    p : (k,) array

    Returns
    -------
    bool
        True iff ``p = sum_i beta_i m_i`` with ``beta >= 0``, ``sum beta = 1``
        (to HiGHS's feasibility tolerance, about 1e-7 relative).

    Examples
    --------
    >>> import numpy as np
    >>> from dmirl.bounds import in_convex_hull
    >>> M = np.array([[1.0, 0.0], [0.0, 1.0]])
    >>> in_convex_hull(M, [0.5, 0.5]), in_convex_hull(M, [1.0, 1.0])
    (True, False)
    """
    A = as_feature_sums(M)
    q = _as_point(p, A.shape[1])
    groups = repeated_rows(A)
    if groups is not None:
        A = A[groups[0]]  # the hull of the distinct rows
    return _in_distinct_hull(A, q)


def _in_distinct_hull(A: np.ndarray, q: np.ndarray,
                      eig: tuple[np.ndarray, np.ndarray] | None = None,
                      a_max: float | None = None) -> bool:
    """:func:`in_convex_hull` for distinct rows ``A (r, k)``; ``eig`` as for
    :func:`_distinct_representation`."""
    r = A.shape[0]
    a_max = float(np.abs(A).max()) if a_max is None else a_max
    scale = max(1.0, float(np.abs(q).max()), a_max)
    if _outside_row_space(A, q, scale, eig):
        return False  # the hull lies in the row space
    A_eq = np.vstack([A.T / scale, np.ones((1, r))])
    b_eq = np.concatenate([q / scale, [1.0]])
    res = linprog(np.zeros(r), A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    if res.status == 0:
        return bool(np.abs(A.T @ res.x - q).max() <= _REP_RTOL * scale * 10)
    if res.status == 2:
        return False
    raise RuntimeError(f"in_convex_hull: the LP solver failed ({res.message})")


def _outside_row_space(A: np.ndarray, q: np.ndarray, scale: float,
                       eig: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
    """Whether ``q (k,)`` is clearly outside the row space of a wide ``A (r, k)``.

    With more features than rows the LPs' ``k`` equalities in ``r`` unknowns are
    usually inconsistent; the orthogonal projection on the row space says so before
    HiGHS works through them. The projector ``A^T G^+ A`` uses the small Gram matrix
    ``G = A A^T`` (O(k r^2), one BLAS-3 product) with the directions
    :func:`~dmirl.linalg.numerical_rank` counts, applied twice (one refinement step).
    Only a distance above ``_SPAN_RTOL * scale * sqrt(k)`` counts: ten times the
    largest violation HiGHS's feasibility tolerance allows. A point whose
    representation would need directions weaker than the rank tolerance counts as
    outside, as it does for the rank. Tall ``A`` goes to the LP directly. ``eig``:
    ``numpy.linalg.eigh(A A^T)`` when already made (:meth:`dmirl.linalg.RowDesign.eigh`).
    """
    r, k = A.shape
    if r >= k:
        return False
    with single_threaded_blas():  # threads only contend on shared cores
        d, U = np.linalg.eigh(A @ A.T) if eig is None else eig
        keep = d > max(float(d[-1]), 0.0) * rank_tolerance(A.shape) ** 2
        if not keep.any():
            return bool(np.linalg.norm(q) > _SPAN_RTOL * scale * np.sqrt(k))
        Uk = U[:, keep] / np.sqrt(d[keep])
        off = q
        for _ in range(2):
            off = off - A.T @ (Uk @ (Uk.T @ (A @ off)))
    return bool(np.linalg.norm(off) > _SPAN_RTOL * scale * np.sqrt(k))


def _nonneg_scalar(x: object, name: str) -> float:
    if (isinstance(x, bool) or not isinstance(x, numbers.Real) or not np.isfinite(float(x))
            or float(x) < 0):
        raise ValueError(f"{name}: must be a finite number >= 0, got {x!r}")
    return float(x)


def _times(a: float, d: float) -> float:
    """``a * d`` with ``inf * 0 = inf``: an unreachable point has no bound."""
    return float(np.inf) if not np.isfinite(a) else a * d


def evaluation_bound(M: ArrayLike, p: ArrayLike, delta: float, eps: float,
                     nonnegative_features: bool | None = False) -> float:
    """Theorem 1: ``|e_true(p) - e_hat(p)| <= alpha(p) (delta + eps)``.

    Parameters
    ----------
    M : (r, k) array
    p : (k,) array
    delta : float >= 0
        Judge noise ``||v_true - v||_inf``.
    eps : float >= 0
        Fit residual ``||M w_hat - v||_inf``.
    nonnegative_features : bool, optional
        See :func:`representation_weights`.

    Returns
    -------
    float
        The bound (``inf`` when p is not representable).

    Examples
    --------
    >>> import numpy as np
    >>> from dmirl.bounds import evaluation_bound
    >>> M = np.array([[1.0, 0.0], [0.0, 1.0]])
    >>> round(evaluation_bound(M, [2.0, 0.0], delta=0.5, eps=0.1), 9)  # alpha (delta + eps)
    1.2
    """
    d = _nonneg_scalar(delta, "delta") + _nonneg_scalar(eps, "eps")
    return _times(representation_cost(M, p, nonnegative_features), d)


def suboptimality_bound(M: ArrayLike, p_hat: ArrayLike, delta: float, eps: float,
                        p_star: ArrayLike | None = None,
                        nonnegative_features: bool | None = False) -> float:
    """Theorem 2: ``e_true(p*) - e_true(p_hat) <= (alpha* + alpha_hat) (delta + eps)``.

    Parameters
    ----------
    M : (r, k) array
    p_hat : (k,) array
        ``mu`` of the learned policy (optimal for ``w_hat``).
    delta, eps : float >= 0
    p_star : (k,) array, optional
        ``mu`` of the truly optimal policy. Usually unknown: when omitted the
        bound assumes ``p*`` lies in the convex hull of the rows of M, where
        ``alpha* <= 1``, and returns ``(1 + alpha_hat) (delta + eps)`` — at
        most ``2 (delta + eps)`` when ``p_hat`` is in the hull too.
    nonnegative_features : bool, optional
        See :func:`representation_weights`.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from dmirl.bounds import suboptimality_bound
    >>> M = np.array([[1.0, 0.0], [0.0, 1.0]])
    >>> round(suboptimality_bound(M, [2.0, 0.0], delta=0.5, eps=0.1), 9)  # (alpha_hat + 1) (delta + eps)
    1.8
    """
    d = _nonneg_scalar(delta, "delta") + _nonneg_scalar(eps, "eps")
    a_hat = representation_cost(M, p_hat, nonnegative_features)
    a_star = 1.0 if p_star is None else representation_cost(M, p_star, nonnegative_features)
    return _times(a_hat + a_star, d)


def estimate_delta(scores: ArrayLike, groups: ArrayLike) -> float | None:
    """Judge-noise estimate from trajectories scored more than once.

    Two scores ``v_a, v_b`` of one trajectory satisfy ``|v_a - v_b| <= 2
    delta``, so half the largest spread within a group is a *lower* bound on
    delta: bounds computed with it are estimates, not guarantees.

    Parameters
    ----------
    scores : (r,) array
    groups : (r,) array
        Equal labels mark scores of the same trajectory.

    Returns
    -------
    float or None
        The estimate; None when no trajectory was scored twice, so the data
        say nothing about delta (:meth:`BoundReport.from_fit` then reports
        the bounds as functions of an unknown delta).

    Examples
    --------
    >>> from dmirl.bounds import estimate_delta
    >>> estimate_delta([1.0, 1.4, 3.0, 2.0], groups=[0, 0, 1, 1])   # half the widest spread
    0.5
    """
    v = as_float_array(scores, "scores", ndim=1)
    g = np.asarray(groups)
    if g.shape != v.shape:
        raise ValueError(f"groups: expected one label per score, shape {v.shape}, "
                         f"got {g.shape}")
    _, inv, counts = np.unique(g, return_inverse=True, return_counts=True)
    if not np.any(counts > 1):
        return None
    hi = np.full(counts.size, -np.inf)
    lo = np.full(counts.size, np.inf)
    np.maximum.at(hi, inv, v)
    np.minimum.at(lo, inv, v)
    return float(((hi - lo)[counts > 1]).max() / 2.0)


@dataclass(frozen=True, eq=False)
class BoundReport:
    """The a-posteriori guarantees of one DM-IRL fit (docs/design.md, "Bounds").

    Build it with :meth:`from_fit`. All bounds are ``alpha (delta + eps)``
    forms: with ``delta`` unknown, :meth:`to_text` prints them as affine
    functions of delta.

    Attributes
    ----------
    method : str
        The estimator's method.
    n_trajectories, n_features, rank : int
        Shape and numerical rank of M (one row per score: a trajectory scored
        twice counts twice); the rank is :func:`dmirl.linalg.numerical_rank`
        of M with the estimator's column scaling, i.e. the estimator's
        ``rank_``, computed whatever the size.
    eps : float
        Fit residual ``||M w_hat - v||_inf``.
    delta : float or None
        Judge noise used in the bounds.
    delta_source : str
        ``"given"``, ``"repeats"`` (estimated by :func:`estimate_delta`, a
        lower bound on the true noise) or ``"unknown"``.
    mu_hat : (k,) ndarray
        Feature expectation of the learned policy in the learner's MDP.
    alpha_hat : float
        :func:`representation_cost` of ``mu_hat`` (inf when it is not
        representable).
    in_hull : bool
        Whether ``mu_hat`` lies in the convex hull of the rows of M.
    evaluation_bound : float or None
        Theorem 1 at ``mu_hat``: ``|e_true(mu_hat) - e_hat(mu_hat)|`` bound.
    suboptimality_bound : float or None
        Theorem 2 assuming the optimum's ``mu`` lies in the hull
        (``alpha* <= 1``), or with the true ``alpha*`` when ``true_weights``
        was given.
    alpha_star : float or None
        Only with ``true_weights``.
    true_evaluation_error, true_suboptimality : float or None
        Only with ``true_weights`` (synthetic studies): the quantities the
        bounds bound.
    posterior_draws : PosteriorDraws or None
        Only with ``posterior``: what :meth:`credible` computes from.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> from dmirl.bounds import BoundReport
    >>> rng = np.random.default_rng(0)
    >>> Phi = rng.random((20, 3))
    >>> mdp = dmirl.grid_mdp(4, 5, Phi, gamma=0.9)
    >>> trajs = dmirl.rollout(mdp, "random", n=8, length=10, rng=1)
    >>> M = dmirl.discounted_feature_sums(trajs, Phi, gamma=0.9)
    >>> v = dmirl.SyntheticJudge(Phi @ [1.0, 0.0, -1.0], gamma=0.9, eta=0.5).score(trajs, rng=2)
    >>> est = dmirl.DMIRL().fit(M, v)
    >>> rep = BoundReport.from_fit(est, M, v, mdp, delta=0.5)
    >>> rep.n_trajectories, rep.rank, rep.delta_source
    (8, 3, 'given')
    >>> bool(rep.suboptimality_bound >= rep.evaluation_bound > 0)
    True
    >>> print(rep.to_text())                            # doctest: +ELLIPSIS
    A-posteriori bounds (Theorems 1-2) for the l2 fit on 8 scores, 3 features (rank 3)
    ...
    """

    method: str
    n_trajectories: int
    n_features: int
    rank: int
    eps: float
    delta: float | None
    delta_source: str
    mu_hat: np.ndarray = field(repr=False)
    alpha_hat: float
    in_hull: bool
    nonnegative_features: bool
    evaluation_bound: float | None
    suboptimality_bound: float | None
    alpha_star: float | None = None
    true_evaluation_error: float | None = None
    true_suboptimality: float | None = None
    posterior_draws: PosteriorDraws | None = field(default=None, repr=False)

    @classmethod
    def from_fit(cls, estimator: Any, M: ArrayLike, v: ArrayLike, mdp: TabularMDP,
                 delta: float | None = None, groups: ArrayLike | None = None,
                 nonnegative_features: bool | None = False,
                 true_weights: ArrayLike | None = None, posterior: Any = None,
                 n_samples: int = 1000, rng: Any = None,
                 design: RowDesign | None = None,
                 policy: ArrayLike | None = None) -> BoundReport:
        """Evaluate the bounds for a fitted :class:`~dmirl.DMIRL`.

        Parameters
        ----------
        estimator : DMIRL
            Fitted on ``(M, v)``.
        M : (r, k) array
            The discounted feature sums it was fitted on.
        v : (r,) array
            The scores it was fitted on.
        mdp : TabularMDP
            The learner's MDP (same feature map, k columns); the learned
            policy is its optimal policy for ``Phi @ coef_``, ``mu_hat`` its
            feature expectation from ``mdp.start``.
        delta : float, optional
            Judge noise level ``||v_true - v||_inf``. When omitted it is
            estimated from repeated scores (``groups``, or identical rows of
            M) if there are any, and left unknown otherwise.
        groups : (r,) array, optional
            Labels marking scores of the same trajectory.
        nonnegative_features : bool or None
            See :func:`representation_weights`. The default False (as everywhere in this
            module) uses signed weights (negated rows): always valid, never larger than the paper's
            sign-constrained alpha, and finite whenever M has full column
            rank. The sign-constrained program (True) is usually infinite for
            the optimal policy of a learned reward, whose infinite-horizon mu
            concentrates on a few features and leaves the cone of short
            random trajectories (docs/theory.md).
        true_weights : (k,) array, optional
            For synthetic studies: ``w_true``; adds ``alpha_star`` and the
            true errors, and uses ``alpha_star`` in the suboptimality bound.
        posterior : fitted BayesianDMIRL, optional
            A posterior over the weights (fitted on the same ``M, v``, or
            the estimator itself when it is one); enables :meth:`credible`.
            ``n_samples`` posterior samples are drawn (with ``rng``) and
            their optimal policies solved once, here.
        n_samples : int
            Posterior samples behind the credible suboptimality bound.
        rng : Generator, int or None
            Seeds the posterior samples.
        design : dmirl.linalg.RowDesign, optional
            ``RowDesign(M)`` of this very ``M``, shared with the fit
            (:meth:`dmirl.DMIRL.fit`): the repeated rows, the rank's Gram matrix
            (with the estimator's ``scale_``) and the unscaled one of the row-space
            tests are then made once for both. Made here when omitted; the report is
            the same either way, to rounding.
        policy : (S,) int array, optional
            The optimal policy of ``mdp`` for the reward ``Phi @ coef_``
            (``dmirl.solve``), when the caller has solved it already; solved here
            when omitted.
        """
        coef = getattr(estimator, "coef_", None)
        if coef is None:
            raise ValueError("estimator: is not fitted (no coef_); call fit(M, v) first")
        if isinstance(design, RowDesign) and design.shape == np.shape(M):
            # every row of M is one of the design's distinct rows: check those
            A = as_float_array(M, "M", ndim=2, finite=False)
            check_finite(design.distinct, "M")
        else:
            A = as_feature_sums(M)
        r, k = A.shape
        scores = as_float_array(v, "v", shape=(r,))
        if mdp.n_features != k or coef.shape != (k,):
            raise ValueError(f"mdp: has {mdp.n_features} features but M has {k} columns "
                             f"and the estimator {coef.shape[0]} weights")
        if nonnegative_features is None:
            nonnegative_features = bool(np.all(A >= 0))
        if design is None:
            design = RowDesign(A)
            fitted = A @ coef
        elif not isinstance(design, RowDesign) or design.shape != A.shape:
            raise ValueError(f"design: expected the dmirl.linalg.RowDesign of M (shape "
                             f"{A.shape}), got {design!r}")
        else:  # one product per distinct row
            fitted = design.distinct @ coef
            if design.repeats is not None:
                fitted = fitted[design.repeats[1]]
        eps = float(np.abs(fitted - scores).max())
        # a trajectory scored again is one row for the LPs and the rank
        repeats = design.repeats
        distinct = design.distinct
        if delta is not None:
            delta, source = _nonneg_scalar(delta, "delta"), "given"
        else:
            if groups is not None:
                labels = groups
            else:
                labels = np.arange(r) if repeats is None else repeats[1]
            delta = estimate_delta(scores, labels)
            source = "unknown" if delta is None else "repeats"
        if policy is None:
            _, pol = solve(mdp, np.asarray(mdp.features @ coef).ravel())
        else:
            pol = np.asarray(policy)
        mu_hat = feature_expectations(mdp, pol)
        # both row-space tests project with the eigendecomposition of one Gram matrix
        eig = design.eigh() if distinct.shape[0] < k else None
        q_hat = _as_point(mu_hat, k, "mu_hat")
        a_max = float(np.abs(distinct).max())
        a_hat = _distinct_representation(distinct, q_hat, nonnegative_features, eig,
                                         a_max).cost
        hull = _in_distinct_hull(distinct, q_hat, eig, a_max)
        a_star = t_eval = t_sub = None
        if true_weights is not None:
            w_true = as_float_array(true_weights, "true_weights", shape=(k,))
            _, pol_star = solve(mdp, np.asarray(mdp.features @ w_true).ravel())
            mu_star = feature_expectations(mdp, pol_star)
            a_star = _distinct_representation(distinct, _as_point(mu_star, k, "mu_star"),
                                              nonnegative_features, eig, a_max).cost
            t_eval = float(abs(w_true @ mu_hat - coef @ mu_hat))
            t_sub = float(w_true @ mu_star - w_true @ mu_hat)
        ev = sub = None
        if delta is not None:
            ev = _times(a_hat, delta + eps)
            sub = _times(a_hat + (1.0 if a_star is None else a_star), delta + eps)
        scale = getattr(estimator, "scale_", None)
        if scale is None or np.shape(scale) != (k,):
            scale = None
        wide = distinct.shape[0] <= k  # else the rank's Gram matrix is M^T M (k, k)
        rank = numerical_rank(distinct / scale if scale is not None and not wide else distinct,
                              gram=design.gram(scale) if wide else None)
        mu_hat = np.array(mu_hat)
        mu_hat.setflags(write=False)
        draws = None
        if posterior is not None:
            if not hasattr(posterior, "sample_coef") or \
                    getattr(posterior, "coef_", None) is None:
                raise ValueError("posterior: must be a fitted BayesianDMIRL (sample_coef and "
                                 "coef_), e.g. BayesianDMIRL().fit(M, v)")
            draws = posterior_draws(posterior, mdp, mu_hat, coef, n_samples, rng)
        return cls(str(getattr(estimator, "method", "?")), r, k, rank, eps, delta, source,
                   mu_hat, float(a_hat), bool(hull), bool(nonnegative_features), ev, sub,
                   None if a_star is None else float(a_star), t_eval, t_sub, draws)

    def credible(self, level: float = 0.95) -> CredibleBound:
        """Posterior credible bounds on the learned policy at ``level`` (docs/design.md, "Bounds").

        The probabilistic counterpart of Theorems 1 and 2 (the paper, Sec.
        "Learning from Noisy Scores"): with posterior probability ``level``,
        ``|e_true(mu_hat) - e_hat(mu_hat)| <= evaluation_bound``, the value
        loss ``e_true(p*) - e_true(mu_hat) <= suboptimality_bound`` and the
        learned policy's value ``e_true(mu_hat) >= value_lower``; exact for a
        truth drawn from the prior under the model's likelihood, otherwise as
        good as the posterior (:mod:`dmirl.credible`; measured in
        docs/theory.md, "Credible bounds").

        Parameters
        ----------
        level : float in (0, 1)

        Returns
        -------
        CredibleBound
            Monotone in ``level``; deterministic for a given report (the
            samples were drawn by :meth:`from_fit`).
        """
        if self.posterior_draws is None:
            raise ValueError("credible: this report has no posterior; build it with "
                             "BoundReport.from_fit(..., posterior=BayesianDMIRL().fit(M, v))")
        return credible_bound(self.posterior_draws, level)

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python, strict-JSON fields: ``mu_hat`` as a list, and infinite
        values (a point that is not representable) as None, like unknown ones."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            if name == "posterior_draws":
                continue
            val = getattr(self, name)
            if isinstance(val, (float, np.floating)):
                val = float(val) if np.isfinite(val) else None
            out[name] = val
        out["mu_hat"] = [float(x) for x in self.mu_hat]
        if self.posterior_draws is not None:
            out["credible"] = {k: float(v) if isinstance(v, float) else v
                               for k, v in self.credible(0.95)._asdict().items()}
        return out

    def to_text(self) -> str:
        """A human-readable summary, as ``dmirl learn --bounds`` prints it."""
        lines = [
            f"A-posteriori bounds (Theorems 1-2) for the {self.method} fit on "
            f"{self.n_trajectories} scores, {self.n_features} features "
            f"(rank {self.rank})",
            f"  fit residual eps = ||M w - v||_inf        {self.eps:.6g}",
        ]
        if self.delta is None:
            lines.append("  judge noise delta                         unknown (pass delta, "
                         "or score a trajectory twice)")
        else:
            note = " (estimated from repeated scores: a lower bound)" \
                if self.delta_source == "repeats" else ""
            lines.append(f"  judge noise delta                         {self.delta:.6g}{note}")
        sign = "alpha >= 0" if self.nonnegative_features else "signed, negated rows"
        lines.append(f"  alpha_hat of the learned policy's mu     {self.alpha_hat:.6g} ({sign})")
        lines.append(f"  learned mu inside the hull of M's rows   "
                     f"{'yes' if self.in_hull else 'no'}")
        a_star = 1.0 if self.alpha_star is None else self.alpha_star
        star_note = "assuming the optimum's mu is in the hull (alpha* <= 1)" \
            if self.alpha_star is None else f"alpha* = {self.alpha_star:.6g}"
        if not np.isfinite(self.alpha_hat):
            lines.append("  bounds                                    none: the learned "
                         "policy's mu is not a combination of the scored trajectories")
        elif self.delta is None:
            lines.append(f"  evaluation error   <= {self.alpha_hat:.6g} * (delta + "
                         f"{self.eps:.6g})")
            lines.append(f"  suboptimality      <= {self.alpha_hat + a_star:.6g} * (delta + "
                         f"{self.eps:.6g})   [{star_note}]")
        else:
            lines.append(f"  evaluation error   <= {self.evaluation_bound:.6g}")
            lines.append(f"  suboptimality      <= {self.suboptimality_bound:.6g}   "
                         f"[{star_note}]")
        if self.posterior_draws is not None:
            c = self.credible(0.95)
            lines.append(f"  credible (posterior, 95 %, {c.n_samples} samples): evaluation "
                         f"error <= {c.evaluation_bound:.6g}, suboptimality <= "
                         f"{c.suboptimality_bound:.6g}, value >= {c.value_lower:.6g}")
        if self.true_suboptimality is not None:
            lines.append(f"  (true evaluation error {self.true_evaluation_error:.6g}, "
                         f"true suboptimality {self.true_suboptimality:.6g})")
        return "\n".join(lines)


# Query design (which policies to have scored next) lives in dmirl.proposals;
# the name stays importable from here too.
from .proposals import propose_policies  # noqa: E402,F401
