"""Tests of dmirl.hardness: the 3-SAT reduction and policy targeting (SPEC §4).

Independent references: pycosat / python-sat (satisfiability), brute-force
enumeration of deterministic policies, and a finite-horizon (gamma = 1)
evaluation of the layered reduction written here, not in the library.
"""

import itertools

import numpy as np
import pycosat
import pytest
from pysat.solvers import Minisat22

from dmirl import feature_expectations, random_mdp
from dmirl.hardness import (
    assignment_from_policy,
    cnf_to_mdp,
    is_satisfied,
    random_3sat,
    read_dimacs,
    reduction_layout,
    target_policy,
)

# --------------------------------------------------------------------------
# independent helpers


def sat_oracle(clauses):
    return pycosat.solve(clauses) != "UNSAT"


def undiscounted_mu(mdp, policy, clauses, horizon=6):
    """gamma = 1 feature expectation of the unscaled construction (SPEC §4).

    Propagates the start distribution through P_pi for ``horizon`` steps (the
    chain is absorbed in the zero-feature END after 5) and sums the unscaled
    features: +-e_i on literal states, -e_i on T_i, +e_i on F_i.
    """
    lay = reduction_layout(clauses)
    S, k = mdp.n_states, mdp.n_features
    Phi1 = np.zeros((S, k))
    for c, Ls in zip(lay.literals, lay.literal_states):
        for lit, L in zip(c, Ls):
            Phi1[L, abs(lit) - 1] = np.sign(lit)
    for i in range(lay.n_vars):
        Phi1[lay.true_states[i], i] = -1.0
        Phi1[lay.false_states[i], i] = 1.0
    pol = np.asarray(policy)
    if pol.ndim == 1:
        pol = np.eye(mdp.n_actions)[pol]
    d = np.asarray(mdp.start, dtype=float)
    total = np.zeros(k)
    for _ in range(horizon):
        total += d @ Phi1
        d = sum((d * pol[:, a]) @ mdp.P[a] for a in range(mdp.n_actions))
    assert d[lay.end] == pytest.approx(1.0)
    return total


def brute_force_reduction(clauses):
    """Whether some choice of literals and truth values gives mu = 0 (gamma = 1)."""
    mdp, _ = cnf_to_mdp(clauses, 0.9)
    lay = reduction_layout(clauses)
    choices = [range(len(c)) for c in lay.literals] + [range(2)] * lay.n_vars
    for combo in itertools.product(*choices):
        pol = np.zeros(mdp.n_states, dtype=int)
        pol[lay.clause_states] = combo[:len(lay.literals)]
        pol[lay.variable_states] = combo[len(lay.literals):]
        if np.allclose(undiscounted_mu(mdp, pol, clauses), 0):
            return True
    return False


def all_deterministic_mus(mdp):
    return {pol: feature_expectations(mdp, np.array(pol))
            for pol in itertools.product(range(mdp.n_actions), repeat=mdp.n_states)}


# --------------------------------------------------------------------------
# the construction


def test_reduction_layout_and_features_follow_spec():
    clauses = [[1, -2, -4], [-2, -3, 4]]  # the paper's Figure 2d
    gamma = 0.8
    mdp, target = cnf_to_mdp(clauses, gamma)
    lay = reduction_layout(clauses)
    assert mdp.n_states == 1 + 2 + 6 + 3 * 4 + 1
    assert mdp.n_actions == 3 and mdp.n_features == 4
    np.testing.assert_array_equal(target, np.zeros(4))
    assert mdp.start[lay.start] == 1.0
    Phi = np.asarray(mdp.features)
    # literal states: +-e_i; truth states: -+e_i / gamma^2; the rest zero
    assert Phi[lay.literal_states[0][0]].tolist() == [1, 0, 0, 0]
    assert Phi[lay.literal_states[0][1]].tolist() == [0, -1, 0, 0]
    assert Phi[lay.literal_states[1][2]].tolist() == [0, 0, 0, 1]
    np.testing.assert_allclose(Phi[lay.true_states[2]], [0, 0, -1 / gamma**2, 0])
    np.testing.assert_allclose(Phi[lay.false_states[0]], [1 / gamma**2, 0, 0, 0])
    for s in [lay.start, lay.end, *lay.clause_states, *lay.variable_states]:
        assert not Phi[s].any()
    for a in range(3):
        P = mdp.P[a].toarray()
        np.testing.assert_allclose(P[lay.start, lay.clause_states], 0.5)
        assert P[lay.end, lay.end] == 1.0  # absorbing
        assert P[lay.clause_states[1], lay.literal_states[1][a]] == 1.0
        assert P[lay.literal_states[0][1], lay.variable_states[1]] == 1.0
    assert mdp.P[0][lay.variable_states[3], lay.true_states[3]] == 1.0
    assert mdp.P[1][lay.variable_states[3], lay.false_states[3]] == 1.0


