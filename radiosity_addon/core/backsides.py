"""Both sides of a surface: a back patch where rays from the open reach a face's back.

Cycles reflects light from both sides of a mesh face; a patch has one. A face whose back
rays reach from the open (a wall modelled as a single plane, seen from outside; a table
top of one plane, seen from below) gets a second patch: its triangles reversed, the same
reflectivity, no emission (mesh emitters stay one-sided, as in Cycles' comparison bake).
It shoots, receives lamps, emitters, the sun and the sky, and is seen by the gather like
any patch; it is never written (a corner has one colour: its front's). A face whose back
no ray from the open reaches (a closed room's walls, a box's) gets none, so a closed
scene is solved exactly as before.

The ray caster keeps one triangle per face, the front (traced) ones: a hit on a traced
triangle's back counts for its back patch where it has one (``back_rows``), else it is
absorbed as before. The patch set marks its back triangles in ``PatchSet.back_of``.
"""

from __future__ import annotations

import numpy as np

from . import probes
from .patches import PatchSet
from .raycast import RayCaster
from .sampling import RaySampler

# Probe rays per patch, cosine-distributed like the form factors' own: a back side that
# fewer than ``MIN_HITS`` of them reach matters too little to be solved for. A first
# pass of ``SCOUT_RAYS`` finds whether any back is reached at all: a closed scene (no
# back patch) pays only that.
PROBE_RAYS = 64
SCOUT_RAYS = 8
MIN_HITS = 2
# Probe rays per batch (as the shooter's).
_BATCH_RAYS = 1 << 16


def traced(patches) -> int:
    """How many of ``patches``' triangles the ray caster holds (the first ones)."""
    return len(patches.triangles) if patches.back_of is None else int(
        (patches.back_of < 0).sum())


def ray_caster(patches) -> RayCaster:
    """The ``RayCaster`` of ``patches``' traced triangles, with origin lifts
    (``tri_offset``) for all of them: a back triangle lifts its rays as its front does,
    along its own (reversed) normal."""
    nt = traced(patches)
    caster = RayCaster(patches.vertices, patches.triangles[:nt])
    if patches.back_of is not None:
        source = np.where(patches.back_of < 0, np.arange(len(patches.back_of)),
                          patches.back_of)
        caster.tri_offset = caster.tri_offset[source]
    return caster


def back_rows(patches, absorbed) -> np.ndarray:
    """(nt,) int: per triangle, the column a hit on its back counts in: its face's back
    patch, or ``absorbed`` where it has none (and on the untraced back triangles)."""
    rows = np.full(len(patches.triangles), absorbed, np.int64)
    if patches.back_of is not None:
        back = patches.back_of >= 0
        rows[patches.back_of[back]] = patches.tri_patch[back]
    return rows


def reached(patches, caster, *, rays=PROBE_RAYS, seed=0) -> np.ndarray:
    """(n,) bool: the faces of ``patches`` (no back sides yet) whose back ``MIN_HITS`` or
    more of ``rays`` cosine-distributed rays from every patch reach from the open.

    A back hit is from the open when both ends of its ray are: of five probes leaving
    the hit point behind the face, and of five leaving the ray's origin along its
    patch's normal (``probes.back_probes``), at most two meet a back. Inside a closed
    object they meet its walls from within (a ray that slips into a box through its
    seam with the floor; one from the part of a floor patch under a box). Emitters are
    never reached (one-sided).
    """
    if patches.back_of is not None:
        raise ValueError("these patches have back sides already")
    one_sided = (patches.emission > 0).any(axis=1)
    if not _open_back_hits(patches, caster, min(rays, SCOUT_RAYS), seed + 1)[~one_sided].any():
        return np.zeros(patches.n, dtype=bool)
    return (_open_back_hits(patches, caster, rays, seed) >= MIN_HITS) & ~one_sided


def _open_back_hits(patches, caster, rays, seed):
    """(n,) how many of ``rays`` rays from every patch hit each face's back from the open."""
    n = patches.n
    rng = np.random.default_rng(seed)
    sampler = RaySampler(patches, rays, caster.shift, caster.tri_offset, rng.random())
    shifts = rng.random((n, 4))

    def batch(span):
        p0, p1 = span
        o, d = sampler.rays(p0, p1, shifts[p0:p1])
        prim, back, dist = probes.first_hits(caster, o, d, local=True)
        k = np.flatnonzero(back)
        o = o[k].astype(np.float64) + caster.shift
        return p0 + k // rays, prim[k], o, o + dist[k, None] * d[k]

    found = list(caster.map(batch, sampler.runs(max(1, _BATCH_RAYS // rays))))
    source, prim, origin, x = (np.concatenate(a) for a in zip(*found))
    if not len(prim):
        return np.zeros(n, np.int64)
    # Both ends of the ray in the open: behind the face hit, and before the one shot from.
    behind = -caster.tri_normal[prim].astype(np.float64)
    ends = [(x, behind), (origin, patches.normal[source])]
    open_ = np.logical_and.reduce([probes.back_probes(patches, p, nrm, caster)[1]
                                   .reshape(5, -1).sum(axis=0) < 3 for p, nrm in ends])
    return np.bincount(patches.tri_patch[prim[open_]], minlength=n)


def with_back_sides(patches, faces) -> PatchSet:
    """``patches`` with a back patch for each of ``faces`` (patch indices) appended, in
    the order of ``faces``: their triangles reversed, the same reflectivity and name, no
    emission."""
    faces = np.unique(np.asarray(faces, dtype=np.int64))
    if patches.back_of is not None:
        raise ValueError("these patches have back sides already")
    n, nt = patches.n, len(patches.triangles)
    patch_of = np.full(n, -1, np.int64)
    patch_of[faces] = n + np.arange(len(faces))
    tris = np.flatnonzero(patch_of[patches.tri_patch] >= 0)
    names = patches.names + [patches.names[f] for f in faces] \
        if len(patches.names) == n else patches.names
    return PatchSet(patches.vertices,
                    np.concatenate([patches.triangles, patches.triangles[tris, ::-1]]),
                    np.concatenate([patches.tri_patch, patch_of[patches.tri_patch[tris]]]),
                    np.concatenate([patches.rho, patches.rho[faces]]),
                    np.concatenate([patches.emission, np.zeros((len(faces), 3))]),
                    names, np.concatenate([np.full(nt, -1, np.int64), tris]))


def like(patches, solved) -> PatchSet:
    """``patches`` (no back sides) with the back patches of ``solved``, which are patches
    of the same geometry with back sides found before: the materials are ``patches``'
    (a re-solve after a material change keeps the form factors)."""
    if solved.back_of is None:
        return patches
    back = solved.back_of >= 0
    return with_back_sides(patches, solved.tri_patch[solved.back_of[back]])
