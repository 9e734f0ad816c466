"""Maximum (causal) entropy IRL on the learner's MDP: the demonstrations-only baseline.

What a user of today's IRL libraries would run on the same trajectories: the
scores are ignored, the trajectories are taken as demonstrations of a
Boltzmann-rational soft-optimal agent (Ziebart et al. 2008; the causal,
discounted form of Ziebart, Bagnell & Dey 2010 and Bloem & Bambos 2014), and
the reward ``R_theta = Phi @ theta`` that makes them most likely is learned.

The model
---------
Soft value iteration on the learner's own MDP (transitions ``P[a]``, state
rewards received in the state occupied: docs/design.md, "Conventions")::

    Q(s, a) = R(s) + gamma * sum_s' P[a][s, s'] V(s')
    V(s)    = log sum_a exp Q(s, a)
    pi(a|s) = exp(Q(s, a) - V(s))

The objective is the discounted causal log-likelihood of the demonstrated
state-action pairs, averaged over the r trajectories, with an L2 penalty::

    J(theta) = (1/r) sum_i sum_t gamma^t log pi_theta(a_t | s_t)  -  (alpha / 2) ||theta||^2

Because ``log pi(a|s) = R(s) + gamma (P[a] V)(s) - V(s)``, ``J`` is linear in
``R`` plus a linear functional of ``V``: ``J = z . R + u . V(R)`` with ``z`` the
demonstrations' mean discounted visitation (so ``Phi^T z`` is the empirical
feature expectation, the mean row of ``M``) and ``u = (1/r) sum gamma^t
(gamma P[a_t][s_t, :] - e_{s_t})``. Its gradient is one adjoint solve::

    grad J = Phi^T (z + y) - alpha * theta,     (I - gamma P_pi)^T y = u

For infinitely long demonstrations in the learner's dynamics ``u = -D`` (the
demonstrations' start distribution) and this is the textbook "empirical minus
expected feature expectations under the soft policy from the demonstrations'
start states". Our trajectories stop after T states, so ``u`` also holds
``+gamma^T`` times the distribution of the state after the last one: the
model expects the demonstrator to go on acting softly-optimally afterwards.
This keeps the objective invariant to adding a constant to the reward (the
policy is); the untruncated formula would not be, since demonstrations of T
states accumulate ``(1 - gamma^T) / (1 - gamma)`` of discounted mass and the
model ``1 / (1 - gamma)``.

Without actions (state sequences only) on a deterministic MDP the
likelihood of each observed transition ``s_t -> s_{t+1}`` is used: all actions
leading there have the same soft Q-value, so it is ``log pi(a*|s_t)`` plus the
log of their number, for any one such ``a*``.

Solvers
-------
Soft values are computed exactly by Newton's method on the soft Bellman
equation, which is soft policy iteration: evaluate the current softmax policy
with one sparse LU, ``V = (I - gamma P_pi)^{-1} (R + H_pi)``, and repeat; it
converges quadratically. Inside an optimiser the previous reward's
factorisation first serves as a chord step (refactored when the residual
falls by less than 8x); the adjoint and Hessian solves reuse it with
iterative refinement, so they are exact at the final policy. ``theta`` is
found by a trust-region Newton method with the exact Hessian (``"newton"``,
scipy's ``trust-exact``; for k <= 64) or L-BFGS (``"lbfgs"``). Stopping rule:
the sup-norm of the gradient of ``J`` falls below ``tol``, or ``max_iter``
iterations; ``converged_`` is True when the optimiser reports success or the
final gradient sup-norm is at most ``10 tol max(1, |J|)`` (else a
:class:`MaxEntConvergenceWarning`). ``J`` is not concave in general (the
truncation term ``+gamma^T V`` is convex in R): the optimiser finds a
stationary point, started from ``theta = 0`` (or the previous fit).

The Hessian, for the trust-region method::

    H = sum_s y(s) Cov_{a ~ pi(.|s)}[gamma (P[a] F)(s, .)] - alpha I,
    F = (I - gamma P_pi)^{-1} Phi
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import minimize
from sklearn.base import BaseEstimator

from .._validation import Hidden, InstanceOf, Interval, Options, as_features, as_float_array
from ..estimators.base import (
    DEPRECATED,
    ParameterConstraintsMixin,
    RewardMixin,
    fit_context,
    renamed_parameter,
)
from ..mdp import TabularMDP, stacked_transitions
from ..trajectories import as_trajectory_set

__all__ = [
    "MaxEntConvergenceWarning",
    "MaxEntIRL",
    "ScoreFilteredMaxEnt",
    "demonstration_statistics",
    "soft_values",
    "top_fraction_indices",
]

_SOLVERS = ("auto", "newton", "lbfgs")
_SCALINGS = ("none", "std")
_NEWTON_MAX_K = 64


class MaxEntConvergenceWarning(UserWarning):
    """The MaxEnt optimiser stopped at ``max_iter`` before its gradient tolerance."""


def _stacked(mdp: TabularMDP) -> sp.csr_matrix:
    """(A * S, S) stacked transitions, row ``a * S + s`` (:func:`dmirl.mdp.stacked_transitions`)."""
    return stacked_transitions(mdp)


def _policy_matrix(mdp: TabularMDP, pi: np.ndarray) -> sp.csc_matrix:
    """``P_pi`` (S, S) of a stochastic policy ``pi (S, A)`` as a CSC matrix."""
    S, A = mdp.n_states, mdp.n_actions
    if mdp.is_deterministic:
        rows = np.tile(np.arange(S), A)
        return sp.csc_matrix((pi.T.ravel(), (rows, mdp.next_state.ravel())), shape=(S, S))
    # P_pi = W @ P_stack with W[s, a S + s] = pi[s, a]
    W = sp.csr_matrix((pi.T.ravel(), (np.tile(np.arange(S), A), np.arange(A * S))),
                      shape=(S, A * S))
    return sp.csc_matrix(W @ _stacked(mdp))


def _backup(mdp: TabularMDP, V: np.ndarray) -> np.ndarray:
    """``gamma * (P[a] V)(s)`` for every action and state: (A, S)."""
    if mdp.is_deterministic:
        return mdp.gamma * V[mdp.next_state]
    return mdp.gamma * (_stacked(mdp) @ V).reshape(mdp.n_actions, mdp.n_states)


def _softmax_policy(G: np.ndarray):
    """Softmax over actions of ``G (A, S)``: ``(pi (S, A), log-sum-exp (S,))``."""
    m = G.max(axis=0)
    e = np.exp(G - m)
    tot = e.sum(axis=0)
    return (e / tot).T, m + np.log(tot)


class _SoftSolution:
    """Soft values, policy and a (possibly stale) LU of ``I - gamma P_pi``."""

    __slots__ = ("V", "pi", "logpi", "lu", "n_iter", "n_factor")

    def __init__(self, V, pi, logpi, lu, n_iter, n_factor):
        self.V, self.pi, self.logpi, self.lu = V, pi, logpi, lu
        self.n_iter, self.n_factor = n_iter, n_factor


def _apply_system(mdp: TabularMDP, pi: np.ndarray, X: np.ndarray, trans: bool = False):
    """``(I - gamma P_pi) X`` or its transpose for ``X (S,)`` or ``(S, m)``, no matrix built."""
    gamma = mdp.gamma
    if mdp.is_deterministic:
        nxt = mdp.next_state
        if not trans:
            return X - gamma * np.einsum("sa,as...->s...", pi, X[nxt])
        S = mdp.n_states
        wts = pi.T.reshape(pi.shape[1], S, *([1] * (X.ndim - 1))) * X[None]
        flat = wts.reshape(-1, *X.shape[1:])
        out = np.zeros_like(X, dtype=np.float64)
        np.add.at(out, nxt.ravel(), flat)
        return X - gamma * out
    P = _policy_matrix(mdp, pi)
    return X - gamma * (P.T @ X if trans else P @ X)


def _refined_solve(mdp, sol, b, trans=False, tol=1e-13, max_iter=50):
    """Solve ``(I - gamma P_pi) x = b`` (or the transpose) at ``sol.pi`` using
    ``sol.lu``, which may belong to a nearby policy: iterative refinement."""
    x = sol.lu.solve(b, trans="T" if trans else "N")
    bnorm = np.abs(b).max() + 1e-300
    for _ in range(max_iter):
        res = b - _apply_system(mdp, sol.pi, x, trans)
        if np.abs(res).max() <= tol * bnorm:
            break
        x = x + sol.lu.solve(res, trans="T" if trans else "N")
    return x


def _factor(mdp, pi):
    eye = sp.identity(mdp.n_states, format="csc")
    return spla.splu(sp.csc_matrix(eye - mdp.gamma * _policy_matrix(mdp, pi)),
                     permc_spec="MMD_AT_PLUS_A")


def _soft_solve(mdp: TabularMDP, R: np.ndarray, V0=None, lu=None, tol: float = 1e-12,
                max_iter: int = 100) -> _SoftSolution:
    """Newton's method on ``V = T V`` (the soft Bellman operator).

    A fresh factorisation of the Jacobian ``I - gamma P_pi`` gives a Newton
    step, identical to one step of soft policy iteration. A factorisation from
    a nearby policy (``lu``, from the previous reward of an optimiser) gives a
    cheaper chord step; it is replaced as soon as the residual falls by less
    than a factor of 8 in a step.
    """
    gamma = mdp.gamma
    V = R / (1.0 - gamma) if V0 is None else V0.copy()
    scale = 1.0 + (np.abs(R).max() + np.log(mdp.n_actions)) / (1.0 - gamma)
    n_factor = 0
    prev = np.inf
    n_iter = 0
    for it in range(1, max_iter + 1):
        n_iter = it
        G = _backup(mdp, V)
        pi, lse = _softmax_policy(G)
        res = V - (R + lse)
        norm = np.abs(res).max()
        if norm <= tol * scale * (1.0 - gamma):
            break
        if lu is None or norm > prev / 8.0:
            lu = _factor(mdp, pi)
            n_factor += 1
        prev = norm
        V = V - lu.solve(res)
    logpi = G.T - lse[:, None]
    return _SoftSolution(V, pi, logpi, lu, n_iter, n_factor)


def soft_values(mdp: TabularMDP, reward, tol: float = 1e-12, max_iter: int = 100):
    """Soft (maximum-entropy) optimal values and policy of a state reward.

    Solves ``V(s) = R(s) + log sum_a exp(gamma (P[a] V)(s))`` exactly by soft
    policy iteration (see the module docstring).

    Parameters
    ----------
    mdp : TabularMDP
    reward : (S,) array
        State reward ``R``.
    tol : float
        Stop when the Bellman residual ``max|V - T V|`` is at most
        ``(1 - gamma) tol`` times the scale ``1 + (max|R| + log A) / (1 - gamma)``,
        so that V is within ``tol`` times that scale of the solution.
    max_iter : int

    Returns
    -------
    V : (S,) ndarray
        Soft values.
    policy : (S, A) ndarray
        ``pi(a|s) = exp(Q(s, a) - V(s))``, rows summing to 1.
    """
    if not isinstance(mdp, TabularMDP):
        raise TypeError(f"mdp: expected a dmirl.TabularMDP, got {type(mdp).__name__}")
    R = as_float_array(reward, "reward", shape=(mdp.n_states,))
    sol = _soft_solve(mdp, R, tol=tol, max_iter=max_iter)
    return sol.V, sol.pi


def demonstration_statistics(mdp: TabularMDP, trajectories, use_actions="auto"):
    """The demonstrations' sufficient statistics for MaxEnt IRL (module docstring).

    Parameters
    ----------
    mdp : TabularMDP
        The learner's MDP.
    trajectories : TrajectorySet, (r, T) int array or list of 1-D int arrays
    use_actions : {"auto", True, False}
        ``"auto"``: the recorded actions when the trajectories have them, else
        the observed transitions (deterministic MDPs only).

    Returns
    -------
    z : (S,) ndarray
        Mean discounted visitation of the states whose action (or successor)
        is observed, ``(1/r) sum_i sum_t gamma^t e_{s_t}``.
    u : (S,) ndarray
        ``(1/r) sum_i sum_t gamma^t (gamma P[a_t][s_t, :] - e_{s_t})``.
    pairs : tuple (states, actions, weights, log_multiplicity)
        The observed pairs, their weights ``gamma^t / r`` and, for state-only
        data, the log of the number of actions consistent with each transition.
    start : (S,) ndarray
        Empirical distribution of the start states.
    """
    S, A, gamma = mdp.n_states, mdp.n_actions, mdp.gamma
    traj = as_trajectory_set(trajectories, n_states=S)
    r = len(traj)
    t = traj.time_index()
    start = np.bincount(traj.states[traj.offsets[:-1]], minlength=S) / r
    if use_actions not in ("auto", True, False):
        raise ValueError(f"use_actions: must be 'auto', True or False, got {use_actions!r}")
    with_actions = traj.actions is not None and use_actions in ("auto", True)
    if use_actions is True and traj.actions is None:
        raise ValueError("trajectories: use_actions=True, but the trajectories have no actions")
    if with_actions and traj.actions is not None:  # (with_actions implies the actions)
        s = traj.states
        a = traj.actions
        if a.max() >= A:
            bad = np.flatnonzero(a >= A)
            raise ValueError(f"trajectories: actions must be < {A} (the learner's MDP has "
                             f"{A} actions), found {int(a.max())} (in trajectories "
                             f"{', '.join(map(str, np.unique(traj.trajectory_index()[bad])[:5]))})")
        w = gamma ** t.astype(np.float64) / r
        logmult = np.zeros(s.size)
    else:
        if not mdp.is_deterministic:
            raise ValueError("trajectories: MaxEnt IRL on a stochastic MDP needs the "
                             "demonstrated actions (trajectories.actions is None)")
        last = np.zeros(traj.states.size, dtype=bool)
        last[traj.offsets[1:] - 1] = True
        idx = np.flatnonzero(~last)
        s = traj.states[idx]
        nxt = traj.states[idx + 1]
        match = mdp.next_state[:, s] == nxt[None, :]  # (A, n)
        count = match.sum(axis=0)
        if np.any(count == 0):
            bad = np.unique(traj.trajectory_index()[idx[count == 0]])
            raise ValueError(f"trajectories: {int((count == 0).sum())} transitions are "
                             "impossible in the learner's MDP (in trajectories "
                             f"{', '.join(map(str, bad[:5]))}); pass the actions instead")
        a = np.argmax(match, axis=0)
        w = gamma ** t[idx].astype(np.float64) / r
        logmult = np.log(count)
    z = np.bincount(s, weights=w, minlength=S)
    if mdp.is_deterministic:
        succ = np.bincount(mdp.next_state[a, s], weights=w, minlength=S)
    else:
        rows = np.bincount(a * S + s, weights=w, minlength=A * S)
        succ = np.asarray(_stacked(mdp).T @ rows).ravel()
    u = gamma * succ - z
    return z, u, (s, a, w, logmult), start


class _Objective:
    """``-J``, its gradient and Hessian in theta, caching the soft solution."""

    def __init__(self, mdp, Phi, z, u, pairs, alpha):
        self.mdp, self.Phi, self.z, self.u, self.alpha = mdp, Phi, z, u, alpha
        self.s, self.a, self.w, self.logmult = pairs
        self.const = float(self.w @ self.logmult)
        self.z_feat = Phi.T @ z
        self._key = None
        self._V = None
        self._lu = None
        self.n_soft_iter = 0
        self.n_factor = 0

    def _eval(self, theta):
        key = theta.tobytes()
        if key == self._key:
            return
        R = self.Phi @ theta
        sol = _soft_solve(self.mdp, R, V0=self._V, lu=self._lu)
        self.n_soft_iter += sol.n_iter
        self.n_factor += sol.n_factor
        y = _refined_solve(self.mdp, sol, self.u, trans=True)
        J = float(self.w @ sol.logpi[self.s, self.a]) + self.const
        J -= 0.5 * self.alpha * float(theta @ theta)
        grad = self.z_feat + self.Phi.T @ y - self.alpha * theta
        self._key, self._V, self._lu = key, sol.V, sol.lu
        self.sol, self.y, self.J, self.grad = sol, y, J, grad
        self._H = None

    def fun(self, theta):
        self._eval(theta)
        return -self.J

    def jac(self, theta):
        self._eval(theta)
        return -self.grad

    def hess(self, theta):
        self._eval(theta)
        if self._H is None:
            mdp, sol = self.mdp, self.sol
            F = _refined_solve(mdp, sol, self.Phi)  # (S, k)
            if mdp.is_deterministic:
                Gm = mdp.gamma * F[mdp.next_state]  # (A, S, k)
            else:
                Gm = mdp.gamma * (_stacked(mdp) @ F).reshape(mdp.n_actions, mdp.n_states, -1)
            pw = sol.pi.T * self.y[None, :]  # (A, S)
            mean = np.einsum("as,ask->sk", sol.pi.T, Gm)
            H = np.einsum("as,asi,asj->ij", pw, Gm, Gm) - (mean * self.y[:, None]).T @ mean
            H = 0.5 * (H + H.T) - self.alpha * np.eye(H.shape[0])
            self._H = -H
        return self._H


class MaxEntIRL(ParameterConstraintsMixin, RewardMixin, BaseEstimator):
    """Maximum causal entropy IRL (discounted) on the learner's MDP; scores ignored.

    Parameters
    ----------
    mdp : TabularMDP
        The learner's own MDP (dynamics, discount); its features are used
        unless ``features`` is given.
    features : (S, k) array, optional
        ``Phi`` to learn the reward on (default ``mdp.features``).
    alpha : float >= 0
        Weight of the penalty ``(alpha / 2) ||theta||^2`` (on the scaled
        features), against the per-trajectory mean log-likelihood. It keeps
        ``theta`` finite when the demonstrations are deterministic in some state.
    feature_scale : {"none", "std"}
        ``"std"`` divides every feature by its standard deviation over the
        states (no centring: docs/design.md, "Findings") before fitting;
        ``coef_`` is reported in the original units.
    solver : {"auto", "newton", "lbfgs"}
        ``"auto"``: trust-region Newton with the exact Hessian for k <= 64,
        L-BFGS beyond.
    tol : float
        Gradient tolerance (sup-norm of the gradient of the mean log-likelihood).
    max_iter : int
        Optimiser iterations.
    use_actions : {"auto", True, False}
        See :func:`demonstration_statistics`.
    warm_start : bool
        Start from the previous fit's ``coef_`` (same features) instead of 0,
        as along a growing set of demonstrations.
    l2, feature_scaling
        Deprecated former names of ``alpha`` and ``feature_scale``; they warn
        (``FutureWarning``) and are removed in the next release.

    Attributes
    ----------
    coef_ : (k,) ndarray
        ``theta``: the learned reward is ``Phi @ coef_``.
    n_features_in_ : int
    log_likelihood_ : float
        ``J`` at ``coef_`` (penalty included).
    gradient_norm_ : float
        Sup-norm of the gradient of ``J`` at the end.
    n_iter_ : int
    converged_ : bool
    policy_ : (S, A) ndarray
        The soft-optimal policy of the learned reward in ``mdp``.
    start_distribution_ : (S,) ndarray
        Empirical distribution of the demonstrations' start states.
    scale_ : (k,) ndarray

    Notes
    -----
    This is a reference implementation on the tabular core: no part of it
    is copied from other libraries. It is cross-checked against a finite-
    difference gradient and a hand-solved 3-state MDP in the tests.
    """

    _parameter_constraints = {
        "mdp": [InstanceOf(TabularMDP, "a dmirl.TabularMDP (the learner's MDP)")],
        "features": ["array-like", None],
        "alpha": [Interval(numbers.Real, 0, None, closed="left")],
        "feature_scale": [Options(*_SCALINGS)],
        "solver": [Options(*_SOLVERS)],
        "tol": [Interval(numbers.Real, 0, None, closed="neither")],
        "max_iter": [Interval(numbers.Integral, 1, None)],
        "use_actions": [Options("auto", True, False)],
        "warm_start": ["boolean"],
        "l2": [Hidden(Options(DEPRECATED)), Interval(numbers.Real, 0, None, closed="left")],
        "feature_scaling": [Hidden(Options(DEPRECATED)), Options(*_SCALINGS)],
    }

    def __init__(self, mdp=None, features=None, alpha=1e-3, feature_scale="none",
                 solver="auto", tol=1e-7, max_iter=200, use_actions="auto",
                 warm_start=False, l2=DEPRECATED, feature_scaling=DEPRECATED):
        self.mdp = mdp
        self.features = features
        self.alpha = alpha
        self.feature_scale = feature_scale
        self.solver = solver
        self.tol = tol
        self.max_iter = max_iter
        self.use_actions = use_actions
        self.warm_start = warm_start
        self.l2 = l2
        self.feature_scaling = feature_scaling

    def _renamed(self):
        """``(alpha, feature_scale)``, from their former names where those were given."""
        return (renamed_parameter(self, "l2", "alpha", defaults=(1e-3,), stacklevel=5),
                renamed_parameter(self, "feature_scaling", "feature_scale",
                                  defaults=("none",), stacklevel=5))

    def _features(self):
        Phi = self.mdp.features if self.features is None else as_features(
            self.features, "features", n_states=self.mdp.n_states)
        if not isinstance(Phi, np.ndarray):  # CSR
            Phi = Phi.toarray()
        return np.asarray(Phi, dtype=np.float64)

    @fit_context
    def fit(self, X, y=None):
        """Learn ``theta`` from demonstrations.

        Parameters
        ----------
        X : TrajectorySet, (r, T) int array or list of 1-D int arrays
            The demonstrations (states, and actions when recorded).
        y : ignored
            The scores; MaxEnt IRL does not use them.

        Returns
        -------
        self
        """
        return self._fit_trajectories(X, *self._renamed())

    def _fit_trajectories(self, trajectories, alpha, feature_scale):
        mdp = self.mdp
        Phi = self._features()
        k = Phi.shape[1]
        if feature_scale == "std":
            scale = Phi.std(axis=0)
            scale[scale == 0] = 1.0
        else:
            scale = np.ones(k)
        Phis = Phi / scale
        z, u, pairs, start = demonstration_statistics(mdp, trajectories, self.use_actions)
        obj = _Objective(mdp, Phis, z, u, pairs, float(alpha))
        solver = self.solver
        if solver == "auto":
            solver = "newton" if k <= _NEWTON_MAX_K else "lbfgs"
        theta0 = np.zeros(k)
        prev = getattr(self, "coef_", None)
        if self.warm_start and prev is not None and prev.shape == (k,):
            theta0 = prev * scale
            warm = getattr(self, "_soft_warm", None)
            if warm is not None and warm[0] is mdp and warm[1].shape == (mdp.n_states,):
                # the previous fit's soft values and factorisation: exact at theta0
                obj._V, obj._lu = warm[1], warm[2]
        if solver == "newton":
            res = minimize(obj.fun, theta0, jac=obj.jac, hess=obj.hess, method="trust-exact",
                           options=dict(gtol=float(self.tol), maxiter=int(self.max_iter)))
        else:
            res = minimize(obj.fun, theta0, jac=obj.jac, method="L-BFGS-B",
                           options=dict(gtol=float(self.tol), maxiter=int(self.max_iter),
                                        ftol=0.0))
        theta = res.x
        obj._eval(theta)
        gnorm = float(np.abs(obj.grad).max())
        self.converged_ = bool(gnorm <= 10 * float(self.tol) * max(1.0, abs(obj.J))
                               or res.success)
        if not self.converged_:
            warnings.warn(f"MaxEntIRL: stopped after {res.nit} iterations with gradient "
                          f"norm {gnorm:.3g} > tol {self.tol:g} ({res.message})",
                          MaxEntConvergenceWarning, stacklevel=3)
        self.coef_ = theta / scale
        self.scale_ = scale
        self.n_features_in_ = k
        self.log_likelihood_ = obj.J
        self.gradient_norm_ = gnorm
        self.n_iter_ = int(res.nit)
        self.policy_ = obj.sol.pi
        self.start_distribution_ = start
        self.n_demonstrations_ = len(as_trajectory_set(trajectories))
        self._soft_warm = (mdp, obj.sol.V, obj.sol.lu)
        return self


def top_fraction_indices(scores, top_fraction: float) -> np.ndarray:
    """Indices of the best-scored trajectories, best first (ties kept together).

    Parameters
    ----------
    scores : (r,) array
    top_fraction : float in (0, 1]

    Returns
    -------
    (r_kept,) int ndarray
        Every trajectory scored at least as high as the ``ceil(q r)``-th best,
        in order of decreasing score (stable among ties).
    """
    v = np.asarray(scores, dtype=np.float64)
    keep = max(1, int(np.ceil(top_fraction * v.size - 1e-9)))
    order = np.argsort(-v, kind="stable")
    threshold = v[order[keep - 1]]
    return order[v[order] >= threshold]


class ScoreFilteredMaxEnt(MaxEntIRL):
    """MaxEnt IRL on the best-scored fraction of the trajectories.

    The trajectories whose score is at least the ``ceil(top_fraction * r)``-th
    highest are kept (all of those tied with it too), and
    :class:`MaxEntIRL` is fitted on them: the judge only says which
    trajectories count as demonstrations.

    Parameters
    ----------
    top_fraction : float in (0, 1]
        q, the fraction kept.
    (others as :class:`MaxEntIRL`)

    Attributes
    ----------
    kept_ : (r_kept,) int ndarray
        Indices of the trajectories used, best first.
    (others as :class:`MaxEntIRL`)
    """

    _parameter_constraints = {
        **MaxEntIRL._parameter_constraints,
        "top_fraction": [Interval(numbers.Real, 0, 1, closed="right")],
    }

    def __init__(self, mdp=None, features=None, top_fraction=0.5, alpha=1e-3,
                 feature_scale="none", solver="auto", tol=1e-7, max_iter=200,
                 use_actions="auto", warm_start=False, l2=DEPRECATED,
                 feature_scaling=DEPRECATED):
        super().__init__(mdp=mdp, features=features, alpha=alpha, feature_scale=feature_scale,
                         solver=solver, tol=tol, max_iter=max_iter, use_actions=use_actions,
                         warm_start=warm_start, l2=l2, feature_scaling=feature_scaling)
        self.top_fraction = top_fraction

    @fit_context
    def fit(self, X, y=None):
        """Keep the top-q trajectories by score ``y (r,)`` and fit MaxEnt on them.

        Returns
        -------
        self
        """
        alpha, feature_scale = self._renamed()
        if y is None:
            raise ValueError("scores: ScoreFilteredMaxEnt needs y, one score per trajectory")
        traj = as_trajectory_set(X, n_states=self.mdp.n_states)
        v = as_float_array(y, "scores", ndim=1)
        if v.size != len(traj):
            raise ValueError(f"scores: got {v.size} scores for {len(traj)} trajectories")
        kept = top_fraction_indices(v, self.top_fraction)
        self.kept_ = kept
        return self._fit_trajectories(traj.subset(kept), alpha, feature_scale)
