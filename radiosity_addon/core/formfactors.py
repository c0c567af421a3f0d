"""Form factors by shooting cosine-distributed rays from every patch.

F_ij = (rays from i whose first hit is the front of j) / (rays shot from i). Rays that
hit nothing left the scene: their fraction is the patch's view of the sky. Rays that
hit the back of a surface are absorbed there (one-sided surfaces).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .matrix import DenseMatrix
from .raycast import RayCaster
from .sampling import PatchSampler, cosine_directions, r4_sequence

# Rays traced per batch: bounds the memory of origins, directions and hit keys.
_BATCH_RAYS = 2_000_000


@dataclass
class FormFactors:
    """Form-factor matrix with what was learnt while estimating it.

    Attributes
    ----------
    matrix : DenseMatrix or CSRMatrix
        F_ij, behind the interface of ``matrix.py``.
    sky : (n,) float64
        Fraction of each patch's rays that left the scene.
    rays_per_patch : int
    stats : dict
        Rays traced, seconds, storage description.
    """

    matrix: object
    sky: np.ndarray
    rays_per_patch: int
    estimator: str = "shooting"
    stats: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.matrix.n

    def row_sums(self) -> np.ndarray:
        return self.matrix.row_sums()

    def matmul(self, x):
        """F @ x for x of shape (n,) or (n, c)."""
        return self.matrix.matmul(x)


def shoot(patches, rays_per_patch=256, *, seed=0, caster=None, progress=None):
    """Estimate form factors of ``patches`` by shooting ``rays_per_patch`` rays each.

    Parameters
    ----------
    patches : PatchSet
    rays_per_patch : int
    seed : int
        Seeds the per-patch shifts of the low-discrepancy sequence.
    caster : RayCaster, optional
        Reuse an existing Embree scene of the same triangles.
    progress : callable(fraction) -> None, optional
        Called after each batch; may raise to cancel.
    """
    if rays_per_patch < 1:
        raise ValueError("rays_per_patch must be at least 1")
    t0 = time.perf_counter()
    caster = caster or RayCaster(patches.vertices, patches.triangles)
    sampler = PatchSampler(patches)
    n, N = patches.n, int(rays_per_patch)
    shifts = np.random.default_rng(seed).random((n, 4))
    F = np.zeros((n, n), dtype=np.float32)
    escaped = np.zeros(n)
    # Patches per batch: bounded by rays and by the dense key range of bincount.
    step = max(1, min(_BATCH_RAYS // N, _BATCH_RAYS // max(n, 1)))
    eps = caster.epsilon
    for p0 in range(0, n, step):
        p1 = min(n, p0 + step)
        ids = np.repeat(np.arange(p0, p1), N)
        u = r4_sequence(N, shifts[p0:p1])
        pts, tri = sampler.points(ids, u[:, 0], u[:, 1])
        dirs = cosine_directions(sampler.frames[ids], u[:, 2], u[:, 3])
        origins = pts + eps * sampler.tri_normal[tri]
        prim = caster.intersect(origins, dirs)
        hit = prim >= 0
        escaped[p0:p1] = np.bincount(ids[~hit] - p0, minlength=p1 - p0)
        hp = prim[hit]
        front = np.einsum("ij,ij->i", dirs[hit], sampler.tri_normal[hp]) < 0
        j = patches.tri_patch[hp[front]]
        key = (ids[hit][front] - p0) * n + j
        counts = np.bincount(key, minlength=(p1 - p0) * n)
        F[p0:p1] = counts.reshape(p1 - p0, n) * np.float32(1.0 / N)
        if progress is not None:
            progress(p1 / n)
    seconds = time.perf_counter() - t0
    M = DenseMatrix(F)
    stats = {"rays": n * N, "seconds": seconds, "storage": M.storage,
             "bytes": M.nbytes, "density": M.density}
    return FormFactors(M, escaped / N, N, "shooting", stats)
