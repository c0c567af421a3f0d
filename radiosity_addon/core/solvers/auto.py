"""``method="auto"``: pick a method from n, rho_avg, density and the tolerance.

The rule comes from ``benchmarks/bench_solvers.py`` (numbers in docs/solvers.md): on
the report's scene (n = 992, cases A-F, rho_avg 0.24-0.89, densities 15-42 %) and at
every tolerance from 1e-1 to 1e-6, CG was the fastest method or within the noise of
the fastest, and its lead grows with rho_avg (iterations ~ 1 / sqrt(1 - rho) against
1 / (1 - rho) for Gauss-Seidel); it needs only products with F, so it suits sparse
storage too, and it falls back to Gauss-Seidel if it breaks down. The LU solve is
exact and needs no reciprocity; alone on the machine it cost 0.2 ms at n = 62 (CG
0.3 ms), but from n ~ 200 it was 10-50 times slower than CG.
"""

from __future__ import annotations

import numpy as np

# Largest n solved directly: LU and CG cost about the same (< 1 ms) up to here.
DIRECT_MAX_N = 100


def choose_method(system, tol, tol_mode="relative"):
    """Return ``(method name, reason)`` for solving ``system`` to ``tol``.

    The reason is one line for the UI, e.g. ``"direct: n=150 is small"``.
    """
    n = system.n
    if n <= DIRECT_MAX_N:
        return "direct", f"direct: n={n} is small (LU up to n={DIRECT_MAX_N} is exact and fast)"
    rho_avg = float(np.max(system.rho_avg())) if system.channels else 0.0
    density = float(getattr(system.F, "density", 1.0))
    return "cg", (f"cg: n={n}, rho_avg={rho_avg:.2f}, density {density:.0%}, tol {tol:g}: "
                  "CG was fastest or as fast as any method at every reflectivity and "
                  "tolerance measured")