@pytest.mark.parametrize("gamma", [0.3, 0.9, 0.99])
def test_discounted_mu_is_gamma_squared_times_undiscounted_mu(gamma):
    rng = np.random.default_rng(int(gamma * 100))
    clauses = random_3sat(5, 12, rng)
    mdp, _ = cnf_to_mdp(clauses, gamma)
    for _ in range(10):
        det = rng.integers(0, mdp.n_actions, size=mdp.n_states)
        sto = rng.dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
        for pol in (det, sto):
            np.testing.assert_allclose(feature_expectations(mdp, pol),
                                       gamma**2 * undiscounted_mu(mdp, pol, clauses),
                                       atol=1e-12)


@pytest.mark.parametrize("seed", range(25))
def test_reduction_zero_mu_iff_satisfiable_by_enumeration(seed):
    """The reduction itself (not the solver): brute force over all choices."""
    rng = np.random.default_rng(seed)
    clauses = random_3sat(3, int(rng.integers(2, 6)), rng)
    assert brute_force_reduction(clauses) == sat_oracle(clauses)


def test_degenerate_clauses():
    # repeated literals merge; a tautology is kept; short clauses work
    clauses = [[1, 1, 2], [3, -3], [-2], [2, 1, 2]]
    lay = reduction_layout(clauses)
    assert lay.literals == ((1, 2), (3, -3), (-2,), (2, 1))
    mdp, target = cnf_to_mdp(clauses)
    pol = target_policy(mdp, target, deterministic=True)
    assert sat_oracle(clauses) and pol is not None
    a = assignment_from_policy(clauses, pol)
    assert is_satisfied(clauses, a)
    # contradictory unit clauses: no deterministic policy, but a randomised one
    clauses = [[1], [-1]]
    mdp, target = cnf_to_mdp(clauses)
    assert target_policy(mdp, target, deterministic=True) is None
    rand = target_policy(mdp, target)
    np.testing.assert_allclose(feature_expectations(mdp, rand), 0, atol=1e-7)
    np.testing.assert_allclose(rand[reduction_layout(clauses).variable_states[0]],
                               [0.5, 0.5])


def test_no_clauses_and_unused_variables():
    mdp, target = cnf_to_mdp([], n_vars=2)
    assert target_policy(mdp, target, deterministic=True) is not None
    mdp, target = cnf_to_mdp([[1, 2, 3]], n_vars=5)
    assert mdp.n_features == 5
    pol = target_policy(mdp, target, deterministic=True)
    assert is_satisfied([[1, 2, 3]], assignment_from_policy([[1, 2, 3]], pol, n_vars=5))


def test_cnf_validation_messages():
    with pytest.raises(ValueError, match=r"clauses\[1\]: is empty"):
        cnf_to_mdp([[1, 2], []])
    with pytest.raises(ValueError, match=r"clauses\[0\]: literal 0"):
        cnf_to_mdp([[1, 0, 2]])
    with pytest.raises(TypeError, match=r"clauses\[0\]: literals must be"):
        cnf_to_mdp([[1.5, 2]])
    with pytest.raises(ValueError, match="gamma"):
        cnf_to_mdp([[1, 2, 3]], gamma=1.0)
    with pytest.raises(ValueError, match="exceeds n_vars"):
        cnf_to_mdp([[1, 7]], n_vars=3)


# --------------------------------------------------------------------------
# the solvers against independent oracles


def _random_formulas(count, seed, n_lo=4, n_hi=12):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        n = int(rng.integers(n_lo, n_hi + 1))
        m = max(1, int(round(n * rng.uniform(3.0, 6.0))))
        out.append(random_3sat(n, m, rng))
    return out


