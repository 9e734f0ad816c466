"""The compiled path: its padded layout, the preconditioned kernel, the switches that turn it off."""

import os
import subprocess
import sys

import numpy as np
import pytest

from dmirl.mdp import _compiled

from .helpers import dense_P, mdp_with_teleport_rows, slippery_grid


def test_padded_layout_with_overflow_reproduces_the_stacked_matrix(solver_path):
    mdp = mdp_with_teleport_rows()
    S, A = mdp.n_states, mdp.n_actions
    if solver_path != "compiled":
        pytest.skip("the padded layout belongs to the compiled path")
    E = _compiled.stack_ell(mdp)
    assert E.ix.shape[1] < S and E.oix.size > 0  # the long rows did overflow
    dense = np.zeros((S * A, S))
    np.add.at(dense, (np.repeat(np.arange(S * A), E.ix.shape[1]), E.ix.ravel()),
              E.d.ravel())
    over_rows = np.repeat(np.arange(S * A), np.diff(E.oip))
    np.add.at(dense, (over_rows, E.oix), E.od)
    state_major = dense_P(mdp).transpose(1, 0, 2).reshape(S * A, S)  # row s * A + a
    np.testing.assert_array_equal(dense, state_major)


@pytest.mark.parametrize("one_norm", [False, True])
def test_gauss_seidel_preconditioned_evaluation_certifies_on_its_own(one_norm, solver_path):
    # the compiled evaluations try the preconditioned method first and fall
    # back to the plain one; this checks the first one alone, so a broken
    # preconditioner cannot hide behind the fallback
    if solver_path != "compiled":
        pytest.skip("the preconditioned kernel is the compiled path's")
    from dmirl.mdp import _kernels as fk

    mdp = slippery_grid(12, 17, np.random.default_rng(0).random((204, 3)), 0.97)
    pi = np.random.default_rng(1).dirichlet(np.ones(4), size=204)
    S, gamma = 204, 0.97
    E = _compiled.ell_from_csr([mdp.transition_matrix(pi)])
    split = fk.gs_split(E.ix, E.d, S, gamma)
    b = np.random.default_rng(2).normal(size=S)
    x = np.zeros(S)
    tol = 1e-12
    ok, products, res = fk.evaluate_eisenstat(*E.arrays, *split, S, gamma, b, x, tol, 400,
                                              one_norm)
    plain = fk.evaluate_stochastic(*E.arrays, S, gamma, b, np.zeros(S), tol, 400, one_norm,
                                   np.empty(S))
    assert ok and res <= tol
    assert products < plain[1]  # fewer iterations than the plain method
    M = np.eye(S) - gamma * mdp.transition_matrix(pi).toarray()
    np.testing.assert_allclose(x, np.linalg.solve(M, b), atol=1e-10)


