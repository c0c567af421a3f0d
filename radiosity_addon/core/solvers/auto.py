"""``method="auto"``: pick a method from n, rho_avg, density and the tolerance.

The thresholds come from ``benchmarks/bench_solvers.py`` (see docs/solvers.md).
"""

from __future__ import annotations

import numpy as np

# Direct LU costs ~n^3/3 flops once; below this n it beats the iterative methods
# at every reflectivity measured.
DIRECT_MAX_N = 1500
# Tolerances at least this loose are met by a few shots of progressive refinement.
LOOSE_TOL = 1e-1
# Above this rho_avg, Chebyshev's O(1 / sqrt(1 - rho)) beats Gauss-Seidel's O(1 / (1 - rho)).
HIGH_RHO = 0.6


def choose_method(system, tol, tol_mode="relative"):
    """Return ``(method name, reason)`` for solving ``system`` to ``tol``."""
    n = system.n
    rho_avg = float(np.max(system.rho_avg())) if system.channels else 0.0
    if n <= DIRECT_MAX_N:
        return "direct", f"direct: n={n} is small (LU below n={DIRECT_MAX_N} is fastest)"
    if tol_mode == "relative" and tol >= LOOSE_TOL:
        return "progressive", (f"progressive: tolerance {tol:g} is loose, a few shots "
                               "reach it")
    if rho_avg > HIGH_RHO:
        return "chebyshev_est", (f"chebyshev_est: rho_avg={rho_avg:.2f} is high, Chebyshev "
                                 "needs O(1/sqrt(1-rho)) iterations")
    density = getattr(system.F, "density", 1.0)
    return "gauss_seidel", (f"gauss_seidel: rho_avg={rho_avg:.2f} is low (density "
                            f"{density:.0%}), a sweep costs one mat-vec and few are needed")