def _check_formulas(formulas, gamma=0.9, other_gamma=None):
    n_sat = 0
    for clauses in formulas:
        sat = sat_oracle(clauses)
        mdp, target = cnf_to_mdp(clauses, gamma)
        det = target_policy(mdp, target, deterministic=True)
        assert (det is not None) == sat, clauses
        if det is not None:
            n_sat += 1
            assert det.shape == (mdp.n_states,)
            assert np.abs(feature_expectations(mdp, det)).max() <= 1e-7
            assert is_satisfied(clauses, assignment_from_policy(clauses, det))
            # gamma = 1 on the acyclic structure: the same policy hits zero
            np.testing.assert_allclose(undiscounted_mu(mdp, det, clauses), 0, atol=1e-12)
        rand = target_policy(mdp, target)
        assert rand is not None
        assert np.abs(feature_expectations(mdp, rand)).max() <= 1e-7
        assert np.abs(undiscounted_mu(mdp, rand, clauses)).max() <= 1e-7 / gamma**2
        if other_gamma is not None:
            mdp2, t2 = cnf_to_mdp(clauses, other_gamma)
            assert (target_policy(mdp2, t2, deterministic=True) is not None) == sat
    return n_sat


def test_targeting_agrees_with_sat_solver_on_300_random_formulas():
    """300 formulas, 4-12 variables, clause ratio 3-6 (the phase transition is 4.26)."""
    formulas = _random_formulas(300, seed=2016)
    n_sat = _check_formulas(formulas)
    assert 60 <= n_sat <= 240  # both outcomes well represented


def test_gamma_does_not_change_the_answer():
    formulas = _random_formulas(30, seed=7, n_hi=8)
    _check_formulas(formulas, gamma=0.5, other_gamma=0.97)


@pytest.mark.slow
def test_targeting_agrees_with_sat_solver_on_1000_more_formulas():
    formulas = _random_formulas(1000, seed=42, n_lo=4, n_hi=14)
    _check_formulas(formulas, gamma=0.95)


def test_second_sat_oracle_agrees():
    for clauses in _random_formulas(40, seed=11, n_hi=9):
        with Minisat22(bootstrap_with=clauses) as solver:
            sat = solver.solve()
        mdp, target = cnf_to_mdp(clauses)
        assert (target_policy(mdp, target, deterministic=True) is not None) == sat


@pytest.mark.parametrize("seed", range(12))
def test_deterministic_search_matches_brute_force_on_tiny_mdps(seed):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(4, 2, 2, gamma=0.7, deterministic=bool(seed % 2), rng=rng)
    mus = all_deterministic_mus(mdp)
    # a reachable target: some policy's mu
    pol0 = np.array(list(mus)[rng.integers(len(mus))])
    target = mus[tuple(pol0)]
    found = target_policy(mdp, target, deterministic=True)
    assert found is not None
    np.testing.assert_allclose(feature_expectations(mdp, found), target, atol=1e-7)
    # an unreachable one: nudge it away from every deterministic mu
    nudged = target + np.array([1e-3, -1e-3])
    reachable = any(np.abs(m - nudged).max() <= 1e-7 for m in mus.values())
    assert (target_policy(mdp, nudged, deterministic=True) is not None) == reachable
    # closest: the L1-nearest deterministic mu, as the enumeration says
    closest = target_policy(mdp, nudged, deterministic=True, closest=True)
    best = min(np.abs(m - nudged).sum() for m in mus.values())
    assert np.abs(feature_expectations(mdp, closest) - nudged).sum() == \
        pytest.approx(best, abs=1e-6)


@pytest.mark.parametrize("seed", range(12))
def test_randomised_lp_hits_mixtures_and_rejects_far_targets(seed):
    rng = np.random.default_rng(100 + seed)
    mdp = random_mdp(6, 3, 3, gamma=0.9, rng=rng)
    mix = rng.dirichlet(np.ones(3), size=6)
    target = feature_expectations(mdp, mix)
    pol = target_policy(mdp, target)
    assert pol.shape == (6, 3)
    np.testing.assert_allclose(pol.sum(axis=1), 1)
    assert np.abs(feature_expectations(mdp, pol) - target).max() <= 1e-7
    far = target + 100.0  # features lie in [0, 1): mu <= 1 / (1 - gamma) = 10
    assert target_policy(mdp, far) is None
    near = target_policy(mdp, far, closest=True)
    # the randomised optimum is at least as close as every deterministic policy
    d_lp = np.abs(feature_expectations(mdp, near) - far).sum()
    d_det = min(np.abs(m - far).sum() for m in all_deterministic_mus(mdp).values())
    assert d_lp <= d_det + 1e-6


