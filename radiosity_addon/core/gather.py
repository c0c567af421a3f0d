"""Final gather: the light arriving at single points from the solved surfaces.

A patch's solved radiosity holds the light from other surfaces averaged over the patch,
so it cannot darken where a wall meets the floor or next to a lamp's rim. A final
gather evaluates that light at the point itself: cosine-distributed rays from the
point, each taking the outgoing radiance of what it hits,

    H(x) = integral of L(w) cos(theta) dw = pi * mean over the rays of L,

with L the radiance of the patch whose front the ray hits, on a back side that of the
face's back patch (``core.backsides``) or 0 where it has none (absorbed), and the
uniform world radiance for rays that leave the scene. The directions of a point are a
2-D Fibonacci lattice (``sampling.padded_points``), Malley-mapped and randomly shifted
per point (the elevation per ray, the azimuth as a turn of the point's frame), so each
point's rays are stratified over its hemisphere while points stay independent.

Near contact a patch's mean is wrong for the point a ray hits: under a box standing
1 cm above a sunlit floor, the floor patch seen is half in the sun, and its mean leaks
light under the box. With ``near`` (a ``NearContact``) a ray that hits a front closer
than ``near.reach`` times the square root of that patch's area (``ShortHits``) takes the
radiance ``near.radiance_at`` evaluates at the hit point itself (``core.contact``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import backsides
from .lamps import along
from .sampling import hit_table, padded_points, tangent_frames

# Rays per batch: about 100 bytes of working memory a ray, two batches in flight per
# thread.
_BATCH_RAYS = 1 << 18


@dataclass(frozen=True)
class NearContact:
    """The near-contact rule of a gather: ``radiance_at(points, normals, patch, rays)``
    gives (m, 3) radiance at hit points on ``patch`` (m,), ``rays`` (m,) the gather's ray
    index of each (point * K + ray, in increasing order), used for hits closer than
    ``reach`` times ``size`` (n,) of the patch hit."""

    radiance_at: Callable
    size: np.ndarray
    reach: float


class ShortHits:
    """Finds a gather's short front hits: closer than ``reach`` times ``size`` (n,) of
    the patch hit. The distance comes from the hit triangle's plane, which is cheaper
    than Embree's full answer."""

    def __init__(self, patches, caster, size, reach):
        v = patches.vertices[patches.triangles]
        nt = len(v)
        # Per triangle, for one ``np.take`` per ray: its plane (twice-area normal c and
        # c . v0, recentred) and the distance below which a hit is short. The last row,
        # which a miss's index -1 picks, is never short.
        table = np.zeros((nt + 1, 5), np.float32)
        table[:nt, :3] = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        table[:nt, 3] = np.einsum("ij,ij->i", table[:nt, :3], v[:, 0] - caster.shift)
        table[:nt, 4] = reach * np.asarray(size, dtype=np.float64)[patches.tri_patch]
        table[nt, 4] = -np.inf
        self.table, self.n = table, patches.n
        # The same planes in world coordinates and float64, for the hit points: far from
        # the caster's centre a float32 origin is centimetres off.
        self.normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        self.offset = np.einsum("ij,ij->i", self.normal, v[:, 0])

    def find(self, prim, row, origins, dirs, world, per):
        """(index of the ray in this batch, hit point in world coordinates (float64),
        patch) of the short hits among rays from ``origins`` along ``dirs`` (caster
        coordinates) that hit triangles ``prim`` and see rows ``row``; ``world`` (P, 3)
        are the batch's origins in world coordinates (float64), ``per`` rays each."""
        tab = np.take(self.table, prim, axis=0)
        o, d = origins, dirs
        num = tab[:, 3] - (tab[:, 0] * o[:, 0] + tab[:, 1] * o[:, 1] + tab[:, 2] * o[:, 2])
        den = tab[:, 0] * d[:, 0] + tab[:, 1] * d[:, 1] + tab[:, 2] * d[:, 2]
        # 0 < t = num / den < limit; den < 0 on a front hit (the ray meets the normal),
        # den > 0 on the back of a face with a back patch (``core.backsides``).
        with np.errstate(invalid="ignore"):
            k = np.flatnonzero((num * np.sign(den) < tab[:, 4] * np.abs(den))
                               & (row < self.n))
        tri, o64 = prim[k], np.take(world, k // per, axis=0)
        d64 = np.take(d, k, axis=0).astype(np.float64)
        c = np.take(self.normal, tri, axis=0)
        t = (self.offset[tri] - np.einsum("ij,ij->i", c, o64)) / np.einsum("ij,ij->i", c, d64)
        return k, along(o64, t, d64), row[k]


class GatherRays:
    """The rays of a final gather from ``points`` (m, 3) with unit ``normals``, ``rays``
    per point (the module docstring's lattice, shifts and turns), traced by batches of
    points: ``trace(p0)`` for each of ``starts()``, on the caster's threads. ``tangent``,
    optional: ``sampling.tangent_frames(normals)`` when the caller has them, (m, 3, 3) or
    a pair (frames (n, 3, 3), index (m,)) of the points' frames among n.

    Per ray only the shifted elevation varies; the azimuth shift turns each point's
    frame, so the lattice's cosines and sines are computed once. A point's frame and
    lifted origin are made in its batch (on the caster's threads, from random numbers
    drawn here for every point: the same rays however the points are batched).
    """

    def __init__(self, patches, points, normals, caster, rays, seed, tangent=None):
        self.points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        self.normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        self.m, self.K, self.caster = len(self.points), max(1, int(rays)), caster
        lattice = padded_points(self.K)[:, 2:]
        self.elevation = lattice[:, 0].astype(np.float32)
        phi = 2.0 * np.pi * lattice[:, 1]
        self.cos_sin = np.stack([np.cos(phi), np.sin(phi)]).astype(np.float32)
        rng = np.random.default_rng(seed)
        self.shift = rng.random(self.m).astype(np.float32)
        self.turn = 2.0 * np.pi * rng.random(self.m)
        # ``tangent``: the normals' ``tangent_frames`` when the caller has them (one per
        # patch, picked for points on patches, costs far less).
        self.tangent = tangent
        # Per triangle its normal and the rows it shows from the front and from the
        # back; a miss takes the last.
        v = patches.vertices[patches.triangles]
        self.hits = hit_table(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]),
                              patches.tri_patch, patches.n + 1,
                              backsides.back_rows(patches, patches.n))
        # At least two batches per thread, or a small gather runs on one core.
        self.step = max(1, min(_BATCH_RAYS // self.K, -(-self.m // (2 * caster.threads))))

    def starts(self):
        """The first point of each batch."""
        return range(0, self.m, self.step)

    def _frames(self, p0, p1):
        """The turned frames of points p0..p1-1 (float32)."""
        t = self.tangent
        if t is None:
            t = tangent_frames(self.normals[p0:p1])
        elif isinstance(t, tuple):
            t = np.take(t[0], t[1][p0:p1], axis=0)
        else:
            t = t[p0:p1]
        return _turned(t, self.turn[p0:p1])

    def trace(self, p0):
        """The rays of the batch starting at point ``p0``, traced on the calling thread:
        (its end p1, directions (P K, 3), origins (P K, 3) (both float32, the caster's
        coordinates), triangle hit (P K,), row seen (P K,): ``_row_seen``, the batch's
        origins in world coordinates (P, 3) float64)."""
        p1 = min(self.m, p0 + self.step)
        dirs = _directions(self.elevation, self.cos_sin, self.shift[p0:p1],
                           self._frames(p0, p1))
        # Origins lifted off the surfaces, in world coordinates (float64: short hits'
        # points) and in the caster's recentred float32 ones (Embree's).
        x = self.points[p0:p1]
        world = along(x, self.caster.offsets(x), self.normals[p0:p1])
        origins = np.repeat((world - self.caster.shift).astype(np.float32), self.K, axis=0)
        prim = self.caster.trace_local(origins, dirs)
        return p1, dirs, origins, prim, _row_seen(prim, dirs, self.hits), world

    def short(self, finder, p0, traced):
        """``finder.find`` (a ``ShortHits``) on the batch at ``p0`` (``trace``'s result):
        (index of the ray in the batch, hit point in world coordinates, patch)."""
        p1, dirs, origins, prim, row, world = traced
        return finder.find(prim, row, origins, dirs, world, self.K)


def gather_irradiance(points, normals, patches, caster, radiance, world=None, *,
                      rays=64, seed=0, progress=None, near=None):
    """Irradiance (m, 3) at ``points`` from the surfaces' radiance and a uniform world.

    Parameters
    ----------
    points, normals : (m, 3) float
        Points on the surfaces and their unit front normals; rays start
        ``caster.offsets(points)`` above the points.
    patches : PatchSet
        The triangles ``caster`` traces.
    caster : RayCaster
    radiance : (n, 3) float
        Outgoing radiance of each patch as seen by the gather (the bake passes the
        reflected part B - Le: the emitters' own light is gathered with shadow rays).
    world : (3,) float, optional
        Radiance of rays that hit nothing (a uniform world); default black.
    rays : int
        Rays per point.
    seed : int
    progress : callable(fraction), optional
        Called after each batch (may raise to stop).
    near : NearContact, optional
        Recompute the radiance of short hits at the hit point (module docstring).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    radiance = np.asarray(radiance, dtype=np.float64).reshape(patches.n, 3)
    world = np.zeros(3) if world is None else np.asarray(world, dtype=np.float64).reshape(3)
    m, K = len(points), max(1, int(rays))
    H = np.zeros((m, 3))
    if m == 0:
        return H
    bundle = GatherRays(patches, points, normals, caster, K, seed)
    # Radiance by row: the patches', then an absorbing back side's (black), then the world's.
    table = np.vstack([radiance, np.zeros(3), world]).astype(np.float32)
    short = None if near is None else ShortHits(patches, caster, near.size, near.reach)

    def batch(p0):
        # Generation and tracing of one batch, on the caster's threads.
        traced = bundle.trace(p0)
        p1, row = traced[0], traced[4]
        close = None
        if short is not None:
            k, x, patch = bundle.short(short, p0, traced)
            close = (p0 * K + k, x, patch)
        seen = table[row].reshape(p1 - p0, K, 3)
        # Summed by a (1 x K) by (K x 3) product per point (a sum over the middle axis
        # is several times slower).
        return p0, p1, np.matmul(ones, seen)[:, 0], close

    ones = np.ones((1, K), np.float32)
    found = []
    for p0, p1, total, close in caster.map(batch, bundle.starts()):
        H[p0:p1] = total.astype(np.float64) * (np.pi / K)
        if close is not None and len(close[0]):
            found.append(close)
        if progress is not None:
            progress(p1 / m)
    if found:
        # Evaluated here, not in the batches: its rays use the caster's threads.
        ray, x, patch = (np.concatenate(a) for a in zip(*found))
        L = near.radiance_at(x, np.take(patches.normal, patch, axis=0), patch, ray)
        np.add.at(H, ray // K, (L - np.take(table, patch, axis=0)) * (np.pi / K))
        # The change never takes more than the rays brought; rounding might.
        np.maximum(H, 0.0, out=H)
    return H


def _turned(frames, angles):
    """``sampling.turned(frames, angles)`` as float32, by components (the same products
    and sums, several times faster than over rows of 3)."""
    c, s = np.cos(angles), np.sin(angles)
    out = np.empty(frames.shape, np.float32)
    for i in range(3):
        t, b = frames[:, 0, i], frames[:, 1, i]
        out[:, 0, i] = c * t + s * b
        out[:, 1, i] = c * b - s * t
        out[:, 2, i] = frames[:, 2, i]
    return out


def _directions(elevation, cos_sin, shift, frames):
    """(P K, 3) float32 cosine-distributed unit directions: the lattice's elevation
    shifted per point, mapped to each point's (turned) frame (Malley: uniform on the
    disc, lifted)."""
    u = elevation[None] + shift[:, None]
    u -= u >= 1.0
    r = np.sqrt(u)
    if u.shape[1] == 1:  # one ray a point: by components (a stack of 1 x 3 by 3 x 3
        # products is several times slower)
        a, b, c = r[:, 0] * cos_sin[0, 0], r[:, 0] * cos_sin[1, 0], np.sqrt(1.0 - u[:, 0])
        out = np.empty((len(a), 3), np.float32)
        for i in range(3):
            out[:, i] = a * frames[:, 0, i] + b * frames[:, 1, i] + c * frames[:, 2, i]
        return out
    local = np.empty((*u.shape, 3), np.float32)
    np.multiply(r[..., None], cos_sin.T, out=local[..., :2])
    np.sqrt(1.0 - u, out=local[..., 2])
    return np.matmul(local, frames).reshape(-1, 3)


def _row_seen(prim, dirs, hits):
    """Row of the radiance table each ray sees, with n patches: its patch on a front hit,
    on a back hit the face's back patch or n (black: it has none), n + 1 (the world) on
    a miss (``GatherRays.hits``)."""
    hit = np.take(hits, prim, axis=0)
    normal = hit[:, :3].view(np.float32)
    facing = normal[:, 0] * dirs[:, 0] + normal[:, 1] * dirs[:, 1] + normal[:, 2] * dirs[:, 2]
    return np.where(facing > 0.0, hit[:, 4], hit[:, 3])
