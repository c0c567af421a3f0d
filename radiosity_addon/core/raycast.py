"""One small wrapper around embreex that hides its quirks.

Quirks handled here (see FACTS.md): embreex wants float32 (N, 3) arrays, tnear is fixed
at 0 so origins are offset by the caller's scale-aware epsilon, OCCLUDED answers
0 for "occluded" and -1 for "free", and one ``run()`` uses one core but releases the
GIL, so batches are split over threads (``map`` runs whole batches of work, generation
included, on a persistent pool).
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

    Geometry is translated so its bounding-box centre is at the origin before it is
    rounded to float32: scenes far from the world origin keep their precision.

    Parameters
    ----------
    vertices : (nv, 3) float
    triangles : (nt, 3) int
    threads : int, optional
        Threads to trace on; default all cores.
    """

    def __init__(self, vertices, triangles, threads=None):
        if _rtcs is None:
            raise RuntimeError(f"embreex is not available: {_IMPORT_ERROR}")
        vertices = np.asarray(vertices, dtype=np.float64)
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        self.shift = 0.5 * (lo + hi)
        self.extent = float(np.linalg.norm(hi - lo)) or 1.0
        self.threads = threads or os.cpu_count() or 1
        self._scene = _rtcs.EmbreeScene()
        _TriangleMesh(self._scene,
                      np.ascontiguousarray(vertices - self.shift, dtype=np.float32),
                      np.ascontiguousarray(triangles, dtype=np.int32))

    @property
    def epsilon(self) -> float:
        """Origin offset that clears float32 rounding of the surface anywhere in the scene."""
        # Recentred coordinates are at most extent / 2, where a float32 ulp is
        # extent * 2^-24: 2^-17 of the extent is 128 ulps, far above the rounding of a
        # point computed on a triangle, and far below any patch size.
        return self.extent * 2.0 ** -17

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

    def visible(self, origins, directions, dists) -> np.ndarray:
        """True where nothing lies within ``dists`` along the ray (``directions`` unit)."""
        return self._run(origins, directions, dists, "OCCLUDED") == -1

    def _run(self, origins, directions, dists, query):
        o = np.ascontiguousarray(np.asarray(origins, dtype=np.float64) - self.shift,
                                 dtype=np.float32).reshape(-1, 3)
        d = np.ascontiguousarray(directions, dtype=np.float32).reshape(-1, 3)
        if dists is not None:
            # embreex writes into a float32 tfar array in place: always give it a copy.
            dists = np.array(np.broadcast_to(dists, (len(o),)), dtype=np.float32)
        count = len(o)
        chunks = min(self.threads, max(1, count // _MIN_RAYS_PER_THREAD))
        if chunks == 1:
            return self._scene.run(o, d, dists=dists, query=query)
        self.commit()
        bounds = np.linspace(0, count, chunks + 1).astype(int)

        def part(k):
            s, e = bounds[k], bounds[k + 1]
            return self._scene.run(o[s:e], d[s:e],
                                   dists=None if dists is None else dists[s:e],
                                   query=query)

        return np.concatenate(list(_pool(chunks).map(part, range(chunks))))
