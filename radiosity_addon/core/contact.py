"""Near contact without leaks: the light at a gather's short hits, from the hit point.

A final-gather ray from under a table standing 1 cm above a sunlit floor hits the
floor a few centimetres away. The floor patch's mean radiance there is half in the
sun and holds the light bounced onto the open floor, so taking it leaks light under
the table. A ray that hits a front closer than ``REACH`` times the square root of the
hit patch's area (``gather.ShortHits``) takes instead the radiance at the hit point x
itself, as a final gather with direct light recomputed at short hits does:

    L(x) = rho / pi * ( E_direct(x) + pi * mean over s of L_s ),

E_direct the lamps' and emitters' light at x by shadow rays (one sample each, and one
shadow ray for all lamps, the lamp picked by its unshadowed estimate: the gather
averages many short hits), L_s the radiance seen by ``SECONDARY_RAYS``
cosine-distributed rays from x (one is enough for the same reason): the mean B1 of
the patch hit, the sky for a ray that escapes, black on a back side, and at a hit y
that is itself short L(y), by the same rule, ``BOUNCES`` levels deep; at the last
level a short hit takes only rho / pi * E_direct. Of the short hits the secondary rays
find, a share ``KEEP`` is followed, each standing for 1 / KEEP (Russian roulette: the
same mean); most lie in a gap where every level is short again. Under a table both its
bottom and the floor under it then see the gap, not the open room, while in a concave
corner (where a wall meets the ceiling) the second level's rays leave the corner and
bring back the light bounced into it.

Everything after the rays is linear in the patches' B1, the sky and the direct light at
the points: ``ContactPoints`` keeps the rays' outcomes and ``FrameLight`` that linear
map, so a daylight frame traces only the lamps' shadow rays at the points and takes the
same light a still bake would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .emitters import emitter_irradiance_at
from .gather import GatherRays, NearContact, ShortHits
from .lamps import LitPoints
from .sampling import tangent_frames
from .skydirs import NBINS, bin_index
from .sparse import CSRMatrix

# A hit closer than this times the square root of the hit patch's area is short.
REACH = 1.0
# Secondary rays per short hit.
SECONDARY_RAYS = 1
# Levels of short hits that trace secondary rays; below them a short hit takes only
# its direct light.
BOUNCES = 2
# Of the short hits found by the secondary rays, this share is followed, each standing
# for 1 / KEEP (Russian roulette: the same mean). Most of them are in the gaps under
# objects, where every level is short again and brings little light.
KEEP = 0.75


@dataclass(frozen=True)
class Bounce:
    """Short hits at one level: ``points`` (p, 3) on ``patch`` (p,); the outcome
    ``column`` (p S,) of their ``secondary`` rays (a patch j < n, n + a sky bin,
    n + NBINS + q the q-th short hit of ``next``, -1 black) and ``next``, the
    ``Bounce`` of those short hits; at the last level ``column`` and ``next`` are None
    (only the direct light is taken). Below the first level ``keep`` is the share of
    the short hits followed (``KEEP``)."""

    points: np.ndarray
    patch: np.ndarray
    column: np.ndarray = None
    next: "Bounce" = None
    keep: float = 1.0  # each point stands for 1 / keep short hits (``KEEP``)

    def levels(self):
        b = self
        while b is not None:
            yield b
            b = b.next


@dataclass(frozen=True)
class ContactPoints:
    """The short hits of a gather of ``rays`` rays per point: their gather ray index
    ``ray`` (s,) and ``first``, the ``Bounce`` of their points, ``secondary`` rays each."""

    rays: int
    ray: np.ndarray
    secondary: int
    first: Bounce

    @property
    def patch(self):
        return self.first.patch

    def lit(self, patches):
        """Where the direct light is needed, every level's points in turn: (points,
        their normals)."""
        levels = list(self.first.levels())
        patch = np.concatenate([b.patch for b in levels])
        return (np.concatenate([b.points for b in levels]),
                np.take(patches.normal, patch, axis=0))


def short_hits(patches, caster, reach=REACH):
    """The gather's ``ShortHits`` finder of this rule."""
    return ShortHits(patches, caster, np.sqrt(patches.area), reach)


