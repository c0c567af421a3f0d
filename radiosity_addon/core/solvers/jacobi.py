"""Jacobi iteration: B <- E + diag(rho) F B, one mat-vec per sweep of n steps."""

from __future__ import annotations

from .base import Residual, solver, start_from_emission


@solver("jacobi")
def solve_jacobi(system, mon, x0):
    """Jacobi iteration from B = E (or ``x0``); see ``base`` for the common signature."""
    BT = start_from_emission(system, x0).T.copy()
    residual = Residual(system, BT)
    rT = residual.r
    steps = 0
    while not mon.done(BT.T, rT.T, steps, exact=False, copy=False):
        if mon.restart is not None:
            rT = mon.restart.T.copy()
            residual.rebase(BT, rT)
        # Jacobi's update is the residual itself: B + r = E + rho F B.
        BT = BT + rT
        rT = residual(BT)
        steps += system.n
    return mon.result(BT.T)