@pytest.mark.parametrize("env, expected", [
    ({"DMIRL_NO_NUMBA": "1"}, False),
    ({"DMIRL_PURE_NUMPY": "yes"}, False),
    ({"DMIRL_NO_NUMBA": "0", "DMIRL_PURE_NUMPY": ""}, True),
])
def test_either_environment_variable_switches_the_compiled_path_off(env, expected,
                                                                     solver_path):
    if solver_path != "compiled":
        pytest.skip("needs numba; one run is enough")
    clean = {k: v for k, v in os.environ.items()
             if k not in ("DMIRL_NO_NUMBA", "DMIRL_PURE_NUMPY")}
    out = subprocess.run([sys.executable, "-c",
                          "import dmirl.mdp as m; print(m.compiled_available())"],
                         env={**clean, **env}, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == str(expected)


# ---------------------------------------------------------------------------
# the stochastic policy iteration's kernels


def _kernels_or_skip(solver_path):
    if solver_path != "compiled":
        pytest.skip("the kernel is the compiled path's")
    from dmirl.mdp import _policy_iteration

    return _policy_iteration


def _tied_random_mdp(S=300, seed=0, gamma=0.95):
    """A random MDP whose action 3 copies action 0: exact ties in every state."""
    from dmirl import TabularMDP
    from dmirl.mdp import random_mdp

    base = random_mdp(S, 3, 2, gamma=gamma, branching=5, rng=seed)
    return TabularMDP(list(base.P) + [base.P[0]], base.features, gamma)


def _run_backup(fk, mdp, V, R, pol, t, howard, margin, stamp, drift, pv):
    S, A = mdp.n_states, mdp.n_actions
    E = _compiled.stack_ell(mdp)
    K = E.ix.shape[1]
    pix, pd, w = np.empty((S, K), dtype=E.ix.dtype), np.empty((S, K)), np.empty(S)
    out = fk.backup(*E.arrays, S, A, V, R, mdp.gamma, pol, t, howard, pix, pd, 2, margin,
                    stamp, drift, pv, w)
    return out, w


@pytest.mark.parametrize("howard", [True, False])
@pytest.mark.parametrize("step", [1e-4, 1e-2, 1.0])
def test_a_backup_that_skips_known_states_decides_as_a_full_one(howard, step, solver_path):
    # margins found at V1, then the values move to V2 (a random step plus a
    # constant): the pass that trusts the margins (less the drift) must give
    # the policy, flags, residual and gap of the pass that reads every row
    fk = _kernels_or_skip(solver_path)
    mdp = _tied_random_mdp()
    S, gamma = mdp.n_states, mdp.gamma
    rng = np.random.default_rng(1)
    R = rng.normal(size=S)
    t = 1e-12 * np.abs(R).max() / (1 - gamma) / gamma
    V1 = rng.normal(size=S) * 3
    pol1 = np.zeros(S, dtype=np.int64)
    margin, stamp = np.full(S, -np.inf), np.zeros(S)
    _run_backup(fk, mdp, V1, R, pol1, t, False, margin, stamp, 0.0, np.empty(S))
    V2 = V1 + step * rng.normal(size=S) + 7.0
    drift = np.ptp(V2 - V1)
    pv = np.asarray(mdp.transition_matrix(pol1) @ V2).ravel()  # the evaluation leaves P_pi V
    pol_skip = pol1.copy()
    (ch, imp, res, gap, wmin, wmax, wabs, n_full), w = _run_backup(
        fk, mdp, V2, R, pol_skip, t, howard, margin, stamp, drift, pv.copy())
    pol_full = pol1.copy()
    (ch_f, imp_f, res_f, gap_f, *_rest, n_all), w_f = _run_backup(
        fk, mdp, V2, R, pol_full, t, howard, np.full(S, -np.inf), np.zeros(S), drift,
        np.empty(S))
    assert n_all == S
    if step < 1:
        assert n_full < S  # some states were decided without their rows
    if step > 1e-4:
        assert np.any(pol_full != pol1)  # and some decisions changed
    np.testing.assert_array_equal(pol_skip, pol_full)
    assert (ch, imp) == (ch_f, imp_f)
    np.testing.assert_allclose([res, gap], [res_f, gap_f], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(w, w_f, rtol=1e-12, atol=1e-12)
    assert (wmin, wmax, wabs) == (w.min(), w.max(), np.abs(w).max())
    assert np.all(pol_full[(pol_full == 0) | (pol_full == 3)] == 0)  # ties: lowest index


def _policy_chain(mdp, pol):
    E = _compiled.policy_ell(_compiled.stack_ell(mdp), mdp.n_states, mdp.n_actions, pol)
    return E, mdp.transition_matrix(pol).toarray()


def test_value_iteration_with_the_value_correction_certifies_a_fast_mixing_chain(solver_path):
    # gamma 0.99: plain value iteration would need thousands of products for
    # 1e-12; with the correction the residual falls at the chain's mixing rate
    fk = _kernels_or_skip(solver_path)
    from dmirl.mdp import random_mdp

    S, gamma = 400, 0.99
    mdp = random_mdp(S, 2, 1, gamma=gamma, branching=20, rng=3)
    pol = np.random.default_rng(4).integers(0, 2, S)
    E, P = _policy_chain(mdp, pol)
    b = np.random.default_rng(5).random(S)
    x = np.zeros(S)
    w = b - (x - gamma * P @ x)
    pv = np.empty(S)
    tol = 1e-12 * np.abs(b).max()
    ok, slow, products, res = fk.evaluate_span(*E.arrays, S, gamma, b, x, tol, 400, w, pv,
                                               w.min(), w.max(), np.abs(w).max())
    assert ok and not slow and res <= tol
    assert products <= 40
    assert np.abs(b - (x - gamma * P @ x)).max() <= 2 * tol  # the true residual
    np.testing.assert_allclose(pv, P @ x, rtol=1e-14)
    np.testing.assert_allclose(x, np.linalg.solve(np.eye(S) - gamma * P, b), rtol=1e-9)


def test_a_slowly_mixing_chain_goes_on_with_bicgstab(solver_path):
    fk = _kernels_or_skip(solver_path)
    S, gamma = 12 * 17, 0.97
    mdp = slippery_grid(12, 17, np.ones((S, 1)), gamma)
    pol = np.zeros(S, dtype=np.int64)  # always "up": the mass drifts slowly
    E, P = _policy_chain(mdp, pol)
    b = np.random.default_rng(2).normal(size=S)
    x = np.zeros(S)
    w, pv = b.copy(), np.empty(S)
    tol = 1e-12 * np.abs(b).max()
    ok, slow, products, _ = fk.evaluate_span(*E.arrays, S, gamma, b, x.copy(), tol, 400,
                                             w.copy(), pv, w.min(), w.max(), np.abs(w).max())
    assert not ok and slow and products == 2
    ok, slow = fk.evaluate_policy(*E.arrays, S, gamma, b, x, tol, 400, w, pv, w.min(),
                                   w.max(), np.abs(w).max(), False)
    assert ok and slow
    assert np.abs(b - (x - gamma * P @ x)).max() <= 2 * tol
    np.testing.assert_allclose(pv, P @ x, rtol=1e-13)
