"""Compressed sparse row (CSR) storage with the interface of ``matrix.py``, NumPy only.

Shooting N rays per patch gives at most N nonzeros per row, so a scene of many
patches shot with few rays is stored in O(n N) instead of O(n^2). Blender ships no
SciPy, hence this small implementation.

Products run on a padded copy (sliced ELL): the rows of a range of rows are grouped
by length, each group padded to one width w, so that a group's product is one
gather of x and one batched ``matmul`` of (m, 1, w) by (m, w, c). Gathering x once
for every column (a row of x packed into one word of up to 32 bytes: three float32
columns in 16, three float64 ones in 32) and summing by ``matmul`` is what makes c
columns cost about 1.5 single columns instead of 25 (a reduction along axis 0 of an
(nnz, c) array); figures in docs/solvers.md and docs/scale.md. The copy is built on
the first product and kept (one at a time), and so are the row sums; the matrix must
not be modified after. A large product is split by rows over the cores, with NumPy's
OpenBLAS held to one thread meanwhile (``one_blas_thread``).
Its size, bounded by ``padded_copy_bytes``, is not in ``nbytes``: memory plans add it.
"""

from __future__ import annotations

import ctypes
import glob
import os
import threading
from concurrent.futures import ThreadPoolExecutor, wait
from contextlib import contextmanager

import numpy as np
from numpy.lib.stride_tricks import as_strided

# Padded entries per piece of a product: bounds the gathered temporaries (16 or 32
# bytes an entry) to a few MB, about the size of the caches. Also the stored entries
# of Gauss-Seidel's blocks (``row_blocks``), at most n // 8 rows each.
_RANGE_ENTRIES = 1 << 17
# Stored entries per row range of a product's own copy: rows of one width in a range
# make one piece (or a few), so larger ranges mean fewer pieces, each a few NumPy
# calls; the rows of a piece still lie close together, and so do their columns.
_PRODUCT_RANGE_ENTRIES = 1 << 20
# Padding of a row group: widths are rounded up to 4 steps per power of two (<= 25 %).
_STEPS_PER_OCTAVE = 4
# Most bytes of one gathered word: the columns of a row of x are packed into a word
# of a power of two bytes up to this, wider rows into several such words.
_WORD = 32
# A product of at least this many padded entries times gathered words is split by
# rows over the cores, the calling thread taking one part (the pieces are
# independent, so the result is the same); smaller ones stay on the calling thread.
_SPLIT_WORDS = 1 << 21
_POOL, _POOL_LOCK = None, threading.Lock()
# OpenBLAS, which NumPy's wheels bundle, runs even the products' tiny (1, w) @ (w, c)
# matmuls and small mat-vecs on all cores, and its idle threads then spin, taking the
# core from the other threads (the products' second part, the ray caster's): while
# ``one_blas_thread`` is active, it runs on the calling thread only.
_BLAS = {"lib": None, "users": 0, "threads": None}
_BLAS_LOCK = threading.Lock()


