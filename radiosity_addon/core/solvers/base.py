"""What every solver shares: one tolerance rule, one result, one monitor.

Every method is reached through one signature (``registry.solve``)::

    solve(system, method, *, tol=1e-6, tol_mode="relative", maxiter=None, x0=None,
          reference=None, callback=None, fallback="default", reduce=True,
          **options) -> SolveResult

Tolerance: ``tol_mode="absolute"`` stops when max_i |r_i A_i| < tol (the report's
test); ``"relative"`` (default) when max_i |r_i A_i| < tol * max_i |E_i A_i|, which is
free of the scene's units. The monitor records the history, stops at ``maxiter``,
detects non-finite values, divergence and stagnation, and never lets NaN or inf out.
A method whose residual is updated rather than recomputed has its convergence
confirmed on the true residual E - G B before it may say "converged".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..history import History, max_unshot_power

CONVERGED, MAXITER, BREAKDOWN, DIVERGED, CANCELLED, STAGNATED = 0, 1, 2, 3, 4, 5
INFO_TEXT = {CONVERGED: "converged", MAXITER: "reached the iteration limit",
             BREAKDOWN: "broke down", DIVERGED: "diverged", CANCELLED: "was cancelled",
             STAGNATED: "stagnated (no progress: the residual is at the precision of "
                        "the stored form factors, or the system is nearly singular)"}

# A residual this many times above the smallest one seen means the iteration diverges.
_DIVERGENCE_FACTOR = 1e6
# An updated residual this far below the one last computed precisely is refreshed,
# or sooner after few iterations: float32 products move the updated residual from
# the true one by at most about _DRIFT of the base per iteration (float32 rounding
# times a row's terms), so after k iterations it holds down to k * _DRIFT of it.
_REBASE = 1e-3
_DRIFT = 1e-5
# No new best residual over this many records means stagnation.
_PATIENCE = 200
# Iteration limit of the general methods unless a method or the caller sets one.
_MAXITER = 20000
# Spectral radius of diag(rho) F at or above this is treated as singular.
_SINGULAR = 1.0 - 1e-6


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
        Radiosity; always finite (the best finite iterate if the method failed).
    converged : bool
        True only if max |r_i A_i| of the returned B met the tolerance.
    info : int
        ``CONVERGED``, ``MAXITER``, ``BREAKDOWN``, ``DIVERGED``, ``CANCELLED`` or
        ``STAGNATED``.
    message : str
        One sentence a user can read.
    history : list of dict
        One record per iteration (see ``History``).
    fallback : str or None
        The method taken over after this one diverged or broke down.
    columns_solved : int
        Columns actually iterated (fewer than ``B.shape[1]`` when proportional
        columns were solved once and scaled).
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
    fallback: str = None
    columns_solved: int = 0


class Monitor:
    """Drives the stopping test, the history, the safety checks and the restarts of
    one solve.

    A method calls ``done(B, r, steps)`` once per iteration when r = E - G B was
    computed from B, or ``track(iterate, steps)`` when its residual is an estimate
    (updated, or computed against a base iterate, in float32 products). ``iterate``
    has ``B`` and ``r`` (n, c) and ``rebase(B, r)``. The monitor computes E - G B in
    float64 to confirm a residual below the target, each time r has fallen below
    1e-3 of the last such check's (k * 1e-5 of it when only k < 100 iterations have
    passed since), and once before it declares stagnation, and hands it
    to ``iterate.rebase``; ``refreshed`` then tells the method (CG restarts its
    directions). Each call may stand for ``advance`` iterations (batches of shots).
    """

    def __init__(self, system, method, *, tol=1e-6, tol_mode="relative", maxiter=None,
                 reference=None, callback=None, diverge=_DIVERGENCE_FACTOR,
                 patience=_PATIENCE):
        if tol_mode not in ("relative", "absolute"):
            raise ValueError(f"tol_mode must be 'relative' or 'absolute', not {tol_mode!r}")
        if not tol > 0:
            raise ValueError("tol must be positive")
        self.system = system
        self.method = method
        scale = max_unshot_power(system.E, system.area) if tol_mode == "relative" else 1.0
        self.threshold = tol * scale
        self.maxiter = _MAXITER if maxiter is None else int(maxiter)
        self.history = History(system, reference)
        self.callback = callback
        self.diverge = diverge
        self.patience = patience
        self.iteration = self.completed = 0
        self.unit = "iterations"
        self.best = np.inf
        self.best_B = None
        self.since_gain = 0
        self.base_err = None
        self.base_iteration = 0
        self.rebased = False
        self.refreshed = False
        self.info = None
        system.matvecs = 0

    def done(self, B, r, steps, *, advance=1, copy=True) -> bool:
        """Record iterate B with its exact residual r; say whether the solve should stop.

        ``copy=False`` promises that the method will not modify B in place, so the
        best iterate is kept by reference.
        """
        return self._step(B, r, steps, None, advance, copy)

    def track(self, iterate, steps, *, advance=1, copy=True) -> bool:
        """As ``done`` for an iterate whose residual is an estimate (see the class)."""
        return self._step(iterate.B, iterate.r, steps, iterate, advance, copy)

    def _step(self, B, r, steps, iterate, advance, copy):
        self.refreshed = False
        self.completed = self.iteration
        err = self.history.record(B, r, steps, self.iteration)
        # r is computed from B, so a NaN or inf in either shows in max |r A|.
        if not np.isfinite(err):
            self.history.drop_last()
            self.info = BREAKDOWN if self.best_B is None else DIVERGED
            return True
        if self.base_err is None:
            self.base_err = err
        stalled = self.since_gain >= self.patience
        drift = min(_REBASE, _DRIFT * (self.iteration - self.base_iteration))
        if iterate is not None and (err <= self.threshold or err < drift * self.base_err
                                    or (stalled and not self.rebased)):
            # Confirm, or refresh the method's residual: float32 products have
            # drifted from E - G B, or limit it.
            precise = self.system.residual(B, precise=True)
            err = self.base_err = max_unshot_power(precise, self.system.area)
            self.base_iteration = self.iteration
            self.history.last()["max_rA_exact"] = err
            iterate.rebase(B, precise)
            self.refreshed = True
            if stalled:
                self.rebased, self.since_gain = True, 0
        if err < self.best:
            self.best, self.best_B = err, np.array(B, dtype=np.float64, copy=copy)
            self.since_gain, self.rebased = 0, False
        self.since_gain += 1
        if self.callback is not None:
            # The caller's time (progress display) is not the solver's.
            with self.history.paused():
                try:
                    self.callback(self.history.last())
                except Cancelled:
                    self.info = CANCELLED
                    return True
        if err <= self.threshold:
            self.info = CONVERGED
        elif err > self.diverge * self.best:
            self.info = DIVERGED
        elif self.since_gain > self.patience and (iterate is None or self.rebased):
            self.info = STAGNATED
        elif self.iteration >= self.maxiter:
            self.info = MAXITER
        self.iteration += advance
        return self.info is not None

    def result(self, B=None, info=None, message=None) -> SolveResult:
        """The result: B when converged, else the best finite iterate seen."""
        info = self.info if info is None else info
        if info != CONVERGED or B is None or not np.isfinite(B).all():
            B = self.best_B if self.best_B is not None else self.system.E.copy()
        recs = self.history.to_list()
        steps = recs[-1]["steps"] if recs else 0
        iterations = self.completed
        if message is None:
            message = f"{self.method} {INFO_TEXT[info]} after {iterations} {self.unit}"
            if recs:
                message += f" (max |r A| = {self.best:.3g}, target {self.threshold:.3g})"
        return SolveResult(B=np.array(B, dtype=np.float64), converged=info == CONVERGED,
                           info=info, message=message, method=self.method,
                           iterations=iterations, steps=steps,
                           seconds=self.history.elapsed(), history=recs,
                           matvecs=self.system.matvecs,
                           columns_solved=self.system.channels)


def start_from_emission(system, x0):
    """The report's start B = E, or a given guess (warm start)."""
    if x0 is None:
        return system.E.copy()
    B = np.array(x0, dtype=np.float64).reshape(system.E.shape)
    if not np.isfinite(B).all():
        raise ValueError("x0 contains NaN or inf")
    return B


