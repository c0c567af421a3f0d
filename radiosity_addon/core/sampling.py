"""Stratified ray origins on patches and cosine-distributed directions, fast.

Every patch gets the same 4-D point set of N points with its own random
Cranley-Patterson shift: the rays of one patch are stratified over its area and
hemisphere (error falls faster than 1/sqrt(N)), while patches stay independent. The
point set is *padded*: a 2-D Kronecker set for the position, a 2-D Fibonacci lattice
for the direction (as even as 2-D sets get), paired by a fixed random permutation
(chosen over one 4-D Kronecker (R4) set on the closed-cube study of the benchmark).

Speed (generating rays must cost less than Embree tracing them, docs/form_factors.md):
nothing is done per ray that can be done per patch or per triangle.

- The template is sorted by its first coordinate u1 and stored twice in a row, so the
  shifted points of a patch, in increasing shifted u1, are one contiguous slice of it
  (copied whole by fancy indexing a window view).
- A patch that is one rectangle (a quad, a grid of quads: ``patch_boxes``) maps its
  points with one (N x 3) by (3 x 3) matrix product: corner + u1 edge1 + u2 edge2.
- On other patches u1 picks the triangle by area (inverse CDF). Because the slice is
  sorted, the number of rays of each triangle follows from one ``searchsorted`` per
  *triangle*, and the per-ray triangle rows come from ``np.repeat`` instead of a
  per-ray search.
- The shift of the azimuth coordinate is a rotation of the patch's tangent frame, and
  the elevation shift is one per sampler (shared by all patches, still random per
  seed): the local directions are computed once, and a patch's directions are one
  (N x 3) by (3 x 3) matrix product.
- Everything is float32 in the ray caster's recentred coordinates, ready for Embree.
"""

from __future__ import annotations

import math
import weakref
from types import SimpleNamespace

import numpy as np

# Plastic number (root of x^3 = x + 1): the best-spread 2-D Kronecker sequence.
_PLASTIC = 1.324717957244746
_GOLDEN = (1.0 + 5.0 ** 0.5) / 2.0


def padded_points(count):
    """(count, 4) points: 2-D Kronecker (position) beside a 2-D Fibonacci lattice (direction).

    The lattice (k + 1/2) / N, frac(k / golden) spreads cosine-mapped directions like a
    Vogel spiral; a fixed permutation pairs it with positions.
    """
    k = np.arange(count, dtype=np.float64)
    pos = ((k[:, None] + 1.0) * np.array([1.0 / _PLASTIC, 1.0 / _PLASTIC ** 2])) % 1.0
    lattice = np.stack([(k + 0.5) / count, (k / _GOLDEN + 0.5) % 1.0], axis=1)
    return np.concatenate([pos, lattice[np.random.default_rng(12345).permutation(count)]], axis=1)


# Runs of rows apart by at most this many patches are batched as one (a batch costs
# about as much as this many patches: a few patches too many cost less than a batch).
_ROW_GAP = 16


def row_spans(n, step, rows=None):
    """(p0, p1) runs of at most ``step`` consecutive patches covering ``rows`` (bool
    (n,) or None: every patch), in order; short gaps between rows are covered too."""
    if rows is None:
        return [(p0, min(n, p0 + step)) for p0 in range(0, n, step)]
    idx = np.flatnonzero(rows)
    if not len(idx):
        return []
    starts = np.concatenate([[0], np.flatnonzero(np.diff(idx) > _ROW_GAP + 1) + 1])
    ends = np.append(starts[1:], len(idx))
    out = []
    for a, b in zip(idx[starts].tolist(), (idx[ends - 1] + 1).tolist()):
        out += [(p0, min(b, p0 + step)) for p0 in range(a, b, step)]
    return out


def tangent_frames(normals):
    """(n, 3, 3) orthonormal frames whose third row is the normal."""
    n = np.asarray(normals, dtype=np.float64)
    by_x = np.abs(n[:, 0]) < 0.9  # the helper axis: x, else y
    helper = np.array([by_x, ~by_x, np.zeros_like(by_x)], dtype=np.float64)
    # By components (np.cross and norms over length-3 rows are slow), the same
    # products, differences and sums in the same order.
    t = _cross(n.T, helper)
    t /= np.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    return np.stack([t.T, _cross(n.T, t).T, n], axis=1)