def padded_copy_bytes(nnz, dtype=np.float32) -> int:
    """Upper bound of the bytes of the padded copy that the first product builds for
    ``nnz`` stored entries: a value and an int32 column per padded entry, at most
    ``1 + 1 / _STEPS_PER_OCTAVE`` entries per stored one. Not part of ``nbytes``."""
    per_entry = np.dtype(dtype).itemsize + 4
    return int(per_entry * nnz * (1 + 1 / _STEPS_PER_OCTAVE))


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
    def padded_nbytes(self) -> int:
        """Bytes of the padded copy while it is kept (0 before the first product);
        at most ``padded_copy_bytes(nnz, dtype)``."""
        cached = getattr(self, "_ell", None)
        return 0 if cached is None else sum(D.nbytes + I.nbytes for _, _, pieces in cached[1]
                                            for _, D, I in pieces)

    @property
    def density(self) -> float:
        return self.nnz / max(1, self._shape[0] * self._shape[1])

    def row_ids(self):
        """Row index of every stored entry (nnz,)."""
        return np.repeat(np.arange(self._shape[0]), np.diff(self.indptr))

    @property
    def word_columns(self) -> int:
        """Columns that one gathered word holds (8 in float32): a row-block operand of
        at most this many columns is gathered without repacking."""
        size = self.dtype.itemsize
        return 1 if _WORD % size else _WORD // size

    def padded_columns(self, c) -> int:
        """Columns of an operand that ``matmul`` gathers without repacking: c rounded
        up to a word of a power of two bytes, or to whole 32-byte words (1 stays 1)."""
        return _width(c, self.dtype)

    def matmul(self, x, split=True):
        """F @ x for x (cols,) or (cols, c), computed and returned in F's precision;
        ``split=False`` keeps a large product on the calling thread (when the other
        cores are busy, e.g. tracing rays)."""
        x = np.asarray(x, dtype=self.dtype)
        out = self._product(x.reshape(len(x), -1), self._blocks(product=True), self.dtype,
                            split)
        return out.reshape((self._shape[0],) + x.shape[1:])

    def matmul_precise(self, x):
        """F @ x in float64: the stored values multiplied and summed in float64."""
        x = np.asarray(x, dtype=np.float64)
        out = self._product(x.reshape(len(x), -1), self._blocks(product=True), np.float64)
        return out.reshape((self._shape[0],) + x.shape[1:])

    def row_blocks(self, rows=None):
        """Blocks of ``rows`` consecutive rows (default: the ranges of the padded copy,
        about ``_RANGE_ENTRIES`` entries and at most max(8, n // 8) rows each):
        list of (s, e, block), where
        ``block.matmul(X, out)`` writes rows s..e-1 of F @ X into ``out``, in F's
        precision; X of ``padded_columns(c)`` columns, c <= ``word_columns``, is not
        repacked (so a block costs its entries, not n)."""
        blocks = self._blocks(None if rows is None else int(rows))
        return [(s, e, _RowBlock(s, pieces)) for s, e, pieces in blocks]

    def _blocks(self, rows=None, *, product=False):
        """The padded copy, by ranges of ``rows`` rows (default: see ``row_blocks``);
        ``product``: whatever partition is cached (any serves a whole product), else
        ranges of about ``_PRODUCT_RANGE_ENTRIES`` entries."""
        cached = getattr(self, "_ell", None)
        if cached is not None and (product or cached[0] == rows):
            return cached[1]
        n, nnz = self._shape[0], self.nnz
        key = "product" if product else rows
        if product:
            cuts = np.searchsorted(self.indptr, np.arange(_PRODUCT_RANGE_ENTRIES, nnz,
                                                          _PRODUCT_RANGE_ENTRIES))
        elif rows is None:
            cuts = np.r_[np.searchsorted(self.indptr, np.arange(_RANGE_ENTRIES, nnz,
                                                                _RANGE_ENTRIES)),
                         np.arange(max(8, n // 8), n, max(8, n // 8))]
        else:
            cuts = np.arange(rows, n, rows)
        bounds = np.unique(np.r_[0, cuts, n])
        self._ell = None  # one copy at a time
        blocks = [(int(s), int(e), self._pieces(int(s), int(e)))
                  for s, e in zip(bounds[:-1], bounds[1:])]
        self._ell = (key, blocks)
        return blocks

    def _pieces(self, s, e):
        """Rows s..e-1 grouped by padded width: list of (rows, data (m, 1, w), cols (m, w))."""
        lengths = np.diff(self.indptr[s:e + 1])
        step = 2 ** np.maximum(0, np.floor(np.log2(np.maximum(lengths, 1))).astype(np.int64)
                               - int(np.log2(_STEPS_PER_OCTAVE)))
        width = -(-lengths // step) * step
        pieces = []
        for w in np.unique(width[width > 0]):
            group = np.flatnonzero(width == w)
            # Pieces of at most _RANGE_ENTRIES padded entries bound the temporaries.
            for rows in np.array_split(group, -(-len(group) * w // _RANGE_ENTRIES)):
                # A row's padded entries are the w stored from its first on: past its
                # length (the next rows' entries) a zero value and a valid column.
                first, length = self.indptr[s + rows], lengths[rows]
                data = _windows(self.data, first, w)
                # Only the padding is zeroed (a few % of the entries): its flat
                # positions row by row, j * w + length_j + t for t < w - length_j.
                pad = w - length
                start = np.repeat(np.arange(len(rows)) * w + length - (np.cumsum(pad) - pad),
                                  pad)
                data.reshape(-1)[start + np.arange(len(start))] = 0
                pieces.append((s + rows, data[:, None, :], _windows(self.indices, first, w)))
        return pieces

    def _product(self, X, blocks, dtype, split=True):
        """Rows of F @ X covered by ``blocks``, X (cols, c) in ``dtype``; ``split``:
        by rows over the cores if large (``_SPLIT_WORDS``)."""
        c = X.shape[1]
        op = _operand(X, _width(c, dtype))
        out = np.zeros((self._shape[0], c), dtype=dtype)
        pieces = [piece for _, _, part in blocks for piece in part]

        def run(part):
            for rows, D, I in part:
                out[rows] = _piece_product(D.astype(dtype, copy=False), op, I, dtype)[:, :c]

        parts = _split(pieces, len(op)) if split else [pieces]
        with one_blas_thread():
            futures = [_pool().submit(run, part) for part in parts[1:]]
            try:
                run(parts[0])
            finally:
                wait(futures)
        for f in futures:
            f.result()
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
        """Sums of the rows in float64 (one reduction per row: 3-4x faster than a
        weighted bincount of the row ids); kept, as the padded copy is: every solve
        of a system on this matrix asks for them."""
        kept = getattr(self, "_row_sums", None)
        if kept is None:
            kept = self._row_sums = self._sum_rows()
        return kept.copy()

    def _sum_rows(self):
        out = np.zeros(self._shape[0])
        # By ranges of rows, each cast to float64 whole: reduceat's own casting of
        # float32 to a float64 sum runs in small buffers, which is slower.
        cuts = np.searchsorted(self.indptr,
                               np.arange(_RANGE_ENTRIES, self.nnz, _RANGE_ENTRIES))
        bounds = np.unique(np.r_[0, cuts, self._shape[0]])
        for s, e in zip(bounds[:-1], bounds[1:]):
            starts = self.indptr[s:e]
            full = starts < self.indptr[s + 1:e + 1]
            if full.any():
                a, b = self.indptr[s], self.indptr[e]
                out[s:e][full] = np.add.reduceat(self.data[a:b].astype(np.float64),
                                                 starts[full] - a)
        return out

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


class _RowBlock:
    """Rows s..e-1 of a CSRMatrix in its padded copy (see ``CSRMatrix.row_blocks``)."""

    def __init__(self, start, pieces):
        self.pieces = [(rows - start, D, I) for rows, D, I in pieces]

    def matmul(self, X, out):
        """Write rows s..e-1 of F @ X into ``out`` (e - s, c); rows without entries get 0."""
        op = _operand(X, X.shape[1])
        out[...] = 0.0
        for rows, D, I in self.pieces:
            out[rows] = _piece_product(D, op, I, X.dtype)
        return out


def _split(pieces, words):
    """``pieces`` in consecutive parts of about equal entries, one per core, when their
    gathers are many enough to share (``_SPLIT_WORDS``); else one part."""
    size = np.cumsum([I.size for _, _, I in pieces]) if pieces else np.zeros(1)
    parts = min(os.cpu_count() or 1, max(1, int(size[-1] * words // _SPLIT_WORDS)))
    if parts == 1:
        return [pieces]
    cuts = np.searchsorted(size, size[-1] * np.arange(1, parts) / parts)
    return [pieces[a:b] for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(pieces)])]


@contextmanager
def one_blas_thread():
    """While active (on any thread; nested or concurrent uses count), NumPy's OpenBLAS
    uses one thread per call; a no-op where NumPy has no OpenBLAS of its own."""
    with _BLAS_LOCK:
        lib = _openblas()
        if lib is not None and _BLAS["users"] == 0:
            _BLAS["threads"] = lib[0]()
            lib[1](1)
        _BLAS["users"] += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _BLAS["users"] -= 1
            if lib is not None and _BLAS["users"] == 0:
                lib[1](_BLAS["threads"])


def _openblas():
    """NumPy's bundled OpenBLAS thread controls (found once): (get, set) of its number
    of threads, or None."""
    if _BLAS["lib"] is None:
        _BLAS["lib"] = False
        here = os.path.dirname(os.path.abspath(np.__file__))
        for path in (glob.glob(os.path.join(here + ".libs", "*openblas*"))
                     + glob.glob(os.path.join(here, ".dylibs", "*openblas*"))
                     + glob.glob(os.path.join(here, ".libs", "*openblas*"))):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for prefix in ("scipy_openblas", "openblas"):
                for suffix in ("64_", ""):
                    get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                    set_ = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                    if get is not None and set_ is not None:
                        get.restype, set_.argtypes = ctypes.c_int, [ctypes.c_int]
                        _BLAS["lib"] = (get, set_)
                        return _BLAS["lib"]
    return _BLAS["lib"] or None


def _pool():
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max(1, (os.cpu_count() or 1) - 1),
                                       thread_name_prefix="radiosity product")
        return _POOL


def _windows(values, first, w):
    """(m, w) copy of values[f:f + w] for each f of ``first``: one gather of the rows
    of a sliding-window view (a row copied whole, no index per entry); a window that
    runs past the end repeats the last value there."""
    n = len(values)
    inside = first <= n - w
    if inside.all():
        return as_strided(values, (n - w + 1, w), (values.itemsize,) * 2,
                          writeable=False)[first]
    out = np.take(values, np.minimum(first[:, None] + np.arange(w), n - 1))
    if inside.any():
        out[inside] = _windows(values, first[inside], w)
    return out


def _width(c, dtype):
    """c rounded up so that a row is one word of a power of two bytes up to ``_WORD``,
    or whole ``_WORD``-byte words (1 stays 1)."""
    size = np.dtype(dtype).itemsize
    if c == 1 or _WORD % size:
        return c
    if c * size >= _WORD:
        return -(-c * size // _WORD) * _WORD // size
    return (1 << (c * size - 1).bit_length()) // size


def _operand(X, width):
    """X (cols, c) as the arrays one gather per entry reads: one column, or the
    columns packed into words of up to ``_WORD`` bytes (X padded to ``width``
    columns, no copy if it is already so); see ``_piece_product``."""
    if X.shape[1] == 1:
        return [np.ascontiguousarray(X[:, 0])]
    if X.shape[1] != width or not X.flags.c_contiguous:
        P = np.zeros((len(X), width), dtype=X.dtype)
        P[:, :X.shape[1]] = X
        X = P
    row = width * X.dtype.itemsize
    word = min(row, _WORD)
    if row % word or word & (word - 1):
        return [np.ascontiguousarray(col) for col in X.T]
    # np.take of a void word: one copy per entry, whatever the columns' dtype.
    words = X.view(f"V{word}")
    return [np.ascontiguousarray(words[:, g]) for g in range(words.shape[1])] \
        if words.shape[1] > 1 else [words[:, 0]]


def _piece_product(D, op, I, dtype):
    """(m, width) products of padded rows D (m, 1, w) with the gathered operand: per
    word, one gather and one batched (m, 1, w) @ (m, w, per) product. ``np.take``,
    not ``g[I]``, which is slower for the same gather."""
    m, w = I.shape
    if len(op) > 1:
        # np.take converts its indices to intp on every call: once for all the words.
        I = I.astype(np.intp)
    parts = [np.matmul(D, np.take(g, I).view(dtype).reshape(m, w, -1))[:, 0] for g in op]
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)
