"""A furnished room at any patch count, built in NumPy, for the scale benchmark.

``furnished_room(k)`` is a 6 x 5 x 3 m room (floor, ceiling, four walls) with a table
on four legs, four chairs, a bookshelf, a sofa and a cabinet, each one object. Every
object is a set of rectangles; each rectangle is a mesh of faces of about
``face_size`` metres, and each face is cut into k x k patches (one quad, two
triangles each), as a bake with Patch Size = face_size / k cuts a mesh: the corners
(for light at vertices) are the mesh's, the patches are finer. Patches come in face
order (a face's k x k patches together, faces row by row), which is the order
``blender/patching.subdivide`` gives before any reordering.

Patch counts: 720 k^2 (k = 4: 11.5k, 8: 46k, 17: 208k, 37: 986k).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from radiosity_addon.core.lamps import Lamp
from radiosity_addon.core.ordering import ranges_order
from radiosity_addon.core.patches import ObjectPatches, PatchSet

WHITE, WOOD, FABRIC = (0.8, 0.8, 0.8), (0.55, 0.35, 0.2), (0.3, 0.35, 0.6)
ROOM = (6.0, 5.0, 3.0)


def _rect(origin, eu, ev, face_size, k):
    """One rectangle: vertices, triangles, patch of each triangle (local), and per patch
    its face and the centroid's (u, v) in the face; the face corners' points."""
    origin, eu, ev = (np.asarray(a, dtype=np.float64) for a in (origin, eu, ev))
    fu = max(1, int(round(np.linalg.norm(eu) / face_size)))
    fv = max(1, int(round(np.linalg.norm(ev) / face_size)))
    nu, nv = fu * k, fv * k
    s, t = np.meshgrid(np.arange(nu + 1) / nu, np.arange(nv + 1) / nv, indexing="ij")
    verts = origin + s.reshape(-1, 1) * eu + t.reshape(-1, 1) * ev
    # Patches in face order: face (a, b) row by row, its k x k quads together.
    a, b, i, j = np.meshgrid(np.arange(fu), np.arange(fv), np.arange(k), np.arange(k),
                             indexing="ij")
    a, b, i, j = (x.ravel() for x in (a, b, i, j))
    I, J = a * k + i, b * k + j
    v0 = I * (nv + 1) + J
    v1, v2, v3 = v0 + (nv + 1), v0 + (nv + 2), v0 + 1
    m = len(v0)
    tris = np.concatenate([np.stack([v0, v1, v2], 1), np.stack([v0, v2, v3], 1)])
    tri_patch = np.concatenate([np.arange(m), np.arange(m)])
    face = a * fv + b
    uv = np.stack([(i + 0.5) / k, (j + 0.5) / k], axis=1)
    fs, ft = np.meshgrid(np.arange(fu + 1) / fu, np.arange(fv + 1) / fv, indexing="ij")
    corners = origin + fs.reshape(-1, 1) * eu + ft.reshape(-1, 1) * ev
    fa, fb = np.meshgrid(np.arange(fu), np.arange(fv), indexing="ij")
    c0 = (fa * (fv + 1) + fb).ravel()
    quad = np.stack([c0, c0 + fv + 1, c0 + fv + 2, c0 + 1], axis=1)  # the face's 4 corners
    return verts, tris, tri_patch, face, uv, corners[quad].reshape(-1, 3)


def _box(lo, hi, bottom=False):
    """Outward rectangles (origin, eu, ev) of an axis-aligned box; no bottom by default."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    size = hi - lo
    out = []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        eu, ev = np.zeros(3), np.zeros(3)
        eu[u], ev[v] = size[u], size[v]
        for side in (0, 1):
            if axis == 2 and side == 0 and not bottom:
                continue
            origin = lo.copy()
            origin[axis] = hi[axis] if side else lo[axis]
            # eu x ev points along +axis: flip the faces that must face -axis.
            out.append((origin + eu, -eu, ev) if side == 0 else (origin, eu, ev))
    return out