def contact_points(patches, caster, ray, rays, points, patch, *, secondary=SECONDARY_RAYS,
                   bounces=BOUNCES, seed=0, reach=REACH, keep=KEEP) -> ContactPoints:
    """Trace the ``secondary`` rays of the short hits (``ray``, in increasing order,
    ``points``, ``patch``) of a gather of ``rays`` rays per point, ``bounces`` levels
    deep, following a share ``keep`` of the short hits they find, and keep their
    outcomes."""
    ray, patch = np.asarray(ray), np.asarray(patch)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    S = max(1, int(secondary))
    short = short_hits(patches, caster, reach)
    tangent = tangent_frames(patches.normal)  # the points' frames, by patch
    levels = [(points, patch)]
    columns = []
    for level in range(bounces):
        column, inner = _secondary(patches, caster, *levels[-1], S, seed + level, short,
                                   tangent)
        column, inner = _roulette(column, inner, patches.n, keep,
                                  np.random.default_rng([seed, level, 1]))
        columns.append(column)
        levels.append(inner)
    first = Bounce(*levels[-1], keep=keep if bounces else 1.0)
    for k, ((p, j), column) in enumerate(zip(levels[-2::-1], columns[::-1])):
        first = Bounce(p, j, column, first, keep if k < bounces - 1 else 1.0)
    return ContactPoints(rays, ray, S, first)


def truncated(cp, bounces):
    """``cp`` cut to its first ``bounces`` levels: what ``contact_points`` traces with
    that many and the same seed (each level's rays come from the seed and the level).
    Its points are a prefix of ``cp``'s (``ContactPoints.lit``), so their direct light
    is a prefix of ``cp``'s too."""
    levels = list(cp.first.levels())[:bounces + 1]
    last = levels[-1]
    first = Bounce(last.points, last.patch, keep=last.keep)
    for b in levels[-2::-1]:
        first = Bounce(b.points, b.patch, b.column, first, b.keep)
    return ContactPoints(cp.rays, cp.ray, cp.secondary, first)


def _roulette(column, inner, n, keep, rng):
    """``_secondary``'s answer with each short hit followed with probability ``keep``:
    the others' columns black (-1), the followed ones' renumbered."""
    points, patch = inner
    if keep >= 1.0 or len(patch) == 0:
        return column, inner
    kept = rng.random(len(patch)) < keep
    index = np.cumsum(kept) - 1
    short = np.flatnonzero(column >= n + NBINS)
    k = column[short] - (n + NBINS)
    column = column.copy()
    column[short] = np.where(kept[k], n + NBINS + index[k], -1)
    return column, (points[kept], patch[kept])


def _secondary(patches, caster, points, patch, S, seed, short, tangent):
    """The outcome column (p S,) of ``S`` rays from each of ``points`` on ``patch``
    (``Bounce``), and their short hits (points (q, 3), patch (q,)); ``tangent`` the
    patches' ``tangent_frames``."""
    s, n = len(patch), patches.n
    if s == 0:
        return np.zeros(0, np.int64), (np.zeros((0, 3)), np.zeros(0, np.int64))
    # Rows by np.take: several times faster than fancy indexing of (m, 3) rows.
    bundle = GatherRays(patches, points, np.take(patches.normal, patch, axis=0), caster, S,
                        seed, tangent=(tangent, patch))

    def batch(p0):
        traced = bundle.trace(p0)
        dirs, col = traced[1], traced[4].astype(np.int64)
        k, x, inner = bundle.short(short, p0, traced)
        escaped = col == n + 1
        col[escaped] = n + bin_index(dirs[escaped])
        col[col == n] = -1  # a back side: black
        return col, k, x, inner

    cols, xs, inners = [], [], []
    count = 0
    for col, k, x, inner in caster.map(batch, bundle.starts()):
        col[k] = n + NBINS + count + np.arange(len(k))
        count += len(k)
        cols.append(col)
        xs.append(x)
        inners.append(inner)
    return np.concatenate(cols), (np.concatenate(xs).reshape(-1, 3), np.concatenate(inners))


def lamp_light(cp, patches, caster, lamps, *, seed=0):
    """(s + q, 3) direct irradiance of ``lamps`` at the points of ``cp`` (``lit``): one
    light sample and one shadow ray a point for all lamps (``lamps.LitPoints``'
    ``one_ray``: the gather averages many short hits)."""
    return LitPoints(*cp.lit(patches), caster, samples=1, seed=seed).irradiance(
        lamps, one_ray=True)


def emitter_light(cp, patches, caster, *, samples=1, seed=0):
    """(s + q, 3) direct irradiance of the emissive patches at the points of ``cp``."""
    if not patches.emission.any():
        return np.zeros((sum(len(b.patch) for b in cp.first.levels()), 3))
    x, normal = cp.lit(patches)
    return emitter_irradiance_at(x, normal, patches, caster, samples=samples, seed=seed)