def _cross(a, b):
    """Cross products (3, m) of the columns of ``a`` and ``b`` (3, m), as np.cross."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def hit_table(tri_normal, tri_patch, miss, back=None):
    """(nt + 1, 4) int32, one row per triangle for a single ``np.take`` per hit: its
    normal (nt, 3) as float32 bits and its patch. The last row, which a miss's index -1
    picks, has a zero normal (no side) and ``miss``. With ``back`` (nt,), the row a hit
    on each triangle's back takes (``backsides.back_rows``), a fifth column."""
    nt = len(tri_patch)
    table = np.zeros((nt + 1, 4 if back is None else 5), np.int32)
    table[:nt, :3] = np.asarray(tri_normal, np.float32).view(np.int32)
    table[:nt, 3] = tri_patch
    table[nt, 3] = miss
    if back is not None:
        table[:nt, 4] = back
        table[nt, 4] = miss
    return table


def turned(frames, angles):
    """``tangent_frames`` turned about their normals by ``angles`` (radians)."""
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    return np.stack([c * frames[:, 0] + s * frames[:, 1], c * frames[:, 1] - s * frames[:, 0],
                     frames[:, 2]], axis=1)


def triangle_normals(e1, e2):
    """Unit normals (3, nt) of triangles with edges ``e1``, ``e2`` given as (3, nt)."""
    # By components: np.cross and norms over length-3 rows are slow.
    c = np.stack([e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                  e1[0] * e2[1] - e1[1] * e2[0]])
    return c / np.maximum(np.sqrt((c * c).sum(axis=0)), 1e-300)


def patch_boxes(v0, e1, e2, tri_first, normals, area):
    """Each patch's box in its plane, how flat it is, and whether it is the box.

    ``v0``, ``e1``, ``e2`` (3, nt): first corner and edges of the triangles, sorted by
    patch with patch p's at ``tri_first[p]:tri_first[p + 1]``; ``normals`` (n, 3) unit
    patch normals, ``area`` (n,). A patch is a rectangle when its vertices lie in its
    plane and the box around them, along the shortest edge of its first triangle (a
    side of a quad, or of a grid of quads), has the patch's area (both to 1e-5).

    Returns (rect (n,) bool, corner (n, 3), edge1 (n, 3), edge2 (n, 3), flat (n,)): the
    box is corner + [0, 1] edge1 + [0, 1] edge2, and every vertex of the patch lies
    within ``flat`` of its plane.
    """
    starts = tri_first[:-1]
    f1, f2 = e1[:, starts], e2[:, starts]
    edges = np.stack([f1, f2, f2 - f1])  # (3 edges, 3, n) the first triangle's edges
    # By components (sums over short last axes are slow), in their order.
    shortest = np.argmin(edges[:, 0] * edges[:, 0] + edges[:, 1] * edges[:, 1]
                         + edges[:, 2] * edges[:, 2], axis=0)
    u = np.take_along_axis(edges, shortest[None, None], axis=0)[0]  # (3, n)
    nt = normals.T
    u -= (u[0] * nt[0] + u[1] * nt[1] + u[2] * nt[2]) * nt
    u /= np.maximum(np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]), 1e-300)
    v = _cross(nt, u).T
    u = u.T
    origin = v0[:, starts].T
    # Every triangle corner's coordinates in its patch's (u, v, normal) frame, by
    # components (reductions over short last axes are slow).
    counts = np.diff(tri_first)
    # Relative to the patch, float32 keeps 7 digits of the patch's own size: enough
    # for the 1e-6 tests below, at half the memory traffic.
    rel = (v0 - np.repeat(origin.T, counts, axis=1)).astype(np.float32)
    e1, e2 = e1.astype(np.float32), e2.astype(np.float32)
    lo, hi = [], []
    for axis in (u, v, normals):
        a = np.repeat(axis.T.astype(np.float32), counts, axis=1)
        c0 = (rel * a).sum(axis=0)
        c1 = c0 + (e1 * a).sum(axis=0)
        c2 = c0 + (e2 * a).sum(axis=0)
        lo.append(np.minimum.reduceat(np.minimum(np.minimum(c0, c1), c2), starts))
        hi.append(np.maximum.reduceat(np.maximum(np.maximum(c0, c1), c2), starts))
    lo, hi = [x.astype(np.float64) for x in lo], [x.astype(np.float64) for x in hi]
    box = (hi[0] - lo[0]) * (hi[1] - lo[1])
    flat = np.maximum(hi[2], -lo[2])
    rect = (np.abs(box - area) <= 1e-5 * area) & (flat <= 1e-5 * np.sqrt(area))
    corner = origin + lo[0][:, None] * u + lo[1][:, None] * v
    return rect, corner, (hi[0] - lo[0])[:, None] * u, (hi[1] - lo[1])[:, None] * v, flat


