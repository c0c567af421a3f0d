"""Jacobi iteration: B <- E + diag(rho) F B, one mat-vec per sweep of n steps."""

from __future__ import annotations

from .base import Monitor, start_from_emission


def solve_jacobi(system, *, tol=1e-6, tol_mode="relative", maxiter=None, x0=None,
                 reference=None, callback=None):
    """Jacobi iteration from B = E (or ``x0``); see ``base`` for the common signature."""
    mon = Monitor(system, "jacobi", tol=tol, tol_mode=tol_mode, maxiter=maxiter,
                  reference=reference, callback=callback)
    B = start_from_emission(system, x0)
    r = system.residual(B)
    steps = 0
    while not mon.done(B, r, steps):
        # Jacobi's update is the residual itself: B + r = E + rho F B.
        B = B + r
        r = system.residual(B)
        steps += system.n
    return mon.result(B)
