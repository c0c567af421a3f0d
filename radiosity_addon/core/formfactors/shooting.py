"""Form factors by shooting (the report's SR, stratified).

F_ij = (rays from i whose first hit is the front of j) / (rays shot from i). Rays that
hit nothing left the scene: their fraction is the patch's view of the sky, also kept per
direction bin (``skydirs``). Rays that hit the back of a surface count for its back
patch where it has one (``backsides``), else are absorbed there (one-sided surfaces)
and counted in ``stats["back_hits"]``, unless they started inside a closed object (the
part of a floor patch under a box): those are dropped and the row is the fraction of
the rest (``FormFactors.open``, ``stats["dropped"]``).
"""

from __future__ import annotations

import threading
import time
from contextlib import closing

import numpy as np

from .. import backsides, probes, skydirs
from ..matrix import DenseMatrix
from ..sampling import RaySampler, Workspace, hit_table
from ..sparse import CSRMatrix
from .result import FormFactors

# Rays per batch: large enough that NumPy's per-call cost vanishes, small enough that
# a batch's arrays stay in cache (measured: 2^16 beat 2^14 and 2^18). A patch with more
# rays is shot in parts of at most this many, so a batch's memory never depends on N.
BATCH_RAYS = 1 << 16
# Bytes of working memory per ray in flight (origins, directions, temporaries).
BYTES_PER_RAY = 256
# Bytes per ray of the point set every patch shares (``RaySampler``: 96 kept, 192 at
# the peak while it is built, measured with tracemalloc).
SAMPLER_BYTES_PER_RAY = 192
# Distinct 16-bit codes a row's sort can tell apart: the columns themselves while the
# row width fits, else their ranks among the batch's columns (``_row_entries``).
_CODES = 1 << 16
# ``np.take``'s mode where every index is in range by construction (a miss's -1 picks
# the last row, as Python's indexing does): no bounds check per element, a large part
# of a gather's cost.
_IN_RANGE = "wrap"
# Batches a worker traces together in order of direction (``_groups``): the more rays
# in one order, the more of them share the hierarchy's nodes. A group's arrays (its
# rays twice, in both orders) keep a thread within the two batches of BYTES_PER_RAY
# the memory plan allows it (``plan.estimate_bytes``).
TRACE_BATCHES = 4
# Triangles from which a batch's rays are traced in order of direction: in smaller
# scenes the hierarchy stays in cache and the reorder costs about what it saves
# (measured on bench_scale's furnished room).
_ORDER_TRIANGLES = 1 << 16
# Cells per axis of the direction key of ``_by_direction``: 6^3 = 216 cells, one byte
# (NumPy's stable argsort of bytes is one radix pass).
_DIRECTION_CELLS = 6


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
    caster = caster or backsides.ray_caster(patches)
    shooter = _Shooter(patches, int(rays_per_patch), seed, caster, storage)
    n, N = patches.n, shooter.N
    batches = _batches(shooter.sampler, N, caster.threads)
    t1 = time.perf_counter()
    caster.commit()  # Embree's BVH build, on the first use of this caster
    t2 = time.perf_counter()
    groups = _groups(batches, shooter.by_direction and N <= BATCH_RAYS, caster.threads)
    # closing(): a cancelling progress callback stops the workers before it propagates.
    with closing(caster.map(shooter.group, groups)) as results:
        for spans, parts in zip(groups, results):
            for span, part in zip(spans, parts):
                part = shooter.merge(span, part)
                if part is not None:
                    shooter.collect(part)
                if progress is not None:
                    progress((span[1] - 1 + span[3] / N) / n)
    t3 = time.perf_counter()
    M, sky_bins = shooter.finish()
    sky = np.asarray(sky_bins.row_sums() if storage == "csr" else
                     sky_bins.sum(axis=1, dtype=np.float64), dtype=np.float64)
    t4 = time.perf_counter()
    stats = {"rays": n * N, "seconds": time.perf_counter() - t0, "threads": caster.threads,
             "back_hits": shooter.back_hits / max(1, n * N),
             "dropped": float(1.0 - shooter.kept.sum() / max(1, n * N)), "storage": M.storage,
             # Seconds summed over the worker threads, per stage.
             "stage_seconds": dict(zip(("generate", "trace", "count"),
                                       shooter.stage_seconds.tolist())),
             # Seconds on the calling thread alone: the point set and tables, the BVH
             # build, the matrix from the rows collected.
             "serial_seconds": {"setup": t1 - t0, "commit": t2 - t1, "finish": t4 - t3},
             "bytes": M.nbytes, "density": shooter.nnz / max(1, n * n)}
    return FormFactors(M, sky, N, "shooting", stats, sky_bins, shooter.kept / N)


