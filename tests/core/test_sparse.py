"""CSRMatrix: the matrix.py interface, the same answers as dense storage."""

import numpy as np
import pytest

from radiosity_addon.core.matrix import DenseMatrix
from radiosity_addon.core.sparse import CSRMatrix, padded_copy_bytes


@pytest.fixture
def pair():
    rng = np.random.default_rng(4)
    a = rng.random((40, 40)).astype(np.float32)
    a[a < 0.8] = 0
    a[7] = 0  # an empty row, including the last one
    a[-1] = 0
    return DenseMatrix(a), CSRMatrix.from_dense(a)


def test_interface_matches_dense(pair):
    dense, csr = pair
    assert csr.shape == dense.shape and csr.n == dense.n and csr.dtype == dense.dtype
    assert csr.storage == "csr" and csr.density == pytest.approx(dense.density)
    assert csr.nbytes == csr.indptr.nbytes + csr.indices.nbytes + csr.data.nbytes
    np.testing.assert_array_equal(csr.to_dense(), dense.to_dense())
    np.testing.assert_array_equal(csr.rows(5, 12), dense.rows(5, 12))
    np.testing.assert_array_equal(csr.row(7), dense.row(7))
    np.testing.assert_array_equal(csr.diagonal(), dense.diagonal())
    np.testing.assert_allclose(csr.row_sums(), dense.row_sums(), rtol=1e-6)
    x = np.random.default_rng(1).random(40)
    np.testing.assert_allclose(csr.matmul(x), dense.matmul(x), rtol=1e-5)
    X = np.random.default_rng(2).random((40, 3))
    np.testing.assert_allclose(csr.matmul(X), dense.matmul(X), rtol=1e-5)


def test_coo_sums_duplicates_and_transpose(pair):
    dense, csr = pair
    m = CSRMatrix.from_coo([0, 0, 2, 0], [1, 1, 0, 3], [1.0, 2.0, 5.0, 4.0], (3, 4))
    np.testing.assert_array_equal(m.to_dense(), [[0, 3, 0, 4], [0, 0, 0, 0], [5, 0, 0, 0]])
    np.testing.assert_array_equal(m.transpose().to_dense(), m.to_dense().T)
    np.testing.assert_array_equal(csr.transpose().to_dense(), dense.to_dense().T)
    s = np.arange(40.0)
    np.testing.assert_allclose(csr.scale(s).to_dense(), s[:, None] * dense.to_dense())
    np.testing.assert_allclose(csr.scale(s, s + 1).to_dense(),
                               s[:, None] * dense.to_dense() * (s + 1)[None], rtol=1e-6)
    np.testing.assert_allclose(csr.add(csr.transpose()).to_dense(),
                               dense.to_dense() + dense.to_dense().T)


def test_rejects_inconsistent_arrays():
    with pytest.raises(ValueError):
        CSRMatrix([0, 1], [0, 1], [1.0, 2.0], (1, 2))


def _random_csr(rows, cols, dtype, seed=3):
    """Rows of very different lengths (0 to ~cols), some empty, as CSR and dense."""
    rng = np.random.default_rng(seed)
    a = rng.random((rows, cols))
    keep = rng.random((rows, 1)) ** 3  # a few long rows, many short ones
    a[rng.random((rows, cols)) > keep] = 0
    a[::7] = 0
    a = a.astype(dtype)
    return a, CSRMatrix.from_dense(a)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("columns", [None, 1, 2, 3, 4, 5, 12])