def test_target_policy_validation():
    mdp, target = cnf_to_mdp([[1, 2, 3]])
    with pytest.raises(ValueError, match="target: expected shape"):
        target_policy(mdp, np.zeros(5))
    with pytest.raises(ValueError, match="atol"):
        target_policy(mdp, target, atol=0)


# --------------------------------------------------------------------------
# formulas in and out


def test_read_dimacs(tmp_path):
    f = tmp_path / "f.cnf"
    f.write_text("c a comment\np cnf 4 3\n1 -2 0\n3\n -4 0 2 4\n -1 0\n%\n0\n")
    clauses, n = read_dimacs(f)
    assert n == 4
    assert clauses == [[1, -2], [3, -4], [2, 4, -1]]


@pytest.mark.parametrize("first", ["c a comment\n", ""])
def test_read_dimacs_drops_a_byte_order_mark(tmp_path, first):
    # the BOM precedes a comment line or the header itself; both must read as without it
    text = first + "p cnf 3 2\n1 -2 0\n2 3 0\n"
    plain, bom = tmp_path / "plain.cnf", tmp_path / "bom.cnf"
    plain.write_bytes(text.encode("utf-8"))
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    assert read_dimacs(bom) == read_dimacs(plain) == ([[1, -2], [2, 3]], 3)


@pytest.mark.parametrize("text, message", [
    ("p cnf 2 1\n1 x 0\n", "expected an integer literal"),
    ("p cnf 2 1\n1 3 0\n", "exceeds the 2 variables"),
    ("p cnf 2 1\n1 2\n", "not terminated by 0"),
    ("p dnf 2 1\n1 2 0\n", "expected a header"),
])
def test_read_dimacs_errors(tmp_path, text, message):
    f = tmp_path / "bad.cnf"
    f.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_dimacs(f)


def test_read_dimacs_warns_on_clause_count(tmp_path):
    f = tmp_path / "f.cnf"
    f.write_text("p cnf 3 5\n1 2 3 0\n")
    with pytest.warns(UserWarning, match="announces 5 clauses"):
        clauses, n = read_dimacs(f)
    assert clauses == [[1, 2, 3]] and n == 3


def test_random_3sat_shape_and_reproducibility():
    a = random_3sat(6, 20, rng=5)
    assert a == random_3sat(6, 20, rng=5)
    assert len(a) == 20
    for c in a:
        assert len({abs(l) for l in c}) == 3 and all(1 <= abs(l) <= 6 for l in c)


def test_stochastic_assignment_reads_the_majority():
    clauses = [[1, 2, 3]]
    lay = reduction_layout(clauses)
    mdp, _ = cnf_to_mdp(clauses)
    pol = np.full((mdp.n_states, mdp.n_actions), 1 / 3)
    pol[lay.variable_states] = [[0.7, 0.3, 0.0], [0.2, 0.8, 0.0], [0.5, 0.5, 0.0]]
    np.testing.assert_array_equal(assignment_from_policy(clauses, pol), [True, False, True])


@pytest.mark.parametrize("kind", ["deterministic", "stochastic"])
def test_assignment_from_policy_old_argument_order_warns_and_agrees(kind):
    clauses = [[1, -2, 3], [-1, 2, -3]]
    lay = reduction_layout(clauses)
    rng = np.random.default_rng(0)
    if kind == "deterministic":
        pol = rng.integers(0, lay.n_actions, size=lay.n_states)
    else:
        pol = rng.dirichlet(np.ones(lay.n_actions), size=lay.n_states)
    want = assignment_from_policy(clauses, pol)
    with pytest.warns(FutureWarning, match=r"assignment_from_policy\(clauses, policy\)"):
        got = assignment_from_policy(pol, clauses)
    np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match=r"clauses\[0\]: literal 0"):
        assignment_from_policy([[0, 1]], pol)        # a bad formula keeps its own message


def test_builtin_dpll_agrees_with_pycosat():
    from dmirl.hardness import solve_sat
    for clauses in _random_formulas(80, seed=3, n_hi=10):
        got = solve_sat(clauses, backend="dpll")
        assert (got is not None) == sat_oracle(clauses)
        if got is not None:
            assert is_satisfied(clauses, got)


def test_check_reduction_record():
    from dmirl.hardness import check_reduction
    res = check_reduction([[1, 2, -3], [-1, 2, 3]], gamma=0.8)
    assert res.satisfiable and res.deterministic_found and res.assignment_ok
    assert res.randomised_found and res.agrees and res.n_states == 1 + 2 + 6 + 9 + 1
