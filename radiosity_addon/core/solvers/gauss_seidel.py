"""Gauss-Seidel and SOR by blocks of rows: a sweep costs about one mat-vec.

Rows are taken ``block`` at a time. For block b the residual of the latest iterate,
r_b = E_b - B_b + rho_b (F_b,: B), comes from one mat-vec of the (k, n) row block per
column; the diagonal block is then solved exactly with a precomputed inverse of
I - diag(rho_b) F_bb, and B_b += w (I - diag(rho_b) F_bb)^-1 r_b. With w = 1 this is
block Gauss-Seidel, which for the M-matrix G converges at least as fast as the
point-wise sweep of the report (Varga's comparison of regular splittings), and the
diagonal solve takes care of concave patches (F_ii != 0). The state is kept transposed,
(c, n), so that each column is a contiguous vector for the block mat-vecs.
"""

from __future__ import annotations

import numpy as np

from .base import solver, start_from_emission

# Rows per block: 256 made a sweep cost least (docs/solvers.md); small systems use
# n // 8 so that a block solve does not swallow the whole system.
BLOCK = 256


def block_size(n, block=None):
    """The block size for n rows: ``block`` if given, else min(BLOCK, max(8, n // 8))."""
    return int(block) if block else min(BLOCK, max(8, n // 8))


class BlockPlan:
    """Precomputed blocks of one system: bounds, and w (I - diag(rho) F_bb)^-1 per block
    and distinct rho column, in F's precision (float32 halves their memory traffic).

    Columns are reordered so that columns sharing a rho vector are contiguous: each
    block's update is then one small product per group, on views.
    """

    def __init__(self, system, w, block):
        n = system.n
        self.k = block_size(n, block)
        groups = system.rho_groups()
        self.order = np.concatenate([cols for cols, _ in groups])
        self.unorder = np.argsort(self.order)
        sizes = np.cumsum([0] + [len(cols) for cols, _ in groups])
        self.slices = [slice(a, b) for a, b in zip(sizes[:-1], sizes[1:])]
        self.bounds = [(s, min(n, s + self.k)) for s in range(0, n, self.k)]
        self.inverses = []
        for s, e in self.bounds:
            Fbb = np.asarray(system.F.rows(s, e), dtype=np.float64)[:, s:e]
            eye = np.eye(e - s)
            self.inverses.append(
                [(w * np.linalg.inv(eye - rho[s:e, None] * Fbb).T).astype(system.F.dtype)
                 for _, rho in groups])


def sweeps(system, mon, x0, w, block):
    """Run block SOR sweeps with relaxation ``w`` under ``mon``; return the result.

    The sweep works on the correction d of B = B_base + d against the residual
    r_base of B_base, so float32 products err relative to d (see ``base.Residual``).
    Per block: one mat-vec of the row block per column (one skinny product per block
    was slower), the block's residual, then the exact block solve.
    """
    plan = BlockPlan(system, w, block)
    order, unorder = plan.order, plan.unorder
    base = start_from_emission(system, x0)
    rbaseT = system.residual(base).T[order]
    rhoT = system.rho.T[order]
    c = system.channels
    dT = np.zeros_like(rbaseT)
    dT32 = dT.astype(system.F.dtype)
    RT = rbaseT.copy()
    prod = np.empty((c, plan.k), dtype=system.F.dtype)
    steps = 0
    # RT is the residual seen during the sweep, an estimate that the monitor
    # confirms on the true residual before it accepts convergence.
    while not mon.done(base + dT[unorder].T, RT[unorder].T, steps, exact=False):
        if mon.restart is not None:
            base, rbaseT = base + dT[unorder].T, mon.restart.T[order]
            dT[:], dT32[:] = 0.0, 0.0
        for (s, e), inverses in zip(plan.bounds, plan.inverses):
            Fb, p = system.F.rows(s, e), prod[:, :e - s]
            for j in range(c):
                np.dot(Fb, dT32[j], out=p[j])
            rb = RT[:, s:e]
            np.subtract(rbaseT[:, s:e], dT[:, s:e], out=rb)
            rb += rhoT[:, s:e] * p
            rb32 = rb.astype(p.dtype)
            for g, invT in zip(plan.slices, inverses):
                dT[g, s:e] += rb32[g] @ invT
            dT32[:, s:e] = dT[:, s:e]
        system.matvecs += 1
        steps += system.n
    return mon.result(base + dT[unorder].T)


@solver("gauss_seidel")
def solve_gauss_seidel(system, mon, x0, block=None):
    """Block Gauss-Seidel from B = E (or ``x0``); ``block`` rows per dense product."""
    return sweeps(system, mon, x0, 1.0, block)
