"""Gauss-Seidel and SOR by blocks of rows: a sweep costs about one mat-vec.

Rows are taken ``block`` at a time. For block b the residual of the latest iterate,
r_b = E_b - B_b + rho_b (F_b,: B), comes from one mat-vec of the (k, n) row block per
column, and B_b += w r_b / (1 - rho_b F_bb,diag): Gauss-Seidel between blocks, Jacobi
within a block. This is a regular splitting of the M-matrix G, so it converges
whenever Jacobi does, and it takes F_ii != 0 (concave patches) into account. Solving
each diagonal block exactly instead saved 0-3 % of the sweeps at k <= 128 on the
report's scene (docs/solvers.md) but cost c inverses of k x k per block and their
memory traffic, more than it saved. The state is kept transposed, (c, n), so that
each column is a contiguous vector for the block mat-vecs.
"""

from __future__ import annotations

import numpy as np

from .base import solver, start_from_emission

# Rows per block: fewer blocks cost less Python overhead, smaller ones converge like
# point Gauss-Seidel; 128 balanced the two (docs/solvers.md).
BLOCK = 128


def block_size(n, block=None):
    """The block size for n rows: ``block`` if given, else min(BLOCK, max(8, n // 8))."""
    return int(block) if block else min(BLOCK, max(8, n // 8))


def sweeps(system, mon, x0, w, block):
    """Run block SOR sweeps with relaxation ``w`` under ``mon``; return the result.

    The sweep works on the correction d of B = B_base + d against the residual
    r_base of B_base, so float32 products err relative to d (see ``base.Residual``).
    Each block's views are made once and every operation writes into them: at
    n ~ 1000 the sweep's cost is its number of NumPy calls.
    """
    n, c = system.n, system.channels
    k = block_size(n, block)
    rhoT = np.ascontiguousarray(system.rho.T)
    scaleT = w / (1.0 - rhoT * system.F.diagonal())
    base = start_from_emission(system, x0)
    rbaseT = system.residual(base).T.copy()
    dT = np.zeros_like(rbaseT)
    dT32 = dT.astype(system.F.dtype)
    RT = rbaseT.copy()
    prod = np.empty((c, k), dtype=system.F.dtype)
    tmp = np.empty((c, k))
    # Dense storage gives row blocks as views; other storage builds them per sweep
    # rather than holding a dense copy of F.
    keep = system.F.storage == "dense"
    blocks = []
    for s in range(0, n, k):
        e, m = min(n, s + k), min(n, s + k) - s
        blocks.append(((s, e), system.F.rows(s, e) if keep else None,
                       list(zip(dT32, prod[:, :m])), prod[:, :m],
                       RT[:, s:e], rbaseT[:, s:e], dT[:, s:e], rhoT[:, s:e],
                       scaleT[:, s:e], dT32[:, s:e], tmp[:, :m]))
    steps = 0
    # RT is the residual seen during the sweep, an estimate that the monitor
    # confirms on the true residual before it accepts convergence.
    while not mon.done(base + dT.T, RT.T, steps, exact=False, copy=False):
        if mon.restart is not None:
            base = base + dT.T
            rbaseT[:] = mon.restart.T
            dT[:], dT32[:] = 0.0, 0.0
        for (s, e), Fb, columns, p, r, rbase, d, rho, scale, d32, t in blocks:
            Fb = system.F.rows(s, e) if Fb is None else Fb
            for x, pj in columns:
                np.dot(Fb, x, out=pj)
            np.multiply(rho, p, out=t)
            np.subtract(rbase, d, out=r)
            r += t
            np.multiply(scale, r, out=t)
            d += t
            d32[...] = d
        system.matvecs += 1
        steps += n
    return mon.result(base + dT.T)


@solver("gauss_seidel")
def solve_gauss_seidel(system, mon, x0, block=None):
    """Block Gauss-Seidel from B = E (or ``x0``); ``block`` rows per block mat-vec."""
    return sweeps(system, mon, x0, 1.0, block)
