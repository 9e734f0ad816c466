"""Targeted feature expectations: the 3-SAT reduction and exact solvers.

The paper's Theorem 3, as working code (docs/design.md, "Hardness").

Having a policy produce trajectories with a chosen feature expectation would
let a learner ask the judge about exactly what it knows least. For
*deterministic stationary* policies this is strongly NP-hard (the paper's
hardness result); for *randomised* policies it is a linear program over
discounted occupancy measures. This module makes both statements executable:

* :func:`cnf_to_mdp` builds the reduction below from a CNF formula, with
  target ``mu = 0``; :func:`assignment_from_policy` reads the truth assignment
  off a policy and :func:`is_satisfied` checks it.
* :func:`~dmirl.targeting.target_policy` (in :mod:`dmirl.targeting`, re-exported
  here) finds a policy with a given feature expectation: an LP for randomised
  policies, an exact MILP (HiGHS branch and bound) for deterministic ones,
  which either finds one or proves that none exists.
* :func:`read_dimacs` and :func:`random_3sat` supply formulas.

The reduction
-------------
States, with their depth (time step at which they are visited)::

    depth 0   s0                      start state, D = e_{s0}
    depth 1   C_1 .. C_m              s0 moves uniformly at random to a clause
    depth 2   L_{j,1} .. L_{j,n_j}    C_j: the action picks one of its literals
    depth 3   X_1 .. X_n              L_{j,k} moves (no choice) to its variable
    depth 4   T_i, F_i                X_i: the action picks true or false
    depth 5+  END                     absorbing, zero features

Features live in R^n (one dimension per variable):
``phi(L_{j,k}) = +e_i`` for a positive literal of variable i and ``-e_i`` for
a negated one, ``phi(T_i) = -e_i / gamma^2`` and ``phi(F_i) = +e_i / gamma^2``,
everything else 0. The factor ``gamma^-2`` compensates the two extra steps
between a literal state and its truth state, so that for *every* policy
``mu_gamma(pi) = gamma^2 mu_1(pi)``, where ``mu_1`` is the undiscounted
(finite, the chain ends after 5 steps) feature expectation of the unscaled
construction. Hence the target is exactly zero for every gamma in (0, 1) and
the gamma < 1 problem has the same solutions as the gamma = 1 one.

Component i of ``m mu_1`` sums, over the clauses whose chosen literal is on
variable i, ``sign(literal) + Pr(F_i) - Pr(T_i)``. For a deterministic policy
each term is 0 when the chosen literal is true under the choice at X_i and
``+-2`` otherwise, with one sign per variable (the choice at X_i is global),
so the mismatches cannot cancel: ``mu = 0`` iff every clause picks a literal
that the X-choices make true, i.e. iff the formula is satisfiable. A
randomised policy can always reach ``mu = 0``: whatever the clause choices,
``Pr(F_i) - Pr(T_i) = -(mean sign of the literals of i that were picked)``
lies in [-1, 1].

Degenerate clauses: repeated literals in a clause are merged (a choice
between identical literals is no choice); a clause holding both ``x`` and
``-x`` is kept (it is always satisfiable and the reduction handles it: the
policy picks whichever literal is true); clauses with fewer than 3 distinct
literals have fewer distinct choices (the MDP has ``A = max(2, longest
clause)`` actions and action ``a`` at ``C_j`` picks literal ``a mod n_j``).
An empty clause is rejected (the formula is trivially unsatisfiable and no
policy of any kind could represent it with target 0). Variables that occur in
no clause keep their states, which no policy reaches.
"""

from __future__ import annotations

import numbers
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ._validation import check_gamma, check_rng
from .mdp import TabularMDP
from .targeting import target_policy  # re-exported: dmirl.hardness.target_policy

__all__ = [
    "ReductionCheck",
    "ReductionLayout",
    "assignment_from_policy",
    "check_reduction",
    "cnf_to_mdp",
    "is_satisfied",
    "random_3sat",
    "read_dimacs",
    "reduction_layout",
    "solve_sat",
    "target_policy",
]


# ---------------------------------------------------------------------------
# formulas


