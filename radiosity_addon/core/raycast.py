"""One small wrapper around embreex that hides its quirks.

Quirks handled here: embreex wants float32 (N, 3) arrays, tnear is fixed at 0 so
origins are offset by the caller (``offsets``, ``tri_offset``), OCCLUDED answers 0 for
"occluded" and -1 for "free" (and its ``output=1`` is unusable), INTERSECT with
``output=1`` gives the hit triangle and its distance from one trace (``hit``), and one
``run()`` uses one core but releases the GIL, so batches are split over threads (``map``
runs whole batches of work, generation included, on a persistent pool).
"""

from __future__ import annotations

import os
import threading
from collections import deque
from concurrent.futures import ThreadPoolExecutor, wait
from itertools import islice

import numpy as np

try:
    from embreex import rtcore_scene as _rtcs
    from embreex.mesh_construction import TriangleMesh as _TriangleMesh
except ImportError as exc:  # pragma: no cover - only without the wheel
    _rtcs = None
    _IMPORT_ERROR = exc

# Origin offsets are this fraction of the magnitude of the recentred float32
# coordinates (128 ulps): far above the rounding of a point computed on a triangle and
# of Embree's own arithmetic there, far below any patch size.
_OFFSET = 2.0 ** -16
# Below this many rays a thread pool costs more than it saves.
_MIN_RAYS_PER_THREAD = 20000
# Worker pools by size, started once: starting threads costs milliseconds per call.
_POOLS = {}
_POOLS_LOCK = threading.Lock()


def _pool(threads):
    with _POOLS_LOCK:
        if threads not in _POOLS:
            _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="raycast")
        return _POOLS[threads]


