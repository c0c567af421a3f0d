"""Storage-independent access to a form-factor matrix.

Solvers and the writers of reports use only this interface, so dense and sparse
(``sparse.CSRMatrix``) storage are interchangeable:

``shape``, ``n``, ``storage``, ``nbytes``, ``density``, ``dtype``,
``matmul(x)`` (F @ x for x of shape (n,) or (n, c)), ``rows(s, e)`` (dense block of
rows s..e-1), ``row(i)``, ``diagonal()``, ``row_sums()``, ``to_dense()``.
"""

from __future__ import annotations

import numpy as np


class DenseMatrix:
    """A dense (n, n) form-factor matrix (float32 by default)."""

    storage = "dense"

    def __init__(self, array):
        self.array = np.ascontiguousarray(array)

    @property
    def shape(self):
        return self.array.shape

    @property
    def n(self) -> int:
        return self.array.shape[0]

    @property
    def dtype(self):
        return self.array.dtype

    @property
    def nbytes(self) -> int:
        return int(self.array.nbytes)

    @property
    def density(self) -> float:
        return float(np.count_nonzero(self.array)) / max(1, self.array.size)

    def matmul(self, x):
        return self.array @ np.asarray(x, dtype=self.array.dtype)

    def rows(self, s, e):
        return self.array[s:e]

    def row(self, i):
        return self.array[i]

    def diagonal(self):
        return np.asarray(np.diagonal(self.array), dtype=np.float64)

    def row_sums(self):
        return self.array.sum(axis=1, dtype=np.float64)

    def to_dense(self):
        return self.array
