"""Form factors: estimators, storage choice, memory check, reciprocity.

Shooting (the report's SR, stratified): F_ij = (rays from i whose first hit is the
front of j) / (rays shot from i). Rays that hit nothing left the scene: their fraction
is the patch's view of the sky, also kept per direction bin (``skydirs``). Rays that hit
the back of a surface are absorbed there (one-sided surfaces) and counted in
``stats["back_hits"]``, unless they started inside a closed object (the part of a floor
patch under a box): those are dropped and the row is the fraction of the rest
(``FormFactors.open``, ``stats["dropped"]``).

Quadrature (the report's PDM) lives in ``quadrature.py``; ``compute_form_factors``
chooses between them, picks dense or CSR storage and refuses, before allocating, a
computation that would not fit the memory budget.
"""

from __future__ import annotations

import os
import threading
import time
from contextlib import closing
from dataclasses import dataclass, field

import numpy as np

from . import skydirs
from .matrix import DenseMatrix
from .raycast import RayCaster
from .sampling import RaySampler, Workspace, hit_table
from .sparse import CSRMatrix

# Rays per batch: large enough that NumPy's per-call cost vanishes, small enough that
# a batch's arrays stay in cache (measured: 2^16 beat 2^14 and 2^18).
_BATCH_RAYS = 1 << 16
# Bytes of working memory per ray in flight (origins, directions, temporaries).
_BYTES_PER_RAY = 256
# Below this many patches dense storage is always chosen (16 MB at float32).
_SMALL_N = 2048
# "auto" uses quadrature while its visibility rays, (Gauss points)^2 at most, stay
# below this (about a second here, see the docs).
_QUADRATURE_MAX_RAYS = 1 << 22
# Rows and columns of the blocks dense reciprocity averages at a time.
_RECIPROCITY_BLOCK = 1024
# Bytes per stored CSR entry while it is built (batch parts, then the concatenation),
# and while reciprocity transposes and adds (COO keys, sort order, two copies: the
# peak measured with tracemalloc on 18 432 patches x 256 rays was 154 bytes per entry).
_CSR_BUILD_BYTES, _CSR_RECIPROCITY_BYTES = 16, 160


