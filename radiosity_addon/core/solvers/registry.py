"""The methods, each registered with a fixed number, and the one entry point ``solve``.

A method module writes its body, ``body(system, mon, x0, **options) -> SolveResult``,
and registers it::

    @register("cg", 5, label="CG", fallback="gauss_seidel")
    def solve_cg(system, mon, x0, precondition=True): ...

``number`` is the method's bit in the Compare choices that Blender saves in .blend
files (``1 << number``): it is given once and never reused, so adding a method leaves
saved choices as they were. ``METHODS`` lists the methods in that order. Calling a
method, ``METHODS[name](system, ...)``, is ``solve(system, name, ...)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .auto import choose_method
from .base import (BREAKDOWN, CONVERGED, DIVERGED, STAGNATED, Monitor, SolveResult,
                   check_solvable)
from .columns import follows, reduce_columns

#: name -> Method, in the order of the methods' numbers.
METHODS = {}


@dataclass(frozen=True)
class Method:
    """A registered solver: its body and what ``solve`` needs to run it."""

    name: str
    number: int
    label: str
    body: Callable = field(repr=False)
    fallback: str = None
    default_maxiter: Callable = None
    monitor: dict = field(default_factory=dict)

    @property
    def flag(self) -> int:
        """The method's bit in a set of methods (Blender's ENUM_FLAG items)."""
        return 1 << self.number

    def enum_item(self):
        """(identifier, name, description, number) of the Compare choice."""
        return (self.name, self.label, f"Include {self.label} in the comparison", self.flag)

    def __call__(self, system, **kw):
        return solve(system, self.name, **kw)


def register(name, number, *, label, fallback=None, default_maxiter=None, diverge=None,
             patience=None):
    """Register ``body`` as method ``name`` with the fixed ``number`` (see the module).

    ``fallback`` names the method that continues from the best iterate if this one
    diverges, breaks down or stagnates; ``default_maxiter(n)`` replaces the monitor's
    iteration limit; ``diverge`` and ``patience`` the monitor's divergence factor and
    stagnation patience.
    """
    def wrap(body):
        taken = {m.number: m.name for m in METHODS.values()}
        if name in METHODS or number in taken:
            raise ValueError(f"method {name!r} or number {number} is already registered")
        options = {k: v for k, v in (("diverge", diverge), ("patience", patience))
                   if v is not None}
        method = Method(name, int(number), label, body, fallback, default_maxiter, options)
        ordered = sorted([*METHODS.values(), method], key=lambda m: m.number)
        METHODS.clear()
        METHODS.update((m.name, m) for m in ordered)
        return method
    return wrap


def solve(system, method="auto", *, tol=1e-6, tol_mode="relative", maxiter=None, x0=None,
          reference=None, callback=None, fallback="default", reduce=True, **options):
    """Solve ``system`` with the named method (see ``METHODS``, or ``"auto"``).

    Parameters
    ----------
    tol, tol_mode
        Stop when max_i |r_i A_i| < tol (``"absolute"``) or < tol * max_i |E_i A_i|
        (``"relative"``).
    maxiter : int, optional
        Iteration (shot) limit; default the method's own.
    x0 : (n, c), optional
        Starting guess (warm start).
    reference : (n, c), optional
        Converged solution: the history then records RMS and Gortler errors.
    callback : callable, optional
        Called with each history record; may raise ``Cancelled``.
    fallback : str or None
        Method that takes over from the best iterate if this one diverges, breaks down
        or stagnates; ``"default"``: the method's own, None: none.
    reduce : bool
        Columns proportional to another column with the same reflectivity are not
        iterated but scaled from it (with an ``x0`` only if its columns are in the
        same proportions); ``result.columns_solved`` tells how many were.
    **options
        The method's own options (e.g. ``w`` of SOR, ``block`` of Gauss-Seidel).
    """
    reason = None
    if method == "auto":
        method, reason = choose_method(system, tol)
    chosen = _lookup(method)
    if fallback == "default":
        fallback = chosen.fallback
    elif fallback is not None:
        _lookup(fallback)
    kw = dict(tol=tol, tol_mode=tol_mode, maxiter=maxiter, callback=callback,
              fallback=fallback, options=options)
    reps, S = reduce_columns(system)
    if (not reduce or len(reps) == system.channels
            or (x0 is not None and not follows(x0, reps, S))):
        result = _run(chosen, system, x0=x0, reference=reference, **kw)
    else:
        if reference is not None:
            reference = np.asarray(reference)[:, reps]
        result = _run(chosen, system.subsystem(reps),
                      x0=None if x0 is None else np.asarray(x0)[:, reps],
                      reference=reference, **kw)
        result.B = result.B @ S
        result.message += f" ({system.channels} columns solved as {len(reps)})"
    if reason is not None:
        result.message = f"auto chose {reason}. {result.message}"
    return result


def _lookup(name):
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; choose one of "
                         f"{', '.join(METHODS)} or 'auto'") from None


def _run(method, system, *, tol, tol_mode, maxiter, x0, reference, callback, fallback,
         options):
    """One method on ``system`` under a monitor, then its fallback if it failed."""
    check_solvable(system)
    limit = maxiter
    if limit is None and method.default_maxiter is not None:
        limit = method.default_maxiter(system.n)
    mon = Monitor(system, method.name, tol=tol, tol_mode=tol_mode, maxiter=limit,
                  reference=reference, callback=callback, **method.monitor)
    if x0 is None and not system.E.any():
        zero = np.zeros_like(system.E)
        mon.done(zero, zero, 0)
        return mon.result(zero, CONVERGED, f"{method.name}: no emission, so B = 0 everywhere")
    result = method.body(system, mon, x0, **options)
    if fallback and result.info in (DIVERGED, BREAKDOWN, STAGNATED):
        second = _run(METHODS[fallback], system, tol=tol, tol_mode=tol_mode,
                      maxiter=maxiter, x0=result.B, reference=reference, callback=callback,
                      fallback=None, options={})
        result = _joined(result, second)
    return result


def _joined(first, second):
    """The result of ``first`` continued by its fallback ``second``: one history."""
    last = first.history[-1] if first.history else {"seconds": 0.0, "steps": 0,
                                                     "iteration": 0}
    history = first.history + [
        dict(r, seconds=r["seconds"] + last["seconds"], steps=r["steps"] + last["steps"],
             iteration=r["iteration"] + last["iteration"] + 1, method=second.method)
        for r in second.history]
    return SolveResult(
        B=second.B, converged=second.converged, info=second.info,
        message=f"{first.message}; fell back to {second.method}: {second.message}",
        method=first.method, iterations=first.iterations + second.iterations,
        steps=first.steps + second.steps, seconds=first.seconds + second.seconds,
        history=history, matvecs=first.matvecs + second.matvecs, fallback=second.method,
        columns_solved=second.columns_solved)