class RayCaster:
    """Closest-hit and visibility queries against a fixed triangle set.

    Geometry is translated to where its area is (``shift``: the area-weighted median of
    the triangle centroids, per axis) before it is rounded to float32: scenes far from
    the world origin keep their precision, and a small object far from the rest (a
    forgotten plane at the origin) costs the rest none.

    Ray origins must be lifted off their surface (Embree's tnear is 0). The lift
    (``offsets``, ``tri_offset``) is ``2^-16`` (128 float32 ulps) of the local
    coordinates' magnitude: of a triangle, its largest recentred coordinate, so it grows
    with the triangle's size and its distance from ``shift`` -- the two things the
    float32 rounding of a point on it depends on -- and never with unrelated geometry
    elsewhere. A floor, the area-weighted median of those magnitudes, keeps small
    triangles near ``shift`` clear of their large coplanar neighbours' rounding.

    Parameters
    ----------
    vertices : (nv, 3) float
    triangles : (nt, 3) int
    threads : int, optional
        Threads to trace on; default all cores.

    Attributes
    ----------
    shift : (3,) float64
        Subtracted from every position before it goes to Embree.
    tri_offset : (nt,) float64
        Origin lift for rays leaving each triangle.
    tri_normal : (nt + 1, 3) float32
        Unit normal of each triangle (front side: counter-clockwise); the last row, which
        a miss's index -1 picks, is zero.
    """

    def __init__(self, vertices, triangles, threads=None):
        if _rtcs is None:
            raise RuntimeError(f"embreex is not available: {_IMPORT_ERROR}")
        vertices = np.asarray(vertices, dtype=np.float64)
        triangles = np.asarray(triangles, dtype=np.int64)
        tri = vertices[triangles]  # (nt, 3, 3)
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        double_area = np.linalg.norm(cross, axis=1)
        weight = double_area if double_area.sum() > 0 else np.ones(len(tri))
        self.shift = np.array([_weighted_median(c, weight) for c in tri.mean(axis=1).T])
        # Each triangle's largest recentred coordinate, from its vertices'.
        scale = np.abs(vertices - self.shift).max(axis=1)[triangles].max(axis=1)
        self._floor = _weighted_median(scale, weight)
        self.tri_offset = _OFFSET * np.maximum(scale, self._floor)
        self.tri_normal = np.zeros((len(tri) + 1, 3), np.float32)
        self.tri_normal[:-1] = cross / np.maximum(double_area, 1e-300)[:, None]
        self.threads = threads or os.cpu_count() or 1
        self._scene = _rtcs.EmbreeScene()
        _TriangleMesh(self._scene,
                      np.ascontiguousarray(vertices - self.shift, dtype=np.float32),
                      np.ascontiguousarray(triangles, dtype=np.int32))

    def offsets(self, points) -> np.ndarray:
        """(m,) origin lifts for rays leaving surfaces at ``points`` (m, 3), world units.

        ``2^-16`` of the points' largest recentred coordinate, at least that of the
        median triangle (see the class docstring).
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        # By columns: a max over rows of 3 is ten times slower.
        largest = np.abs(p[:, 0] - self.shift[0])
        for c in (1, 2):
            np.maximum(largest, np.abs(p[:, c] - self.shift[c]), out=largest)
        return _OFFSET * np.maximum(largest, self._floor)

    def commit(self):
        """Build the acceleration structure now (a run() from two threads at once would race)."""
        if not self._scene.is_committed:
            self._scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32),
                            query="INTERSECT")

    def trace_local(self, origins, directions, query="INTERSECT", dists=None):
        """One Embree call on the calling thread, for rays already in scene coordinates.

        ``origins`` and ``directions`` are float32 (m, 3) arrays or views with any
        strides (embreex reads them element by element), origins with ``shift``
        already subtracted; call ``commit()`` first when threads share the scene.
        """
        return self._scene.run(origins, directions, dists=dists, query=query)

    def hit_local(self, origins, directions, dists=None):
        """``hit`` for rays already in scene coordinates, on the calling thread (as
        ``trace_local``); with ``dists`` (m,) only hits closer than them count (the
        traversal stops there, which is cheaper for short probes)."""
        if dists is not None:
            dists = np.array(dists, dtype=np.float32)  # embreex writes into it
        return _prim_and_distance(self._scene.run(origins, directions, dists=dists,
                                                  query="INTERSECT", output=1))

    def visible_local(self, origins, directions, dists):
        """``visible`` for rays already in scene coordinates, on the calling thread (as
        ``trace_local``)."""
        dists = np.array(dists, dtype=np.float32)  # embreex writes into it
        # Any strides (as ``trace_local``): a transposed view stays one, cast if need be.
        return self._scene.run(np.asarray(origins, dtype=np.float32),
                               np.asarray(directions, dtype=np.float32),
                               dists=dists, query="OCCLUDED") == -1

    def map(self, fn, items):
        """Yield ``fn(item)`` for each item in order, computed on ``threads`` threads.

        ``fn`` should spend its time in Embree and NumPy, which release the GIL. At most
        ``2 * threads`` items are in flight; closing the generator (say, because the
        consumer raised) cancels the rest and waits for the running ones.
        """
        self.commit()
        pool = _pool(self.threads)
        items = iter(items)
        pending = deque(pool.submit(fn, it) for it in islice(items, 2 * self.threads))
        try:
            while pending:
                result = pending.popleft().result()
                pending.extend(pool.submit(fn, it) for it in islice(items, 1))
                yield result
        finally:
            for f in pending:
                f.cancel()
            wait(pending)

    def intersect(self, origins, directions) -> np.ndarray:
        """Index of the first triangle hit by each ray, -1 for a miss."""
        return self._run(origins, directions, None, "INTERSECT")

    def distance(self, origins, directions) -> np.ndarray:
        """Distance to the first hit (float32), ``inf`` for a miss."""
        t = self._run(origins, directions, None, "DISTANCE")
        return np.where(t >= 1e36, np.inf, t)

    def hit(self, origins, directions):
        """First triangle hit by each ray (-1 for a miss) and its distance (float32,
        ``inf`` for a miss), from one trace."""
        return self._run(origins, directions, None, "INTERSECT", hit=True)

    def visible(self, origins, directions, dists) -> np.ndarray:
        """True where nothing lies within ``dists`` along the ray (``directions`` unit)."""
        return self._run(origins, directions, dists, "OCCLUDED") == -1

    def _run(self, origins, directions, dists, query, hit=False):
        o = np.ascontiguousarray(np.asarray(origins, dtype=np.float64) - self.shift,
                                 dtype=np.float32).reshape(-1, 3)
        d = np.ascontiguousarray(directions, dtype=np.float32).reshape(-1, 3)
        if dists is not None:
            # embreex writes into a float32 tfar array in place: always give it a copy.
            dists = np.array(np.broadcast_to(dists, (len(o),)), dtype=np.float32)
        count = len(o)
        chunks = min(self.threads, max(1, count // _MIN_RAYS_PER_THREAD))
        output = 1 if hit else None

        def part(k):
            s, e = bounds[k], bounds[k + 1]
            out = self._scene.run(o[s:e], d[s:e], dists=None if dists is None else dists[s:e],
                                  query=query, output=output)
            return _prim_and_distance(out) if hit else out

        bounds = np.linspace(0, count, chunks + 1).astype(int)
        if chunks == 1:
            return part(0)
        self.commit()
        parts = list(_pool(chunks).map(part, range(chunks)))
        if hit:
            return tuple(np.concatenate(a) for a in zip(*parts))
        return np.concatenate(parts)


def _prim_and_distance(out):
    """(primID, tfar with ``inf`` for a miss) of an ``output=1`` answer."""
    t = out["tfar"]
    return out["primID"], np.where(t >= 1e36, np.float32(np.inf), t)


def _weighted_median(values, weights):
    """The value below and above which half of ``weights`` lies (midpoint of a tie)."""
    order = np.argsort(values, kind="stable")
    v, cum = values[order], np.cumsum(weights[order])
    half = 0.5 * cum[-1]
    lo = v[min(np.searchsorted(cum, half, side="left"), len(v) - 1)]
    hi = v[min(np.searchsorted(cum, half, side="right"), len(v) - 1)]
    return 0.5 * (lo + hi)
