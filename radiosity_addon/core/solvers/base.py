"""What every solver shares: one tolerance rule, one result, one monitor.

Every method has the signature::

    solve_x(system, *, tol=1e-6, tol_mode="relative", maxiter=None, x0=None,
            reference=None, callback=None) -> SolveResult

Tolerance: ``tol_mode="absolute"`` stops when max_i |r_i A_i| < tol (the report's
test); ``"relative"`` (default) when max_i |r_i A_i| < tol * max_i |E_i A_i|, which is
free of the scene's units. The monitor records the history, stops at ``maxiter``,
detects non-finite values and divergence, and never lets NaN or inf out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..history import History, max_unshot_power

CONVERGED, MAXITER, BREAKDOWN, DIVERGED, CANCELLED = 0, 1, 2, 3, 4
INFO_TEXT = {CONVERGED: "converged", MAXITER: "reached the iteration limit",
             BREAKDOWN: "broke down", DIVERGED: "diverged", CANCELLED: "was cancelled"}

# A residual this many times above the smallest one seen means the iteration diverges.
_DIVERGENCE_FACTOR = 1e6


class SolveError(ValueError):
    """The system cannot be solved as posed (the message says why and what to change)."""


class Cancelled(Exception):
    """Raised by a progress callback to stop a solve or a form-factor pass."""


@dataclass
class SolveResult:
    """Outcome of a solve.

    Attributes
    ----------
    B : (n, c) float64
        Radiosity; always finite (the last finite iterate if the method failed).
    converged : bool
    info : int
        ``CONVERGED``, ``MAXITER``, ``BREAKDOWN``, ``DIVERGED`` or ``CANCELLED``.
    message : str
        One sentence a user can read.
    history : list of dict
        One record per iteration (see ``History``).
    """

    B: np.ndarray
    converged: bool
    info: int
    message: str
    method: str
    iterations: int
    steps: int
    seconds: float
    history: list = field(default_factory=list)
    matvecs: int = 0


class Monitor:
    """Drives the stopping test, the history and the safety checks of one solve."""

    def __init__(self, system, method, *, tol=1e-6, tol_mode="relative", maxiter=None,
                 reference=None, callback=None):
        if tol_mode not in ("relative", "absolute"):
            raise ValueError(f"tol_mode must be 'relative' or 'absolute', not {tol_mode!r}")
        if not tol > 0:
            raise ValueError("tol must be positive")
        self.system = system
        self.method = method
        scale = max_unshot_power(system.E, system.area) if tol_mode == "relative" else 1.0
        self.threshold = tol * scale
        self.maxiter = 10 * system.n + 1000 if maxiter is None else int(maxiter)
        self.history = History(system, reference)
        self.callback = callback
        self.iteration = 0
        self.best = np.inf
        self.last_good = None
        self.info = None
        system.matvecs = 0

    def done(self, B, r, steps) -> bool:
        """Record iterate B (residual r) and say whether the solve should stop."""
        if not (np.isfinite(B).all() and np.isfinite(r).all()):
            self.info = BREAKDOWN if self.last_good is None else DIVERGED
            return True
        err = self.history.record(B, r, steps, self.iteration)
        self.last_good = B.copy()
        if self.callback is not None:
            try:
                self.callback(self.history.records[-1])
            except Cancelled:
                self.info = CANCELLED
                return True
        if err <= self.threshold:
            self.info = CONVERGED
        elif err > _DIVERGENCE_FACTOR * self.best:
            self.info = DIVERGED
        elif self.iteration >= self.maxiter:
            self.info = MAXITER
        self.best = min(self.best, err)
        self.iteration += 1
        return self.info is not None

    def result(self, B=None, info=None, message=None) -> SolveResult:
        """The result; B defaults to the last finite iterate."""
        info = self.info if info is None else info
        if B is None or not np.isfinite(B).all():
            B = self.last_good if self.last_good is not None else self.system.E.copy()
        recs = self.history.to_list()
        steps = recs[-1]["steps"] if recs else 0
        if message is None:
            message = f"{self.method} {INFO_TEXT[info]} after {max(0, self.iteration - 1)} iterations"
            if recs:
                message += f" (max |r A| = {recs[-1]['max_rA']:.3g}, target {self.threshold:.3g})"
        return SolveResult(B=np.asarray(B, dtype=np.float64), converged=info == CONVERGED,
                           info=info, message=message, method=self.method,
                           iterations=max(0, self.iteration - 1), steps=steps,
                           seconds=self.history.elapsed(), history=recs,
                           matvecs=self.system.matvecs)


def start_from_emission(system, x0):
    """The report's start B = E, or a given guess (warm start)."""
    if x0 is None:
        return system.E.copy()
    B = np.array(x0, dtype=np.float64).reshape(system.E.shape)
    if not np.isfinite(B).all():
        raise ValueError("x0 contains NaN or inf")
    return B
