"""Iterative and direct solvers of the radiosity system, all with one signature.

``solve(system, method=...)`` dispatches by name; ``METHODS`` lists what exists.
"""

from .base import (BREAKDOWN, CANCELLED, CONVERGED, DIVERGED, MAXITER, Cancelled,
                   SolveError, SolveResult)
from .jacobi import solve_jacobi

METHODS = {
    "jacobi": solve_jacobi,
}


def solve(system, method="jacobi", **kw):
    """Solve ``system`` with the named method (see ``METHODS``)."""
    try:
        fn = METHODS[method]
    except KeyError:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}") from None
    return fn(system, **kw)


__all__ = ["solve", "METHODS", "SolveResult", "SolveError", "Cancelled", "CONVERGED",
           "MAXITER", "BREAKDOWN", "DIVERGED", "CANCELLED"]
