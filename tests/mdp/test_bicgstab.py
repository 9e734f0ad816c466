"""The numpy BiCGSTAB: its certificate on hard systems."""

import numpy as np
import pytest
import scipy.sparse as sp

from dmirl.mdp.bicgstab import bicgstab_rows


@pytest.mark.parametrize("n", [1, 3])
def test_numpy_bicgstab_meets_its_certificate_on_hard_nonsymmetric_systems(n):
    rng = np.random.default_rng(n)
    S, gamma = 200, 0.999
    P = sp.random(S, S, density=0.03, random_state=n, format="csr") + sp.eye(S, k=1)
    P = sp.csr_matrix(P.multiply(1.0 / np.asarray(P.sum(axis=1))))
    B = rng.normal(size=(n, S))
    X = np.zeros((n, S))

    def op(Y):
        return Y - gamma * np.asarray(P @ Y.T).T

    for one_norm in (False, True):
        X[:] = 0.0
        tol = np.full(n, 1e-9)
        ok = bicgstab_rows(op, B, X, tol, 20_000, one_norm)
        assert ok.all()
        resid = np.abs(B - op(X))
        assert np.all((resid.sum(axis=1) if one_norm else resid.max(axis=1)) <= tol)