class RaySampler:
    """Rays for a patch set: N per patch, stratified over area and hemisphere.

    Parameters
    ----------
    patches : PatchSet
    rays_per_patch : int
    centre : (3,) float
        Subtracted from every position (the ray caster's recentring shift).
    epsilon : float or (nt,) float
        Origins are lifted this far along their triangle's normal (no self-hits): one
        distance, or one per triangle (``RayCaster.tri_offset``); a rectangle's rays
        take the largest of its triangles'.
    elevation_shift : float in [0, 1)
        Cranley-Patterson shift of the elevation coordinate, shared by all patches.
    """

    def __init__(self, patches, rays_per_patch, centre, epsilon, elevation_shift=0.0):
        self.n = patches.n
        self.N = N = int(rays_per_patch)
        # The patches' and triangles' tables (the same for any point set).
        self.__dict__.update(_patch_tables(patches, centre, epsilon))
        base = padded_points(N)
        base = base[np.argsort(base[:, 0], kind="stable")]
        self.u1 = base[:, 0]
        # Twice in a row; in the first copy u1 - 1, so that slice + shift needs no mod.
        template = np.stack([np.r_[base[:, 0] - 1.0, base[:, 0]],
                             np.tile(base[:, 1], 2)]).astype(np.float32)
        self.windows = np.lib.stride_tricks.sliding_window_view(template, N, axis=1)
        # Local cosine-distributed directions (Malley), the same for every patch: one
        # elevation shift per sampler, the azimuth shift a per-patch frame rotation.
        u3 = (base[:, 2] + elevation_shift) % 1.0
        phi = 2.0 * np.pi * base[:, 3]
        r = np.sqrt(u3)
        local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1.0 - u3)], axis=1)
        # Twice in a row too, component-major, windowed like the positions (a patch's
        # rays keep each template point's position and direction together).
        local = np.tile(local.T, (1, 2)).astype(np.float32)  # (3, 2N)
        self.local_windows = np.lib.stride_tricks.sliding_window_view(local, N, axis=1)

    def rays(self, p0, p1, shifts, workspace=None, k0=0, k1=None):
        """Origins and directions (M, 3) float32 of patches p0..p1-1, patch-major.

        ``k0``, ``k1``: only rays k0..k1-1 of each patch's N (for one patch whose N rays
        are too many for one batch); the same rays as in the whole set.

        ``shifts`` (p1 - p0, 4) in [0, 1) are the patches' Cranley-Patterson shifts of
        position (columns 0, 1) and azimuth (column 3); column 2 is unused (the
        elevation shift is the sampler's). Origins and directions are transposed views
        of C-contiguous (3, M) arrays (Embree reads any strides). With a ``Workspace``
        both live in it until its next use. Spans of rectangles only take the fast path (``runs`` splits patches
        into such spans).
        """
        ws = workspace or Workspace()
        k1 = self.N if k1 is None else k1
        N, P, K = self.N, p1 - p0, k1 - k0
        s = np.asarray(shifts, dtype=np.float64)
        c0 = np.searchsorted(self.u1, 1.0 - s[:, 0])
        # Each patch's template points: one contiguous window (fancy indexing of the
        # window view copies whole rows, much faster than a per-ray take).
        start = np.minimum(c0, N)
        s32 = s.astype(np.float32)
        u = self.windows[:, start, k0:k1]  # (2, P, K)
        _shift(u[0], u[1], s32, ws)
        if self.rect[p0:p1].all():
            # corner + u1 edge1 + u2 edge2, component by component: every loop runs
            # over the (P, K) rays (a batched (K x 3) by (3 x 3) product costs more).
            table = self.rect_table[p0:p1, :, :, None]  # (P, 3, 3, 1)
            origins = ws.get("origins", (3, P, K), np.float32)
            tmp = ws.get("tmp", (P, K), np.float32)
            for j in range(3):
                np.multiply(u[0], table[:, 0, j], out=origins[j])
                origins[j] += np.multiply(u[1], table[:, 1, j], out=tmp)
                origins[j] += table[:, 2, j]
            origins = origins.reshape(3, -1).T
        else:
            origins = self._triangle_origins(p0, p1, s, c0, u, k0, k1).T
        # Directions: the shared local set, in each patch's ray order, times its frame
        # rotated by the azimuth shift (one batched matrix product).
        frame = turned(self.frames[p0:p1], 2.0 * np.pi * s[:, 3]).astype(np.float32)
        local = self.local_windows[:, start, k0:k1]  # (3, P, K)
        frame = frame[:, :, :, None]  # (P, 3, 3, 1)
        dirs = ws.get("dirs", (3, P, K), np.float32)
        tmp = ws.get("tmp", (P, K), np.float32)
        for j in range(3):
            np.multiply(local[0], frame[:, 0, j], out=dirs[j])
            dirs[j] += np.multiply(local[1], frame[:, 1, j], out=tmp)
            dirs[j] += np.multiply(local[2], frame[:, 2, j], out=tmp)
        return origins, dirs.reshape(3, -1).T

    def runs(self, step):
        """(p0, p1) spans of at most ``step`` patches, each all rectangles or none."""
        cut = np.flatnonzero(self.rect[1:] != self.rect[:-1]) + 1
        bounds = np.r_[0, cut, self.n]
        return [(a, min(b, a + step)) for lo, b in zip(bounds[:-1], bounds[1:])
                for a in range(lo, b, step)]

    def _triangle_origins(self, p0, p1, s, c0, u, k0, k1):
        """(3, M) origins on any patches: a triangle picked by area, then warped into
        (rays k0..k1-1 of each patch)."""
        N, P = self.N, p1 - p0
        t0, t1 = self.tri_first[p0], self.tri_first[p1]
        local = np.repeat(np.arange(P), np.diff(self.tri_first[p0:p1 + 1]))
        # Rays of each triangle: template points whose shifted u1 falls in its slice.
        y = self.hi[t0:t1] - s[local, 0]
        cum = np.searchsorted(self.u1, y % 1.0) - c0[local] + N * (y >= 0)
        cum[self.tri_first[p0 + 1:p1 + 1] - 1 - t0] = N
        if k1 - k0 < N:  # a part of the rays: each triangle's among them
            cum = np.clip(cum, k0, k1) - k0
        counts = np.diff(cum, prepend=0)
        counts[self.tri_first[p0:p1] - t0] = cum[self.tri_first[p0:p1] - t0]
        # np.repeat has no ``out``: this one array is fresh (np.take into the workspace
        # measured slower, its loops run over 4-byte chunks).
        cols = np.repeat(self.table[:, t0:t1], counts, axis=1)  # (11, M)
        # Square-root warp of the unit square onto the triangle (area-uniform). Every
        # step writes into arrays of this batch that are no longer needed: no temporaries
        # (memory traffic and fresh pages, not arithmetic, are what generation costs).
        a = u[0].reshape(-1)
        a -= cols[9]
        a *= cols[10]
        np.sqrt(np.maximum(a, 0.0, out=a), out=a)
        b = np.multiply(a, u[1].reshape(-1), out=cols[10])
        a -= b
        # Component-major (3, M): every NumPy loop runs over contiguous rays, and Embree
        # reads the transposed view without a copy.
        origins = cols[3:6]
        origins *= a
        origins += cols[0:3]
        edge2 = cols[6:9]
        edge2 *= b
        origins += edge2
        return origins


