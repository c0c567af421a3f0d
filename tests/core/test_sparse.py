"""CSRMatrix: the matrix.py interface, the same answers as dense storage."""

import numpy as np
import pytest

from radiosity_addon.core.matrix import DenseMatrix
from radiosity_addon.core.sparse import CSRMatrix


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
