"""Compressed sparse row (CSR) storage with the interface of ``matrix.py``, NumPy only.

Shooting N rays per patch gives at most N nonzeros per row, so a scene of many
patches shot with few rays is stored in O(n N) instead of O(n^2). Blender ships no
SciPy, hence this small implementation.
"""

from __future__ import annotations

import numpy as np


class CSRMatrix:
    """A sparse (rows, cols) matrix: ``indptr`` (rows + 1,), ``indices`` and ``data`` (nnz,).

    Column indices are sorted and unique within each row.
    """

    storage = "csr"

    def __init__(self, indptr, indices, data, shape):
        self.indptr = np.ascontiguousarray(indptr, dtype=np.int64)
        self.indices = np.ascontiguousarray(indices, dtype=np.int32)
        self.data = np.ascontiguousarray(data)
        self._shape = (int(shape[0]), int(shape[1]))
        if len(self.indptr) != self._shape[0] + 1 or self.indptr[-1] != len(self.indices):
            raise ValueError("indptr does not match the shape and the number of entries")

    @classmethod
    def from_coo(cls, rows, cols, vals, shape, dtype=np.float32):
        """Build from (row, col, value) triples, summing duplicates."""
        rows = np.asarray(rows, dtype=np.int64)
        key = rows * shape[1] + np.asarray(cols, dtype=np.int64)
        order = np.argsort(key, kind="stable")
        key = key[order]
        first = np.r_[True, key[1:] != key[:-1]] if len(key) else np.zeros(0, bool)
        starts = np.flatnonzero(first)
        vals = np.add.reduceat(np.asarray(vals, dtype=np.float64)[order], starts) \
            if len(starts) else np.zeros(0)
        key = key[starts]
        r, c = np.divmod(key, shape[1])
        indptr = np.r_[0, np.cumsum(np.bincount(r, minlength=shape[0]))]
        return cls(indptr, c, vals.astype(dtype), shape)

    @classmethod
    def from_dense(cls, array):
        """CSR copy of a dense 2-D array (zeros dropped)."""
        a = np.asarray(array)
        r, c = np.nonzero(a)
        indptr = np.r_[0, np.cumsum(np.bincount(r, minlength=a.shape[0]))]
        return cls(indptr, c, a[r, c], a.shape)

    @property
    def shape(self):
        return self._shape

    @property
    def n(self) -> int:
        return self._shape[0]

    @property
    def dtype(self):
        return self.data.dtype

    @property
    def nnz(self) -> int:
        return len(self.data)

    @property
    def nbytes(self) -> int:
        return int(self.indptr.nbytes + self.indices.nbytes + self.data.nbytes)

    @property
    def density(self) -> float:
        return self.nnz / max(1, self._shape[0] * self._shape[1])

    def row_ids(self):
        """Row index of every stored entry (nnz,)."""
        return np.repeat(np.arange(self._shape[0]), np.diff(self.indptr))

    def matmul(self, x):
        x = np.asarray(x, dtype=self.dtype)
        prod = self.data.reshape((-1,) + (1,) * (x.ndim - 1)) * x[self.indices]
        out = np.zeros((self._shape[0],) + x.shape[1:], dtype=self.dtype)
        # reduceat over the non-empty rows only: an empty row would get its neighbour's entry.
        full = np.flatnonzero(self.indptr[1:] > self.indptr[:-1])
        if len(full):
            out[full] = np.add.reduceat(prod, self.indptr[full], axis=0)
        return out

    def rows(self, s, e):
        a, b = self.indptr[s], self.indptr[e]
        block = np.zeros((e - s, self._shape[1]), dtype=self.dtype)
        r = np.repeat(np.arange(e - s), np.diff(self.indptr[s:e + 1]))
        block[r, self.indices[a:b]] = self.data[a:b]
        return block

    def row(self, i):
        return self.rows(i, i + 1)[0]

    def diagonal(self):
        r = self.row_ids()
        on = self.indices == r
        d = np.zeros(min(self._shape))
        d[r[on]] = self.data[on]
        return d

    def row_sums(self):
        return np.bincount(self.row_ids(), weights=self.data, minlength=self._shape[0])

    def to_dense(self):
        return self.rows(0, self._shape[0])

    def transpose(self):
        """The transpose, as a new CSRMatrix."""
        return CSRMatrix.from_coo(self.indices, self.row_ids(), self.data,
                                  self._shape[::-1], self.dtype)

    def scale(self, rows=None, cols=None):
        """diag(rows) @ self @ diag(cols) (either may be None), as a new CSRMatrix."""
        data = self.data.astype(np.float64)
        if rows is not None:
            data *= np.asarray(rows, dtype=np.float64)[self.row_ids()]
        if cols is not None:
            data *= np.asarray(cols, dtype=np.float64)[self.indices]
        return CSRMatrix(self.indptr, self.indices, data.astype(self.dtype), self._shape)

    def add(self, other):
        """self + other (same shape), as a new CSRMatrix."""
        rows = np.concatenate([self.row_ids(), other.row_ids()])
        cols = np.concatenate([self.indices, other.indices])
        vals = np.concatenate([self.data, other.data])
        return CSRMatrix.from_coo(rows, cols, vals, self._shape, self.dtype)