def _check_clauses(clauses, n_vars=None):
    """Validate clauses (lists of non-zero signed ints); return (clauses, n_vars)."""
    if isinstance(clauses, (str, bytes)):
        raise TypeError("clauses: expected a sequence of clauses (lists of signed ints), "
                        "got a string; use read_dimacs(path) for a DIMACS file")
    out = []
    for j, clause in enumerate(clauses):
        lits = []
        for lit in clause:
            if isinstance(lit, bool) or not isinstance(lit, numbers.Integral):
                raise TypeError(f"clauses[{j}]: literals must be non-zero integers, "
                                f"got {lit!r}")
            if lit == 0:
                raise ValueError(f"clauses[{j}]: literal 0 is not allowed (0 ends a clause "
                                 "in DIMACS and is not a variable)")
            lits.append(int(lit))
        if not lits:
            raise ValueError(f"clauses[{j}]: is empty; an empty clause makes the formula "
                             "trivially unsatisfiable and has no policy representation")
        out.append(lits)
    largest = max((abs(l) for c in out for l in c), default=0)
    if n_vars is None:
        n_vars = largest
    else:
        if isinstance(n_vars, bool) or not isinstance(n_vars, numbers.Integral) or n_vars < 0:
            raise ValueError(f"n_vars: must be a non-negative integer, got {n_vars!r}")
        n_vars = int(n_vars)
        if largest > n_vars:
            raise ValueError(f"clauses: literal on variable {largest} exceeds "
                             f"n_vars = {n_vars}")
    return out, n_vars


def _distinct(lits):
    seen, out = set(), []
    for lit in lits:
        if lit not in seen:
            seen.add(lit)
            out.append(lit)
    return out


def is_satisfied(clauses, assignment) -> bool:
    """Whether a truth assignment satisfies every clause.

    Parameters
    ----------
    clauses : sequence of sequences of non-zero ints
        DIMACS-style literals: ``i`` is variable i true, ``-i`` false (1-based).
    assignment : (n_vars,) bool array
        ``assignment[i - 1]`` is the value of variable i.
    """
    cl, n = _check_clauses(clauses)
    a = np.asarray(assignment, dtype=bool)
    if a.ndim != 1 or a.size < n:
        raise ValueError(f"assignment: expected a 1-D bool array of at least {n} values, "
                         f"got shape {a.shape}")
    return all(any(a[abs(l) - 1] == (l > 0) for l in c) for c in cl)


