"""What every solver shares: one tolerance rule, one result, one monitor.

Every method has the signature::

    solve_x(system, *, tol=1e-6, tol_mode="relative", maxiter=None, x0=None,
            reference=None, callback=None, fallback=..., **options) -> SolveResult

Tolerance: ``tol_mode="absolute"`` stops when max_i |r_i A_i| < tol (the report's
test); ``"relative"`` (default) when max_i |r_i A_i| < tol * max_i |E_i A_i|, which is
free of the scene's units. The monitor records the history, stops at ``maxiter``,
detects non-finite values, divergence and stagnation, and never lets NaN or inf out.
A method whose residual is updated rather than recomputed has its convergence
confirmed on the true residual E - G B before it may say "converged".
"""

from __future__ import annotations

import functools
import time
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
# An updated residual this far below the one last computed precisely is refreshed.
_REBASE = 1e-3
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
    """Drives the stopping test, the history and the safety checks of one solve.

    A method calls ``done(B, r, steps)`` once per iteration (or per batch of shots,
    with ``advance``). With ``exact=False`` (r was updated, or computed against a base
    iterate), the monitor computes E - G B in float64 to confirm a residual below the
    target, each time r has fallen 1000-fold since the last such check, and once
    before it declares stagnation; ``restart`` then holds that residual, and the
    method must continue from it.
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
        self.rebased = False
        self.restart = None
        self.info = None
        system.matvecs = 0

    def done(self, B, r, steps, *, exact=True, advance=1, copy=True) -> bool:
        """Record iterate B (residual r) and say whether the solve should stop.

        ``copy=False`` promises that the method will not modify B in place, so the
        best iterate is kept by reference.
        """
        self.restart = None
        self.completed = self.iteration
        err = self.history.record(B, r, steps, self.iteration)
        # r is computed from B, so a NaN or inf in either shows in max |r A|.
        if not np.isfinite(err):
            self.history.records.pop()
            self.info = BREAKDOWN if self.best_B is None else DIVERGED
            return True
        if self.base_err is None:
            self.base_err = err
        stalled = self.since_gain >= self.patience
        if not exact and (err <= self.threshold or err < _REBASE * self.base_err
                          or (stalled and not self.rebased)):
            # Confirm, or refresh the method's residual: float32 products have
            # drifted from E - G B, or limit it.
            self.restart = self.system.residual(B, precise=True)
            err = self.base_err = max_unshot_power(self.restart, self.system.area)
            self.history.records[-1]["max_rA_exact"] = err
            if stalled:
                self.rebased, self.since_gain = True, 0
        if err < self.best:
            self.best, self.best_B = err, np.array(B, dtype=np.float64, copy=copy)
            self.since_gain, self.rebased = 0, False
        self.since_gain += 1
        if self.callback is not None:
            start = time.perf_counter()
            try:
                self.callback(self.history.records[-1])
            except Cancelled:
                self.info = CANCELLED
                return True
            finally:
                # The caller's time (progress display) is not the solver's.
                self.history._paused += time.perf_counter() - start
        if err <= self.threshold:
            self.info = CONVERGED
        elif err > self.diverge * self.best:
            self.info = DIVERGED
        elif self.since_gain > self.patience and (exact or self.rebased):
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
    """r(B) = r_base - G (B - B_base), in the transposed (c, n) layout.

    The product acts on the correction only: the float32 product of F then errs
    relative to the correction, not to B, so the residual is not floored at float32
    precision times |B|. ``rebase`` takes the precise residual the monitor computed.
    """

    def __init__(self, system, BT):
        self.system = system
        self.rhoT = np.ascontiguousarray(system.rho.T)
        self.rebase(BT, system.residual(BT.T).T)

    def rebase(self, BT, rT):
        self.base, self.r = np.array(BT, dtype=np.float64), np.ascontiguousarray(rT)

    def apply(self, XT):
        """G X for X held transposed."""
        return XT - self.rhoT * self.system.FBT(XT)

    def __call__(self, BT):
        return self.r - self.apply(BT - self.base)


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


def solver(name, *, fallback=None, default_maxiter=None, diverge=_DIVERGENCE_FACTOR,
           patience=_PATIENCE):
    """Give a method body ``body(system, mon, x0, **options)`` the common signature.

    The wrapper checks solvability, answers B = 0 without emission, builds the
    ``Monitor`` and, if the method diverged, broke down or stagnated and ``fallback`` names
    another method, continues with that one from the best iterate (``result.fallback``).
    ``default_maxiter(n)`` replaces the monitor's default iteration limit.
    """
    def wrap(body):
        @functools.wraps(body)
        def run(system, *, tol=1e-6, tol_mode="relative", maxiter=None, x0=None,
                reference=None, callback=None, fallback=fallback, **options):
            check_solvable(system)
            if maxiter is None and default_maxiter is not None:
                maxiter = default_maxiter(system.n)
            mon = Monitor(system, name, tol=tol, tol_mode=tol_mode, maxiter=maxiter,
                          reference=reference, callback=callback, diverge=diverge,
                          patience=patience)
            if x0 is None and not system.E.any():
                mon.done(np.zeros_like(system.E), np.zeros_like(system.E), 0)
                return mon.result(np.zeros_like(system.E), CONVERGED,
                                  f"{name}: no emission, so B = 0 everywhere")
            result = body(system, mon, x0, **options)
            if fallback and result.info in (DIVERGED, BREAKDOWN, STAGNATED):
                result = _fall_back(result, system, fallback, tol=tol, tol_mode=tol_mode,
                                    maxiter=maxiter, reference=reference, callback=callback)
            return result
        run.method_name = name
        return run
    return wrap


def _fall_back(first, system, name, **kw):
    from . import METHODS  # the registry imports every method module
    second = METHODS[name](system, x0=first.B, fallback=None, **kw)
    last = first.history[-1] if first.history else {"seconds": 0.0, "steps": 0,
                                                     "iteration": 0}
    history = first.history + [
        dict(r, seconds=r["seconds"] + last["seconds"], steps=r["steps"] + last["steps"],
             iteration=r["iteration"] + last["iteration"] + 1, method=name)
        for r in second.history]
    return SolveResult(
        B=second.B, converged=second.converged, info=second.info,
        message=f"{first.message}; fell back to {name}: {second.message}",
        method=first.method, iterations=first.iterations + second.iterations,
        steps=first.steps + second.steps, seconds=first.seconds + second.seconds,
        history=history, matvecs=first.matvecs + second.matvecs, fallback=name,
        columns_solved=second.columns_solved)