class FormFactorMemoryError(MemoryError):
    """The form factors would not fit the memory budget (the message says what to change)."""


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
    estimator : str
        ``"shooting"`` or ``"quadrature"``.
    stats : dict
        ``rays``, ``seconds``, ``storage``, ``bytes``, ``density`` and more.
    sky_bins : (n, skydirs.NBINS) float32 ndarray or CSRMatrix, optional
        Fraction of patch i's rays that escaped through direction bin k (rows sum to
        ``sky``). Quadrature fills it from a short shooting pass.
    open : (n,) float64, optional
        Fraction of each patch's rays that did not start inside a closed object: about
        the fraction of its area in the open (None: all of it).
    """

    matrix: object
    sky: np.ndarray
    rays_per_patch: int
    estimator: str = "shooting"
    stats: dict = field(default_factory=dict)
    sky_bins: object = None
    open: np.ndarray = None

    @property
    def n(self) -> int:
        return self.matrix.n

    def row_sums(self) -> np.ndarray:
        return self.matrix.row_sums()

    def matmul(self, x):
        """F @ x for x of shape (n,) or (n, c)."""
        return self.matrix.matmul(x)

    def open_mean(self, H):
        """Means ``H`` (n,) or (n, c) over whole patches as means over their open parts.

        Direct light averaged over a patch is zero on the part inside a closed object;
        the rows of F see from the open part only, so the light must be its mean too.
        """
        if self.open is None:
            return H
        o = self.open.reshape((-1,) + (1,) * (np.ndim(H) - 1))
        return np.where(o > 0, H / np.maximum(o, 1e-12), 0.0)


def compute_form_factors(patches, *, estimator="auto", rays_per_patch=256, reciprocity=False,
                         storage="auto", memory_budget=2 ** 31, seed=0, caster=None,
                         progress=None):
    """Form factors of ``patches``: the one entry point of the Blender glue and the scripts.

    Parameters
    ----------
    patches : PatchSet
    estimator : {"auto", "shooting", "quadrature"}
        ``"auto"``: quadrature (accurate, O(n^2)) while its visibility rays, at most
        (3 Gauss points per triangle)^2, stay under 2^22; shooting beyond.
    rays_per_patch : int
        Rays per patch for shooting.
    reciprocity : bool
        Replace A_i F_ij and A_j F_ji by their mean, keeping the row sums
        (``apply_reciprocity``).
    storage : {"auto", "dense", "csr"}
        ``"auto"``: dense up to 2048 patches or while CSR would not store the matrix
        in under half the bytes, CSR beyond. Quadrature is always dense.
    memory_budget : int
        Bytes the computation may use; above it ``FormFactorMemoryError`` is raised
        before anything large is allocated.
    seed, caster, progress
        As for ``shoot``.

    Returns
    -------
    FormFactors
        ``stats`` also holds ``estimator_reason``, ``storage_reason`` and
        ``estimated_bytes``.
    """
    n, N = patches.n, int(rays_per_patch)
    if estimator == "auto":
        from .quadrature import DEFAULT_RULE

        rays = (DEFAULT_RULE * len(patches.triangles)) ** 2
        estimator = "quadrature" if rays <= _QUADRATURE_MAX_RAYS else "shooting"
        why_est = (f"quadrature needs at most {rays} visibility rays "
                   f"({'<=' if estimator == 'quadrature' else '>'} {_QUADRATURE_MAX_RAYS})")
    elif estimator in ("shooting", "quadrature"):
        why_est = "requested"
    else:
        raise ValueError(f"estimator must be 'auto', 'shooting' or 'quadrature', not {estimator!r}")
    storage, why_storage, need = plan_storage(n, N, estimator=estimator, storage=storage,
                                              reciprocity=reciprocity,
                                              memory_budget=memory_budget)
    if estimator == "quadrature":
        from .quadrature import quadrature

        ff = quadrature(patches, caster=caster, progress=progress)
    else:
        ff = shoot(patches, N, seed=seed, caster=caster, progress=progress, storage=storage)
    if reciprocity:
        ff = apply_reciprocity(ff, patches.area, overwrite=True)
    ff.stats.update(estimator_reason=why_est, storage_reason=why_storage,
                    estimated_bytes=need, reciprocity=bool(reciprocity))
    return ff


def estimate_bytes(n, rays_per_patch, *, estimator="shooting", storage="dense",
                   reciprocity=False, threads=None):
    """Peak bytes a form-factor computation is expected to use (an upper bound for CSR)."""
    threads = threads or os.cpu_count() or 1
    if estimator == "quadrature":
        from .quadrature import working_bytes

        return 12 * n * n + working_bytes()
    work = 2 * threads * _BATCH_RAYS * _BYTES_PER_RAY
    if storage == "dense":
        # Reciprocity works in place, block pair by block pair (float64 temporaries).
        extra = 4 * 8 * _RECIPROCITY_BLOCK ** 2 if reciprocity else 0
        return 4 * n * n + 4 * n * skydirs.NBINS + work + extra
    # Shooting stores at most one entry per ray, and a row has at most n columns.
    nnz = n * min(rays_per_patch, n) + n * min(rays_per_patch, skydirs.NBINS)
    extra = _CSR_RECIPROCITY_BYTES * n * min(rays_per_patch, n) if reciprocity else 0
    return _CSR_BUILD_BYTES * nnz + 8 * n + extra + work


def plan_storage(n, rays_per_patch, *, estimator="shooting", storage="auto",
                 reciprocity=False, memory_budget=2 ** 31):
    """Choose the storage and check the memory budget, before anything is computed.

    Returns
    -------
    (storage, reason, estimated_bytes)

    Raises
    ------
    FormFactorMemoryError
        When no allowed storage fits ``memory_budget``; the message says what to change.
    """
    if storage not in ("auto", "dense", "csr"):
        raise ValueError(f"storage must be 'auto', 'dense' or 'csr', not {storage!r}")
    if estimator == "quadrature" and storage == "csr":
        raise ValueError("quadrature computes every pair: it stores dense only")
    need = {s: estimate_bytes(n, rays_per_patch, estimator=estimator, storage=s,
                              reciprocity=reciprocity) for s in ("dense", "csr")}
    if storage != "auto":
        order, reason = [storage], "requested"
    elif estimator == "quadrature":
        order, reason = ["dense"], "quadrature is dense"
    elif n <= _SMALL_N:
        order, reason = ["dense", "csr"], f"n={n} <= {_SMALL_N}: dense is small"
    elif 8 * min(rays_per_patch, n) < 4 * n / 2:
        # The stored matrix decides (the solvers keep it); the peak is checked below.
        order, reason = ["csr", "dense"], (f"at most {rays_per_patch} entries per row of "
                                           f"{n}: CSR stores under half of dense")
    else:
        order, reason = ["dense", "csr"], "rows may be dense: dense is no larger"
    for s in order:
        if need[s] <= memory_budget:
            if s != order[0]:
                reason = f"{order[0]} would exceed the memory budget"
            return s, reason, need[s]
    raise FormFactorMemoryError(_memory_message(n, rays_per_patch, estimator, order, need,
                                                memory_budget))


def _memory_message(n, N, estimator, tried, need, budget):
    gb = lambda b: f"{b / 2 ** 30:.2f} GB"  # noqa: E731 - local formatting helper
    got = " or ".join(f"{gb(need[s])} with {s} storage" for s in tried)
    hints = ["use fewer patches (a larger patch size or coarser meshes)"]
    if estimator == "quadrature":
        hints.append("use the shooting estimator (it can store the matrix sparse)")
    elif "csr" not in tried:
        hints.append(f"use sparse storage (storage='csr' needs about {gb(need['csr'])})")
    else:
        hints.append("shoot fewer rays per patch (sparse rows hold at most one entry per ray)")
    hints.append(f"raise the memory budget above {gb(min(need[s] for s in tried))}")
    how = "quadrature" if estimator == "quadrature" else f"shooting, {N} rays per patch"
    return (f"form factors of {n} patches ({how}) need about {got}, more than the "
            f"memory budget of {gb(budget)}: " + "; or ".join(hints) + ".")


def apply_reciprocity(ff, area, *, tol=1e-6, maxiter=100, overwrite=False):
    """FormFactors that satisfy reciprocity, with the row sums ``ff`` had.

    First A_i F_ij and A_j F_ji are replaced by their mean: both estimate the same
    exchanged power, and for shooting they are independent, so the noise of each factor
    drops by about sqrt(2). That moves each row sum by the difference of the two
    estimates, while a shot row sum is exact (the fraction of rays that hit anything),
    so the rows are then rebalanced symmetrically, F_ij <- d_i F_ij d_j (which keeps
    reciprocity), with d from the square-root Sinkhorn iteration
    d <- sqrt(d * r / (F d)) until every row sum is within ``tol`` of r. ``sky`` is kept.
    ``overwrite=True`` lets a dense ``ff.matrix`` be changed in place (no n^2 copy).
    A patch partly inside a closed object exchanges light through its open part only:
    its area counts times ``ff.open``.
    """
    area = np.asarray(area, dtype=np.float64)
    if ff.open is not None:
        area = area * np.maximum(ff.open, 1e-12)
    target = np.asarray(ff.row_sums(), dtype=np.float64)
    M = ff.matrix
    if M.storage == "csr":
        K = M.scale(area)
        M = K.add(K.transpose()).scale(0.5 / area)
    else:
        F = M.to_dense() if overwrite else np.array(M.to_dense())
        M = DenseMatrix(_symmetrize_dense(F, area))
    d = np.ones(len(area))
    for _ in range(maxiter):
        got = np.asarray(M.matmul(d), dtype=np.float64)
        if np.all(np.abs(d * got - target) <= tol * np.maximum(target, 1e-30)):
            break
        with np.errstate(invalid="ignore", divide="ignore"):
            d = np.sqrt(d * np.where(got > 0, target / got, 1.0))
    if M.storage == "csr":
        M = M.scale(d, d)
    else:
        M.array *= d[:, None].astype(np.float32)
        M.array *= d[None, :].astype(np.float32)
    stats = _storage_stats(M, dict(ff.stats))
    return FormFactors(M, ff.sky, ff.rays_per_patch, ff.estimator, stats, ff.sky_bins,
                       ff.open)


def _symmetrize_dense(F, area, block=_RECIPROCITY_BLOCK):
    """In place: F_ij = (A_i F_ij + A_j F_ji) / (2 A_i), block pair by block pair."""
    n = len(F)
    for i in range(0, n, block):
        I = slice(i, min(n, i + block))
        for j in range(i, n, block):
            J = slice(j, min(n, j + block))
            mean = 0.5 * (area[I, None] * F[I, J] + (area[J, None] * F[J, I]).T)
            F[I, J] = mean / area[I, None]
            F[J, I] = (mean / area[None, J]).T
    return F


def shoot(patches, rays_per_patch=256, *, seed=0, caster=None, progress=None,
          storage="dense"):
    """Estimate form factors of ``patches`` by shooting ``rays_per_patch`` rays each.

    Parameters
    ----------
    patches : PatchSet
    rays_per_patch : int
    seed : int
        Seeds the per-patch shifts of the low-discrepancy point set.
    caster : RayCaster, optional
        Reuse an existing Embree scene of the same triangles.
    progress : callable(fraction) -> None, optional
        Called after each batch; may raise (``solvers.base.Cancelled``) to cancel.
    storage : {"dense", "csr"}
        Storage of the matrix and of ``sky_bins``.

    Returns
    -------
    FormFactors
    """
    if rays_per_patch < 1:
        raise ValueError("rays_per_patch must be at least 1")
    if storage not in ("dense", "csr"):
        raise ValueError(f"storage must be 'dense' or 'csr', not {storage!r}")
    t0 = time.perf_counter()
    caster = caster or RayCaster(patches.vertices, patches.triangles)
    shooter = _Shooter(patches, int(rays_per_patch), seed, caster, storage)
    n, N = patches.n, shooter.N
    batches = _batches(shooter.sampler, N, caster.threads)
    parts = []
    # closing(): a cancelling progress callback stops the workers before it propagates.
    with closing(caster.map(shooter.batch, batches)) as results:
        for (_, p1), part in zip(batches, results):
            parts.append(part)
            if progress is not None:
                progress(p1 / n)
    M, sky_bins = shooter.finish(parts)
    sky = np.asarray(sky_bins.row_sums() if storage == "csr" else
                     sky_bins.sum(axis=1, dtype=np.float64), dtype=np.float64)
    stats = {"rays": n * N, "seconds": time.perf_counter() - t0, "threads": caster.threads,
             "back_hits": shooter.back_hits / max(1, n * N),
             "dropped": float(1.0 - shooter.kept.sum() / max(1, n * N)), "storage": M.storage,
             # Seconds summed over the worker threads, per stage.
             "stage_seconds": dict(zip(("generate", "trace", "count"),
                                       shooter.stage_seconds.tolist())),
             "bytes": M.nbytes, "density": shooter.nnz / max(1, n * n)}
    return FormFactors(M, sky, N, "shooting", stats, sky_bins, shooter.kept / N)


def _batches(sampler, N, threads):
    """Spans of patches for the workers: about ``_BATCH_RAYS`` rays each, all rectangles
    or none (``RaySampler.runs``), the last ones a quarter of that, so that at the end no
    thread waits long for another's last batch."""
    spans = sampler.runs(max(1, _BATCH_RAYS // N))
    head, tail = spans[:-2 * threads], []
    for p0, p1 in spans[len(head):]:
        cuts = np.linspace(p0, p1, min(4, p1 - p0) + 1).astype(int)
        tail += list(zip(cuts[:-1].tolist(), cuts[1:].tolist()))
    return head + tail


class _Shooter:
    """Per-batch work of ``shoot``: generate, trace and count on a worker thread.

    Each ray lands in one column of its patch's row: the patch whose front it hits
    (0..n-1), ``MISS`` (it left the scene), ``BACK`` (the back of a surface absorbed it)
    or ``DROPPED`` (it started inside a closed object: see ``_inside``).
    """

    def __init__(self, patches, N, seed, caster, storage):
        self.n, self.N, self.storage = patches.n, N, storage
        self.caster = caster
        # The elevation shift first: a patch's rays then do not depend on n.
        rng = np.random.default_rng(seed)
        elevation = rng.random()
        self.shifts = rng.random((patches.n, 4))
        self.sampler = RaySampler(patches, N, caster.shift, caster.epsilon, elevation)
        n = self.n
        self.MISS, self.BACK, self.DROPPED = n, n + 1, n + 2
        self.width = n + 3
        # Dense counting (one bincount over P * width keys) while n is not much more
        # than N; beyond, sorting the keys of the rays costs less than clearing rows.
        self.dense_keys = self.width <= 8 * N
        # While n is at most a few N, a table of which (source, target) pairs can meet a
        # back side costs less than testing every ray (``_may_be_back``; measured: 25%
        # less counting at n = 2.3 N, 25% more at n = 4.5 N).
        self.pair_table = self.width <= 3 * N
        if self.pair_table:  # float32 (halves the table's memory traffic)
            sm = self.sampler
            self._box = [np.asarray(b, np.float32) for b in sm.box]
            self._normal_t = np.ascontiguousarray(sm.frames[:, 2].T, dtype=np.float32)
            self._offset = sm.plane_offset.astype(np.float32)
            self._curved = ~sm.planar
        step = max(1, _BATCH_RAYS // N)
        # bincount wants intp (other keys are converted first, a pass as long as the
        # count itself); int32 sorts faster.
        keys = (np.intp if self.dense_keys or step * self.width >= 2 ** 31 else np.int32)
        # Per triangle its normal and the column it counts in (``sampling.hit_table``),
        # the column also alone in ``column`` for the key of every ray.
        self.hit_table = hit_table(self.sampler.tri_normal.T, patches.tri_patch, self.MISS)
        self.column = np.ascontiguousarray(self.hit_table[:, 3], dtype=keys)
        # Key offset of every ray of a batch: its patch's row times the row width.
        self.row_key = np.repeat(np.arange(step, dtype=keys) * self.width, N)
        self.F = np.zeros((n, n), np.float32) if storage == "dense" else None
        self.bins = np.zeros((n, skydirs.NBINS), np.float32) if storage == "dense" else None
        self.kept = np.full(n, N, np.int64)  # rays of each patch not dropped
        self._local = threading.local()  # one Workspace per worker thread

    def batch(self, span):
        """Generate, trace and count the rays of patches span[0]..span[1]-1.

        Returns (back hits, entries, CSR parts or None, seconds of the three stages).
        """
        p0, p1 = span
        ws = getattr(self._local, "workspace", None)
        if ws is None:
            ws = self._local.workspace = Workspace()
        t0 = time.perf_counter()
        o, d = self.sampler.rays(p0, p1, self.shifts[p0:p1], ws)
        t1 = time.perf_counter()
        prim = self.caster.trace_local(o, d)
        t2 = time.perf_counter()
        counted = self._count(p0, p1, prim, o, d, ws)
        return counted + (np.array([t1 - t0, t2 - t1, time.perf_counter() - t2]),)

    def _inside(self, rows, o, d):
        """Which of these back-hitting rays started inside a closed object.

        A ray that hits the back of a surface either started in the open below a
        one-sided surface (a plane seen from behind absorbs it) or inside a closed
        object (part of a floor patch under a box): a probe from the same origin along
        the surface (towards the ray's azimuth) tells them apart. Inside a box standing
        on the floor it meets the box's wall from within (a back again); under a table
        top, or in the gap between a ceiling and a lamp hanging just below it, it runs
        out into the room.
        """
        nrm = self.sampler.frames[rows, 2].astype(np.float32)
        t = d - (d * nrm).sum(axis=1, keepdims=True) * nrm
        length = np.linalg.norm(t, axis=1, keepdims=True)
        # A ray along the normal has no azimuth: use the frame's first tangent.
        t = np.where(length > 1e-3, t / np.maximum(length, 1e-30),
                     self.sampler.frames[rows, 0].astype(np.float32))
        return self._hits_back(self.caster.trace_local(np.ascontiguousarray(o),
                                                       np.ascontiguousarray(t)), t)

    def _hits_back(self, prim, d):
        """Whether rays ``d`` that hit triangles ``prim`` met their back (a miss: no)."""
        return np.einsum("ij,ij->i", self.hit_table[prim, :3].view(np.float32), d) > 0.0

    def _may_be_back(self, p0, p1):
        """(P * width,) bool: which (row, column) keys of this batch may be back hits.

        A ray from patch i that hits a planar patch j hits its front whenever all of i
        lies on the front side of j's plane, or in it (the ray travels from that side
        to the plane): only the other pairs, and patches that are not planar, need a
        test per ray. Patch i's box bounds it; within the caster's epsilon counts as in
        the plane (patches meeting at an edge).
        """
        corner, edge1, edge2, flat = (b[p0:p1] for b in self._box)
        lowest = corner @ self._normal_t - self._offset
        lowest += np.minimum(edge1 @ self._normal_t, 0.0)
        lowest += np.minimum(edge2 @ self._normal_t, 0.0)
        lowest -= flat[:, None]
        table = np.zeros((p1 - p0, self.width), bool)
        np.less(lowest, -self.caster.epsilon, out=table[:, :self.n])
        table[:, :self.n] |= self._curved
        return table.reshape(-1)

    def _facing(self, prim, d, ws):
        """Cosine between each ray and the normal of the triangle it hit (0: a miss)."""
        M = len(prim)
        hit = np.take(self.hit_table, prim, axis=0, out=ws.get("hit", (M, 4), np.int32))
        normal, dt = hit.view(np.float32), d.T
        facing = np.multiply(normal[:, 0], dt[0], out=ws.get("facing", (M,), np.float32))
        tmp = ws.get("tmp", (M,), np.float32)
        facing += np.multiply(normal[:, 1], dt[1], out=tmp)
        facing += np.multiply(normal[:, 2], dt[2], out=tmp)
        return facing

    def _count(self, p0, p1, prim, o, d, ws):
        """Count the hits ``prim`` of rays ``o``, ``d`` into rows p0..p1-1 (see ``batch``)."""
        N, P, W = self.N, p1 - p0, self.width
        M = P * N
        key = np.take(self.column, prim, out=ws.get("key", (M,), self.row_key.dtype))
        key += self.row_key[:M]
        # The rays that may have hit a back side, and of those the ones that did.
        if self.pair_table:
            test = np.flatnonzero(np.take(self._may_be_back(p0, p1), key))
            back = test[self._hits_back(prim[test], d[test])]
        else:
            back = np.flatnonzero(self._facing(prim, d, ws) > 0.0)
        if len(back):
            inside = self._inside(p0 + back // N, o[back], d[back])
            key[back] = back // N * W + np.where(inside, self.DROPPED, self.BACK)
        if self.dense_keys:
            counts = np.bincount(key, minlength=P * W).reshape(P, W)
            r, c = np.nonzero(counts[:, :self.n]) if self.F is None else (None, None)
            cnt = None if r is None else counts[r, c]
            rows = counts[:, self.MISS:]
        else:
            key.reshape(P, N).sort(axis=1)  # rows are in order already: sort within each
            r, c, cnt = _distinct(key, W)
            rows = np.zeros((P, 3), np.int64)
            extra = c >= self.MISS
            np.add.at(rows, (r[extra], c[extra] - self.MISS), cnt[extra])
            keep = ~extra
            r, c, cnt = r[keep], c[keep], cnt[keep]
        # Rays that started inside an object are no samples of the patch's view: each
        # row is the fraction of the rest (a patch wholly inside keeps a zero row).
        kept = N - rows[:, 2]
        self.kept[p0:p1] = kept
        scale = np.where(kept > 0, 1.0 / np.maximum(kept, 1), 0.0)
        if rows[:, 0].any():
            esc = np.flatnonzero(prim < 0)
            sky_key = esc // N * skydirs.NBINS + skydirs.bin_index(d[esc])
        else:  # closed around these patches
            sky_key = np.zeros(0, np.intp)
        back_hits = int(rows[:, 1].sum())
        if self.F is not None:  # dense storage: straight into the batch's rows
            if self.dense_keys:
                np.multiply(counts[:, :self.n], scale[:, None], out=self.F[p0:p1],
                            casting="unsafe")
                entries = np.count_nonzero(counts[:, :self.n])
            else:
                self.F[p0 + r, c] = cnt * scale[r]
                entries = len(c)
            if len(sky_key):  # else closed around these patches: the rows stay zero
                bins = np.bincount(sky_key, minlength=P * skydirs.NBINS)
                np.multiply(bins.reshape(P, skydirs.NBINS), scale[:, None],
                            out=self.bins[p0:p1], casting="unsafe")
            return back_hits, entries, None
        sr, sc, scnt = _distinct(np.sort(sky_key), skydirs.NBINS)
        return back_hits, len(c), ((np.bincount(r, minlength=P), c, cnt * scale[r]),
                                   (np.bincount(sr, minlength=P), sc, scnt * scale[sr]))

    def finish(self, parts):
        """The matrix and the sky bins from the batches' results, in batch order."""
        self.back_hits = sum(p[0] for p in parts)
        self.nnz = sum(p[1] for p in parts)
        self.stage_seconds = sum(p[3] for p in parts)
        if self.storage == "dense":
            return DenseMatrix(self.F), self.bins
        return (_csr_from_parts([p[2][0] for p in parts], (self.n, self.n)),
                _csr_from_parts([p[2][1] for p in parts], (self.n, skydirs.NBINS)))


def _distinct(key, width):
    """Rows, columns and multiplicities of the distinct values of a sorted ``key``.

    ``key`` holds row * width + column.
    """
    starts = np.flatnonzero(key[1:] != key[:-1]) + 1
    starts = np.concatenate([[0], starts]) if len(key) else starts
    r, c = np.divmod(key[starts], width)
    return r, c, np.diff(np.append(starts, len(key)))


def _csr_from_parts(parts, shape):
    indptr = np.concatenate([[0], np.cumsum(np.concatenate([p[0] for p in parts]))])
    return CSRMatrix(indptr, np.concatenate([p[1] for p in parts]),
                     np.concatenate([p[2] for p in parts]).astype(np.float32), shape)


def _storage_stats(M, stats):
    stats.update(storage=M.storage, bytes=M.nbytes, density=M.density)
    return stats
