"""Final gather: the light arriving at single points from the solved surfaces.

A patch's solved radiosity holds the light from other surfaces averaged over the patch,
so it cannot darken where a wall meets the floor or next to a lamp's rim. A final
gather evaluates that light at the point itself: cosine-distributed rays from the
point, each taking the outgoing radiance of what it hits,

    H(x) = integral of L(w) cos(theta) dw = pi * mean over the rays of L,

with L the radiance of the patch whose front the ray hits, 0 on a back side (the
add-on's surfaces absorb light reaching their back) and the uniform world radiance for
rays that leave the scene. The directions of a point are a 2-D Fibonacci lattice
(``sampling.padded_points``), Malley-mapped and randomly shifted per point, so each
point's rays are stratified over its hemisphere while points stay independent.
"""

from __future__ import annotations

import numpy as np

from .sampling import padded_points, tangent_frames

# Rays per batch: about 100 bytes of working memory a ray, two batches in flight per
# thread.
_BATCH_RAYS = 1 << 18


def gather_irradiance(points, normals, patches, caster, radiance, world=None, *,
                      rays=64, seed=0, progress=None):
    """Irradiance (m, 3) at ``points`` from the surfaces' radiance and a uniform world.

    Parameters
    ----------
    points, normals : (m, 3) float
        Points on the surfaces and their unit front normals; rays start
        ``caster.epsilon`` above the points.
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
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    radiance = np.asarray(radiance, dtype=np.float64).reshape(patches.n, 3)
    world = np.zeros(3) if world is None else np.asarray(world, dtype=np.float64).reshape(3)
    m, K = len(points), max(1, int(rays))
    H = np.zeros((m, 3))
    if m == 0:
        return H
    lattice = padded_points(K)[:, 2:].astype(np.float32)
    shift = np.random.default_rng(seed).random((m, 2)).astype(np.float32)
    frames = tangent_frames(normals).astype(np.float32)
    v = patches.vertices[patches.triangles]
    tri_normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]).astype(np.float32)
    # Radiance by row: the patches', then a back side's (black), then the world's.
    table = np.vstack([radiance, np.zeros(3), world]).astype(np.float32)
    # Origins in the caster's recentred float32 coordinates, as Embree takes them.
    lifted = (points + caster.epsilon * normals - caster.shift).astype(np.float32)
    n = patches.n

    def batch(p0):
        # Generation and tracing of one batch, on the caster's threads.
        p1 = min(m, p0 + step)
        dirs = _directions(lattice, shift[p0:p1], frames[p0:p1])
        prim = caster.trace_local(np.repeat(lifted[p0:p1], K, axis=0), dirs)
        row = _row_seen(prim, dirs, tri_normal, patches.tri_patch, n)
        return p0, p1, table[row].reshape(-1, K, 3).sum(axis=1, dtype=np.float64)

    step = max(1, _BATCH_RAYS // K)
    for p0, p1, total in caster.map(batch, range(0, m, step)):
        H[p0:p1] = total * (np.pi / K)
        if progress is not None:
            progress(p1 / m)
    return H


def _directions(lattice, shift, frames):
    """(P K, 3) float32 cosine-distributed unit directions: the lattice shifted per
    point, mapped to each point's hemisphere (Malley: uniform on the disc, lifted)."""
    u = lattice[None] + shift[:, None]
    u -= u >= 1.0
    r, phi = np.sqrt(u[..., 0]), np.float32(2.0 * np.pi) * u[..., 1]
    local = (r * np.cos(phi), r * np.sin(phi), np.sqrt(1.0 - u[..., 0]))
    # Component by component: a batched (K x 3) @ (3 x 3) product is three times slower.
    dirs = np.empty((*u.shape[:2], 3), np.float32)
    for c in range(3):
        dirs[..., c] = sum(a * frames[:, None, k, c] for k, a in enumerate(local))
    return dirs.reshape(-1, 3)


def _row_seen(prim, dirs, tri_normal, tri_patch, n):
    """Row of the radiance table each ray sees: its patch on a front hit, ``n`` (black)
    on a back hit, ``n + 1`` (the world) on a miss."""
    q = np.maximum(prim, 0)
    front = np.einsum("ij,ij->i", tri_normal[q], dirs) < 0
    return np.where(prim < 0, n + 1, np.where(front, tri_patch[q], n))
