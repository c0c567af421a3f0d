"""Read evaluated meshes (modifiers applied, world space) into a core ``PatchSet``.

One patch per polygon of the evaluated mesh. What could not be read exactly is
collected in ``SceneData.notes`` (per object and material) rather than guessed silently.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.patches import PatchSet
from .materials import read_material


class SceneReadError(ValueError):
    """The scene cannot be baked as it is (the message says what to change)."""


@dataclass
class ObjectPatches:
    """Where one object's polygons sit in the patch arrays."""

    name: str
    first_patch: int
    polygons: int


@dataclass
class SceneData:
    patches: PatchSet
    objects: list
    notes: list = field(default_factory=list)


def bakeable_objects(context, selected_only=False):
    """Mesh objects that take part: visible in the view layer and enabled for render."""
    pool = context.selected_objects if selected_only else context.view_layer.objects
    return [ob for ob in pool
            if ob.type == "MESH" and ob.visible_get() and not ob.hide_render]


def _mesh_arrays(ob, depsgraph):
    ob_eval = ob.evaluated_get(depsgraph)
    mesh = ob_eval.to_mesh()
    try:
        mesh.calc_loop_triangles()
        nv, nt, npoly = len(mesh.vertices), len(mesh.loop_triangles), len(mesh.polygons)
        co = np.empty(nv * 3, dtype=np.float64)
        mesh.vertices.foreach_get("co", co)
        tri = np.empty(nt * 3, dtype=np.int64)
        mesh.loop_triangles.foreach_get("vertices", tri)
        tri_poly = np.empty(nt, dtype=np.int64)
        mesh.loop_triangles.foreach_get("polygon_index", tri_poly)
        mat_index = np.empty(npoly, dtype=np.int64)
        mesh.polygons.foreach_get("material_index", mat_index)
    finally:
        ob_eval.to_mesh_clear()
    m = np.array(ob_eval.matrix_world, dtype=np.float64)
    co = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
    tri = tri.reshape(-1, 3)
    if np.linalg.det(m[:3, :3]) < 0:
        # Negative scale mirrors the winding: flip it back so normals stay outward.
        tri = tri[:, ::-1]
    return co, tri, tri_poly, mat_index, npoly


def read_scene(context, objects):
    """Read ``objects`` (mesh objects) from the evaluated depsgraph.

    Raises
    ------
    SceneReadError
        When nothing can be baked (no meshes, no faces).
    """
    if not objects:
        raise SceneReadError("no mesh objects to bake: select or show some meshes")
    depsgraph = context.evaluated_depsgraph_get()
    verts, tris, tri_patch, rho, emission, names = [], [], [], [], [], []
    placed, notes = [], []
    vo = po = 0
    cache = {}
    for ob in objects:
        co, tri, tri_poly, mat_index, npoly = _mesh_arrays(ob, depsgraph)
        if npoly == 0 or len(tri) == 0:
            notes.append(f"{ob.name}: no faces, left out")
            continue
        if len(ob.data.polygons) != npoly:
            raise SceneReadError(
                f"{ob.name}: its modifiers change the number of faces ({len(ob.data.polygons)} "
                f"-> {npoly}), so colours cannot be stored on the mesh; apply the modifiers "
                f"or disable them for the bake")
        slots = [s.material for s in ob.material_slots] or [None]
        albedo = np.empty((len(slots), 3))
        emit = np.empty((len(slots), 3))
        for k, mat in enumerate(slots):
            key = mat.name_full if mat is not None else None
            if key not in cache:
                cache[key] = read_material(mat)
                label = mat.name if mat is not None else "(none)"
                notes += [f"{ob.name} / {label}: {n}" for n in cache[key][2]]
            albedo[k], emit[k] = cache[key][0], cache[key][1]
        mat_index = np.clip(mat_index, 0, len(slots) - 1)
        verts.append(co)
        tris.append(tri + vo)
        tri_patch.append(tri_poly + po)
        rho.append(albedo[mat_index])
        emission.append(emit[mat_index])
        names += [ob.name] * npoly
        placed.append(ObjectPatches(ob.name, po, npoly))
        vo += len(co)
        po += npoly
    if not placed:
        raise SceneReadError("the objects to bake have no faces")
    rho = np.concatenate(rho)
    bad = ~np.isfinite(rho).all(axis=1) | ~np.isfinite(np.concatenate(emission)).all(axis=1)
    if bad.any():
        raise SceneReadError(f"{names[np.flatnonzero(bad)[0]]}: a material colour is NaN or inf")
    if (rho >= 1).any():
        notes.append(f"{int((rho >= 1).any(axis=1).sum())} patch(es) have albedo >= 1; "
                     "clamped to 0.999 (a surface cannot reflect more than it receives)")
        rho = np.minimum(rho, 0.999)
    patches = PatchSet(np.concatenate(verts), np.concatenate(tris), np.concatenate(tri_patch),
                       np.clip(rho, 0, None), np.clip(np.concatenate(emission), 0, None), names)
    return SceneData(patches, placed, notes)