def _room_objects():
    """(name, colour, rectangles) of every object."""
    X, Y, Z = ROOM
    walls = [("Floor", (0, 0, 0), (X, 0, 0), (0, Y, 0)),
             ("Ceiling", (0, 0, Z), (0, Y, 0), (X, 0, 0)),
             ("Wall_x0", (0, 0, 0), (0, Y, 0), (0, 0, Z)),
             ("Wall_x1", (X, 0, 0), (0, 0, Z), (0, Y, 0)),
             ("Wall_y0", (0, 0, 0), (0, 0, Z), (X, 0, 0)),
             ("Wall_y1", (0, Y, 0), (X, 0, 0), (0, 0, Z))]
    objects = [(name, WHITE, [(o, u, v)]) for name, o, u, v in walls]
    # A table: top slab and four legs.
    table = _box((2.0, 1.8, 0.72), (3.6, 2.8, 0.76), bottom=True)
    for x, y in ((2.05, 1.85), (3.47, 1.85), (2.05, 2.67), (3.47, 2.67)):
        table += _box((x, y, 0.0), (x + 0.08, y + 0.08, 0.72))
    objects.append(("Table", WOOD, table))
    for n, (x, y) in enumerate(((2.3, 1.2), (3.0, 1.2), (2.3, 2.95), (3.0, 2.95))):
        chair = _box((x, y, 0.0), (x + 0.45, y + 0.45, 0.45))
        back_y = y if n < 2 else y + 0.4
        chair += _box((x, back_y, 0.45), (x + 0.45, back_y + 0.05, 0.95))
        objects.append((f"Chair_{n}", WOOD, chair))
    shelf = _box((0.05, 0.5, 0.0), (0.45, 2.3, 2.1))
    for z in (0.5, 1.0, 1.5):  # shelves standing out of the front
        shelf += _box((0.45, 0.55, z), (0.6, 2.25, z + 0.03), bottom=True)
    objects.append(("Bookshelf", WOOD, shelf))
    sofa = _box((4.0, 4.0, 0.0), (5.8, 4.9, 0.45)) + _box((4.0, 4.7, 0.45), (5.8, 4.9, 0.9))
    objects.append(("Sofa", FABRIC, sofa))
    objects.append(("Cabinet", WOOD, _box((5.3, 0.3, 0.0), (5.9, 1.5, 1.0))))
    return objects


def furnished_room(k, face_size=0.5, emissive=False):
    """(PatchSet, [ObjectPatches], lamps) of the furnished room, k x k patches a face.

    ``emissive`` adds a glowing ceiling panel (patches with emission) besides the lamps.
    """
    verts, tris, tri_patch, rho, emit, objects, names = [], [], [], [], [], [], []
    nv = npatch = 0
    for name, colour, rects in _room_objects():
        first, mapping, corner_points, nloops = npatch, ([], [], []), [], 0
        for origin, eu, ev in rects:
            v, t, p, face, uv, cpts = _rect(origin, eu, ev, face_size, k)
            m = int(p.max()) + 1
            area = np.linalg.norm(np.cross(eu, ev)) / m
            # Each patch lights its face's 4 corners, by the bilinear weight of its centroid.
            u, w = uv[:, 0], uv[:, 1]
            bilinear = np.stack([(1 - u) * (1 - w), u * (1 - w), u * w, (1 - u) * w], axis=1)
            local = npatch - first + np.arange(m)
            mapping[0].append((nloops + 4 * face[:, None] + np.arange(4)).ravel())
            mapping[1].append(np.repeat(local, 4))
            mapping[2].append((area * bilinear).ravel())
            corner_points.append(cpts)
            nloops += len(cpts)
            verts.append(v)
            tris.append(t + nv)
            tri_patch.append(p + npatch)
            nv += len(v)
            npatch += m
        rho.append(np.tile(colour, (npatch - first, 1)))
        emit.append(np.zeros((npatch - first, 3)))
        names += [name] * (npatch - first)
        objects.append(ObjectPatches(name, first, npatch - first,
                                   *(np.concatenate(x) for x in mapping),
                                   corner_points=np.concatenate(corner_points)))
    emission = np.concatenate(emit)
    patches = PatchSet(np.concatenate(verts), np.concatenate(tris), np.concatenate(tri_patch),
                       np.concatenate(rho), emission, names)
    if emissive:
        c = patches.centroid
        panel = ((np.abs(c[:, 0] - 3.0) < 0.5) & (np.abs(c[:, 1] - 2.5) < 0.5)
                 & (c[:, 2] > ROOM[2] - 1e-6))
        emission[panel] = 5.0
        patches = PatchSet(patches.vertices, patches.triangles, patches.tri_patch,
                           patches.rho, emission, names)
    lamps = [Lamp("AREA", (1.0, 0.95, 0.9), 400.0, position=(3.0, 2.5, 2.9),
                  direction=(0, 0, -1), size=1.0),
             Lamp("POINT", (1.0, 0.9, 0.8), 100.0, position=(1.0, 4.0, 2.0), radius=0.1)]
    return patches, objects, lamps


def reordered(patches, objects, order):
    """The scene with its patches permuted by ``order`` (new patch p = old ``order[p]``);
    ``order`` must keep every object's range (``ordering.ranges_order``)."""
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    out = []
    for o in objects:
        patch = inverse[o.first_patch + o.patch] - o.first_patch
        if patch.min() < 0 or patch.max() >= o.patches:
            raise ValueError(f"the order moves patches of {o.name} out of its range")
        out.append(replace(o, patch=patch))
    return patches.reordered(order), out


def morton_ordered(patches, objects):
    """``reordered`` along each object's Z-order curve of its patch centroids."""
    order = ranges_order(patches.centroid, [(o.first_patch, o.patches) for o in objects])
    return reordered(patches, objects, order)
