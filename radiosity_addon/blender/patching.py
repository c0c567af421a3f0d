"""Patches for the solve, cut from a mesh's triangles without changing the mesh.

Each triangle is split into k x k similar triangles (k = ceil(longest edge / size));
every small triangle is one patch. Colours go back to the mesh's face corners with
the patch's area times the barycentric weight of its centroid at that corner, so a
corner's colour comes from the patches next to it. The patches of one mesh come
ordered along a Z-order curve of their centroids (``core.ordering``): neighbours get
nearby indices, which keeps the gathers of the sparse product local.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..core.emitters import emitter_irradiance_at
from ..core.lamps import irradiance_at
from ..core.ordering import morton_order
from ..core.pipeline import corner_frame

# More patches than this would make form factors no machine here can hold.
MAX_PATCHES = 200_000
# The coarse-mesh check: sample points inside each patch triangle (barycentric), the
# triangles sampled per object at most, light samples per point, and when a sample
# counts as light the vertices cannot carry (beyond their range by this fraction of
# the object's mean) and how much of the object's area must show it for a note.
_INSIDE = np.array([[4, 1, 1], [1, 4, 1], [1, 1, 4], [2, 2, 2]], dtype=np.float64) / 6
_CHECKED_TRIANGLES = 1000
_CHECK_SAMPLES = 8
_BEYOND = 0.25
_AREA_SHARE = 0.05


@lru_cache(maxsize=64)
def _template(k):
    """Barycentric lattice (m, 3) and its k*k triangles (k*k, 3) as lattice indices."""
    ij = [(i, j) for i in range(k + 1) for j in range(k + 1 - i)]
    index = {p: n for n, p in enumerate(ij)}
    tris = [(index[i, j], index[i + 1, j], index[i, j + 1]) for i, j in ij if i + j < k]
    tris += [(index[i + 1, j], index[i + 1, j + 1], index[i, j + 1])
             for i, j in ij if i + j < k - 1]
    lattice = np.array([(k - i - j, i, j) for i, j in ij], dtype=np.float64) / k
    return lattice, np.array(tris, dtype=np.int64)


def subdivide(vertices, triangles, size):
    """Split ``triangles`` into patches whose edges are at most ``size`` long.

    Parameters
    ----------
    vertices : (nv, 3) float
    triangles : (nt, 3) int
    size : float
        Longest edge allowed.

    Returns
    -------
    points : (nv', 3) float
        Vertices of the small triangles (not shared between source triangles).
    small : (m, 3) int
        The small triangles, one patch each, in the winding of their source, in
        Z-order of their centroids.
    parent : (m,) int
        Source triangle of each small triangle.
    bary : (m, 3) float
        Barycentric coordinates of each small triangle's centroid in its source.

    Raises
    ------
    ValueError
        If ``size`` would make more than ``MAX_PATCHES`` patches.
    """
    v = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]
    longest = np.linalg.norm(v - np.roll(v, 1, axis=1), axis=2).max(axis=1)
    k = np.maximum(1, np.ceil(longest / size - 1e-9)).astype(np.int64)
    total = int((k * k).sum())
    if total > MAX_PATCHES:
        raise ValueError(f"a patch size of {size:g} would make {total} patches (at most "
                         f"{MAX_PATCHES}); choose a larger patch size")
    points, small, parent, bary = [], [], [], []
    base = 0
    for kk in np.unique(k):
        idx = np.flatnonzero(k == kk)
        lattice, tris = _template(int(kk))
        m = len(lattice)
        points.append(np.einsum("lc,tcd->tld", lattice, v[idx]).reshape(-1, 3))
        small.append((tris[None] + (base + m * np.arange(len(idx)))[:, None, None]).reshape(-1, 3))
        parent.append(np.repeat(idx, len(tris)))
        bary.append(np.tile(lattice[tris].mean(axis=1), (len(idx), 1)))
        base += m * len(idx)
    points, small = np.concatenate(points), np.concatenate(small)
    order = morton_order(points[small].mean(axis=1))
    return points, small[order], np.concatenate(parent)[order], np.concatenate(bary)[order]


def _subdivision_level(sizes, faces):
    """Catmull-Clark level L >= 1 that turns faces of ``sizes`` corners into ``faces``
    faces (a quad into 4^L quads, an n-gon into n 4^(L-1)), with the faces each makes."""
    sizes = np.asarray(sizes, dtype=np.int64)
    for level in range(1, 12):
        counts = np.where(sizes == 4, 4 ** level, sizes * 4 ** (level - 1))
        if counts.sum() == faces:
            return counts
        if counts.sum() > faces:
            break
    return None


def base_corners(base_loop_vert, base_loop_poly, loop_vert, loop_poly, faces):
    """The base-mesh corner each evaluated corner stands for (-1: none), or None.

    Exact for a mesh subdivided as Blender's Subdivision Surface does: the base
    vertices come first among the evaluated vertices, each base face's faces follow
    one another, and each base corner (face, vertex) is the one evaluated corner at
    that vertex inside that face's faces. None if the evaluated mesh is not so made.

    Parameters
    ----------
    base_loop_vert, base_loop_poly : (nc,) int
        Vertex and face of each base corner.
    loop_vert, loop_poly : (ne,) int
        Vertex and face of each evaluated corner.
    faces : int
        Faces of the evaluated mesh.
    """
    base_loop_vert, base_loop_poly = np.asarray(base_loop_vert), np.asarray(base_loop_poly)
    sizes = np.bincount(base_loop_poly)
    counts = _subdivision_level(sizes, faces)
    if counts is None or len(loop_poly) == 0:
        return None
    nv = int(base_loop_vert.max()) + 1
    origin = np.repeat(np.arange(len(sizes)), counts)[np.asarray(loop_poly)]
    base_key = base_loop_poly * nv + base_loop_vert
    order = np.argsort(base_key)
    if (np.diff(base_key[order]) == 0).any():  # a face using a vertex twice
        return None
    at_base = np.flatnonzero(np.asarray(loop_vert) < nv)
    key = origin[at_base] * nv + np.asarray(loop_vert)[at_base]
    pos = np.minimum(np.searchsorted(base_key[order], key), len(order) - 1)
    found = base_key[order][pos] == key
    if not found.all() or len(np.unique(key)) != len(key) or len(key) != len(base_key):
        return None
    out = np.full(len(loop_vert), -1, dtype=np.int64)
    out[at_base] = order[pos]
    return out


def onto_base(mapping, corner_points, to_base):
    """``mapping`` and ``corner_points`` of evaluated corners moved onto the base
    corners ``to_base`` gives (``base_corners``); other evaluated corners dropped."""
    loops, patch, weight = mapping
    keep = to_base[loops] >= 0
    points = np.zeros((int(to_base.max()) + 1, 3))
    has = to_base >= 0
    points[to_base[has]] = corner_points[has]
    return (to_base[loops[keep]], patch[keep], weight[keep]), points


def _direct(points, normals, patches, caster, lamps, seed):
    return (irradiance_at(points, normals, caster, lamps, samples=_CHECK_SAMPLES, seed=seed)
            + emitter_irradiance_at(points, normals, patches, caster,
                                    samples=_CHECK_SAMPLES, seed=seed)).mean(axis=1)


def coarse_mesh_notes(patches, objects, caster, lamps, seed=0):
    """Notes on objects whose vertices are too far apart for the direct light they get.

    Colours between vertices are interpolated from the vertices' (linearly, as Blender
    draws and renders them), so they never leave the range of a face's vertex values:
    the direct light of lamps and emitters sampled inside each patch that falls outside
    the range of its corners by more than ``_BEYOND`` of the object's mean is a shadow
    or a highlight the mesh cannot show. An object gets a note, naming it and the fix,
    when that is so over more than ``_AREA_SHARE`` of its area.
    """
    if not lamps and not patches.emission.any():
        return []
    rng = np.random.default_rng(seed)
    notes = []
    for o in objects:
        if not o.writable or o.corner_points is None:
            continue
        frame = corner_frame(patches, o, caster)
        corner = np.full(frame.corners, np.nan)
        corner[frame.index] = _direct(frame.points, frame.normals, patches, caster, lamps,
                                      seed)
        loops, patch, _ = o.mapping
        known = np.isfinite(corner[loops])
        lo = np.full(o.patches, np.inf)
        hi = np.full(o.patches, -np.inf)
        np.minimum.at(lo, patch[known], corner[loops[known]])
        np.maximum.at(hi, patch[known], corner[loops[known]])
        tris = np.flatnonzero((patches.tri_patch >= o.first_patch)
                              & (patches.tri_patch < o.first_patch + o.patches))
        if len(tris) > _CHECKED_TRIANGLES:
            tris = np.sort(rng.choice(tris, _CHECKED_TRIANGLES, replace=False))
        local = patches.tri_patch[tris] - o.first_patch
        v = patches.vertices[patches.triangles[tris]]
        points = np.einsum("sc,tcd->tsd", _INSIDE, v).reshape(-1, 3)
        normals = np.repeat(patches.normal[patches.tri_patch[tris]], len(_INSIDE), axis=0)
        inside = _direct(points, normals, patches, caster, lamps, seed).reshape(len(tris), -1)
        mean = np.nanmean(np.concatenate([corner[frame.index], inside.ravel()]))
        if not mean > 0:
            continue
        margin = _BEYOND * mean
        beyond = ((inside < lo[local, None] - margin) | (inside > hi[local, None] + margin))
        area = patches.tri_area[tris]
        share = float((area * beyond.mean(axis=1)).sum() / area.sum())
        if share > _AREA_SHARE:
            # The widest face: the largest extent of one patch's corners.
            lo_xyz = np.full((o.patches, 3), np.inf)
            hi_xyz = np.full((o.patches, 3), -np.inf)
            np.minimum.at(lo_xyz, patch, o.corner_points[loops])
            np.maximum.at(hi_xyz, patch, o.corner_points[loops])
            width = np.linalg.norm(hi_xyz - lo_xyz, axis=1)
            notes.append(
                f"{o.name}: its vertices are too far apart for the light it receives: on "
                f"{100 * share:.0f}% of its area the direct light has shadows or highlights "
                "between its vertices, which its colours cannot show (they are interpolated "
                f"from {len(np.unique(o.corner_points, axis=0))} vertices, up to "
                f"{np.nanmax(width[np.isfinite(width)]):.3g} apart); subdivide its mesh "
                "(select it, F3 > Subdivide for Baking; or Edit Mode > Edge > Subdivide) "
                "and bake again")
    return notes
