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
    plain = fk.evaluate_stochastic(*E.arrays, S, gamma, b, np.zeros(S), tol, 400, one_norm)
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