# The tables of the last sampler of each live PatchSet, by id: a bake builds samplers of
# the same patches and ray caster for the back-side probes, the form factors and the
# lamps, which differ only in their point sets. Dropped with the PatchSet.
_TABLES = {}


def _patch_tables(patches, centre, epsilon):
    """The attributes of a ``RaySampler`` that do not depend on its point set (a dict),
    built once for ``patches`` and the same ``centre`` and ``epsilon``."""
    centre = np.asarray(centre, dtype=np.float64)
    key = id(patches)
    entry = _TABLES.get(key)
    if (entry is not None and entry[0]() is patches and np.array_equal(entry[1], centre)
            and np.array_equal(entry[2], epsilon)):
        return entry[3]
    tables = vars(_build_tables(patches, centre, epsilon))
    _TABLES[key] = (weakref.ref(patches, lambda _, key=key: _TABLES.pop(key, None)),
                    centre, epsilon, tables)
    return tables


def _build_tables(patches, centre, epsilon):
    """``_patch_tables``, built (a namespace)."""
    t = SimpleNamespace()
    tp = patches.tri_patch
    # Scene readers emit triangles patch by patch: sort only when they did not.
    in_order = bool((tp[1:] >= tp[:-1]).all())
    order = np.arange(len(tp)) if in_order else np.argsort(tp, kind="stable")
    tris = patches.triangles if in_order else patches.triangles[order]
    tp = tp[order]
    t.tri_sorted = order
    t.tri_first = np.searchsorted(tp, np.arange(patches.n + 1))
    vt = (patches.vertices - centre).T
    epsilon = np.broadcast_to(np.asarray(epsilon, dtype=np.float64), tp.shape)[order]
    v0, v1, v2 = (np.take(vt, tris[:, k], axis=1) for k in range(3))
    e1, e2 = v1 - v0, v2 - v0
    normal = triangle_normals(e1, e2)
    # Unit normal (3, nt) of every triangle in the PatchSet's own order.
    if in_order:
        t.tri_normal = normal
    else:
        t.tri_normal = np.empty_like(normal)
        t.tri_normal[:, order] = normal
    t.frames = tangent_frames(patches.normal)
    # Rectangles (most patches: quads and grids of quads) are sampled directly,
    # without picking a triangle: per patch, lifted corner (3) and edges (3 + 3).
    rect, corner, edge1, edge2, flat = patch_boxes(v0, e1, e2, t.tri_first,
                                                   t.frames[:, 2], patches.area)
    t.rect = rect
    # Each patch's box (recentred coordinates: within ``flat`` of corner + [0, 1]
    # edge1 + [0, 1] edge2) and plane, for callers that must know which side of a
    # patch another one is on.
    t.box = (corner, edge1, edge2, flat)
    t.planar = flat <= 1e-5 * np.sqrt(patches.area)
    t.plane_offset = (corner * t.frames[:, 2]).sum(axis=1)
    # Each patch's origin lift (the largest of its triangles').
    t.lift = np.maximum.reduceat(epsilon, t.tri_first[:-1])
    # The other patches pick a triangle by area, per ray: only they need the table.
    t.table = None if rect.all() else _triangle_table(
        t, patches.tri_area[order] / patches.area[tp], v0, e1, e2, normal, epsilon)
    lifted = corner + t.lift[:, None] * t.frames[:, 2]
    t.rect_table = np.stack([edge1, edge2, lifted], axis=1).astype(np.float32)  # (n, 3, 3)
    return t


