"""Active selection: which trajectory should the judge score next?

From a pool of candidate trajectories (random rollouts of the learner's MDP
and rollouts of the randomised policies of :func:`propose_policies`, built
by :func:`candidate_pool`), a *strategy* picks the next trajectory, or a
batch of ``b``, for the judge.

The strategy protocol
---------------------
A strategy is a small object with one method::

    indices = strategy.select(pool, scored, model, b, rng)

``pool`` : :class:`CandidatePool` (or an ``(N, k)`` array of psi rows for the
    rules that do not need the MDP)
    ``pool.psi`` is the ``(N, k)`` matrix of the candidates' discounted
    feature sums ``psi(tau) = sum_t gamma^t phi(s_t)`` (docs/design.md, "Conventions");
    ``pool.mdp`` the learner's MDP, whose ``features`` (S, k) have the same
    k columns (needed by the policy-aware rules).
``scored`` : (m,) int array
    Indices into the pool of the candidates already scored; they are never
    returned. ``m = 0`` before the first score.
``model`` : :class:`dmirl.estimators.BayesianDMIRL` or None
    Fitted on ``pool.psi[scored]`` and their scores (None, or unfitted,
    before any score: the prior is used).
``b`` : int >= 1
    How many to pick.
``rng`` : Generator, int or None
    The random stream of a randomised strategy.

Returns ``(b,)`` int ndarray: distinct indices into the pool, not in
``scored``, in the order they were picked (a batch is chosen greedily: each
pick is made as if the earlier picks of the batch had been scored, which
changes the covariance but, in expectation, not the mean).

The strategies
--------------
* :class:`RandomSelection` -- uniform, the control.
* :class:`DOptimal` -- greedy D-optimal design on psi: maximise
  ``log det(A^T A + lambda I)`` over the design ``A`` (scored rows and the
  picks). The gain of a row x is ``log(1 + x^T (A^T A + lambda I)^{-1} x)``,
  evaluated in the dual form (the ``(m, m)`` matrix ``lambda I + A A^T``).
* :class:`MaxVariance` -- the largest posterior variance ``x^T Sigma x`` of
  the predicted (true) score, from the Bayesian model.
* :class:`ExpectedPolicyDivergence` -- Daniel et al. (2014): the trajectory
  whose score is expected to change the learner's policy most. The policies
  considered are the optimal policies of Thompson samples of w (as IDRL's);
  a score ``y`` of x moves the posterior mean by ``Sigma x (y - x w_bar) /
  (x^T Sigma x + n_x)`` (rank one), so each policy's value moves linearly in
  a standard normal ``z``; the expectation over ``z`` (Gauss-Hermite) of the
  fraction of states where the new best policy disagrees with the current
  one is the score.
* :class:`IDRL` -- Lindner et al. (2021): Thompson-sample w, take the two
  candidate optimal policies whose return difference ``w . (mu_a - mu_b)``
  has the largest posterior variance, and score the trajectory that reduces
  that variance most: ``Cov(d, x)^2 / (x^T Sigma x + n_x)`` in closed form
  (a rank-one update of Sigma).

Adaptivity
----------
With a Gaussian prior and a known homoscedastic noise the posterior
covariance does not depend on the scores, only on which trajectories were
scored: :class:`DOptimal` and :class:`MaxVariance` then choose the same
sequence whatever the judge says (a design that can be precomputed; the
tests pin this). They adapt only through hyperparameters fitted to the
scores (evidence maximisation) or the multiplicative noise model, whose
variances scale with the scores. The policy-aware rules adapt through the
posterior mean (which policies are plausible optima).

Large pools
-----------
Under the isotropic prior everything depends on the features only through
inner products, so an expanded pool of k = 63,000 columns can be replaced,
exactly, by the ``(S, d)`` factor of :func:`gram_features` (``d <= S``).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ._validation import as_features, as_float_array, check_rng
from .mdp import TabularMDP, discounted_occupancy, solve
from .proposals import difference_basis, propose_policies
from .trajectories import discounted_visitation, rollout, visitation_feature_sums

if TYPE_CHECKING:
    from ._typing import ArrayLike, FeaturesLike, RNGLike
    from .estimators import BayesianDMIRL
    from .trajectories import TrajectorySet

#: Noise variance of a candidate's score as a function of its posterior variance.
NoiseFn = Callable[[np.ndarray], np.ndarray]

__all__ = [
    "DOptimal",
    "ExpectedPolicyDivergence",
    "IDRL",
    "CandidatePool",
    "MaxVariance",
    "RandomSelection",
    "STRATEGIES",
    "candidate_pool",
    "difference_basis",
    "gram_features",
    "make_strategy",
    "propose_policies",
]


# ---------------------------------------------------------------------------
# the pool


@dataclass(frozen=True, eq=False)
class CandidatePool:
    """Candidate trajectories for the judge.

    Attributes
    ----------
    psi : (N, k) ndarray
        Discounted feature sums of the candidates (rows of a future ``M``).
    mdp : TabularMDP or None
        The learner's MDP; ``mdp.features`` must have the k columns of psi.
    visitation : (N, S) sparse matrix or None
        Discounted visitation ``Z`` (``psi = Z @ Phi``, true scores ``Z @ R``).
    source : (N,) ndarray of str
        ``"random"`` or ``"policy j"``: where each candidate came from.
    trajectories : TrajectorySet or None
        The state sequences, for showing them to a judge.
    """

    psi: np.ndarray
    mdp: TabularMDP | None = None
    visitation: Any = None  # scipy.sparse
    source: np.ndarray | None = None
    trajectories: TrajectorySet | None = None

    def __post_init__(self) -> None:
        psi = as_float_array(self.psi, "pool.psi", ndim=2)
        object.__setattr__(self, "psi", psi)
        if self.mdp is not None and self.mdp.n_features != psi.shape[1]:
            raise ValueError(f"pool.mdp: has {self.mdp.n_features} features but pool.psi has "
                             f"{psi.shape[1]} columns")

    def __len__(self) -> int:
        return int(self.psi.shape[0])

    def with_features(self, features: FeaturesLike) -> CandidatePool:
        """The same trajectories described by other features ``(S, k')`` (needs visitation)."""
        if self.visitation is None:
            raise ValueError("pool: has no visitation matrix; cannot change its features")
        Phi = as_features(features, "features", keep_float32=True)
        psi = visitation_feature_sums(self.visitation, Phi)
        mdp = None if self.mdp is None else self.mdp.with_features(Phi)
        return CandidatePool(psi, mdp, self.visitation, self.source, self.trajectories)


def candidate_pool(mdp: TabularMDP, n_random: int, length: int, n_policies: int = 0,
                   per_policy: int = 1, rng: RNGLike = None,
                   reach: float = 0.9) -> CandidatePool:
    """Random rollouts of the learner's MDP plus rollouts of proposed policies.

    Parameters
    ----------
    mdp : TabularMDP
        The learner's MDP (features ``Phi (S, k)``).
    n_random : int >= 0
        Uniform-random rollouts.
    length : int
        States per trajectory.
    n_policies : int >= 0
        Randomised policies from :func:`propose_policies`, aimed at the
        directions the random rollouts cover least.
    per_policy : int >= 1
        Rollouts of each proposed policy.
    rng : Generator, int or None
    reach : float
        Passed to :func:`propose_policies`.

    Returns
    -------
    CandidatePool
        ``n_random + n_policies * per_policy`` candidates, random ones first.
    """
    for name, val, lo in (("n_random", n_random, 0), ("n_policies", n_policies, 0),
                          ("per_policy", per_policy, 1), ("length", length, 1)):
        if isinstance(val, bool) or not isinstance(val, numbers.Integral) or val < lo:
            raise ValueError(f"{name}: must be an integer >= {lo}, got {val!r}")
    if n_random + n_policies == 0:
        raise ValueError("n_random, n_policies: the pool would be empty")
    rng = check_rng(rng)
    S = mdp.n_states
    blocks, sources, seqs = [], [], []
    if n_random:
        t = rollout(mdp, "random", int(n_random), int(length), rng=rng)
        blocks.append(discounted_visitation(t, S, mdp.gamma))
        sources += ["random"] * int(n_random)
        seqs.append(t.to_padded())
    if n_policies:
        if n_random:
            base = visitation_feature_sums(blocks[0], mdp.features)
        else:
            base = np.zeros((1, mdp.n_features))
        policies, _ = propose_policies(mdp, base, int(n_policies), rng=rng, reach=reach)
        for j, pol in enumerate(policies):
            t = rollout(mdp, pol, int(per_policy), int(length), rng=rng)
            blocks.append(discounted_visitation(t, S, mdp.gamma))
            sources += [f"policy {j}"] * int(per_policy)
            seqs.append(t.to_padded())
    Z = sp.vstack(blocks, format="csr")
    from .trajectories import TrajectorySet
    trajs = TrajectorySet.from_array(np.concatenate(seqs), n_states=S)
    return CandidatePool(visitation_feature_sums(Z, mdp.features), mdp, Z,
                         np.array(sources), trajs)


def gram_features(features: FeaturesLike, tol: float = 1e-10) -> np.ndarray:
    """An ``(S, d)`` matrix ``L`` with ``L L^T = Phi Phi^T``, ``d <= S``.

    Under DM-IRL's Bayesian model with an isotropic prior (and for every rule
    of this module) the features enter only through inner products
    ``phi(s) . phi(s')``, so ``L`` can replace a wide ``Phi`` exactly: the
    posterior of the reward ``Phi w`` and of every score is the same. For the
    expanded terrain pool (1350 x 63,000) this costs one Gram matrix and an
    ``(S, S)`` eigendecomposition.

    Parameters
    ----------
    features : (S, k) array or sparse
    tol : float
        Eigenvalues below ``tol`` times the largest are dropped.

    Returns
    -------
    L : (S, d) float64 ndarray
    """
    Phi = as_features(features, "features", keep_float32=True)
    if sp.issparse(Phi):
        G = np.asarray((Phi @ Phi.T).toarray(), dtype=np.float64)
    else:
        G = np.zeros((Phi.shape[0], Phi.shape[0]))
        # float64 blocks of columns: a float32 Gram loses the small eigenvalues
        step = max(1, (1 << 24) // max(1, Phi.shape[0]))
        for j in range(0, Phi.shape[1], step):
            B = np.asarray(Phi[:, j:j + step], dtype=np.float64)
            G += B @ B.T
    lam, U = np.linalg.eigh(G)
    keep = lam > tol * max(float(lam[-1]), np.finfo(float).tiny)
    L: np.ndarray = U[:, keep] * np.sqrt(lam[keep])
    return L


# ---------------------------------------------------------------------------
# Gaussian posteriors over w with fantasised (rank-one) updates


class _Gaussian:
    """``w ~ N(mean, Sigma)``, ``Sigma = tau2 I - tau2^2 D^T K^{-1} D`` (dual form).

    ``D`` (r, k) are the observed rows and ``K = tau2 D D^T + diag(noise)``.
    """

    L: np.ndarray | None

    def __init__(self, D: ArrayLike, tau2: float, noise_diag: np.ndarray,
                 mean: np.ndarray | None = None):
        self.D = np.asarray(D, dtype=np.float64)
        self.tau2 = float(tau2)
        self.k = self.D.shape[1]
        self.mean = np.zeros(self.k) if mean is None else mean
        if self.D.shape[0]:
            K = self.tau2 * (self.D @ self.D.T) + np.diag(noise_diag)
            self.L = sla.cholesky(K, lower=True)
        else:
            self.L = None

    @classmethod
    def from_model(cls, model: BayesianDMIRL | None, k: int,
                   prior_var: float = 1.0) -> _Gaussian:
        if model is None or not hasattr(model, "coef_"):
            return cls(np.zeros((0, k)), prior_var, np.zeros(0))
        if model.n_features_in_ != k:
            raise ValueError(f"model: fitted with {model.n_features_in_} features, the pool "
                             f"has {k}")
        g = cls.__new__(cls)
        g.D, g.tau2, g.k = model.X_fit_, model.prior_var_, k
        g.mean = model.coef_
        g.L = model.chol_[0]
        return g

    def whiten(self, A: np.ndarray) -> np.ndarray:
        """``L^{-1} D A^T``: (r, n) -- so ``Cov(a, b) = tau2 a.b - tau2^2 wa.wb``."""
        if self.L is None:
            return np.zeros((0, A.shape[0]))
        W: np.ndarray = sla.solve_triangular(self.L, self.D @ A.T, lower=True)
        return W

    def cov(self, A: np.ndarray, B: np.ndarray, WA: np.ndarray | None = None,
            WB: np.ndarray | None = None) -> np.ndarray:
        WA = self.whiten(A) if WA is None else WA
        WB = self.whiten(B) if WB is None else WB
        C: np.ndarray = self.tau2 * (A @ B.T) - self.tau2 ** 2 * (WA.T @ WB)
        return C

    def var(self, A: np.ndarray, WA: np.ndarray | None = None) -> np.ndarray:
        WA = self.whiten(A) if WA is None else WA
        v: np.ndarray = np.maximum(self.tau2 * np.einsum("ij,ij->i", A, A)
                                   - self.tau2 ** 2 * (WA ** 2).sum(0), 0.0)
        return v


class _Fantasy:
    """Covariances among the candidates (and extra targets) after fantasised picks.

    ``Cov_t(a, b) = Cov_{t-1}(a, b) - Cov_{t-1}(a, x) Cov_{t-1}(x, b) / (Var_{t-1}(x) + n_x)``
    for each picked candidate x; only the columns of picked rows are formed.
    """

    def __init__(self, gauss: _Gaussian, X: np.ndarray, noise_fn: NoiseFn,
                 targets: np.ndarray | None = None):
        self.g, self.X = gauss, X
        self.WX = gauss.whiten(X)
        self.var = gauss.var(X, self.WX)
        self.noise_fn = noise_fn
        self.T = targets
        if targets is not None:
            self.WT = gauss.whiten(targets)
            self.cov_TX = gauss.cov(targets, X, self.WT, self.WX)  # (P, N)
            self.cov_TT = gauss.cov(targets, targets, self.WT, self.WT)
        # (column over X, column over T, denominator)
        self.picks: list[tuple[np.ndarray, np.ndarray | None, float]] = []

    def noise(self) -> np.ndarray:
        return self.noise_fn(self.var)

    def _column(self, j: int) -> np.ndarray:
        x = self.X[j:j + 1]
        col = self.g.cov(self.X, x, self.WX, self.WX[:, j:j + 1])[:, 0]
        for cx, _, d in self.picks:
            col = col - cx * cx[j] / d
        return col

    def pick(self, j: int) -> None:
        cx = self._column(j)
        d = self.var[j] + self.noise()[j]
        ct = None
        if self.T is not None:
            ct = self.cov_TX[:, j].copy()
            self.cov_TX = self.cov_TX - np.outer(ct, cx) / d
            self.cov_TT = self.cov_TT - np.outer(ct, ct) / d
        self.var = np.maximum(self.var - cx ** 2 / d, 0.0)
        self.picks.append((cx, ct, d))


class _MultiplicativeNoise:
    """``max(s2 (mean^2 + var), floor)``: the noise of scores whose spread grows with
    them; ``mean`` (the predicted scores) is set before the first call."""

    def __init__(self, s2: float, floor: float):
        self.s2, self.floor = s2, floor
        self.mean: np.ndarray | None = None

    def __call__(self, var: np.ndarray) -> np.ndarray:
        assert self.mean is not None, "the predicted scores are set first (_fantasy_for)"
        n: np.ndarray = np.maximum(self.s2 * (self.mean ** 2 + var), self.floor)
        return n


def _noise_fn(model: BayesianDMIRL | None) -> NoiseFn | _MultiplicativeNoise:
    """Noise variance of a candidate's score as a function of its posterior variance."""
    if model is None or not hasattr(model, "coef_"):
        return lambda var: np.ones_like(var)
    s2 = model.noise_var_
    floor = float(np.min(model.noise_diag_)) if model.noise_diag_.size else 0.0
    if model.noise == "multiplicative":
        return _MultiplicativeNoise(s2, floor)
    return lambda var: np.full_like(var, max(s2, floor))


def _prepare(pool: CandidatePool | ArrayLike, scored: ArrayLike | None, b: int,
             need_mdp: bool = False
             ) -> tuple[np.ndarray, TabularMDP | None, np.ndarray, np.ndarray]:
    if isinstance(pool, CandidatePool):
        X, mdp = pool.psi, pool.mdp
    else:
        X, mdp = as_float_array(pool, "pool", ndim=2), None
    if need_mdp and mdp is None:
        raise ValueError("pool: this strategy needs a CandidatePool with the learner's mdp")
    N = X.shape[0]
    scored = np.asarray(scored if scored is not None else [], dtype=np.int64).ravel()
    if scored.size and (scored.min() < 0 or scored.max() >= N):
        raise ValueError(f"scored: indices must lie in [0, {N}), got {scored.min()}.."
                         f"{scored.max()}")
    if isinstance(b, bool) or not isinstance(b, numbers.Integral) or b < 1:
        raise ValueError(f"b: must be a positive integer, got {b!r}")
    available = np.ones(N, dtype=bool)
    available[scored] = False
    if available.sum() < b:
        raise ValueError(f"b: asked for {b} candidates but only {int(available.sum())} "
                         "are not scored yet")
    return X, mdp, scored, available


def _argmax(values: np.ndarray, available: np.ndarray,
            tiebreak: np.ndarray | None = None) -> int:
    v = np.where(available, values, -np.inf)
    best = np.max(v)
    if tiebreak is not None:
        ties = available & (v >= best - 1e-12 * max(1.0, abs(best)))
        if ties.sum() > 1:
            return int(np.argmax(np.where(ties, tiebreak, -np.inf)))
    return int(np.argmax(v))


def _fantasy_for(model: BayesianDMIRL | None, X: np.ndarray, targets: np.ndarray | None = None,
                 prior_var: float = 1.0) -> _Fantasy:
    gauss = _Gaussian.from_model(model, X.shape[1], prior_var)
    fn = _noise_fn(model)
    if isinstance(fn, _MultiplicativeNoise):
        fn.mean = X @ gauss.mean
    return _Fantasy(gauss, X, fn, targets)


# ---------------------------------------------------------------------------
# strategies


class RandomSelection:
    """Uniformly random unscored candidates: the control."""

    name = "random"

    def select(self, pool: CandidatePool | ArrayLike, scored: ArrayLike | None,
               model: BayesianDMIRL | None, b: int, rng: RNGLike = None) -> np.ndarray:
        X, _, _, available = _prepare(pool, scored, b)
        rng = check_rng(rng)
        return rng.choice(np.flatnonzero(available), size=int(b), replace=False)


class DOptimal:
    """Greedy D-optimal design on psi: maximise ``log det(A^T A + lam I)``.

    ``A`` stacks the scored rows and the picks; the score does not enter.
    The gain of adding x is ``log(1 + x^T (A^T A + lam I)^{-1} x)``, the
    posterior variance of a unit-noise ridge model with prior variance
    ``1 / lam``, computed in the dual form.

    Parameters
    ----------
    lam : float > 0
        Ridge term; with psi of order 1-10 (the terrain) 1e-3 leaves the
        design in charge.
    """

    name = "d-optimal"
    lam: float

    def __init__(self, lam: float = 1e-3):
        if not (isinstance(lam, numbers.Real) and lam > 0):
            raise ValueError(f"lam: must be a positive number, got {lam!r}")
        self.lam = float(lam)

    def select(self, pool: CandidatePool | ArrayLike, scored: ArrayLike | None,
               model: BayesianDMIRL | None, b: int, rng: RNGLike = None) -> np.ndarray:
        X, _, scored, available = _prepare(pool, scored, b)
        gauss = _Gaussian(X[scored], 1.0 / self.lam, np.ones(scored.size))
        fan = _Fantasy(gauss, X, lambda var: np.ones_like(var))
        out = []
        for _ in range(int(b)):
            j = _argmax(fan.var, available)
            out.append(j)
            available[j] = False
            fan.pick(j)
        return np.array(out, dtype=np.int64)


class MaxVariance:
    """The largest posterior variance of the predicted true score ``x^T Sigma x``.

    Parameters
    ----------
    prior_var : float
        Prior variance used before any score (``model`` None or unfitted).
    """

    name = "max-variance"

    def __init__(self, prior_var: float = 1.0):
        self.prior_var = float(prior_var)

    def select(self, pool: CandidatePool | ArrayLike, scored: ArrayLike | None,
               model: BayesianDMIRL | None, b: int, rng: RNGLike = None) -> np.ndarray:
        X, _, _, available = _prepare(pool, scored, b)
        fan = _fantasy_for(model, X, prior_var=self.prior_var)
        out = []
        for _ in range(int(b)):
            j = _argmax(fan.var, available)
            out.append(j)
            available[j] = False
            fan.pick(j)
        return np.array(out, dtype=np.int64)


class _PolicyAware:
    """Shared part of the policy-aware rules: candidate optimal policies of Thompson samples."""

    n_samples: int
    prior_var: float

    def __init__(self, n_samples: int = 8, prior_var: float = 1.0):
        if isinstance(n_samples, bool) or not isinstance(n_samples, numbers.Integral) \
                or n_samples < 1:
            raise ValueError(f"n_samples: must be a positive integer, got {n_samples!r}")
        self.n_samples = int(n_samples)
        self.prior_var = float(prior_var)

    def _policies(self, mdp: TabularMDP, model: BayesianDMIRL | None,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Distinct optimal policies ``(S, P)`` of the posterior mean (column 0) and samples,
        and their feature expectations ``(P, k)``."""
        k = mdp.n_features
        Phi = mdp.features
        if model is None or not hasattr(model, "coef_"):
            W = rng.normal(scale=np.sqrt(self.prior_var), size=(self.n_samples, k))
            mean = np.zeros(k)
        else:
            W = model.sample_coef(self.n_samples, rng)
            mean = model.coef_
        R = np.asarray(Phi @ np.vstack([mean, W]).T)
        _, pol = solve(mdp, R)
        seen, order = set(), []
        for j in range(pol.shape[1]):  # distinct columns, the mean's policy first
            key = pol[:, j].tobytes()
            if key not in seen:
                seen.add(key)
                order.append(j)
        pol = pol[:, order]
        mu = np.stack([discounted_occupancy(mdp, pol[:, j]) for j in range(pol.shape[1])])
        mu = np.asarray(mu @ Phi) if not sp.issparse(Phi) else np.asarray((Phi.T @ mu.T).T)
        return pol, mu


class IDRL(_PolicyAware):
    """Information-directed reward learning for scores (Lindner et al., 2021).

    Thompson-sample ``n_samples`` weight vectors, solve the learner's MDP for
    each (plus the posterior mean), and among the distinct optimal policies
    take the pair ``(a, b)`` whose return difference ``w . d``, ``d = mu_a -
    mu_b``, has the largest posterior variance. Score the candidate x that
    reduces ``Var(w . d)`` most: ``Cov(d, x)^2 / (Var(x) + n_x)`` (rank-one
    update). A batch repeats the choice on the fantasised posterior with the
    same pair. With a single plausible policy it falls back to
    :class:`MaxVariance`.
    """

    name = "idrl"

    def select(self, pool: CandidatePool | ArrayLike, scored: ArrayLike | None,
               model: BayesianDMIRL | None, b: int, rng: RNGLike = None) -> np.ndarray:
        X, mdp, _, available = _prepare(pool, scored, b, need_mdp=True)
        assert mdp is not None  # need_mdp: _prepare raised otherwise
        rng = check_rng(rng)
        pol, mu = self._policies(mdp, model, rng)
        if mu.shape[0] < 2:
            return MaxVariance(self.prior_var).select(pool, scored, model, b, rng)
        fan0 = _fantasy_for(model, X, mu, self.prior_var)
        C = fan0.cov_TT
        dv = np.diag(C)
        V = dv[:, None] + dv[None, :] - 2 * C
        a, c = np.unravel_index(np.argmax(V), V.shape)
        d = (mu[a] - mu[c])[None, :]
        fan = _fantasy_for(model, X, d, self.prior_var)
        out = []
        for _ in range(int(b)):
            gain = fan.cov_TX[0] ** 2 / (fan.var + fan.noise())
            j = _argmax(gain, available, tiebreak=fan.var)
            out.append(j)
            available[j] = False
            fan.pick(j)
        return np.array(out, dtype=np.int64)


class ExpectedPolicyDivergence(_PolicyAware):
    """Expected policy divergence (Daniel et al., 2014), over candidate optimal policies.

    The current policy is the optimal policy of the posterior mean; the
    alternatives are the optimal policies of ``n_samples`` Thompson samples.
    Scoring x with ``y ~ N(x w_bar, Var(x) + n_x)`` moves the value of
    policy p to ``V_p + Cov(mu_p, x) z / sqrt(Var(x) + n_x)``, ``z ~ N(0, 1)``;
    for each of ``n_quadrature`` Gauss-Hermite nodes the best policy is
    found, and its divergence from the current one -- the fraction of states
    (weighted by the current policy's discounted occupancy) where their
    actions differ -- is averaged. Ties (e.g. no candidate can change the
    policy) are broken by the largest posterior variance.
    """

    name = "epd"

    def __init__(self, n_samples: int = 8, prior_var: float = 1.0, n_quadrature: int = 9):
        super().__init__(n_samples, prior_var)
        self.n_quadrature = int(n_quadrature)

    def select(self, pool: CandidatePool | ArrayLike, scored: ArrayLike | None,
               model: BayesianDMIRL | None, b: int, rng: RNGLike = None) -> np.ndarray:
        X, mdp, _, available = _prepare(pool, scored, b, need_mdp=True)
        assert mdp is not None  # need_mdp: _prepare raised otherwise
        rng = check_rng(rng)
        pol, mu = self._policies(mdp, model, rng)
        if mu.shape[0] < 2:
            return MaxVariance(self.prior_var).select(pool, scored, model, b, rng)
        occ = discounted_occupancy(mdp, pol[:, 0])
        occ = occ / occ.sum()
        div = np.array([occ @ (pol[:, p] != pol[:, 0]) for p in range(pol.shape[1])])
        z, wq = np.polynomial.hermite_e.hermegauss(self.n_quadrature)
        wq = wq / wq.sum()
        fan = _fantasy_for(model, X, mu, self.prior_var)
        V = mu @ fan.g.mean  # (P,)
        out = []
        for _ in range(int(b)):
            s = np.sqrt(fan.var + fan.noise())
            s = np.where(s > 0, s, np.inf)
            slope = fan.cov_TX / s  # (P, N)
            vals = V[:, None, None] + slope[:, :, None] * z[None, None, :]  # (P, N, Q)
            best = np.argmax(vals, axis=0)  # (N, Q)
            score = div[best] @ wq
            j = _argmax(score, available, tiebreak=fan.var)
            out.append(j)
            available[j] = False
            fan.pick(j)
        return np.array(out, dtype=np.int64)


STRATEGIES = {
    "random": RandomSelection,
    "d-optimal": DOptimal,
    "max-variance": MaxVariance,
    "epd": ExpectedPolicyDivergence,
    "idrl": IDRL,
}


def make_strategy(name: str, **kwargs: Any) -> Any:
    """A strategy by name: one of :data:`STRATEGIES` (``random``, ``d-optimal``,
    ``max-variance``, ``epd``, ``idrl``), with its keyword arguments."""
    if name not in STRATEGIES:
        raise ValueError(f"strategy: must be one of {tuple(STRATEGIES)}, got {name!r}")
    return STRATEGIES[name](**kwargs)