def test_products_match_dense(dtype, columns):
    a, csr = _random_csr(300, 170, dtype)
    shape = (170,) if columns is None else (170, columns)
    x = np.random.default_rng(5).random(shape)
    got = csr.matmul(x)
    assert got.shape == (300,) + shape[1:] and got.dtype == dtype
    np.testing.assert_allclose(got, a.astype(np.float64) @ x, rtol=2e-5, atol=1e-6)
    precise = csr.matmul_precise(x)
    assert precise.dtype == np.float64
    np.testing.assert_allclose(precise, a.astype(np.float64) @ x, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("rows", [1, 7, 64, 400])
def test_row_blocks_cover_the_product(rows):
    a, csr = _random_csr(300, 300, np.float32)
    for storage in (csr, DenseMatrix(a)):
        width = storage.padded_columns(3)
        assert width >= 3
        X = np.zeros((300, width), np.float32)
        X[:, :3] = np.random.default_rng(6).random((300, 3))
        blocks = storage.row_blocks(rows)
        assert [b[0] for b in blocks] == list(range(0, 300, rows))
        assert blocks[-1][1] == 300
        out = np.concatenate([blk.matmul(X, np.empty((e - s, width), np.float32))
                              for s, e, blk in blocks])
        np.testing.assert_allclose(out[:, :3], a.astype(np.float64) @ X[:, :3], rtol=2e-5,
                                   atol=1e-6)
    # Any cached partition serves the whole product.
    np.testing.assert_allclose(csr.matmul(X[:, :3]), a @ X[:, :3], rtol=2e-5, atol=1e-6)


def test_padded_copy_pads_at_most_a_quarter():
    _, csr = _random_csr(500, 400, np.float32)
    assert csr.padded_nbytes == 0  # built on the first product
    csr.matmul(np.ones(400))
    stored = sum(D.size for _, _, pieces in csr._ell[1] for _, D, _ in pieces)
    assert csr.nnz <= stored <= 1.25 * csr.nnz
    # What the memory plan counts for the copy bounds the copy itself.
    assert 8 * csr.nnz <= csr.padded_nbytes <= padded_copy_bytes(csr.nnz, csr.dtype)


def test_row_sums_by_ranges_and_products_of_a_large_matrix():
    """Past one range of ``_RANGE_ENTRIES`` the row sums are cast and summed range by
    range: the same bits as one float64 reduction per row; products as dense ones."""
    from radiosity_addon.core import sparse

    n, per = 4000, 200
    rng = np.random.default_rng(8)
    lengths = rng.integers(0, per, n)
    lengths[::9] = 0
    indptr = np.r_[0, np.cumsum(lengths)]
    cols = np.concatenate([np.sort(rng.choice(n, k, replace=False)) for k in lengths])
    data = rng.random(len(cols)).astype(np.float32)
    assert len(cols) >= 2 * sparse._RANGE_ENTRIES
    csr = CSRMatrix(indptr, cols, data, (n, n))
    sums = np.zeros(n)
    full = lengths > 0
    sums[full] = np.add.reduceat(data.astype(np.float64), indptr[:-1][full])
    np.testing.assert_array_equal(csr.row_sums(), sums)
    dense = np.zeros((n, n))
    dense[np.repeat(np.arange(n), lengths), cols] = data
    X = rng.random((n, 3))
    np.testing.assert_allclose(csr.matmul_precise(X), dense @ X, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(csr.matmul(X), dense @ X, rtol=2e-5)


def test_a_row_of_x_is_one_gathered_word():
    """Three columns are gathered as one word: 16 bytes in float32, 32 in float64."""
    _, csr = _random_csr(10, 10, np.float32)
    assert csr.padded_columns(3) == 4 and csr.padded_columns(1) == 1
    assert csr.padded_columns(5) == 8 and csr.padded_columns(12) == 16
    _, csr64 = _random_csr(10, 10, np.float64)
    assert csr64.padded_columns(3) == 4 and csr64.padded_columns(5) == 8


def test_a_product_split_over_the_cores_is_the_one_pass(monkeypatch):
    """Products above ``_SPLIT_WORDS`` run in parts on the cores: the same numbers, in
    float32 and float64, one column and many."""
    import os

    from radiosity_addon.core import sparse

    rng = np.random.default_rng(9)
    n = 3000
    rows = rng.integers(0, n, 200000)
    a = CSRMatrix.from_coo(rows, rng.integers(0, n, len(rows)), rng.random(len(rows)),
                           (n, n))
    for x in (rng.random(n), rng.random((n, 24))):
        alone = a.matmul(x), a.matmul_precise(x)
        monkeypatch.setattr(sparse, "_SPLIT_WORDS", 1)
        assert len(sparse._split([p for _, _, ps in a._blocks(product=True) for p in ps],
                                 1)) == min(2, os.cpu_count())
        np.testing.assert_array_equal(a.matmul(x), alone[0])
        np.testing.assert_array_equal(a.matmul(x, split=False), alone[0])
        np.testing.assert_array_equal(a.matmul_precise(x), alone[1])
        monkeypatch.undo()


def test_one_blas_thread_is_undone_after_nested_and_concurrent_uses():
    """``one_blas_thread``: one OpenBLAS thread while any use is active, the count
    before after the last one (where NumPy bundles OpenBLAS)."""
    import threading

    from radiosity_addon.core.sparse import _openblas, one_blas_thread

    lib = _openblas()
    if lib is None:
        pytest.skip("this NumPy has no OpenBLAS of its own")
    threads = lib[0]
    before = threads()
    inside, entered, leave = [], threading.Barrier(2), threading.Event()

    def other():
        with one_blas_thread():
            entered.wait()
            leave.wait()
            inside.append(threads())

    t = threading.Thread(target=other)
    t.start()
    with one_blas_thread():
        with one_blas_thread():
            entered.wait()
            inside.append(threads())
        inside.append(threads())
    inside.append(threads())  # the other thread's use is still active
    leave.set()
    t.join()
    assert inside == [1, 1, 1, 1]
    assert threads() == before