def _triangle_table(t, frac, v0, e1, e2, normal, epsilon):
    """Per triangle: lifted corner (3), edges (3 + 3), area slice start, 1 / its width.

    ``frac`` is each triangle's fraction of its patch's area; ``t.hi`` becomes the
    upper end of each triangle's slice of [0, 1), exactly 1 for a patch's last.
    """
    hi = np.cumsum(frac)
    hi -= np.repeat(np.r_[0.0, hi[t.tri_first[1:-1] - 1]], np.diff(t.tri_first))
    hi[t.tri_first[1:] - 1] = 1.0
    t.hi = hi
    table = np.empty((11, len(frac)), np.float32)
    np.multiply(normal, epsilon, out=table[0:3], casting="unsafe")
    table[0:3] += v0
    table[3:6], table[6:9], table[9] = e1, e2, hi - frac
    np.divide(1.0, np.maximum(frac, 1e-300), out=table[10], casting="unsafe")
    return table


def _shift(u1, u2, s32, ws):
    """Shift template coordinates (P, N) in place by the patches' (P, 4) ``s32``.

    u1 needs no wrap: each patch's window starts where u1 + shift reaches 0 (its first
    copy holds u1 - 1).
    """
    u1 += s32[:, 0, None]
    u2 += s32[:, 1, None]
    u2 -= np.greater_equal(u2, 1.0, out=ws.get("wrap", u2.shape, bool))


class Workspace:
    """Arrays reused from batch to batch by one thread.

    Fresh arrays of a few megabytes come from the system as new pages, which the kernel
    must fault in and zero; reusing them keeps generation and counting at the cost of
    their arithmetic (measured: about half the generation time).
    """

    def __init__(self):
        self._arrays = {}

    def get(self, name, shape, dtype):
        """An uninitialised array of ``shape`` and ``dtype``, the same memory each time."""
        size = math.prod(shape)  # np.prod of a tuple costs 5 us: a call per array
        a = self._arrays.get(name)
        if a is None or a.size < size or a.dtype != dtype:
            a = self._arrays[name] = np.empty(size, dtype)
        return a[:size].reshape(shape)
