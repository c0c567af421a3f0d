"""Direct light from emissive patches, gathered with shadow rays.

Shooting estimates F_ij from hit counts: for a small emitter a receiver's factor rests
on a handful of hits (at 512 rays, a floor patch of the Cornell box sees the light with
about 8), which is the blotchy noise of a pure shooting bake. The first bounce is
therefore gathered instead: each receiver samples points on the emitters (in
proportion to their power) and traces one shadow ray per sample. The system then
carries only the light from the second bounce on:

    B = Le + B1,   G B1 = rho * H_e / pi,

with H_e the irradiance from the emitters (Le are radiances, so H_e is in W/m^2 when
Le is in W/(m^2 sr)). ``F @ Le`` never enters, so its noise is gone.
"""

from __future__ import annotations

import numpy as np

from .sampling import RaySampler, tangent_frames

_BATCH_RAYS = 1_000_000
# Kronecker steps for 3-D points (triangle choice and the point on it).
_ALPHA3 = np.array([0.8191725133961645, 0.6710436067037893, 0.5497004779019703])


def _luminance(rgb):
    return rgb @ np.array([0.2126, 0.7152, 0.0722])


def emitter_irradiance(patches, caster, *, samples=64, seed=0):
    """Irradiance (n, 3) on every patch straight from the emissive patches, with shadows.

    Parameters
    ----------
    patches : PatchSet
        ``patches.emission`` is the emitted radiance Le per patch and channel.
    caster : RayCaster
        Of the same triangles.
    samples : int
        Shadow rays per receiving patch (stratified over its area and over the emitters).
    seed : int
    """
    n, N = patches.n, max(1, int(samples))
    H = np.zeros((n, 3))
    lum = _luminance(patches.emission)
    emitters = np.flatnonzero(patches.emission.max(axis=1) > 0)
    if not len(emitters):
        return H
    # Emitter triangles, chosen in proportion to area x luminance (colour-only emitters
    # with zero luminance still get a share through the small floor).
    tris = np.flatnonzero(np.isin(patches.tri_patch, emitters))
    owner = patches.tri_patch[tris]
    weight = patches.tri_area[tris] * np.maximum(lum[owner], 1e-6 * lum.max())
    total = weight.sum()
    cdf = np.cumsum(weight) / total
    v = patches.vertices[patches.triangles[tris]]
    e_normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    e_normal /= np.linalg.norm(e_normal, axis=1, keepdims=True)
    # Radiance per unit of sampling weight: Le / (area x luminance) times the total.
    scale = patches.emission[owner] * (total / weight * patches.tri_area[tris])[:, None]
    rng = np.random.default_rng(seed)
    sampler = RaySampler(patches, N, caster.shift, caster.epsilon)
    shifts = rng.random((n, 4))
    light_shift = rng.random((n, 3))
    base = (np.arange(1, N + 1)[:, None] * _ALPHA3) % 1.0
    normals = tangent_frames(patches.normal)[:, 2]
    # Below this distance the 1/r^2 kernel is clamped: it keeps receivers that touch an
    # emitter finite (their exact value is the analytic one, not worth the cost here).
    r2_min = (1e-3 * caster.extent) ** 2
    step = max(1, _BATCH_RAYS // N)
    for p0 in range(0, n, step):
        p1 = min(n, p0 + step)
        o, _ = sampler.rays(p0, p1, shifts[p0:p1])
        x = o.astype(np.float64) + caster.shift
        u = ((base[None] + light_shift[p0:p1, None]) % 1.0).reshape(-1, 3)
        t = np.minimum(np.searchsorted(cdf, u[:, 0], side="right"), len(tris) - 1)
        s = np.sqrt(u[:, 1])
        y = (v[t, 0] * (1 - s)[:, None] + v[t, 1] * (s * (1 - u[:, 2]))[:, None]
             + v[t, 2] * (s * u[:, 2])[:, None])
        d = y - x
        r2 = np.einsum("ij,ij->i", d, d)
        r = np.sqrt(r2)
        w = d / np.maximum(r, 1e-300)[:, None]
        cos_x = np.einsum("ij,ij->i", w, np.repeat(normals[p0:p1], N, axis=0))
        cos_y = -np.einsum("ij,ij->i", w, e_normal[t])
        live = np.flatnonzero((cos_x > 0) & (cos_y > 0))
        if not len(live):
            continue
        # Stop short of the emitter by twice the origin offset: it must not hit itself.
        seen = live[caster.visible(x[live], w[live], r[live] - 2 * caster.epsilon)]
        g = np.zeros(len(x))
        g[seen] = cos_x[seen] * cos_y[seen] / np.maximum(r2[seen], r2_min)
        contrib = g[:, None] * scale[t]
        H[p0:p1] = contrib.reshape(p1 - p0, N, 3).mean(axis=1)
    return H
