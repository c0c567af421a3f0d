"""Conjugate gradients on the symmetrized system diag(A / rho) G B = diag(A / rho) E.

Reciprocity (A_i F_ij = A_j F_ji) makes Gs = diag(A / rho) G symmetric positive
definite; Gs is never formed: products go through G, then the scaling. Patches with
rho = 0 have B_i = E_i and are left out (their rows of every direction vector are 0).
By default the iteration is preconditioned by diag(Gs)^-1 ~ diag(rho / A), which is CG
on the symmetric matrix similar to G: its spectrum is G's, free of the spread of
A / rho. ``precondition=False`` gives the report's plain CG on Gs.
"""

from __future__ import annotations

import numpy as np

from .base import BREAKDOWN, Residual, solver, start_from_emission


def _ratio(num, den):
    """num / den per column, 0 where den is 0 (columns with nothing to solve)."""
    return np.divide(num, den, out=np.zeros_like(num), where=den != 0)


def _dots(X, Y):
    """Per-column inner products of two (c, n) arrays, as a (c, 1) column."""
    return np.matmul(X[:, None, :], Y[:, :, None])[:, 0]


@solver("cg", fallback="gauss_seidel")
def solve_cg(system, mon, x0, precondition=True):
    """CG from B = E (or ``x0``) on the symmetrized system.

    The state is held transposed, (c, n). Black rows stay exact: B_i = E_i gives
    r_i = 0, and with rho_i = 0 every later r_i and direction stay 0.
    """
    active = system.rho > 0
    DT = np.where(active, system.area[:, None] / np.where(active, system.rho, 1.0), 0.0).T
    DT = np.ascontiguousarray(DT)
    B = start_from_emission(system, x0)
    B[~active] = system.E[~active]
    BT = B.T.copy()
    residual = Residual(system, BT)
    rT = residual.r
    steps = 0
    while True:
        zT = rT if precondition else DT * rT
        rz = _dots(DT * rT, zT)
        pT = zT
        while not mon.done(BT.T, rT.T, steps, exact=False, copy=False):
            if mon.restart is not None:
                rT = mon.restart.T.copy()
                break
            qT = residual.apply(pT)
            den = _dots(pT, DT * qT)
            if (den < 0).any():
                return mon.result(BT.T, BREAKDOWN, "cg broke down: the symmetrized matrix "
                                  "is not positive definite (form factors far from "
                                  "reciprocity, or row sums above 1)")
            alpha = _ratio(rz, den)
            BT = BT + alpha * pT
            rT = rT - alpha * qT
            zT = rT if precondition else DT * rT
            rz_new = _dots(DT * rT, zT)
            pT = zT + _ratio(rz_new, rz) * pT
            rz = rz_new
            steps += system.n
        else:
            return mon.result(BT.T)
