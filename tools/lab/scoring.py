"""How the Cycles comparison scores: the field error, and concave seams from the geometry.

The headline error of ``blender_scripts/compare_cycles.py`` is the *field error*

    e = sqrt( sum_v w_v |ours_v - ref_v|^2 / sum_v w_v |ref_v|^2 )

over the RGB vectors of the vertices, w_v the vertex's share of the faces' area: the
RMS error of the baked field relative to the field's RMS. A dark vertex weighs by its
area like any other, so the error under a table counts as much light as it misses,
not as a ratio to the little light there.

A vertex lies on a *concave seam* when another surface passes through it in front of
its face: a wall's foot on the floor, the floor's edge under a wall, a box side's
bottom vertices on the floor it stands on, a leg through a slab. There a Cycles vertex
bake's rays start on that other surface (and partly behind it), so its reference leaks
dark; the add-on evaluates each corner a little inside its face. The headline error is taken over every other vertex.

"Passes through" is a distance below ``tol`` from the vertex to a triangle that is not
one of the vertex's own faces; "in front" is that the triangle reaches more than
``reach`` past the vertex along the vertex's normal. A surface 1 cm away (an object
standing 1 cm above the floor) is no seam; a coplanar neighbour (an unwelded grid piece
of the same wall) reaches nowhere in front and is no seam either; a convex edge (a box's
top meets its side, which lies behind the top) is no seam.

A vertex is *enclosed* when nearly every ray it sends over its hemisphere hits the back
of a surface (the floor under a box that stands on it): nobody can see it, and both
bakes are near zero there, where a per-vertex relative error means nothing: they are
left out of the per-vertex relative error (``relative_errors``) and kept in the field
error, where they weigh what little light they hold.
"""

from __future__ import annotations

import numpy as np

# Metres: a surface this close to a vertex passes through it (exact seams are at 0).
SEAM_TOL = 1e-4
# Metres: how far in front of the vertex the other surface must reach.
SEAM_REACH = 1e-3
# Hemisphere probes per vertex, and the share of them that must hit a back face.
ENCLOSED_RAYS = 32
ENCLOSED_SHARE = 0.9


def field_error(values, ref, weight):
    """The field error (module docstring) of ``values`` (n, 3) against ``ref`` (n, 3) with
    weights ``weight`` (n,). Raises ValueError when ``ref`` is black there."""
    den = float((weight * np.einsum("ij,ij->i", ref, ref)).sum())
    if not den > 0:
        raise ValueError("the reference is black on these vertices: no field error")
    d = values - ref
    return float(np.sqrt((weight * np.einsum("ij,ij->i", d, d)).sum() / den))


def relative_errors(values, ref, weight, floor=0.01):
    """Per vertex |ours - ref| / |ref| of the RGB vectors, the denominator at least
    ``floor`` of the area-weighted mean |ref|: the earlier headline's measure."""
    norm = np.linalg.norm(ref, axis=1)
    least = floor * (weight * norm).sum() / weight.sum()
    return np.linalg.norm(values - ref, axis=1) / np.maximum(norm, least)


def triangulate(faces):
    """Fan triangles (t, 3) and their face index (t,) from a list of vertex-index loops."""
    tris, owner = [], []
    for k, loop in enumerate(faces):
        for j in range(1, len(loop) - 1):
            tris.append((loop[0], loop[j], loop[j + 1]))
            owner.append(k)
    return np.array(tris, dtype=np.int64).reshape(-1, 3), np.array(owner, dtype=np.int64)


def vertex_normals(vertices, tris):
    """Area-weighted unit normals (n, 3) of ``vertices`` from the triangles around them."""
    p = vertices[tris]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # |cross| = twice the area
    normals = np.zeros_like(vertices)
    for j in range(3):
        np.add.at(normals, tris[:, j], cross)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.where(length > 0, length, 1.0)


