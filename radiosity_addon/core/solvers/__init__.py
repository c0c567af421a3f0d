"""Iterative and direct solvers of the radiosity system, all with one signature.

``solve(system, method=...)`` dispatches by name (``"auto"`` asks ``choose_method``)
and solves proportional columns once; ``METHODS`` lists what exists.
"""

import numpy as np

from .auto import choose_method
from .base import (BREAKDOWN, CANCELLED, CONVERGED, DIVERGED, INFO_TEXT, MAXITER, STAGNATED,
                   Cancelled, SolveError, SolveResult)
from .cg import solve_cg
from .chebyshev import solve_chebyshev, solve_chebyshev_est
from .columns import reduce_columns
from .direct import solve_direct
from .feda import solve_feda
from .gauss_seidel import solve_gauss_seidel
from .jacobi import solve_jacobi
from .progressive import solve_progressive
from .sor import solve_sor

METHODS = {
    "jacobi": solve_jacobi,
    "gauss_seidel": solve_gauss_seidel,
    "sor": solve_sor,
    "progressive": solve_progressive,
    "feda": solve_feda,
    "cg": solve_cg,
    "chebyshev": solve_chebyshev,
    "chebyshev_est": solve_chebyshev_est,
    "direct": solve_direct,
}


def solve(system, method="auto", *, reduce=True, **kw):
    """Solve ``system`` with the named method (see ``METHODS``, or ``"auto"``).

    With ``reduce`` (and no ``x0``), columns proportional to another column with the
    same reflectivity are not iterated but scaled from it; ``result.columns_solved``
    tells how many were. Keyword arguments go to the method.
    """
    reason = None
    if method == "auto":
        method, reason = choose_method(system, kw.get("tol", 1e-6))
    try:
        fn = METHODS[method]
    except KeyError:
        raise ValueError(f"unknown method {method!r}; choose one of "
                         f"{', '.join(METHODS)} or 'auto'") from None
    reps, S = reduce_columns(system)
    if not reduce or kw.get("x0") is not None or len(reps) == system.channels:
        result = fn(system, **kw)
    else:
        if kw.get("reference") is not None:
            kw["reference"] = np.asarray(kw["reference"])[:, reps]
        result = fn(system.subsystem(reps), **kw)
        result.B = result.B @ S
        result.message += f" ({system.channels} columns solved as {len(reps)})"
    if reason is not None:
        result.message = f"auto chose {reason}. {result.message}"
    return result


__all__ = ["solve", "choose_method", "METHODS", "SolveResult", "SolveError", "Cancelled",
           "CONVERGED", "MAXITER", "BREAKDOWN", "DIVERGED", "CANCELLED", "STAGNATED",
           "INFO_TEXT"]
