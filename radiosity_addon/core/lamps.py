"""Direct irradiance from Blender-style lamps, with shadow rays, in Cycles' units.

Each lamp is converted exactly as Cycles converts it (``intern/cycles/scene/light.cpp``
``device_update_lights`` and ``kernel/light/{point,spot,area,distant}.h``; the
derivations are in ``docs/units.md``):

- POINT / SPOT of power P watts and radius r > 0: a Lambertian emitter of radiance
  ``L = P / (4 pi r^2 * pi)``; with r = 0 a point of intensity ``I = P / (4 pi)`` W/sr.
  With ``soft_falloff`` (Blender's default) the emitter is a disk of radius r turned
  toward the receiver, otherwise a sphere of radius r. Far away both give I = P/(4 pi).
- SPOT: times ``smoothstep((cos a - cos(s/2)) / ((1 - cos(s/2)) * blend))`` where a is
  the angle from the spot axis and s the spot size (a hard cone when blend = 0).
- AREA of power P: one-sided Lambertian radiance ``L = P / (pi A)`` toward the lamp's -Z
  (so it emits P watts), A = size * size_y (times pi/4 for disks and ellipses);
  ``normalize`` off drops the 1/A. (Cycles before 4.x used P / (4 A): Blender 5.0 is
  the target, and measured, see ``docs/units.md``.)
- SUN of strength S W/m^2: irradiance S on a surface facing it; a disc of angular
  diameter ``angle`` has radiance ``S / (pi sin^2(angle / 2))``, which gives the same S.

``direct_irradiance`` estimates, for every patch, the irradiance H (W/m^2) that reaches
it straight from the lamps: stratified points on the patch (``sampling.RaySampler``),
one light sample per point and lamp, one shadow ray each; ``irradiance_at`` does the
same at given points (e.g. vertices). The radiosity system then
takes ``E = Le + rho * H / pi`` (radiance units, like the rest of the solve).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .sampling import RaySampler, row_spans, tangent_frames

KINDS = ("POINT", "SPOT", "AREA", "SUN")
SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")
# A patch's point whose normal meets the front of a surface closer than this times the
# square root of the patch's area is covered (``exposure_weights``): the bake's
# ``direct_irradiance(covers=COVER_REACH)``.
COVER_REACH = 1.0
# Points per batch of patches (each lamp's shadow rays from them): bounded working
# memory, and batches small enough to share out over the ray caster's threads.
_BATCH_RAYS = 1 << 15
# Plastic number: its 2-D Kronecker set spreads the points on a lamp evenly.
_PLASTIC = 1.324717957244746


@dataclass
class Lamp:
    """One lamp, in world space and Blender's units.

    Parameters
    ----------
    kind : {"POINT", "SPOT", "AREA", "SUN"}
    color : (3,) float
        Linear RGB colour (already times temperature colour and 2^exposure if used).
    power : float
        Watts for POINT, SPOT and AREA; for SUN the strength in W/m^2.
    position : (3,) float
        World position (unused for SUN).
    direction : (3,) float
        Unit direction the light travels: the lamp's -Z axis.
    radius : float
        POINT / SPOT soft size (``shadow_soft_size``), metres.
    spot_size, spot_blend : float
        SPOT cone angle (full, radians) and blend in [0, 1].
    shape : {"SQUARE", "RECTANGLE", "DISK", "ELLIPSE"}
    size, size_y : float
        AREA lamp size along its local X and Y (``size_y`` for RECTANGLE / ELLIPSE only).
    axes : (3, 3) float
        Rows: world vectors of the lamp's local X, Y, Z axes, object scale included
        (AREA extents are ``axes[0] * size`` and ``axes[1] * size_y``).
    angle : float
        SUN angular diameter, radians.
    soft_falloff : bool
        POINT / SPOT with radius: disk turned toward the receiver (Blender's default)
        rather than a sphere.
    normalize : bool
        Power spread over the lamp's area (Blender's default); off: power is radiance.
    spread : float
        AREA spread angle, radians (pi: plain Lambertian).
    cast_shadow : bool
        False: the lamp lights through objects (Blender's ``use_shadow`` off).
    """

    kind: str
    color: np.ndarray
    power: float
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    radius: float = 0.0
    spot_size: float = np.pi
    spot_blend: float = 0.0
    shape: str = "SQUARE"
    size: float = 0.0
    size_y: float = 0.0
    axes: np.ndarray = field(default_factory=lambda: np.eye(3))
    angle: float = 0.0
    soft_falloff: bool = True
    normalize: bool = True
    spread: float = np.pi
    cast_shadow: bool = True

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"lamp kind must be one of {KINDS}, not {self.kind!r}")
        if self.shape not in SHAPES:
            raise ValueError(f"area lamp shape must be one of {SHAPES}, not {self.shape!r}")
        self.color = np.asarray(self.color, dtype=np.float64).reshape(3)
        self.position = np.asarray(self.position, dtype=np.float64).reshape(3)
        d = np.asarray(self.direction, dtype=np.float64).reshape(3)
        self.direction = d / (np.linalg.norm(d) or 1.0)
        self.axes = np.asarray(self.axes, dtype=np.float64).reshape(3, 3)

    @property
    def extents(self):
        """AREA: full edge vectors (u, v) in world space."""
        sv = self.size_y if self.shape in ("RECTANGLE", "ELLIPSE") else self.size
        return self.axes[0] * self.size, self.axes[1] * sv

    @property
    def area(self) -> float:
        """Emitting area as Cycles' ``Light::area`` computes it (m^2)."""
        if self.kind == "AREA":
            u, v = self.extents
            a = np.linalg.norm(u) * np.linalg.norm(v)
            return a * (np.pi / 4 if self.shape in ("DISK", "ELLIPSE") else 1.0)
        if self.kind == "SUN":
            half = 0.5 * self.angle
            return np.pi * np.sin(half) ** 2 if half > 0 else 1.0
        # POINT / SPOT: sphere area, 4 for a point (so that eval_fac = 1 / (4 pi)).
        return 4 * np.pi * self.radius ** 2 if self.radius > 0 else 4.0

    def radiance(self) -> np.ndarray:
        """(3,) emitted radiance of the lamp's surface (W/m^2/sr) as Cycles evaluates it.

        POINT / SPOT with radius 0: the radiant intensity (W/sr) instead. SUN: the
        radiance of its disc (angle 0: the irradiance).
        """
        inv_area = 1.0 / self.area if self.normalize else 1.0
        scale = {"POINT": 1 / np.pi, "SPOT": 1 / np.pi, "AREA": 1 / np.pi, "SUN": 1.0}[self.kind]
        return self.color * self.power * inv_area * scale


def direct_irradiance(patches, caster, lamps, *, samples=16, seed=0, rows=None, covers=None):
    """Irradiance (W/m^2) straight from ``lamps`` on each patch, shadows included.

    Parameters
    ----------
    patches : PatchSet
    caster : RayCaster
        Of the same triangles; shadow rays use ``caster.visible``.
    lamps : sequence of Lamp
    samples : int
        Points per patch (stratified over its area), one light sample and one shadow
        ray per point and lamp.
    seed : int
    rows : (n,) bool, optional
        At least these patches (a refined bake's new ones): others between them may be
        computed too, the rest are zero.
    covers : float, optional
        Average over the patch's exposed part only: a point whose normal meets the front
        of a surface closer than ``covers`` times the square root of the patch's area
        (the floor under a bench standing 1 cm above it) is left out (``exposure_weights``),
        unless every point of the patch is.

    Returns
    -------
    (n, 3) float64
        Patch-averaged irradiance per colour channel.
    """
    n, N = patches.n, max(1, int(samples))
    H = np.zeros((n, 3))
    lamps = _lit(lamps)
    if not lamps:
        return H
    rng = np.random.default_rng(seed)
    sampler = RaySampler(patches, N, caster.shift, caster.tri_offset)
    pos_shift = rng.random((n, 4))
    light_shift = rng.random((len(lamps), n, 2))
    step = max(1, _BATCH_RAYS // N)
    spans = row_spans(n, step, rows)

    def batch(span):
        # On a worker thread: the sampling is NumPy, the tracing Embree (both release
        # the GIL), so the batches run side by side on every core.
        p0, p1 = span
        o, _ = sampler.rays(p0, p1, pos_shift[p0:p1])
        nrm = np.repeat(patches.normal[p0:p1], N, axis=0)
        weight = None if covers is None or N == 1 else exposure_weights(
            caster, o, nrm, covers * np.sqrt(patches.area[p0:p1]), N)
        return _estimate(o, nrm, caster, lamps, light_shift[:, p0:p1], N, local=True,
                         point_weight=weight)

    for (p0, p1), h in zip(spans, caster.map(batch, spans)):
        H[p0:p1] = h
    return H


def exposure_weights(caster, origins, normals, reach, N):
    """(P N,) weights of consecutive groups of N points (lifted ``origins`` in the
    caster's coordinates, unit ``normals``), each group's mean 1: 0 where the point's
    normal meets the front of a surface closer than ``reach`` (P,) of its group.

    The rest of the scene sees a patch where it is exposed: a ray from the room hits the
    open floor, not the floor under a bench 1 cm above it, which is in the bench's
    shadow and whose light the room never sees (the gather's near-contact rule takes
    the light at such hits from the hit point itself). A patch's mean over all its
    points then makes the whole patch as dark as its covered part for every viewer. A
    group with every point covered keeps equal weights."""
    d = np.asarray(normals, dtype=np.float32)
    reach = np.repeat(reach, N)
    prim, dist = caster.hit_local(origins, d, reach)
    front = np.einsum("ij,ij->i", np.take(caster.tri_normal, prim, axis=0), d) < 0.0
    covered = (prim >= 0) & front & (dist < reach)
    w = (~covered).reshape(-1, N).astype(np.float64)
    count = w.sum(axis=1, keepdims=True)
    w = np.where(count > 0, w * (N / np.maximum(count, 1.0)), 1.0)
    return w.reshape(-1)


def irradiance_at(points, normals, caster, lamps, *, samples=16, seed=0):
    """Irradiance (W/m^2) from ``lamps`` at single points, shadows included.

    The point version of ``direct_irradiance`` (e.g. at mesh vertices, where a patch
    average would blur a shadow edge): ``samples`` light samples per point.

    Parameters
    ----------
    points, normals : (m, 3) float
        World positions on the surfaces and their unit front normals; shadow rays start
        ``caster.offsets(points)`` above the points.
    caster : RayCaster
    lamps : sequence of Lamp
    samples : int
    seed : int

    Returns
    -------
    (m, 3) float64
    """
    return LitPoints(points, normals, caster, samples=samples, seed=seed).irradiance(lamps)


class LitPoints:
    """Points made ready for ``irradiance_at``'s shadow rays once, for the lights of
    many frames at the same points (a daylight frame's sun at the near-contact rule's
    points): the lifted origins, the normals and each lamp's light-sample shifts, so
    that ``irradiance(lamps)`` equals ``irradiance_at(points, normals, caster, lamps,
    samples=samples, seed=seed)``."""

    def __init__(self, points, normals, caster, *, samples=16, seed=0):
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        self.m, self.N, self.caster, self.seed = len(points), max(1, int(samples)), caster, seed
        lifted = along(points, caster.offsets(points), normals) if self.m else points
        self.x = np.repeat(lifted, self.N, axis=0) if self.N > 1 else lifted
        self.normal = np.repeat(normals, self.N, axis=0) if self.N > 1 else normals
        # Component-major world positions (``_light_sample``) and the float32 origins in
        # the caster's coordinates (its shadow rays'), made once.
        self.xt = np.array(self.x.T, dtype=np.float64, order="C")
        self.origins = (self.x - caster.shift).astype(np.float32)
        self._shift = np.zeros((0, self.m, 2))
        self._pick = None  # ``_one_ray``'s uniforms

    def shifts(self, count):
        """(count, m, 2) light-sample shifts of the first ``count`` lamps: the prefix of
        one seeded stream, so a lamp's shifts do not depend on how many follow it."""
        if len(self._shift) < count:
            self._shift = np.random.default_rng(self.seed).random((count, self.m, 2))
        return self._shift[:count]

    def irradiance(self, lamps, sparse=False, one_ray=False):
        """(m, 3) irradiance of ``lamps`` at the points; ``sparse`` (one sample a point):
        at the points they light only, (index (k,), irradiance (k, 3)), a point lit by
        several lamps once for each. ``one_ray`` (one sample a point): one shadow ray a
        point for all lamps (``_one_ray``), not one per lamp."""
        lamps = _lit(lamps)
        if not lamps or self.m == 0:
            return ((np.zeros(0, np.int64), np.zeros((0, 3))) if sparse else
                    np.zeros((self.m, 3)))
        if one_ray and len(lamps) > 1 and self.N == 1:
            if self._pick is None:
                self._pick = np.random.default_rng([self.seed, 1]).random(self.m)
            k, E = _one_ray(self, lamps, self.shifts(len(lamps)), self._pick)
            if sparse:
                return k, E
            H = np.zeros((self.m, 3))
            H[k] = E
            return H
        # By batches of points on the caster's threads, each tracing its own shadow rays:
        # every step is per point (the light samples' shifts are drawn for all), so the
        # batches give the whole set's answer.
        N, shifts = self.N, self.shifts(len(lamps))
        step = max(1, _BATCH_RAYS // N)

        def part(g0):
            a, b = g0 * N, min(self.m, g0 + step) * N
            return _estimate(self.x[a:b], self.normal[a:b], self.caster, lamps,
                             shifts[:, g0:g0 + step], N, xt=self.xt[:, a:b],
                             origins=self.origins[a:b], sparse=sparse, here=True)

        starts = range(0, self.m, step)
        parts = list(self.caster.map(part, starts))
        if not sparse:
            return np.concatenate(parts)
        return (np.concatenate([k + g0 for g0, (k, _) in zip(starts, parts)]),
                np.concatenate([E for _, E in parts]))


def _one_ray(points, lamps, light_shift, pick):
    """(index (k,), irradiance (k, 3)) of ``lamps`` at the lit ones of ``points`` (a
    ``LitPoints`` of one sample each), by one light sample and one shadow ray a point:
    lamp j is picked with probability p_j, a mixture of its share of a cheap guess of
    the unshadowed light (``_guess``, at the lamp's centre) and a uniform choice (so
    that p_j > 0 wherever lamp j could give light), by ``pick`` (m,) uniform in [0, 1);
    then only its light sample is taken (as ``_estimate``'s) and its shadow ray traced,
    and the estimate is that sample's light over p_j. Unbiased, as "Monte Carlo
    techniques for direct lighting calculations" (Shirley, Wang, Zimmerman) choose a
    light by its estimated contribution; the noise it adds is the visibility's where
    lamps are shadowed differently, and the guess's error."""
    count, caster = len(lamps), points.caster

    def part(a):
        # Points a..b-1, on a worker thread: every step is per point (the random numbers
        # are drawn for all of them), so the batches give the whole set's answer.
        b = min(points.m, a + _BATCH_RAYS)
        xt, normal = points.xt[:, a:b], points.normal[a:b]
        guess = np.stack([_guess(lamp, xt, normal) for lamp in lamps])
        total = guess.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(total > 0, guess / total, 1.0 / count)
        p = (1.0 - _UNIFORM_SHARE) * share + _UNIFORM_SHARE / count
        chosen = np.minimum((np.cumsum(p, axis=0) <= pick[a:b]).sum(axis=0), count - 1)
        index, values = [], []
        for j, lamp in enumerate(lamps):
            k = np.flatnonzero(chosen == j)
            if len(k) == 0:
                continue
            u, trig = _uniforms(lamp, light_shift[j, a + k])
            w, dist, weight, cos_x = _sample(lamp, np.take(xt, k, axis=1),
                                             np.take(normal, k, axis=0), u, trig)
            live = np.flatnonzero((weight > 0) & (cos_x > 0))
            if lamp.cast_shadow and len(live):
                live = live[_visible(caster, np.take(points.origins, a + k[live], axis=0),
                                     _rows(w, live) if w.strides[0] else w[:len(live)],
                                     dist[live], here=True)]
            index.append(a + k[live])
            values.append(_times(weight[live] * cos_x[live] / p[j, k[live]],
                                 lamp.radiance()))
        return index, values

    index, values = [], []
    for i, v in caster.map(part, range(0, points.m, _BATCH_RAYS)):
        index += i
        values += v
    if not index:
        return np.zeros(0, np.int64), np.zeros((0, 3))
    return np.concatenate(index), np.concatenate(values)


# ``_one_ray``'s share of the uniform choice among lamps.
_UNIFORM_SHARE = 0.1


def _guess(lamp, xt, nrm):
    """(m,) a cheap guess of ``lamp``'s unshadowed irradiance (W/m^2, times the sum of
    its colour's channels) at the points ``xt`` (3, m) with normals ``nrm`` (m, 3), from
    its centre: only ``_one_ray``'s choice of lamp takes it, never the light itself."""
    scale = lamp.power * lamp.color.sum()
    if lamp.kind == "SUN":
        return scale * np.maximum(nrm @ -lamp.direction, 0.0)
    v = lamp.position[:, None] - xt
    d2 = np.maximum(np.einsum("ij,ij->j", v, v), 1e-12)
    cos_x = np.maximum(np.einsum("ij,ji->i", nrm, v), 0.0) / np.sqrt(d2)
    if lamp.kind == "AREA":
        cos_l = np.maximum(-(lamp.direction @ v), 0.0) / np.sqrt(d2)
        return scale / np.pi * cos_x * cos_l / d2
    g = scale / (4 * np.pi) * cos_x / d2
    if lamp.kind == "SPOT":
        g = g * spot_attenuation(lamp, -(v / np.sqrt(d2)).T)
    return g


def _uniforms(lamp, light_shift):
    """One light sample a point (as ``_estimate`` with N = 1): its pair of uniforms and
    (cos, sin) of its azimuth, each None when ``lamp`` takes none, from ``light_shift``
    (m, 2)."""
    if _delta(lamp):
        return None, None
    template = _light_points(1)[0]
    u = []
    for c in range(2):
        uc = light_shift[:, c] + template[c]
        uc -= uc >= 1.0
        u.append(uc)
    return u, _turns(template[1:], light_shift[:, 1]) if _turning(lamp) else None


def _sample(lamp, xt, nrm, u, trig):
    """Direction, shadow-ray length, weight and receiver cosine of the light samples
    ``u``, ``trig`` (``_uniforms``) at the points ``xt`` (3, m) with normals ``nrm``."""
    w, dist, weight = _light_sample(lamp, xt, u, trig)
    if w.strides[0] == 0:
        return w, dist, weight, nrm @ w[0]
    return w, dist, weight, np.einsum("ij,ij->i", w, nrm)


def _lit(lamps):
    return [lp for lp in lamps if lp.power != 0 and np.any(lp.color != 0)]


def _estimate(x, nrm, caster, lamps, light_shift, N, local=False, xt=None, origins=None,
              sparse=False, point_weight=None, here=False):
    """(len(x) / N, 3) mean irradiance of consecutive groups of N points ``x``.

    ``light_shift`` (lamps, groups, 2) shifts each group's stratified light samples.
    ``local``: ``x`` are float32 origins in the caster's recentred coordinates, lifted
    off their surfaces, and the shadow rays are traced on the calling thread; else ``x``
    are world positions (float64) traced on the caster's threads. ``xt``: the world
    positions component-major, ``origins`` the float32 ones in the caster's coordinates
    (then traced on its threads, or with ``here`` on the calling thread), when the caller
    has them. ``sparse`` (N = 1): only the
    lit points, (index (k,), irradiance (k, 3)), a point lit by several lamps once for
    each. ``point_weight`` (len(x),), N > 1: the weights of each group's points (mean
    1).
    """
    H, parts = (None if sparse else np.zeros((len(x) // N, 3))), []
    template = _light_points(N).T
    if xt is None:  # world positions, component-major (see ``_light_sample``)
        xt = np.array(x.T, dtype=np.float64, order="C")
        if local:
            xt += caster.shift[:, None]
    for k, lamp in enumerate(lamps):
        u = trig = None
        if not _delta(lamp):
            u = []
            for c in range(2):  # (groups, N) sums: no broadcast over a short last axis
                uc = (template[c] + light_shift[k, :, c, None]).reshape(-1)
                uc -= uc >= 1.0  # both in [0, 1): the same as % 1.0 (exact), and cheaper
                u.append(uc)
            if _turning(lamp):
                trig = _turns(template[1], light_shift[k, :, 1])
        w, dist, weight = _light_sample(lamp, xt, u, trig)
        if lamp.kind == "SUN" and w.strides[0] == 0:  # one direction for every point
            cos_x = nrm @ w[0]
        else:
            cos_x = np.einsum("ij,ij->i", w, nrm)
        live = np.flatnonzero((weight > 0) & (cos_x > 0))
        if len(live) == 0:
            continue
        if lamp.kind == "SUN" and w.strides[0] == 0:
            seen = np.broadcast_to(w[0], (len(live), 3))  # no copy of one direction
        else:
            seen = _rows(w, live)
        if lamp.cast_shadow and origins is not None:
            live = live[_visible(caster, np.take(origins, live, axis=0), seen, dist[live],
                                 here=here)]
        elif lamp.cast_shadow:
            visible = caster.visible_local if local else caster.visible
            live = live[visible(_rows(x, live), seen, dist[live])]
        value = weight[live] * cos_x[live]
        if N > 1:
            contrib = np.zeros(len(x))
            contrib[live] = value if point_weight is None else value * point_weight[live]
            H += _times(contrib.reshape(-1, N).mean(axis=1), lamp.radiance())
        elif sparse:
            parts.append((live, _times(value, lamp.radiance())))
        else:
            H[live] += _times(value, lamp.radiance())
    if sparse:
        return (np.concatenate([p[0] for p in parts]) if parts else np.zeros(0, np.int64),
                np.concatenate([p[1] for p in parts]) if parts else np.zeros((0, 3)))
    return H


def _visible(caster, origins, directions, dists, here=False):
    """``caster.visible_local`` on the caster's threads, by batches (``here``: on the
    calling thread, in one call). One direction for every ray (a broadcast, a sun's)
    goes to Embree as one (1, 3) row and a sun's unbounded length as one scalar,
    without per-ray copies."""
    one = directions.strides[0] == 0
    sun = one and np.all(dists == 1e30)
    row = np.asarray(directions[:1], dtype=np.float32)
    step = (max(1, len(dists)) if here else
            max(_BATCH_RAYS, -(-len(dists) // (2 * caster.threads))))

    def batch(k):
        if sun:
            return caster.trace_local(origins[k:k + step], row, query="OCCLUDED",
                                      dists=1e30) == -1
        return caster.visible_local(origins[k:k + step],
                                    np.broadcast_to(row, (len(dists[k:k + step]), 3)) if one
                                    else directions[k:k + step], dists[k:k + step])

    if here:
        return batch(0) if len(dists) else np.zeros(0, dtype=bool)
    return np.concatenate(list(caster.map(batch, range(0, len(dists), step))))


def _delta(lamp):
    """Whether ``lamp`` gives every point one direction, its light samples unused (a sun
    of angle 0, a point or spot lamp of radius 0)."""
    if lamp.kind == "SUN":
        return lamp.angle <= 0
    return lamp.kind in ("POINT", "SPOT") and lamp.radius <= 0


def _turning(lamp):
    """Whether ``lamp``'s samples take an azimuth (``_turns``): a disc sun, a disk or
    ellipse area lamp, a point or spot lamp with a radius."""
    if lamp.kind == "AREA":
        return lamp.shape in ("DISK", "ELLIPSE")
    return not _delta(lamp)


def _times(v, rgb):
    """``np.outer(v, rgb)`` (m, 3), by columns: NumPy's broadcast over a last axis of 3 is
    many times slower than three passes over the m values."""
    out = np.empty((len(v), 3))
    for c in range(3):
        np.multiply(v, rgb[c], out=out[:, c])
    return out


def along(x, t, d):
    """``x + t[:, None] * d`` for (m, 3) ``x``, ``d`` and (m,) ``t``, by columns (as
    ``_times``)."""
    out = np.empty(x.shape)
    for c in range(3):
        out[:, c] = x[:, c] + t * d[:, c]
    return out


def _rows(a, index):
    """``a[index]`` of an (m, 3) array, from its component-major (3, m) memory when it
    is a transposed view (``np.take`` copies a non-contiguous array whole first)."""
    if a.T.flags.c_contiguous:
        return np.take(a.T, index, axis=1).T
    return np.take(a, index, axis=0)  # cheaper than fancy indexing of (m, 3) rows


def _light_points(count):
    """(count, 2) Kronecker points on the unit square for the light samples of one patch."""
    alpha = np.array([1 / _PLASTIC, 1 / _PLASTIC ** 2])
    return (np.arange(1, count + 1)[:, None] * alpha) % 1.0


def _turns(a, b):
    """cos and sin of 2 pi (a + b) for each group's shift ``b`` (groups,) and every
    template value ``a`` (N,), group-major (groups * N,) like the samples: by the angle
    sums, trigonometry of N + groups values instead of one per sample (NumPy's float64
    sin and cos cost tens of nanoseconds a value, more than a shadow ray's share)."""
    ca, sa = np.cos(2 * np.pi * a), np.sin(2 * np.pi * a)
    cb, sb = np.cos(2 * np.pi * b)[:, None], np.sin(2 * np.pi * b)[:, None]
    return (ca * cb - sa * sb).reshape(-1), (sa * cb + ca * sb).reshape(-1)


def _light_sample(lamp, xt, u, trig=None):
    """Direction to the lamp (m, 3), shadow-ray length (m,) and weight (m,) per point.

    ``xt`` (3, m) are the points, component-major (every NumPy loop then runs over the
    m points, not over three coordinates); ``u`` is a pair of (m,) arrays in [0, 1):
    each point's light sample, ``trig`` optionally (cos, sin) of 2 pi u[1] (else
    computed here). The directions are a view of a (3, m) array.

    ``weight * cos(receiver) * lamp.radiance()`` is an unbiased estimate of the
    irradiance at the points (the weight is a solid angle, or 1 / d^2 for a point lamp).
    """
    m = xt.shape[1]
    if lamp.kind == "SUN":
        half = 0.5 * lamp.angle
        w = _cone(-lamp.direction[None], 1.0 - np.cos(half), u, trig) if half > 0 else \
            np.broadcast_to(-lamp.direction, (m, 3))
        solid = 2 * np.pi * (1 - np.cos(half)) if half > 0 else 1.0
        return w, np.full(m, 1e30), np.full(m, solid)
    if lamp.kind == "AREA":
        return _area_sample(lamp, xt, u, trig)
    to_c = lamp.position[:, None] - xt
    d = _length(to_c)
    axis = to_c / d
    r = lamp.radius
    if r <= 0:
        w, dist, weight = axis, d, 1.0 / d ** 2
    elif lamp.soft_falloff:
        # Disk of radius r through the centre, facing the receiver (Cycles' "soft falloff").
        t, b = _tangents(-axis)
        rr = r * np.sqrt(u[0])
        cos_phi, sin_phi = _cos_sin(u, trig)
        v = to_c + t * (rr * cos_phi) + b * (rr * sin_phi)  # y - x
        dist = _length(v)
        w = v / dist
        cos_l = (w * axis).sum(axis=0)  # the disk's normal is -axis, seen from x
        weight = np.pi * r * r * cos_l / dist ** 2
    else:
        # Sphere: uniform directions in the cone it subtends; its solid angle is the weight.
        sin2 = np.minimum((r / d) ** 2, 1.0)
        one_minus_cos = sin2 / (1 + np.sqrt(1 - sin2))
        w = _cone(axis.T, one_minus_cos, u, trig).T
        cos_t = (w * axis).sum(axis=0)
        dist = d * cos_t - np.sqrt(np.maximum(r * r - d * d * (1 - cos_t ** 2), 0.0))
        weight = np.where(d > r, 2 * np.pi * one_minus_cos, 0.0)
    if lamp.kind == "SPOT":
        weight = weight * spot_attenuation(lamp, -w.T)
    return w.T, dist * (1 - 1e-6), weight


def spot_attenuation(lamp, rays):
    """Cycles' spot mask for unit ``rays`` (m, 3) leaving the lamp."""
    cos_a = rays @ lamp.direction
    cos_half = np.cos(0.5 * lamp.spot_size)
    if lamp.spot_blend <= 0:
        return (cos_a > cos_half).astype(np.float64)
    t = np.clip((cos_a - cos_half) / ((1 - cos_half) * lamp.spot_blend), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _cos_sin(u, trig):
    """(cos, sin) of 2 pi u[1]: ``trig`` when given."""
    if trig is not None:
        return trig
    phi = 2 * np.pi * u[1]
    return np.cos(phi), np.sin(phi)


def _area_sample(lamp, xt, u, trig=None):
    eu, ev = lamp.extents
    if lamp.shape in ("DISK", "ELLIPSE"):
        rr = np.sqrt(u[0])
        cos_phi, sin_phi = _cos_sin(u, trig)
        a, b = 0.5 * rr * cos_phi, 0.5 * rr * sin_phi
    else:
        a, b = u[0] - 0.5, u[1] - 0.5
    v = np.outer(eu, a)  # y - x, y = position + a eu + b ev
    v += np.outer(ev, b)
    v += lamp.position[:, None]
    v -= xt
    dist = _length(v)
    w = v / np.maximum(dist, 1e-300)
    cos_l = -(lamp.direction @ w)  # one-sided: light leaves along the lamp's -Z
    weight = np.where(cos_l > 0, lamp.area * cos_l / np.maximum(dist, 1e-300) ** 2, 0.0)
    if lamp.spread < np.pi:
        weight = weight * _spread_attenuation(lamp.spread, cos_l)
    return w.T, dist * (1 - 1e-6), weight


def _spread_attenuation(spread, cos_l):
    """Cycles' soft-box grid factor of an area lamp with ``spread`` < pi."""
    half = 0.5 * max(spread, 0.0)
    if half <= 0:
        return np.zeros_like(cos_l)
    tan_half = np.tan(half)
    norm = 1.0 / (tan_half - half) if half > 0.05 else 3.0 / half ** 3
    tan_a = np.sqrt(np.maximum(1 - cos_l ** 2, 0.0)) / np.maximum(cos_l, 1e-12)
    return np.maximum((tan_half - tan_a) * norm, 0.0)


def _length(v):
    """Lengths (m,) of the columns of ``v`` (3, m)."""
    return np.sqrt(np.einsum("ij,ij->j", v, v))


def _tangents(n):
    """The first two rows of ``sampling.tangent_frames`` of the columns of ``n`` (3, m),
    as (3, m) arrays."""
    n0, n1, n2 = n
    by_x = np.abs(n0) < 0.9  # the helper axis: x, else y
    t = np.stack([np.where(by_x, 0.0, -n2), np.where(by_x, n2, 0.0), np.where(by_x, -n1, n0)])
    t /= _length(t)
    t0, t1, t2 = t
    return t, np.stack([n1 * t2 - n2 * t1, n2 * t0 - n0 * t2, n0 * t1 - n1 * t0])


def _cone(axis, one_minus_cos, u, trig=None):
    """Uniform unit directions (m, 3) in cones of ``1 - cos(half angle)`` around ``axis``
    (one (1, 3) or one per point), a view of a (3, m) array: by components, each a
    sum over the m points (a short last axis of 3 is several times slower)."""
    cos_t = 1.0 - one_minus_cos * u[0]
    sin_t = np.sqrt(np.maximum(1.0 - cos_t ** 2, 0.0))
    cos_phi, sin_phi = _cos_sin(u, trig)
    a, b = sin_t * cos_phi, sin_t * sin_phi
    # One axis (a sun): one frame for every point, not one per point.
    f = (tangent_frames(axis)[0] if len(axis) == 1 else
         tangent_frames(np.broadcast_to(axis, (len(u[0]), 3))).transpose(1, 2, 0))
    return np.stack([a * f[0][c] + b * f[1][c] + cos_t * f[2][c] for c in range(3)]).T
