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

``emitter_irradiance_at`` is the same estimate at single points (the bake's direct
light at vertices); both share the emitter sampling of ``_Emitters``.
"""

from __future__ import annotations

import numpy as np

from .sampling import RaySampler, row_spans, tangent_frames

_BATCH_RAYS = 1_000_000
# Kronecker steps for 3-D points (triangle choice and the point on it).
_ALPHA3 = np.array([0.8191725133961645, 0.6710436067037893, 0.5497004779019703])


def _luminance(rgb):
    return rgb @ np.array([0.2126, 0.7152, 0.0722])


def emitter_irradiance(patches, caster, *, samples=64, seed=0, rows=None):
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
    rows : (n,) bool, optional
        At least these patches (a refined bake's new ones): others between them may be
        computed too, the rest are zero.
    """
    n, N = patches.n, max(1, int(samples))
    H = np.zeros((n, 3))
    lights = _Emitters.of(patches, caster)
    if lights is None:
        return H
    rng = np.random.default_rng(seed)
    sampler = RaySampler(patches, N, caster.shift, caster.tri_offset)
    shifts = rng.random((n, 4))
    light_shift = rng.random((n, 3))
    normals = tangent_frames(patches.normal)[:, 2]
    step = max(1, _BATCH_RAYS // N)
    for p0, p1 in row_spans(n, step, rows):
        o, _ = sampler.rays(p0, p1, shifts[p0:p1])
        x = o.astype(np.float64) + caster.shift
        H[p0:p1] = lights.gather(x, np.repeat(normals[p0:p1], N, axis=0),
                                 light_shift[p0:p1], N, caster)
    return H


def emitter_irradiance_at(points, normals, patches, caster, *, samples=64, seed=0):
    """Irradiance (m, 3) from the emissive patches at single points, with shadows.

    The point version of ``emitter_irradiance`` (e.g. near mesh vertices, where a patch
    average blurs a contact shadow): ``samples`` shadow rays per point, starting
    ``caster.offsets(points)`` above it along its unit front normal.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    m, N = len(points), max(1, int(samples))
    H = np.zeros((m, 3))
    lights = _Emitters.of(patches, caster)
    if lights is None or m == 0:
        return H
    light_shift = np.random.default_rng(seed).random((m, 3))
    step = max(1, _BATCH_RAYS // N)
    for p0 in range(0, m, step):
        p1 = min(m, p0 + step)
        x = points[p0:p1]
        x = np.repeat(x + caster.offsets(x)[:, None] * normals[p0:p1], N, axis=0)
        H[p0:p1] = lights.gather(x, np.repeat(normals[p0:p1], N, axis=0),
                                 light_shift[p0:p1], N, caster)
    return H


class _Emitters:
    """The emitter triangles of a patch set, sampled in proportion to their power."""

    @classmethod
    def of(cls, patches, caster):
        """The emitters of ``patches``, or None if nothing emits."""
        emitters = np.flatnonzero(patches.emission.max(axis=1) > 0)
        return cls(patches, caster, emitters) if len(emitters) else None

    def __init__(self, patches, caster, emitters):
        lum = _luminance(patches.emission)
        # Emitter triangles, chosen in proportion to area x luminance (colour-only
        # emitters with zero luminance still get a share through the small floor).
        tris = np.flatnonzero(np.isin(patches.tri_patch, emitters))
        owner = patches.tri_patch[tris]
        weight = patches.tri_area[tris] * np.maximum(lum[owner], 1e-6 * lum.max())
        total = weight.sum()
        self.cdf = np.cumsum(weight) / total
        self.v = patches.vertices[patches.triangles[tris]]
        e_normal = np.cross(self.v[:, 1] - self.v[:, 0], self.v[:, 2] - self.v[:, 0])
        self.e_normal = e_normal / np.linalg.norm(e_normal, axis=1, keepdims=True)
        # Radiance per unit of sampling weight: Le / (area x luminance) times the total.
        self.scale = patches.emission[owner] * (total / weight * patches.tri_area[tris])[:, None]
        # Below a hundredth of the sampled triangle's longest edge the 1/r^2 kernel is
        # clamped: it keeps receivers that touch an emitter finite (their exact value is
        # the analytic one, not worth the cost). Local, so a far speck does not widen it.
        edges = self.v - np.roll(self.v, 1, axis=1)
        self.r2_min = 1e-4 * np.einsum("tij,tij->ti", edges, edges).max(axis=1)
        # Shadow rays stop short of the emitter by twice its triangle's origin lift.
        self.stop = 2.0 * caster.tri_offset[tris]

    def gather(self, x, nrm, light_shift, N, caster):
        """(len(x) / N, 3) mean irradiance of consecutive groups of N points ``x``.

        ``nrm`` are the points' unit normals, ``light_shift`` (groups, 3) shifts each
        group's Kronecker light samples.
        """
        base = (np.arange(1, N + 1)[:, None] * _ALPHA3) % 1.0
        u = ((base[None] + light_shift[:, None]) % 1.0).reshape(-1, 3)
        t = np.minimum(np.searchsorted(self.cdf, u[:, 0], side="right"), len(self.cdf) - 1)
        s = np.sqrt(u[:, 1])
        v = self.v
        y = (v[t, 0] * (1 - s)[:, None] + v[t, 1] * (s * (1 - u[:, 2]))[:, None]
             + v[t, 2] * (s * u[:, 2])[:, None])
        d = y - x
        r2 = np.einsum("ij,ij->i", d, d)
        r = np.sqrt(r2)
        w = d / np.maximum(r, 1e-300)[:, None]
        cos_x = np.einsum("ij,ij->i", w, nrm)
        cos_y = -np.einsum("ij,ij->i", w, self.e_normal[t])
        live = np.flatnonzero((cos_x > 0) & (cos_y > 0))
        out = np.zeros((len(x) // N, 3))
        if not len(live):
            return out
        # Stop short of the emitter: the ray must not hit it.
        seen = live[caster.visible(x[live], w[live], r[live] - self.stop[t[live]])]
        g = np.zeros(len(x))
        g[seen] = cos_x[seen] * cos_y[seen] / np.maximum(r2[seen], self.r2_min[t[seen]])
        return (g[:, None] * self.scale[t]).reshape(-1, N, 3).mean(axis=1)
