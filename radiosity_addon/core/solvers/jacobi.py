"""Jacobi iteration: B <- E + diag(rho) F B, one mat-vec per sweep of n steps."""

from __future__ import annotations

from .base import Residual, solver, start_from_emission


@solver("jacobi")
def solve_jacobi(system, mon, x0):
    """Jacobi iteration from B = E (or ``x0``); see ``base`` for the common signature."""
    B = start_from_emission(system, x0)
    residual = Residual(system, B)
    r = residual.r
    steps = 0
    while not mon.done(B, r, steps, exact=False):
        if mon.restart is not None:
            residual.rebase(B, mon.restart)
            r = mon.restart
        # Jacobi's update is the residual itself: B + r = E + rho F B.
        B = B + r
        r = residual(B)
        steps += system.n
    return mon.result(B)