def _batches(sampler, N, threads):
    """Batches (p0, p1, k0, k1) for the workers: rays k0..k1-1 of patches p0..p1-1.

    Whole patches, about ``BATCH_RAYS`` rays a batch, all rectangles or none
    (``RaySampler.runs``), the last ones a quarter of that, so that at the end no thread
    waits long for another's last batch. A patch of more than ``BATCH_RAYS`` rays is
    split into equal parts of at most that many, one patch a batch.
    """
    if N > BATCH_RAYS:
        cuts = np.linspace(0, N, -(-N // BATCH_RAYS) + 1).astype(int).tolist()
        return [(p, p + 1, k0, k1) for p in range(sampler.n)
                for k0, k1 in zip(cuts[:-1], cuts[1:])]
    spans = sampler.runs(max(1, BATCH_RAYS // N))
    head, tail = spans[:-2 * threads], []
    for p0, p1 in spans[len(head):]:
        cuts = np.linspace(p0, p1, min(4, p1 - p0) + 1).astype(int)
        tail += list(zip(cuts[:-1].tolist(), cuts[1:].tolist()))
    return [(p0, p1, 0, N) for p0, p1 in head + tail]


def _groups(batches, together, threads):
    """``batches`` in the groups a worker traces at once: ``TRACE_BATCHES`` consecutive
    ones (``together``: traced by direction, where more rays in one order share more of
    the hierarchy's nodes), the last ``8 * threads`` alone (the short batches that
    balance the threads' ends); else each alone."""
    if not together:
        return [[b] for b in batches]
    cut = max(0, len(batches) - 8 * threads)
    return ([batches[i:min(cut, i + TRACE_BATCHES)] for i in range(0, cut, TRACE_BATCHES)]
            + [[b] for b in batches[cut:]])


class _Shooter:
    """Per-batch work of ``shoot``: generate, trace and count on a worker thread.

    Each ray lands in one column of its patch's row: the patch whose front it hits
    (0..n-1), ``MISS`` (it left the scene), ``BACK`` (the back of a surface absorbed it)
    or ``DROPPED`` (it started inside a closed object: see ``_inside``).
    """

    def __init__(self, patches, N, seed, caster, storage):
        self.n, self.N, self.storage = patches.n, N, storage
        self.caster = caster
        self.by_direction = len(patches.triangles) >= _ORDER_TRIANGLES
        # The elevation shift first: a patch's rays then do not depend on n.
        rng = np.random.default_rng(seed)
        elevation = rng.random()
        self.shifts = rng.random((patches.n, 4))
        self.sampler = RaySampler(patches, N, caster.shift, caster.tri_offset, elevation)
        # Each patch's frame, (3, 3, n) float32, for the probes of ``_inside``.
        self._frames32 = np.ascontiguousarray(self.sampler.frames.transpose(1, 2, 0),
                                              dtype=np.float32)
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
            self._lift = sm.lift.astype(np.float32)
            self._curved = ~sm.planar
        step = max(1, BATCH_RAYS // N)
        per_patch = min(N, BATCH_RAYS)  # rays of one patch in a batch, at most
        # bincount wants intp (other keys are converted first, a pass as long as the
        # count itself); int32 sorts faster.
        keys = (np.intp if self.dense_keys or step * self.width >= 2 ** 31 else np.int32)
        # Per triangle its normal and the column it counts in (``sampling.hit_table``),
        # the column also alone in ``column`` for the pair-table route, which needs no
        # normal for most rays.
        self.hit_table = hit_table(self.sampler.tri_normal.T, patches.tri_patch, self.MISS)
        self.column = np.ascontiguousarray(self.hit_table[:, 3], dtype=keys)
        # Per triangle the column a hit on its back counts in: its back patch, or BACK.
        self.back_column = backsides.back_rows(patches, self.BACK)
        # Key offset of every ray of a batch: its patch's row times the row width.
        self.row_key = np.repeat(np.arange(step, dtype=keys) * self.width, per_patch)
        self.F = np.zeros((n, n), np.float32) if storage == "dense" else None
        self.bins = np.zeros((n, skydirs.NBINS), np.float32) if storage == "dense" else None
        self.kept = np.full(n, N, np.int64)  # rays of each patch not dropped
        self.back_hits, self.nnz, self.stage_seconds = 0, 0, np.zeros(3)
        if storage == "csr":  # a row holds at most one entry per ray and per column
            self.rows = _Rows((n, n), min(N, n))
            self.sky_rows = _Rows((n, skydirs.NBINS), min(N, skydirs.NBINS))
        self._sums = None  # counts of the patch being shot in parts (``merge``)
        self._local = threading.local()  # one Workspace per worker thread

    def group(self, spans):
        """Generate, trace and count the rays of batches ``spans`` (each (p0, p1, k0,
        k1): rays k0..k1-1 of patches p0..p1-1), one result per batch.

        In a large scene a group's rays are traced together in the order of their
        directions (``_by_direction``; that reorder counts as generation, putting the
        hits back in the rays' order as counting; the group's generation and trace
        seconds are shared among its batches by their rays).

        Each result is (back hits, entries, CSR parts or None, seconds of the three
        stages); for a part of one patch's rays (counts by column (width,), counts by
        sky bin, seconds), which ``merge`` gathers.
        """
        ws = getattr(self._local, "workspace", None)
        if ws is None:
            ws = self._local.workspace = Workspace()
        t0 = time.perf_counter()
        if not self.by_direction:
            p0, p1, k0, k1 = spans[0]
            o, d = self.sampler.rays(p0, p1, self.shifts[p0:p1], ws, k0, k1)
            t1 = time.perf_counter()
            prim = self.caster.trace_local(o, d)
            t2 = time.perf_counter()
            counted = self._count(p0, p1, prim, o, d, ws)
            return [counted + (np.array([t1 - t0, t2 - t1, time.perf_counter() - t2]),)]
        ends = np.cumsum([0] + [(p1 - p0) * (k1 - k0) for p0, p1, k0, k1 in spans])
        o = ws.get("group_o", (3, ends[-1]), np.float32)
        d = ws.get("group_d", (3, ends[-1]), np.float32)
        for (p0, p1, k0, k1), a, b in zip(spans, ends[:-1], ends[1:]):
            oo, dd = self.sampler.rays(p0, p1, self.shifts[p0:p1], ws, k0, k1)
            o[:, a:b], d[:, a:b] = oo.T, dd.T
        order = _by_direction(d.T, ws)
        so = np.take(o, order, axis=1, mode=_IN_RANGE,
                     out=ws.get("sorted_o", o.shape, np.float32))
        sd = np.take(d, order, axis=1, mode=_IN_RANGE,
                     out=ws.get("sorted_d", d.shape, np.float32))
        t1 = time.perf_counter()
        hit = self.caster.trace_local(so.T, sd.T)
        t2 = time.perf_counter()
        prim = ws.get("prim", hit.shape, hit.dtype)
        prim[order] = hit
        out, t3 = [], t2
        for (p0, p1, k0, k1), a, b in zip(spans, ends[:-1], ends[1:]):
            counted = self._count(p0, p1, prim[a:b], o[:, a:b].T, d[:, a:b].T, ws)
            share, t4 = (b - a) / ends[-1], time.perf_counter()
            out.append(counted + (np.array([(t1 - t0) * share, (t2 - t1) * share, t4 - t3]),))
            t3 = t4
        return out

    def _inside(self, rows, o, d):
        """Which of these back-hitting rays (origins, directions ``o``, ``d`` (3, m)
        float32 from patches ``rows``) started inside a closed object.

        A ray that hits the back of a surface either started in the open below a
        one-sided surface (a plane seen from behind absorbs it) or inside a closed
        object (part of a floor patch under a box): a probe from the same origin along
        the surface (towards the ray's azimuth) tells them apart. Inside a box standing
        on the floor it meets the box's wall from within (a back again); under a table
        top, or in the gap between a ceiling and a lamp hanging just below it, it runs
        out into the room. A probe meeting the back of a face with a back patch
        (``backsides``: reached from the open) ran into no object either.
        """
        # Component-major (3, m) float32, each step in the order of a sum over the last
        # axis of (m, 3) rows (the same roundings), without the short-axis reductions.
        frames = self._frames32
        nrm = np.take(frames[2], rows, axis=1, mode=_IN_RANGE)
        dot = d[0] * nrm[0]
        dot += d[1] * nrm[1]
        dot += d[2] * nrm[2]
        t = d - dot * nrm
        length = t[0] * t[0]
        length += t[1] * t[1]
        length += t[2] * t[2]
        np.sqrt(length, out=length)
        t /= np.maximum(length, np.float32(1e-30))
        # A ray along the normal has no azimuth: use the frame's first tangent.
        along = np.flatnonzero(length <= 1e-3)
        t[:, along] = np.take(frames[0], rows[along], axis=1, mode=_IN_RANGE)
        # The first hit alone (no distances): only whether it is a back.
        t = np.ascontiguousarray(t.T)
        prim = self.caster.trace_local(o.T, t)
        back = probes.meets_back(self.caster.tri_normal, prim, t)
        return back & (self.back_column[prim] == self.BACK)

    def _hits_back(self, prim, d):
        """Whether rays ``d`` that hit triangles ``prim`` met their back (a miss: no)."""
        return probes.meets_back(self.hit_table[:, :3].view(np.float32), prim, d)

    def _may_be_back(self, p0, p1):
        """(P * width,) bool: which (row, column) keys of this batch may be back hits.

        A ray from patch i that hits a planar patch j hits its front whenever all of i
        lies on the front side of j's plane, or in it (the ray travels from that side
        to the plane): only the other pairs, and patches that are not planar, need a
        test per ray. Patch i's box bounds it; within the two patches' origin lifts
        counts as in the plane (patches meeting at an edge).
        """
        corner, edge1, edge2, flat = (b[p0:p1] for b in self._box)
        lowest = corner @ self._normal_t - self._offset
        lowest += np.minimum(edge1 @ self._normal_t, 0.0)
        lowest += np.minimum(edge2 @ self._normal_t, 0.0)
        lowest -= flat[:, None]
        lowest += self._lift[p0:p1, None]
        table = np.zeros((p1 - p0, self.width), bool)
        np.less(lowest, -self._lift, out=table[:, :self.n])
        table[:, :self.n] |= self._curved
        return table.reshape(-1)

    def _facing(self, hit, d, ws):
        """Cosine between each ray and the normal of the triangle it hit (0: a miss), from
        the rays' rows of ``hit_table``."""
        M = len(hit)
        normal, dt = hit.view(np.float32), d.T
        facing = np.multiply(normal[:, 0], dt[0], out=ws.get("facing", (M,), np.float32))
        tmp = ws.get("tmp", (M,), np.float32)
        facing += np.multiply(normal[:, 1], dt[1], out=tmp)
        facing += np.multiply(normal[:, 2], dt[2], out=tmp)
        return facing

    def _count(self, p0, p1, prim, o, d, ws):
        """Count the hits ``prim`` of rays ``o``, ``d`` into rows p0..p1-1 (see ``batch``)."""
        P, W, M = p1 - p0, self.width, len(prim)
        N = M // P  # rays of each patch in this batch
        key = ws.get("key", (M,), self.row_key.dtype)
        # The rays that may have hit a back side, and of those the ones that did.
        if self.pair_table:
            np.take(self.column, prim, out=key, mode=_IN_RANGE)
            key += self.row_key[:M]
            test = np.flatnonzero(np.take(self._may_be_back(p0, p1), key, mode=_IN_RANGE))
            back = test[self._hits_back(prim[test], d[test])]
        else:  # every ray tested: its column and normal from one take of its row
            hit = np.take(self.hit_table, prim, axis=0, out=ws.get("hit", (M, 4), np.int32),
                          mode=_IN_RANGE)
            back = np.flatnonzero(self._facing(hit, d, ws) > 0.0)
        fate = None
        if len(back):
            inside = self._inside(p0 + back // N, np.take(o.T, back, axis=1, mode=_IN_RANGE),
                                  np.take(d.T, back, axis=1, mode=_IN_RANGE))
            fate = np.where(inside, self.DROPPED, self.back_column[prim[back]])
        if not self.dense_keys and N == self.N:  # whole rows, sorted within each
            per_row, c, cnt, rows = self._row_entries(hit[:, 3], back, fate, P, N, ws)
        else:
            if not self.pair_table:
                np.add(hit[:, 3], self.row_key[:M], out=key)
            if len(back):
                key[back] = back // N * W + fate
            if N < self.N:  # a part of one patch's rays: ``merge`` makes its row
                esc = np.flatnonzero(prim < 0)
                return (np.bincount(key, minlength=W),
                        np.bincount(skydirs.bin_index(d[esc]), minlength=skydirs.NBINS))
            counts = np.bincount(key, minlength=P * W).reshape(P, W)
            r, c = np.nonzero(counts[:, :self.n]) if self.F is None else (None, None)
            cnt = None if r is None else counts[r, c]
            per_row = None if r is None else np.bincount(r, minlength=P)
            rows = counts[:, self.MISS:]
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
                r = np.repeat(np.arange(P), per_row)
                self.F[p0 + r, c] = cnt * scale[r]
                entries = len(c)
            if len(sky_key):  # else closed around these patches: the rows stay zero
                bins = np.bincount(sky_key, minlength=P * skydirs.NBINS)
                np.multiply(bins.reshape(P, skydirs.NBINS), scale[:, None],
                            out=self.bins[p0:p1], casting="unsafe")
            return back_hits, entries, None
        sr, sc, scnt = _distinct(np.sort(sky_key), skydirs.NBINS)
        # float32 here: the matrix's own type, as ``_Rows`` keeps them (the float64
        # products rounded, written straight into float32).
        values = np.multiply(cnt, np.repeat(scale, per_row), casting="unsafe",
                             out=np.empty(len(cnt), np.float32))
        return back_hits, len(c), ((per_row, c, values),
                                   (np.bincount(sr, minlength=P), sc,
                                    (scnt * scale[sr]).astype(np.float32)))

    def _row_entries(self, col, back, fate, P, N, ws):
        """The entries of P whole rows of N rays each, columns in order within each row:
        ``col`` (P * N,) is each ray's column, ``fate`` the column of the back-hitting
        rays ``back`` instead.

        Returns (entries per row (P,), their columns, their multiplicities, (P, 3) rays
        per row that missed, hit a back or were dropped).

        Sorted as 16-bit values (NumPy's stable sort is a radix sort there, far cheaper
        than sorting int32 keys; docs/scale.md): the columns themselves while they fit,
        else their ranks among the batch's distinct columns, of which there are at most
        ``BATCH_RAYS``.
        """
        M = P * N
        c16 = ws.get("c16", (M,), np.uint16)
        extras = np.array([self.MISS, self.BACK, self.DROPPED])
        if self.width <= _CODES:
            np.copyto(c16, col, casting="unsafe")
            if len(back):
                c16[back] = fate
            labels = None
        else:
            # As intp: indexing and ``np.take`` convert other index types to intp first,
            # a pass and a fresh array each time.
            ci = ws.get("ci", (M,), np.intp)
            ci[:] = col
            if len(back):
                ci[back] = fate
            present = ws.get("present", (self.width,), bool)
            present[:] = False
            present[ci] = True
            labels = np.flatnonzero(present)
            rank = ws.get("rank", (self.width,), np.uint16)
            rank[labels] = np.arange(len(labels), dtype=np.uint16)
            np.take(rank, ci, out=c16, mode=_IN_RANGE)
            labels = labels.astype(np.int32)  # gathered by the entries' codes below
            # An extra column absent from the batch gets a code no ray has.
            extras = np.where(present[extras], rank[extras], len(labels))
        grid = c16.reshape(P, N)
        grid.sort(axis=1, kind="stable")
        new = ws.get("new", (M,), bool)
        np.not_equal(c16[1:], c16[:-1], out=new[1:])
        new[::N] = True  # each row starts a run
        starts = np.flatnonzero(new)
        cnt = np.diff(starts, append=M)
        code = np.take(c16, starts, mode=_IN_RANGE)
        # The extra columns are the three largest: they end each row, one run each.
        first = extras.min()
        entry = code < first
        rows = np.zeros((P, 3), np.int64)
        if not entry.all():  # each extra column is one run of its row, if any
            ex = np.flatnonzero(~entry)
            for k, e in enumerate(extras):
                run = ex[code[ex] == e]
                rows[starts[run] // N, k] = cnt[run]
        per_row = np.count_nonzero(new.reshape(P, N), axis=1) - np.count_nonzero(rows, axis=1)
        c = code[entry]
        c = c.astype(np.int32) if labels is None else np.take(labels, c, mode=_IN_RANGE)
        return per_row, c, cnt[entry], rows

    def merge(self, span, part):
        """``part`` of batch ``span`` as ``finish`` takes it, in batch order; the parts of
        a patch shot in several batches are summed until its last, which gives the row
        (None until then)."""
        p0, _, k0, k1 = span
        if k1 - k0 == self.N:
            return part
        if k0 == 0:
            self._sums = [np.zeros(self.width, np.int64), np.zeros(skydirs.NBINS, np.int64),
                          np.zeros(3)]
        for total, value in zip(self._sums, part):
            total += value
        if k1 < self.N:
            return None
        counts, sky, seconds = self._sums
        kept = self.N - int(counts[self.DROPPED])
        self.kept[p0] = kept
        scale = 1.0 / kept if kept > 0 else 0.0
        c, sc = np.flatnonzero(counts[:self.n]), np.flatnonzero(sky)
        if self.F is not None:
            self.F[p0, c] = counts[c] * scale
            self.bins[p0, sc] = sky[sc] * scale
            csr = None
        else:
            csr = ((np.array([len(c)]), c, (counts[c] * scale).astype(np.float32)),
                   (np.array([len(sc)]), sc, (sky[sc] * scale).astype(np.float32)))
        return int(counts[self.BACK]), len(c), csr, seconds

    def collect(self, part):
        """Take a batch's result from ``merge``, in batch order (on the calling thread,
        while the workers go on)."""
        self.back_hits += part[0]
        self.nnz += part[1]
        self.stage_seconds += part[3]
        if part[2] is not None:
            self.rows.append(*part[2][0])
            self.sky_rows.append(*part[2][1])

    def finish(self):
        """The matrix and the sky bins of the results collected."""
        if self.storage == "dense":
            return DenseMatrix(self.F), self.bins
        return self.rows.matrix(), self.sky_rows.matrix()


def _by_direction(d, ws):
    """An order of rays ``d`` (M, 3) float32 (unit vectors) by the cell of their
    direction (a 6 x 6 x 6 grid over the cube [-1, 1]^3).

    Embree traces one ray at a time: rays in similar directions from nearby origins one
    after the other visit the same nodes of the scene's hierarchy while they are in
    cache. A batch's origins are close together (neighbouring patches), so its rays are
    ordered by direction alone. Stable: within a cell, the batch's own order.
    """
    M = len(d)
    # (d + 1) * scale in [0, 6): the largest component, 1, stays in the last cell.
    scale = np.float32(_DIRECTION_CELLS / 2 * (1 - 2.0 ** -20))
    key = ws.get("direction_key", (M,), np.uint8)
    cell = ws.get("direction_cell", (M,), np.uint8)
    tmp = ws.get("direction_tmp", (M,), np.float32)
    key[:] = 0
    for dc in d.T:
        np.add(dc, np.float32(1.0), out=tmp)
        tmp *= scale
        np.copyto(cell, tmp, casting="unsafe")  # truncation: the cell's index
        key *= _DIRECTION_CELLS
        key += cell
    return np.argsort(key, kind="stable")


def _distinct(key, width):
    """Rows, columns and multiplicities of the distinct values of a sorted ``key``.

    ``key`` holds row * width + column.
    """
    starts = np.flatnonzero(key[1:] != key[:-1]) + 1
    starts = np.concatenate([[0], starts]) if len(key) else starts
    r, c = np.divmod(key[starts], width)
    return r, c, np.diff(np.append(starts, len(key)))


class _Rows:
    """CSR rows appended in order into arrays of their largest possible size.

    Each batch's rows are copied in as they arrive, and the arrays are cut to the
    entries at the end in place (a shrinking realloc): no concatenation of every part
    on the calling thread after the last batch. Only the pages written are ever
    touched, so the unused tail costs address space, not memory.
    """

    def __init__(self, shape, per_row):
        self.shape = shape
        self.indices = np.empty(shape[0] * per_row, np.int32)
        self.data = np.empty(shape[0] * per_row, np.float32)
        self.counts, self.nnz = [], 0

    def append(self, counts, columns, values):
        """Rows with ``counts`` (rows,) entries each, their ``columns`` and ``values``."""
        end = self.nnz + len(columns)
        self.indices[self.nnz:end] = columns
        self.data[self.nnz:end] = values
        self.counts.append(counts)
        self.nnz = end

    def matrix(self):
        # No view of these arrays is kept (appends only write through slices).
        self.indices.resize(self.nnz, refcheck=False)
        self.data.resize(self.nnz, refcheck=False)
        indptr = np.concatenate([[0], np.cumsum(np.concatenate(self.counts))])
        return CSRMatrix(indptr, self.indices, self.data, self.shape)