def concave_seams(meshes, tol=SEAM_TOL, reach=SEAM_REACH, chunk=256):
    """Per vertex of every mesh, concatenated in order: whether it lies on a concave seam.

    Parameters
    ----------
    meshes : list of (vertices (n, 3), triangles (t, 3))
        World-space vertices (metres) and the triangles of each mesh.
    tol, reach : float
        See the module docstring.
    """
    points, normals, tri_pts, tri_id = [], [], [], []
    offset = 0
    for verts, tris in meshes:
        verts = np.asarray(verts, dtype=np.float64)
        tris = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
        points.append(verts)
        normals.append(vertex_normals(verts, tris))
        tri_pts.append(verts[tris])
        tri_id.append(tris + offset)  # global vertex indices: a vertex's own triangles
        offset += len(verts)
    if not offset:
        return np.zeros(0, dtype=bool)
    p, n = np.concatenate(points), np.concatenate(normals)
    t, ids = np.concatenate(tri_pts), np.concatenate(tri_id)
    seam = np.zeros(len(p), dtype=bool)
    if not len(t):
        return seam
    a, b, c = t[:, 0], t[:, 1], t[:, 2]
    lo, hi = t.min(axis=1) - tol, t.max(axis=1) + tol
    plane = np.cross(b - a, c - a)
    twice_area = np.linalg.norm(plane, axis=1)
    good = twice_area > 1e-18
    unit = plane / np.where(good, twice_area, 1.0)[:, None]
    # Inward normals of the three edges, within the triangle's plane.
    edges = [(a, b), (b, c), (c, a)]
    edge_in = []
    for u, v in edges:
        d = np.cross(unit, v - u)
        edge_in.append(d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None])
    for start in range(0, len(p), chunk):
        q, m = p[start:start + chunk, None, :], n[start:start + chunk, None, :]
        near = good & np.all((q >= lo) & (q <= hi), axis=2)  # (c, t) bounding boxes
        qi, ti = np.nonzero(near)
        if not len(qi):
            continue
        x, nq = p[start + qi], n[start + qi]
        own = np.any(ids[ti] == (start + qi)[:, None], axis=1)
        on_plane = np.abs(np.einsum("ij,ij->i", x - a[ti], unit[ti])) <= tol
        inside = np.ones(len(qi), dtype=bool)
        for (u, _), d in zip(edges, edge_in):
            inside &= np.einsum("ij,ij->i", x - u[ti], d[ti]) >= -tol
        ahead = np.einsum("ikj,ij->ik", t[ti] - x[:, None, :], nq).max(axis=1) > reach
        hit = ~own & on_plane & inside & ahead
        seam[start + qi[hit]] = True
    return seam


def _hemisphere(count):
    """(count, 3) cosine-distributed unit directions about +z (a Fibonacci spiral)."""
    k = np.arange(count) + 0.5
    r, phi = np.sqrt(k / count), k * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1.0 - r * r)], axis=1)


def enclosed_vertices(meshes, rays=ENCLOSED_RAYS, share=ENCLOSED_SHARE):
    """Per vertex of every mesh (as ``concave_seams``): whether it is enclosed, at least
    ``share`` of ``rays`` hemisphere probes about its normal hitting a back face."""
    from radiosity_addon.core.raycast import RayCaster
    from radiosity_addon.core.sampling import tangent_frames

    verts, tris, normals, offset = [], [], [], 0
    for v, t in meshes:
        v = np.asarray(v, dtype=np.float64)
        t = np.asarray(t, dtype=np.int64).reshape(-1, 3)
        verts.append(v)
        tris.append(t + offset)
        normals.append(vertex_normals(v, t))
        offset += len(v)
    if not offset:
        return np.zeros(0, dtype=bool)
    p, t, n = np.concatenate(verts), np.concatenate(tris), np.concatenate(normals)
    caster = RayCaster(p, t)
    local = _hemisphere(rays)
    frames = tangent_frames(np.where(np.linalg.norm(n, axis=1, keepdims=True) > 0, n,
                                     [[0.0, 0.0, 1.0]]))
    directions = np.einsum("kj,njc->nkc", local, frames).reshape(-1, 3)
    origins = np.repeat(p + 1e-4 * n, rays, axis=0)
    hit, _ = caster.hit(origins, directions)
    back = (hit >= 0) & (np.einsum("ij,ij->i", directions,
                                   caster.tri_normal[hit].astype(np.float64)) > 0)
    return back.reshape(-1, rays).mean(axis=1) >= share
