"""BiCGSTAB in numpy, certified on the true residual: the solver, its budget, its certificates.

The iterative policy evaluations of :mod:`dmirl.mdp` solve ``(I - gamma P_pi) X
= B`` (or the adjoint) with BiCGSTAB and accept a solution only when the true
residual meets a certificate (:func:`evaluation_tolerance`,
:func:`occupancy_tolerance`); a solve that runs out of its budget of
matrix-vector products (:func:`max_matvecs`) falls back to sparse LU in the
caller. The compiled kernels (:mod:`dmirl.mdp._kernels`) run the same
iteration and receive the same budget and certificates from their callers.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: ``x -> (I - gamma P) x`` (or its transpose) on vectors (S,) or rows (n, S)
Operator = Callable[[np.ndarray], np.ndarray]

__all__ = ["bicgstab", "bicgstab_rows", "evaluation_tolerance", "max_matvecs",
           "occupancy_tolerance"]


def max_matvecs(gamma: float) -> int:
    """A generous cap on BiCGSTAB's matrix-vector products (then sparse LU)."""
    return 40 * int(np.ceil(np.log(1e-16) / np.log(min(max(gamma, 1e-3), 1 - 1e-9)))) + 200


def evaluation_tolerance(scale: np.ndarray, gamma: float) -> np.ndarray:
    """Certificate of an iterative evaluation: ``||R + gamma P_pi V - V||_inf <= tol``.

    Then ``|V - V_pi| <= tol / (1 - gamma) <= 1e-13 * scale`` (a tenth of the tie
    tolerance), unless that is below what float64 can certify, a few ulps of
    ``scale`` (only for gamma within about 0.02 of 1).
    """
    tol: np.ndarray = np.maximum(1e-13 * (1.0 - gamma) * scale, 16 * np.finfo(float).eps * scale)
    return tol


def occupancy_tolerance(gamma: float) -> float:
    """Certificate of an occupancy: ``||D - (I - gamma P_pi)^T x||_1 <= tol`` (``|D|_1 = 1``).

    Then ``||x - x_exact||_1 <= tol / (1 - gamma)``: a relative error of ``tol``
    against ``||x||_1 = 1 / (1 - gamma)``, so ``|mu - mu_exact| <= tol
    max|Phi| / (1 - gamma)``. 1e-13, or a few ulps of the residual's round-off
    floor ``eps (1 + gamma) ||x||_1`` for gamma near 1. (An inf-norm bound
    relative to ``max D`` cannot be met where mass piles up, ``x >> D``.)
    """
    return max(1e-13, 16 * np.finfo(float).eps / (1.0 - gamma))


def bicgstab(op: Operator, b: np.ndarray, x: np.ndarray, tol: float, max_matvecs: int,
             one_norm: bool = False) -> bool:
    """BiCGSTAB for one system ``op(x) = b`` (vectors (S,)), in place; the numpy twin
    of the compiled ``evaluate_stochastic`` (:mod:`dmirl.mdp._kernels`).

    Scalars are Python floats and every step is one numpy call, so the Python
    overhead per step is a third of the batched version's (which masks n rows).
    Stops when the true residual's norm is <= ``tol``; the recursive residual
    only triggers that check, and a false alarm or a breakdown restarts the
    method from the current x. Returns whether it converged.
    """
    def norm(v: np.ndarray) -> float:
        return float(np.abs(v).sum() if one_norm else np.abs(v).max())

    r = b - op(x)
    nmv = 1
    res = norm(r)
    restart = True
    rho = alpha = omega = rho1 = 1.0
    rhat: np.ndarray  # the three are set at the first iteration (restart is True)
    p: np.ndarray
    v: np.ndarray
    while res > tol and np.isfinite(res) and nmv < max_matvecs:
        if restart:
            rhat = r.copy()
            p = np.zeros_like(r)
            v = np.zeros_like(r)
            rho = alpha = omega = 1.0
            rho1 = float(r @ r)
            restart = False
        beta = (rho1 / rho) * (alpha / omega)
        p = r + beta * (p - omega * v)
        v = op(p)
        nmv += 1
        den = float(rhat @ v)
        if den == 0.0 or not np.isfinite(den):
            r = b - op(x)
            nmv += 1
            res = norm(r)
            restart = True
            continue
        alpha = rho1 / den
        sv = r - alpha * v
        t = op(sv)
        nmv += 1
        tt = float(t @ t)
        omega = float(t @ sv) / tt if tt > 0.0 else 0.0
        x += alpha * p
        x += omega * sv
        r = sv - omega * t
        rho = rho1
        rho1 = float(rhat @ r)
        if not np.isfinite(rho1) or omega == 0.0 or rho1 == 0.0 or norm(r) <= tol:
            r = b - op(x)
            nmv += 1
            res = norm(r)
            restart = True
    return bool(res <= tol)


