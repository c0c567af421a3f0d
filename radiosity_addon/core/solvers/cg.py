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

from .base import BREAKDOWN, solver, start_from_emission


def _ratio(num, den):
    """num / den per column, 0 where den is 0 (columns with nothing to solve)."""
    return np.divide(num, den, out=np.zeros_like(num), where=den != 0)


@solver("cg", fallback="gauss_seidel")
def solve_cg(system, mon, x0, precondition=True):
    """CG from B = E (or ``x0``) on the symmetrized system."""
    active = system.rho > 0
    D = np.where(active, system.area[:, None] / np.where(active, system.rho, 1.0), 0.0)
    B = start_from_emission(system, x0)
    B[~active] = system.E[~active]
    r = system.residual(B)
    steps = 0
    while True:
        z = np.where(active, r, 0.0) if precondition else D * r
        rz = np.einsum("ij,ij->j", D * r, z)
        p = z
        while not mon.done(B, r, steps, exact=False):
            if mon.restart is not None:
                r = mon.restart
                break
            q = system.apply(p)
            den = np.einsum("ij,ij->j", p, D * q)
            if (den < 0).any():
                return mon.result(B, BREAKDOWN, "cg broke down: the symmetrized matrix is "
                                  "not positive definite (form factors far from "
                                  "reciprocity, or row sums above 1)")
            alpha = _ratio(rz, den)
            B = B + alpha * p
            r = r - alpha * q
            z = np.where(active, r, 0.0) if precondition else D * r
            rz_new = np.einsum("ij,ij->j", D * r, z)
            p = z + _ratio(rz_new, rz) * p
            rz = rz_new
            steps += system.n
        else:
            return mon.result(B)
