"""Convergence histories: error against run time, recorded outside the timed work."""

from __future__ import annotations

import time
from contextlib import contextmanager

import numpy as np


def max_unshot_power(r, area):
    """max_i |r_i A_i| over patches and channels: the report's stopping measure."""
    return float(np.max(np.abs(r) * area[:, None])) if r.size else 0.0


def error_norms(B, reference, E, area):
    """RMS error (area-weighted) and Gortler error of B against a reference solution."""
    d = reference - B
    rms = float(np.sqrt((area[:, None] * d * d).sum() / (area.sum() * d.shape[1])))
    denom = np.linalg.norm(reference - E)
    gortler = float(np.linalg.norm(d) / denom) if denom > 0 else float(np.linalg.norm(d))
    return rms, gortler


class History:
    """One record per iteration: seconds, steps, max |r_i A_i|, L2 residual [, RMS, Gortler].

    The clock runs only while the solver works: the time spent here computing norms
    is excluded (``pause``), as in the report, so ``seconds`` is the solver's own time.
    """

    def __init__(self, system, reference=None):
        self.system = system
        self.reference = reference
        self.records = []
        self._t0 = time.perf_counter()
        self._paused = 0.0

    def elapsed(self) -> float:
        return time.perf_counter() - self._t0 - self._paused

    def record(self, B, r, steps, iteration):
        """Append a record for iterate B with residual r; return max |r_i A_i|."""
        seconds = self.elapsed()
        with self.paused():
            area = self.system.area
            rec = {"iteration": int(iteration), "seconds": seconds, "steps": int(steps),
                   "max_rA": max_unshot_power(r, area),
                   "l2": float(np.sqrt(np.sum(r * r) / r.shape[1]))}
            if self.reference is not None:
                rec["rms"], rec["gortler"] = error_norms(B, self.reference, self.system.E,
                                                         area)
            self.records.append(rec)
        return rec["max_rA"]

    @contextmanager
    def paused(self):
        """Leave the time spent inside the block (a progress display) off the clock."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self._paused += time.perf_counter() - start

    def last(self) -> dict:
        """The latest record (a method may add fields to it)."""
        return self.records[-1]

    def drop_last(self):
        """Forget the latest record (one whose values were not finite)."""
        self.records.pop()

    def column(self, key):
        return np.array([r.get(key, np.nan) for r in self.records], dtype=np.float64)

    def to_list(self):
        return [dict(r) for r in self.records]


def level_record(level, seconds, patches, estimate, *, level_seconds=None,
                 predicted_seconds=None, checked=None):
    """One point of a refined bake's error-against-time history: after refinement level
    ``level``, ``seconds`` since the bake began, its ``patches``, and the bake's own
    ``estimate`` of its error (a dict with ``total``, ``noise`` and ``discretisation``,
    relative RMS at the corners; ``discretisation`` None before a second level).
    ``level_seconds`` is what the level itself took and ``predicted_seconds`` what the
    level before predicted it would take (None at level 0), so the prediction that
    stops a bake at its time budget can be checked. ``checked`` is the level's own
    estimate (``pipeline.one_level_estimate``'s total) where it was taken, None where
    not."""
    return {"level": int(level), "seconds": float(seconds), "patches": int(patches),
            "estimated_error": estimate["total"], "noise": estimate["noise"],
            "discretisation": estimate["discretisation"],
            "level_seconds": None if level_seconds is None else float(level_seconds),
            "predicted_seconds": None if predicted_seconds is None else
            float(predicted_seconds),
            "checked_error": None if checked is None else float(checked)}