class Residual:
    """An iterate B and its residual r = r_base - G (B - B_base), held transposed
    (``BT``, ``rT``: (c, n)): the iterate ``Monitor.track`` takes.

    The product acts on the correction only: the float32 product of F then errs
    relative to the correction, not to B, so the residual is not floored at float32
    precision times |B|. ``rebase`` takes the precise residual the monitor computed.
    """

    def __init__(self, system, BT):
        self.system = system
        self.rhoT = np.ascontiguousarray(system.rho.T)
        self.rebase(BT.T, system.residual(BT.T))

    @property
    def B(self):
        return self.BT.T

    @property
    def r(self):
        return self.rT.T

    def rebase(self, B, r):
        self.BT = self.base = np.array(B.T, dtype=np.float64)
        self.rT = self.rbase = np.ascontiguousarray(r.T)

    def apply(self, XT):
        """G X for X held transposed."""
        return XT - self.rhoT * self.system.FBT(XT)

    def update(self, BT):
        """Move to iterate BT; its residual from the base's."""
        self.BT = BT
        self.rT = self.rbase - self.apply(BT - self.base)


def check_solvable(system):
    """Raise ``SolveError`` if light can circulate forever (spectral radius >= 1).

    Gerschgorin clears the common case (every rho_i s_i < 1, s the row sums). Otherwise
    a few power steps give Collatz-Wielandt lower bounds min (M x)_i / x_i <= rho(M)
    of M = diag(rho) F, started on the patches with rho_i s_i >= 1.
    """
    if getattr(system, "_solvable", False):
        return
    t = system.rho * system.row_sums()[:, None]
    if t.size and t.max() >= _SINGULAR:
        x = (t >= _SINGULAR).astype(np.float64)
        for _ in range(30):
            y = system.rho * system.FB(x)
            pos = x > 0
            bound = np.where(pos, y, np.inf) / np.where(pos, x, 1.0)
            lower = np.where(pos.any(axis=0), bound.min(axis=0), 0.0)
            if (lower >= _SINGULAR).any():
                raise SolveError(_singular_message(system, t, int(np.argmax(lower))))
            x = y / np.maximum(y.max(axis=0), 1e-300)
    system._solvable = True


def _singular_message(system, t, c):
    s = system.row_sums()
    if s.max() > 1.0 + 1e-6:
        return (f"the system has no physical solution: form-factor row sums reach "
                f"{s.max():.4f} and reflectivities {system.rho[:, c].max():.4f}, so light "
                f"grows with every bounce (column {c}); build the system with "
                f"normalise_rows=True or lower the reflectivity")
    count = int((t[:, c] >= _SINGULAR).sum())
    return (f"the system is singular: {count} patch(es) with reflectivity 1 (column {c}) "
            "reflect all the light they receive and none of it can leave (a closed "
            "room); lower the reflectivity below 1, e.g. to 0.99")