def radiance(cp, patches, reflected, sky, direct):
    """(s, 3) radiance at the short hits of ``cp`` (module docstring) from the patches'
    ``reflected`` B1 (n, 3), a ``sky`` (None, uniform (3,) or per bin (NBINS, 3)) and
    the ``direct`` irradiance at every level's points (``lamp_light`` +
    ``emitter_light``, in ``ContactPoints.lit`` order)."""
    rho = patches.rho
    sky = np.broadcast_to(np.zeros(3) if sky is None else np.asarray(sky, np.float64),
                          (NBINS, 3))
    B1 = np.maximum(reflected, 0.0)
    levels = list(cp.first.levels())
    ends = np.cumsum([len(b.patch) for b in levels])
    # From the last level up: each level's radiance is a table row of the one above.
    L = None
    for b, end in zip(levels[::-1], ends[::-1]):
        E = direct[end - len(b.patch):end]
        if b.column is None:
            L = np.take(rho, b.patch, axis=0) * E / (np.pi * b.keep)
            continue
        # By column: the patches' B1, the sky bins, the next level's hits, black last.
        table = np.vstack([B1, sky, L, np.zeros((1, 3))])
        seen = np.take(table, b.column, axis=0)
        if cp.secondary > 1:
            seen = seen.reshape(len(b.patch), cp.secondary, 3).mean(axis=1)
        L = np.maximum(np.take(rho, b.patch, axis=0) * (E / np.pi + seen), 0.0) / b.keep
    return L


def irradiance(cp, m, patches, reflected, sky, direct):
    """(m, 3) what the rule changes in a gather of ``m`` points whose rays took the
    patch means B1 at the short hits of ``cp``: (pi / K) (L(x) - B1) per short hit."""
    L = radiance(cp, patches, reflected, sky, direct)
    change = (L - np.take(np.maximum(reflected, 0.0), cp.patch, axis=0)) * (np.pi / cp.rays)
    point = cp.ray // cp.rays
    return np.stack([np.bincount(point, change[:, c], minlength=m) for c in range(3)], axis=1)


def near_contact(patches, caster, lamps, reflected, sky, *, rays, seed=0, reach=REACH):
    """The still gather's ``NearContact`` (``gather.gather_irradiance(near=...)``) for
    ``rays`` rays per point: the light of ``lamps``, the emissive patches, the patches'
    ``reflected`` B1 and ``sky`` at the short hits, with the same rays and shadow rays
    as a daylight frame's (``FrameLight``)."""

    def radiance_at(points, normals, patch, ray):
        cp = contact_points(patches, caster, ray, rays, points, patch, seed=seed + 3,
                            reach=reach)
        direct = (emitter_light(cp, patches, caster, seed=seed + 1)
                  + lamp_light(cp, patches, caster, lamps, seed=seed + 1))
        return radiance(cp, patches, reflected, sky, direct)

    return NearContact(radiance_at, np.sqrt(patches.area), reach)


