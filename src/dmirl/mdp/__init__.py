"""Finite MDPs with state features: the tabular core of dmirl.

Conventions (documented once, used everywhere; docs/design.md, "Conventions")
------------------------------------------------------------------------------
* States are ``0 .. S-1``, actions ``0 .. A-1``.
* Transitions are either

  - deterministic: an int array ``next_state`` of shape ``(A, S)``, where
    ``next_state[a, s]`` is the successor of ``s`` under ``a`` (fast path), or
  - stochastic: a sequence of ``A`` row-stochastic ``(S, S)`` matrices
    ``P[a]`` (scipy.sparse or dense), ``P[a][s, s'] = Pr(s' | s, a)``, as in
    the usual MDP toolboxes.

* Rewards are state rewards ``R(s)`` received in the state occupied at time
  ``t`` (the first state counts, undiscounted), so the value of a policy is
  ``V = sum_t gamma^t P_pi^t R`` and ``V = R + gamma P_pi V`` (the paper, Eq. 1).
* A deterministic policy is an int array ``(S,)`` of actions; a stochastic
  policy is an ``(S, A)`` array whose rows are distributions over actions.
* Feature expectations ``mu(pi) = D^T (I - gamma P_pi)^{-1} Phi`` (the paper,
  Eq. 2), with ``D`` the start distribution (uniform unless given;
  docs/design.md, "The learning score").

Modules
-------
* :mod:`~dmirl.mdp.model` -- :class:`TabularMDP`, its input parsing and cached
  layouts (:func:`stacked_transitions`);
* :mod:`~dmirl.mdp.constructors` -- :func:`grid_mdp`, :func:`grid_next_states`,
  :func:`random_mdp`;
* :mod:`~dmirl.mdp.sampling` -- :func:`sample_next_states`;
* :mod:`~dmirl.mdp.evaluation` -- :func:`policy_values`,
  :func:`discounted_occupancy`, :func:`feature_expectations`;
* :mod:`~dmirl.mdp.control` -- :func:`solve`;
* :mod:`~dmirl.mdp.doubling` and :mod:`~dmirl.mdp.bicgstab` -- the exact
  chain sums and the certified iterative solver they use;
* :mod:`~dmirl.mdp.threads` -- the compiled solver's threads
  (``DMIRL_SOLVER_THREADS``); the compiled kernels themselves are private
  (:func:`compiled_available` says whether they are used).
"""

from ._compiled import available as compiled_available
from .constructors import GRID_ACTIONS, grid_mdp, grid_next_states, random_mdp
from .control import SolverConvergenceWarning, solve
from .evaluation import discounted_occupancy, feature_expectations, policy_values
from .model import TabularMDP, stacked_transitions
from .sampling import sample_next_states
from .threads import call_with_solver_threads, solver_threads, worker_solver_threads

__all__ = [
    "GRID_ACTIONS",
    "SolverConvergenceWarning",
    "TabularMDP",
    "call_with_solver_threads",
    "compiled_available",
    "discounted_occupancy",
    "feature_expectations",
    "grid_mdp",
    "grid_next_states",
    "policy_values",
    "random_mdp",
    "sample_next_states",
    "solve",
    "solver_threads",
    "stacked_transitions",
    "worker_solver_threads",
]