def random_3sat(n_vars: int, n_clauses: int, rng=None) -> list[list[int]]:
    """A uniformly random 3-SAT formula (the usual fixed-clause-length model).

    Each clause draws 3 distinct variables uniformly and negates each with
    probability 1/2. The satisfiability phase transition is near
    ``n_clauses / n_vars = 4.26``.

    Returns
    -------
    clauses : list of n_clauses lists of 3 signed ints
    """
    for name, v, low in (("n_vars", n_vars, 3), ("n_clauses", n_clauses, 0)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < low:
            raise ValueError(f"{name}: must be an integer >= {low}, got {v!r}")
    rng = check_rng(rng)
    out = []
    for _ in range(int(n_clauses)):
        var = rng.choice(int(n_vars), size=3, replace=False) + 1
        sign = np.where(rng.random(3) < 0.5, -1, 1)
        out.append([int(x) for x in var * sign])
    return out


def read_dimacs(path):
    """Read a CNF formula in DIMACS format.

    Comment lines (``c ...``) are skipped; the header ``p cnf N M`` gives the
    number of variables and clauses; clauses are whitespace-separated signed
    integers terminated by ``0`` and may span lines. A line starting with
    ``%`` ends the formula (as in the SATLIB benchmark files). The file is
    read as UTF-8; a leading byte-order mark is dropped, as by the CSV readers
    of :mod:`dmirl.io`.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    clauses : list of lists of int
    n_vars : int
        From the header (or the largest variable when there is no header).

    Raises
    ------
    ValueError
        On a malformed header or token, a literal beyond the declared number
        of variables, or a missing final ``0``. A clause count differing from
        the header only warns.
    """
    path = Path(path)
    # utf-8-sig: editors on Windows prefix a BOM, which would hide the first "c" or "p"
    text = path.read_text(encoding="utf-8-sig")
    n_vars = n_clauses = None
    clauses: list[list[int]] = []
    current: list[int] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("c"):
            continue
        if s.startswith("%"):
            break
        if s.startswith("p"):
            parts = s.split()
            if len(parts) != 4 or parts[1] != "cnf":
                raise ValueError(f"{path}:{lineno}: expected a header 'p cnf N M', got {s!r}")
            try:
                n_vars, n_clauses = int(parts[2]), int(parts[3])
            except ValueError:
                raise ValueError(f"{path}:{lineno}: header counts must be integers, "
                                 f"got {s!r}") from None
            continue
        for tok in s.split():
            try:
                lit = int(tok)
            except ValueError:
                raise ValueError(f"{path}:{lineno}: expected an integer literal, "
                                 f"got {tok!r}") from None
            if lit == 0:
                if not current:
                    raise ValueError(f"{path}:{lineno}: empty clause")
                clauses.append(current)
                current = []
            else:
                if n_vars is not None and abs(lit) > n_vars:
                    raise ValueError(f"{path}:{lineno}: literal {lit} exceeds the "
                                     f"{n_vars} variables of the header")
                current.append(lit)
    if current:
        raise ValueError(f"{path}: the last clause is not terminated by 0")
    if n_clauses is not None and n_clauses != len(clauses):
        warnings.warn(f"{path}: the header announces {n_clauses} clauses, "
                      f"the file holds {len(clauses)}", stacklevel=2)
    if n_vars is None:
        n_vars = max((abs(l) for c in clauses for l in c), default=0)
    return clauses, int(n_vars)


# ---------------------------------------------------------------------------
# the reduction


@dataclass(frozen=True, eq=False)
class ReductionLayout:
    """State numbering of :func:`cnf_to_mdp` (all indices are MDP states).

    Attributes
    ----------
    start : int
        ``s0``.
    clause_states : (m,) int ndarray
        ``C_j``.
    literals : tuple of m tuples of int
        The distinct literals of each clause, in order of first occurrence;
        action ``a`` at ``C_j`` picks ``literals[j][a % len(literals[j])]``.
    literal_states : tuple of m (n_j,) int ndarrays
        ``L_{j,k}``.
    variable_states, true_states, false_states : (n,) int ndarrays
        ``X_i``, ``T_i``, ``F_i`` for variable ``i + 1``.
    end : int
        The absorbing zero-feature state.
    n_states, n_actions, n_vars : int
    """

    start: int
    clause_states: np.ndarray
    literals: tuple
    literal_states: tuple
    variable_states: np.ndarray
    true_states: np.ndarray
    false_states: np.ndarray
    end: int
    n_states: int
    n_actions: int
    n_vars: int


def reduction_layout(clauses, n_vars=None) -> ReductionLayout:
    """The state layout :func:`cnf_to_mdp` uses for ``clauses`` (see module docs)."""
    cl, n = _check_clauses(clauses, n_vars)
    lits = tuple(tuple(_distinct(c)) for c in cl)
    m = len(lits)
    nxt = 1 + m
    lit_states = []
    for c in lits:
        lit_states.append(np.arange(nxt, nxt + len(c)))
        nxt += len(c)
    X = np.arange(nxt, nxt + n)
    T = X + n
    F = X + 2 * n
    end = nxt + 3 * n
    n_actions = max([2] + [len(c) for c in lits])
    return ReductionLayout(0, np.arange(1, 1 + m), lits, tuple(lit_states), X, T, F,
                           int(end), int(end + 1), int(n_actions), n)


def cnf_to_mdp(clauses, gamma: float = 0.9, n_vars=None):
    """The MDP of the 3-SAT reduction and its target feature expectation (module docs).

    Parameters
    ----------
    clauses : sequence of sequences of non-zero ints
        DIMACS-style literals (``3`` is x3, ``-3`` is not x3).
    gamma : float in (0, 1)
        Discount. Features of the truth states are scaled by ``gamma^-2`` so
        the target stays exactly zero (module docs).
    n_vars : int, optional
        Number of variables (default: the largest variable in ``clauses``).

    Returns
    -------
    mdp : TabularMDP
        Stochastic (``s0`` moves uniformly to the clauses), ``A = max(2,
        longest clause)`` actions, ``n_features = max(n_vars, 1)``, start
        distribution concentrated on ``s0``. State numbering:
        :func:`reduction_layout`.
    target : (n_features,) ndarray
        The zero vector: a deterministic policy reaches it iff the formula
        is satisfiable.
    """
    g = check_gamma(gamma)
    if g == 0.0:
        raise ValueError("gamma: must lie in (0, 1) for the reduction (gamma = 0 sees "
                         "only the start state)")
    lay = reduction_layout(clauses, n_vars)
    S, A, n = lay.n_states, lay.n_actions, lay.n_vars
    m = len(lay.literals)
    k = max(n, 1)
    # next_state[a, s] for every state except s0, whose row is stochastic.
    nxt = np.tile(np.full(S, lay.end, dtype=np.int64), (A, 1))
    Phi = np.zeros((S, k))
    for j, (c, Ls) in enumerate(zip(lay.literals, lay.literal_states)):
        for a in range(A):
            nxt[a, lay.clause_states[j]] = Ls[a % len(c)]
        for lit, L in zip(c, Ls):
            i = abs(lit) - 1
            nxt[:, L] = lay.variable_states[i]
            Phi[L, i] = 1.0 if lit > 0 else -1.0
    for i in range(n):
        for a in range(A):
            nxt[a, lay.variable_states[i]] = (lay.true_states[i] if a % 2 == 0
                                             else lay.false_states[i])
        Phi[lay.true_states[i], i] = -1.0 / g ** 2
        Phi[lay.false_states[i], i] = 1.0 / g ** 2
    rows = np.arange(S)
    mats = []
    for a in range(A):
        P = sp.lil_matrix((S, S))
        mask = rows != lay.start
        P[rows[mask], nxt[a, mask]] = 1.0
        if m:
            P[lay.start, lay.clause_states] = 1.0 / m
        else:
            P[lay.start, lay.end] = 1.0
        mats.append(sp.csr_matrix(P))
    start = np.zeros(S)
    start[lay.start] = 1.0
    return TabularMDP(mats, Phi, g, start), np.zeros(k)


def assignment_from_policy(clauses, policy, n_vars=None) -> np.ndarray:
    """Read the truth assignment off a policy of :func:`cnf_to_mdp`.

    The formula comes first, as in every function of this module.

    Parameters
    ----------
    clauses, n_vars
        As given to :func:`cnf_to_mdp`.
    policy : (S,) int array or (S, A) array
        Deterministic: variable i is true iff the action at ``X_i`` picks
        ``T_i`` (even action). Stochastic: iff ``Pr(T_i) >= 1/2``.

    Returns
    -------
    assignment : (n_vars,) bool ndarray

    Notes
    -----
    The order ``(policy, clauses)`` of earlier releases still works for one
    release, with a ``FutureWarning`` (a policy is never a list of clauses,
    so the two orders cannot be confused).
    """
    try:
        _check_clauses(clauses, n_vars)
    except (TypeError, ValueError):
        if not _are_clauses(policy, n_vars):
            raise
        warnings.warn("assignment_from_policy(policy, clauses) is deprecated: pass "
                      "assignment_from_policy(clauses, policy), the formula first",
                      FutureWarning, stacklevel=2)
        clauses, policy = policy, clauses
    lay = reduction_layout(clauses, n_vars)
    pol = np.asarray(policy)
    if pol.shape not in ((lay.n_states,), (lay.n_states, lay.n_actions)):
        raise ValueError(f"policy: expected shape ({lay.n_states},) or ({lay.n_states}, "
                         f"{lay.n_actions}) for this formula's MDP, got {pol.shape}")
    X = lay.variable_states
    if pol.ndim == 1:
        return (pol[X] % 2) == 0
    p_true = pol[X][:, 0::2].sum(axis=1)
    return p_true >= 0.5


def _are_clauses(x, n_vars) -> bool:
    try:
        _check_clauses(x, n_vars)
    except (TypeError, ValueError):
        return False
    return True


# ---------------------------------------------------------------------------
# an independent SAT oracle and the equivalence check


def _dpll(clauses, n_vars):
    """A small DPLL (unit propagation + branching); for the fallback oracle only."""
    assign: dict[int, bool] = {}

    def simplify(cls, lit):
        out = []
        for c in cls:
            if lit in c:
                continue
            reduced = [l for l in c if l != -lit]
            if not reduced:
                return None
            out.append(reduced)
        return out

    def search(cls, assign):
        while True:
            units = [c[0] for c in cls if len(c) == 1]
            if not units:
                break
            lit = units[0]
            assign[abs(lit)] = lit > 0
            cls = simplify(cls, lit)
            if cls is None:
                return None
        if not cls:
            return assign
        lit = cls[0][0]
        for choice in (lit, -lit):
            reduced = simplify(cls, choice)
            if reduced is not None:
                trial = dict(assign)
                trial[abs(choice)] = choice > 0
                got = search(reduced, trial)
                if got is not None:
                    return got
        return None

    got = search([list(c) for c in clauses], assign)
    if got is None:
        return None
    return np.array([got.get(i + 1, True) for i in range(n_vars)], dtype=bool)


def solve_sat(clauses, n_vars=None, backend: str = "auto"):
    """Decide a CNF formula with an independent SAT solver.

    Parameters
    ----------
    clauses : sequence of sequences of non-zero ints
    n_vars : int, optional
    backend : {"auto", "pycosat", "pysat", "dpll"}
        ``"auto"`` uses pycosat if installed, else python-sat, else the
        small built-in DPLL. pycosat and python-sat are optional (test)
        dependencies.

    Returns
    -------
    assignment : (n_vars,) bool ndarray, or None when unsatisfiable
    """
    cl, n = _check_clauses(clauses, n_vars)
    if backend not in ("auto", "pycosat", "pysat", "dpll"):
        raise ValueError(f"backend: must be 'auto', 'pycosat', 'pysat' or 'dpll', "
                         f"got {backend!r}")
    if backend in ("auto", "pycosat"):
        try:
            import pycosat
        except ImportError:
            if backend == "pycosat":
                raise
        else:
            sol = pycosat.solve(cl) if cl else []
            if sol == "UNSAT":
                return None
            a = np.ones(n, dtype=bool)
            for lit in sol:
                if abs(lit) <= n:
                    a[abs(lit) - 1] = lit > 0
            return a
    if backend in ("auto", "pysat"):
        try:
            from pysat.solvers import Minisat22
        except ImportError:
            if backend == "pysat":
                raise
        else:
            with Minisat22(bootstrap_with=cl) as solver:
                if not solver.solve():
                    return None
                model = solver.get_model() or []
            a = np.ones(n, dtype=bool)
            for lit in model:
                if abs(lit) <= n:
                    a[abs(lit) - 1] = lit > 0
            return a
    return _dpll(cl, n)


@dataclass(frozen=True)
class ReductionCheck:
    """Outcome of :func:`check_reduction` on one formula.

    Attributes
    ----------
    satisfiable : bool
        The SAT solver's verdict.
    deterministic_found : bool
        Whether the exact search found a deterministic policy with mu = 0.
    assignment_ok : bool or None
        Whether the assignment read off that policy satisfies the formula
        (None when no policy was found).
    randomised_found : bool
        Whether the occupancy LP reached mu = 0 (it always should).
    agrees : bool
        ``deterministic_found == satisfiable`` and, when found, the
        assignment satisfies the formula and the LP succeeded.
    time_deterministic, time_randomised : float
        Seconds spent in each search.
    n_states : int
    """

    satisfiable: bool
    deterministic_found: bool
    assignment_ok: bool | None
    randomised_found: bool
    agrees: bool
    time_deterministic: float
    time_randomised: float
    n_states: int


def check_reduction(clauses, gamma: float = 0.9, n_vars=None,
                    backend: str = "auto") -> ReductionCheck:
    """Run the reduction on one formula and compare with a SAT solver (docs/design.md, "Hardness").

    Builds :func:`cnf_to_mdp`, searches a deterministic policy with mu = 0
    (exact MILP) and a randomised one (LP), and checks the deterministic
    answer against :func:`solve_sat` and the read-off assignment against
    the formula.
    """
    cl, n = _check_clauses(clauses, n_vars)
    mdp, target = cnf_to_mdp(cl, gamma, n)
    t0 = time.perf_counter()
    det = target_policy(mdp, target, deterministic=True)
    t1 = time.perf_counter()
    rnd = target_policy(mdp, target)
    t2 = time.perf_counter()
    sat = solve_sat(cl, n, backend) is not None
    ok = None if det is None else is_satisfied(cl, assignment_from_policy(cl, det, n))
    agrees = ((det is not None) == sat) and ok is not False and rnd is not None
    return ReductionCheck(bool(sat), det is not None, ok, rnd is not None, bool(agrees),
                          t1 - t0, t2 - t1, mdp.n_states)