class FrameLight:
    """The rule for daylight frames: the short hits of a ``GatherMatrix``'s rays traced
    once (``contact_points``, the emitters' light at them), then per frame the lamps'
    shadow rays and one linear step.

    With one secondary ray each, a short hit's radiance is a chain down the levels:
    L = rho0 (E0 / pi + rho1 (E1 / pi + ... + the B1 or sky its last ray saw)), so
    ``irradiance``'s change is, per corner, a fixed linear map of the patches' B1, the
    sky and the direct light at the points. It is kept as two sparse maps (``_paths``):
    per point its corner and weight for its own direct light, per ray end its corner,
    column and weight; a frame then takes only the points that its lamps light.
    """

    def __init__(self, patches, caster, m, short, *, rays, seed=0, reach=REACH):
        self.patches, self.caster, self.m, self.seed = patches, caster, m, seed
        ray, points, patch = short
        self.points = contact_points(patches, caster, ray, rays, points, patch,
                                     seed=seed + 3, reach=reach)
        # The points' shadow-ray origins and light samples, for every frame's lamps
        # (``lamp_light``'s).
        self.lit = LitPoints(*self.points.lit(patches), caster, samples=1, seed=seed + 1)
        self.corner, self.direct_weight, self.end = _paths(self.points, patches)
        self._ends = None  # ``ends``' maps, one per channel, made on its first call
        emitters = emitter_light(self.points, patches, caster, seed=seed + 1)
        k = np.flatnonzero(emitters.any(axis=1))
        self.emitters = self._direct(k, emitters[k])

    def _direct(self, k, E):
        """(m, 3) the change from the direct light ``E`` (k, 3) at the points ``k`` (in
        ``ContactPoints.lit`` order)."""
        w = np.take(self.direct_weight, k, axis=0) * E
        c = self.corner[k]
        return np.stack([np.bincount(c, w[:, i], minlength=self.m) for i in range(3)], axis=1)

    def lamp_rays(self, lamps):
        """The frame's shadow rays: (index (k,), irradiance (k, 3)) of ``lamps`` at the
        points they light, the ``lit`` that ``irradiance`` takes."""
        return self.lit.irradiance(lamps, sparse=True, one_ray=True)

    def ends(self, reflected, skies):
        """(m, F, 3) the ray ends' part of ``irradiance`` for F frames at once, from
        their B1 ``reflected`` (F, n, 3) and ``skies`` (F entries: None, uniform (3,) or
        per bin (NBINS, 3)): per channel one product of the ends' map with the frames'
        columns side by side."""
        F, n = len(reflected), self.patches.n
        table = np.zeros((n + NBINS, 3, F))
        table[:n] = np.maximum(np.asarray(reflected), 0.0).transpose(1, 2, 0)
        for k, sky in enumerate(skies):
            if sky is not None:
                table[n:, :, k] = np.broadcast_to(np.asarray(sky, np.float64), (NBINS, 3))
        if self._ends is None:
            corner, column, weight = self.end  # by corner, then column, unique
            indptr = np.searchsorted(corner, np.arange(self.m + 1))
            self._ends = [CSRMatrix(indptr, column, weight[:, c], (self.m, n + NBINS))
                          for c in range(3)]
        return np.stack([M.matmul(table[:, c]) for c, M in enumerate(self._ends)], axis=2)

    def irradiance(self, lamps, reflected, sky, lit=None, ends=None):
        """(m, 3) the rule's change to the frame's gathered light (``irradiance``);
        ``lit``: ``lamp_rays(lamps)`` when already traced, ``ends`` this frame's
        ``ends`` when already computed."""
        if ends is None:
            sky = np.broadcast_to(np.zeros(3) if sky is None
                                  else np.asarray(sky, np.float64), (NBINS, 3))
            table = np.vstack([np.maximum(reflected, 0.0), sky])
            corner, column, weight = self.end
            seen = weight * np.take(table, column, axis=0)
            ends = np.stack([np.bincount(corner, seen[:, i], minlength=self.m)
                             for i in range(3)], axis=1)
        lit = self.lamp_rays(lamps) if lit is None else lit
        return ends + self.emitters + self._direct(*lit)


def _paths(cp, patches):
    """The linear maps of ``FrameLight``: per point of ``cp`` (``lit`` order) its corner
    and the (p, 3) weight of its direct light; per ray end (corner, column below
    n + NBINS of ``radiance``'s table, (e, 3) weight), the first level's patch B1 with
    weight -pi / K (the gather's matrix took it)."""
    rho, n, S, K = patches.rho, patches.n, cp.secondary, cp.rays
    levels = list(cp.first.levels())
    corner = cp.ray // K
    # Per point: its corner and pi / K times the product of the rho's (and 1 / S's)
    # down to it, its own rho included.
    scale = np.take(rho, cp.first.patch, axis=0) * (np.pi / K)
    corners, direct, ends = [], [], [(corner, cp.first.patch, np.broadcast_to(
        -np.pi / K, (len(corner), 3)))]
    for b in levels:
        corners.append(corner)
        direct.append(scale / np.pi)
        if b.column is None:
            break
        col = b.column
        parent = np.repeat(np.arange(len(b.patch)), S)
        up = np.take(scale, parent, axis=0) / S
        seen = (col >= 0) & (col < n + NBINS)
        ends.append((corner[parent[seen]], col[seen], up[seen]))
        inner = np.flatnonzero(col >= n + NBINS)
        order = col[inner] - (n + NBINS)  # the next level's point of each such ray
        nxt = np.empty(len(inner), np.int64)
        nxt[order] = inner
        corner = corner[parent[nxt]]
        scale = np.take(up, nxt, axis=0) * np.take(rho, b.next.patch, axis=0) / b.next.keep
    # The ends by (corner, column), duplicates summed: a corner's rays often end on one
    # patch.
    corner, column, weight = (np.concatenate(a) for a in zip(*ends))
    width = n + NBINS
    key, at = np.unique(corner * width + column, return_inverse=True)
    weight = np.stack([np.bincount(at, weight[:, c], minlength=len(key)) for c in range(3)],
                      axis=1)
    end = (key // width, key % width, weight)
    return np.concatenate(corners), np.concatenate(direct), end
