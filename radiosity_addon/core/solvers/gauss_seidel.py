"""Gauss-Seidel and SOR by blocks of rows: a sweep costs about one mat-vec.

Rows are taken ``block`` at a time. For block b the residual of the latest iterate,
r_b = E_b - B_b + rho_b (F_b,: B), comes from one dense (c, n) x (n, k) product; the
diagonal block is then solved exactly with a precomputed inverse of
I - diag(rho_b) F_bb, and B_b += w (I - diag(rho_b) F_bb)^-1 r_b. With w = 1 this is
block Gauss-Seidel, which for the M-matrix G converges at least as fast as the
point-wise sweep of the report (Varga's comparison of regular splittings), and the
diagonal solve takes care of concave patches (F_ii != 0). The state is kept transposed,
(c, n), because B^T F_b^T was the fastest layout for the block products.
"""

from __future__ import annotations

import numpy as np

from .base import solver, start_from_emission

# Rows per block: ~128 made a sweep cost about one mat-vec (docs/solvers.md); small
# systems use n // 8 so that a block solve does not swallow the whole system.
BLOCK = 128


def block_size(n, block=None):
    """The block size for n rows: ``block`` if given, else min(BLOCK, max(8, n // 8))."""
    return int(block) if block else min(BLOCK, max(8, n // 8))


def block_inverses(system, block):
    """For each row block, the inverse of I - diag(rho) F_bb per distinct rho column.

    Returns the block bounds and, per block, a list of (columns, inverse^T).
    """
    n = system.n
    bounds = [(s, min(n, s + block)) for s in range(0, n, block)]
    groups = system.rho_groups()
    inverses = []
    for s, e in bounds:
        Fbb = np.asarray(system.F.rows(s, e), dtype=np.float64)[:, s:e]
        eye = np.eye(e - s)
        inverses.append([(cols, np.linalg.inv(eye - rho[s:e, None] * Fbb).T)
                         for cols, rho in groups])
    return bounds, inverses


def sweeps(system, mon, x0, w, block):
    """Run block SOR sweeps with relaxation ``w`` under ``mon``; return the result.

    The sweep works on the correction d of B = B_base + d against the residual
    r_base of B_base, so float32 products err relative to d (see ``base.Residual``).
    """
    bounds, inverses = block_inverses(system, block_size(system.n, block))
    base = start_from_emission(system, x0)
    rbaseT = system.residual(base).T.copy()
    rhoT = system.rho.T
    dT = np.zeros_like(rbaseT)
    dT32 = dT.astype(system.F.dtype)
    RT = rbaseT.copy()
    steps = 0
    while not mon.done(base + dT.T, RT.T, steps, exact=False):
        if mon.restart is not None:
            base, rbaseT = base + dT.T, mon.restart.T.copy()
            dT[:], dT32[:] = 0.0, 0.0
        for (s, e), inv in zip(bounds, inverses):
            rb = rbaseT[:, s:e] - dT[:, s:e] + rhoT[:, s:e] * (dT32 @ system.F.rows(s, e).T)
            RT[:, s:e] = rb
            for cols, invT in inv:
                dT[cols, s:e] += w * (rb[cols] @ invT)
            dT32[:, s:e] = dT[:, s:e]
        system.matvecs += 1
        steps += system.n
        # RT is the residual seen during the sweep, an estimate that the monitor
        # confirms on the true residual before it accepts convergence.
    return mon.result(base + dT.T)


@solver("gauss_seidel")
def solve_gauss_seidel(system, mon, x0, block=None):
    """Block Gauss-Seidel from B = E (or ``x0``); ``block`` rows per dense product."""
    return sweeps(system, mon, x0, 1.0, block)