def bicgstab_rows(op: Operator, B: np.ndarray, X: np.ndarray, tol: np.ndarray,
                  max_matvecs: int, one_norm: bool = False) -> np.ndarray:
    """BiCGSTAB for n independent systems at once (rows of ``B, X (n, S)``), in place.

    Each row has its own scalars; a row stops when its true residual's
    inf-norm (1-norm with ``one_norm``) is <= ``tol[row]`` (a recursive
    residual below it triggers a check of the true one and, on a false alarm,
    a restart). Returns ok (n,).
    """
    n = B.shape[0]
    if n == 1:
        ok = bicgstab(lambda v: op(v[None])[0], B[0], X[0], float(tol[0]), max_matvecs,
                      one_norm)
        return np.array([ok])

    def norms(Y: np.ndarray) -> np.ndarray:
        out: np.ndarray = np.abs(Y).sum(axis=1) if one_norm else np.abs(Y).max(axis=1)
        return out

    Rr = B - op(X)
    nmv = 1
    done = norms(Rr) <= tol
    Rhat = Rr.copy()
    P = np.zeros_like(X)
    Vv = np.zeros_like(X)
    rho = np.ones(n)
    alpha = np.ones(n)
    omega = np.ones(n)
    done_bad = np.zeros(n, dtype=bool)

    def rows_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        dots: np.ndarray = np.einsum("ij,ij->i", a, b)
        return dots

    while not done.all() and nmv < max_matvecs:
        act = ~done
        rho1 = rows_dot(Rhat, Rr)
        bad = act & ((rho1 == 0) | (omega == 0))
        if bad.any():  # breakdown: restart those rows
            Rhat[bad] = Rr[bad]
            P[bad] = 0.0
            Vv[bad] = 0.0
            rho[bad] = alpha[bad] = omega[bad] = 1.0
            rho1[bad] = rows_dot(Rhat[bad], Rr[bad])
        with np.errstate(divide="ignore", invalid="ignore"):
            beta = np.where(act, (rho1 / rho) * (alpha / omega), 0.0)
            P = Rr + beta[:, None] * (P - omega[:, None] * Vv)
            Vv = op(P)
            den = rows_dot(Rhat, Vv)
            alpha = np.where(act & (den != 0), rho1 / den, 0.0)
            Sv = Rr - alpha[:, None] * Vv
            T = op(Sv)
            tt = rows_dot(T, T)
            omega = np.where(act & (tt > 0), rows_dot(T, Sv) / tt, 0.0)
        nmv += 2
        X += alpha[:, None] * P + omega[:, None] * Sv
        Rr = Sv - omega[:, None] * T
        rho = np.where(act, rho1, rho)
        alpha = np.where(act, alpha, 1.0)
        omega = np.where(act, omega, 1.0)
        broken = act & ~np.isfinite(Rr).all(axis=1)
        if broken.any():  # a breakdown produced NaN or inf: give up, the caller uses LU
            done_bad[broken] = True
            done |= broken
        hit = act & ~broken & (norms(Rr) <= tol)
        if hit.any():
            true = B - op(X)
            nmv += 1
            good = hit & (norms(true) <= tol)
            done |= good
            again = hit & ~good
            Rr[again] = true[again]
            Rhat[again] = true[again]
            P[again] = 0.0
            Vv[again] = 0.0
            rho[again] = alpha[again] = omega[again] = 1.0
    return done & ~done_bad
