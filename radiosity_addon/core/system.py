"""The radiosity system G B = E with G = I - diag(rho) F, for several channels at once."""

from __future__ import annotations

import numpy as np

from .matrix import DenseMatrix


class RadiositySystem:
    """B = E + diag(rho) F B for every column (colour channel or frame) of E.

    Parameters
    ----------
    F : FormFactors, a matrix of ``matrix.py``, or an (n, n) ndarray
        Form factors; ``self.F`` is always the ``matrix.py`` interface.
    rho : (n, c) float
        Reflectivity per patch and column.
    E : (n, c) float
        Emitted radiosity per patch and column.
    area : (n,) float
        Patch areas (for the stopping test and the error norms).
    """

    def __init__(self, F, rho, E, area):
        if isinstance(F, np.ndarray):
            F = DenseMatrix(F)
        self.F = getattr(F, "matrix", F)
        self.rho = np.atleast_2d(np.asarray(rho, dtype=np.float64).T).T
        self.E = np.atleast_2d(np.asarray(E, dtype=np.float64).T).T
        self.area = np.asarray(area, dtype=np.float64).reshape(-1)
        n = len(self.area)
        if self.E.shape[0] != n or self.rho.shape[0] != n:
            raise ValueError(f"rho {self.rho.shape} and E {self.E.shape} must have {n} rows")
        if self.rho.shape[1] != self.E.shape[1]:
            self.rho = np.broadcast_to(self.rho, self.E.shape).copy()
        self.matvecs = 0

    @property
    def n(self) -> int:
        return len(self.area)

    @property
    def channels(self) -> int:
        return self.E.shape[1]

    def FB(self, B):
        """F @ B in float64, counted in ``matvecs``."""
        self.matvecs += 1
        return np.asarray(self.F.matmul(B), dtype=np.float64)

    def apply(self, B):
        """G @ B."""
        return B - self.rho * self.FB(B)

    def residual(self, B):
        """r = E - G B."""
        return self.E - self.apply(B)

    def rho_avg(self) -> np.ndarray:
        """Area-weighted mean reflectivity per column."""
        return self.area @ self.rho / self.area.sum()
