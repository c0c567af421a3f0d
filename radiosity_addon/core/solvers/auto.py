"""``method="auto"``: pick a method from n, rho_avg, density and the tolerance.

The rule comes from ``benchmarks/bench_solvers.py`` (numbers in docs/solvers.md): on
the report's scene (n = 992, cases A-F, rho_avg 0.24-0.89, densities 15-42 %) and at
every tolerance from 1e-1 to 1e-6, CG was the fastest method or within the noise of
the fastest, and its lead grows with rho_avg (iterations ~ 1 / sqrt(1 - rho) against
1 / (1 - rho) for Gauss-Seidel); it needs only products with F, so it suits sparse
storage too, and it falls back to Gauss-Seidel if it breaks down. The LU solve costs
~n^3 / 3 flops and lost to CG from n ~ 300 on; below ``DIRECT_MAX_N`` it is exact for
a few milliseconds.
"""

from __future__ import annotations

import numpy as np

# Largest n solved directly (LU of n = 200: ~2 ms; CG and LU were even around there).
DIRECT_MAX_N = 200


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
