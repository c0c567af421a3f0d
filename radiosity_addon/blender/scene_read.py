"""Read evaluated meshes (modifiers applied, world space) into a core ``PatchSet``.

One patch per face of the evaluated mesh, or smaller patches cut from its triangles
(``patching``). Every mesh that Cycles would render takes part, hidden in the
viewport or not: it lights, shadows and reflects. The objects asked for (the
selection, the panel's Objects setting) are only those that *receive* colours
(``ObjectPatches.receives``). Instances (collection instances, geometry-node
instances) take part as geometry, but nothing is written to them. What could not
be read exactly is collected in ``SceneData.notes`` (per object and material) rather
than guessed silently.

A receiving object whose modifiers subdivide it (Subdivision Surface) is baked on
the subdivided surface and written onto its base mesh's corners
(``patching.base_corners``). Refused before any work, for receiving objects: sharing
one mesh (linked duplicates: the colours of one would overwrite the other's) and
modifiers that change the faces in any other way.
Noted: a lamp or an emitter enclosed by a mesh whose normals point away from it (an
inside-out room, ``core.geometry_checks``), which would otherwise bake black silently.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.geometry_checks import enclosed_facing_outward
from ..core.patches import ObjectPatches, PatchSet
from . import patching
from .materials import read_material

# Faces whose area is below this fraction of the object's squared size are degenerate.
_DEGENERATE = 1e-14
# Emissive patches per object whose centres are tested for an inside-out enclosure.
_EMITTER_PROBES = 8


class SceneReadError(ValueError):
    """The scene cannot be baked as it is (the message says what to change)."""


@dataclass
class SceneData:
    patches: PatchSet
    objects: list
    notes: list = field(default_factory=list)
    instances: int = 0

    def linked_receivers(self):
        """(names of the receiving objects linked from a library, how many receive)."""
        receiving = [p for p in self.objects if p.receives]
        return [p.name for p in receiving if p.linked], len(receiving)


def _usable(ob):
    return ob.visible_get() and not ob.hide_render


def rendered(view_layer):
    """Names of the view layer's objects that Cycles renders: enabled for render, in
    collections neither excluded nor disabled for render, hidden in the viewport or not."""
    names = set()

    def walk(layer):
        if layer.exclude or layer.collection.hide_render:
            return
        names.update(ob.name for ob in layer.collection.objects if not ob.hide_render)
        for child in layer.children:
            walk(child)

    walk(view_layer.layer_collection)
    return names


def taking_part(context, source="VISIBLE", collection=None):
    """Mesh objects that receive colours.

    ``source`` is ``"VISIBLE"`` (the view layer), ``"SELECTED"`` or ``"COLLECTION"``
    (``collection``'s objects, nested ones included); hidden objects and objects
    disabled for rendering are left out. The choice is only of who receives:
    ``read_scene`` reads every rendered mesh and instance as lighting geometry.
    """
    # Objects linked by a script since the last update have no view-layer base yet.
    context.view_layer.update()
    if source == "SELECTED":
        pool = context.selected_objects
    elif source == "COLLECTION":
        if collection is None:
            raise SceneReadError("the bake takes the objects of a collection, but none is set: "
                                 "choose one in the Radiosity panel")
        pool = collection.all_objects
    else:
        pool = context.view_layer.objects
    return [ob for ob in pool if _usable(ob) and ob.type == "MESH"]


def bakeable_objects(context, selected_only=False):
    """Mesh objects that receive: visible in the view layer and enabled for render."""
    return taking_part(context, "SELECTED" if selected_only else "VISIBLE")


def read_array(seq, attr, dtype=np.int64, width=1):
    """``seq``'s property ``attr`` for every element, copied out with ``foreach_get``."""
    out = np.empty(len(seq) * width, dtype=dtype)
    seq.foreach_get(attr, out)
    return out


def _mesh_arrays(ob_eval, matrix):
    """World-space arrays of an evaluated object's mesh, copied out of Blender."""
    mesh = ob_eval.to_mesh()
    try:
        mesh.calc_loop_triangles()
        npoly = len(mesh.polygons)
        co = read_array(mesh.vertices, "co", np.float64, 3)
        tri = read_array(mesh.loop_triangles, "vertices", width=3)
        tri_loops = read_array(mesh.loop_triangles, "loops", width=3)
        tri_poly = read_array(mesh.loop_triangles, "polygon_index")
        mat_index = read_array(mesh.polygons, "material_index")
        totals = read_array(mesh.polygons, "loop_total")
        loop_vert = read_array(mesh.loops, "vertex_index")
    finally:
        ob_eval.to_mesh_clear()
    m = np.array(matrix, dtype=np.float64)
    co = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
    tri, tri_loops = tri.reshape(-1, 3), tri_loops.reshape(-1, 3)
    if np.linalg.det(m[:3, :3]) < 0:
        # Negative scale mirrors the winding: flip it back so normals stay outward.
        tri, tri_loops = tri[:, ::-1], tri_loops[:, ::-1]
    loop_poly = np.repeat(np.arange(npoly), totals)
    return co, tri, tri_loops, tri_poly, mat_index, loop_poly, loop_vert


def _cut(co, tri, tri_loops, tri_poly, loop_poly, npoly, patch_size):
    """Patches of one object: (tri_vertices, triangles, tri_patch, patch_poly, mapping, dropped).

    Degenerate triangles are dropped; faces left without a triangle are counted in
    ``dropped`` and get no patch (their corners take their vertices' colour).
    """
    v = co[tri]
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    size = np.ptp(co, axis=0).max() if len(co) else 0.0
    keep = area > _DEGENERATE * size * size
    tri, tri_loops, tri_poly, area = tri[keep], tri_loops[keep], tri_poly[keep], area[keep]
    polys, tri_patch = np.unique(tri_poly, return_inverse=True)
    dropped = npoly - len(polys)
    if patch_size is None or not len(tri):
        # One patch per face; each corner of a face carries the face's area.
        poly_patch = np.full(npoly, -1)
        poly_patch[polys] = np.arange(len(polys))
        poly_area = np.bincount(tri_patch, area, minlength=len(polys))
        loops = np.flatnonzero(poly_patch[loop_poly] >= 0)
        patch = poly_patch[loop_poly[loops]]
        return co, tri, tri_patch, polys, (loops, patch, poly_area[patch]), dropped
    points, small, parent, bary = patching.subdivide(co, tri, patch_size)
    sub = np.arange(len(small))
    sub_area = area[parent] / np.bincount(parent, minlength=len(tri))[parent]
    mapping = (tri_loops[parent].ravel(), np.repeat(sub, 3), (bary * sub_area[:, None]).ravel())
    return points, small, sub, tri_poly[parent], mapping, dropped


def _materials(ob_eval, label, cache, notes):
    """(albedo, emission) arrays per material slot of an object, notes for what was guessed."""
    slots = [s.material for s in ob_eval.material_slots] or [None]
    albedo = np.empty((len(slots), 3))
    emit = np.empty((len(slots), 3))
    for k, mat in enumerate(slots):
        key = mat.name_full if mat is not None else None
        if key not in cache:
            cache[key] = read_material(mat)
            name = mat.name if mat is not None else "(none)"
            notes += [f"{label} / {name}: {n}" for n in cache[key][2]]
        albedo[k], emit[k] = cache[key][0], cache[key][1]
    return albedo, emit


def _linked(ob):
    return (ob.library is not None or ob.data.library is not None
            or getattr(ob.data, "override_library", None) is not None)


def _shared_meshes(objects):
    """Refuse objects to be written that share one mesh (linked duplicates)."""
    users = {}
    for ob in objects:
        if not _linked(ob):
            users.setdefault(ob.data.name_full, []).append(ob.name)
    shared = {mesh: names for mesh, names in users.items() if len(names) > 1}
    if shared:
        what = "; ".join(f"{', '.join(names)} share the mesh '{mesh}'"
                         for mesh, names in shared.items())
        raise SceneReadError(
            f"{what}: the colours baked for one would overwrite the other's. Give each its "
            "own mesh (select them, Object > Relations > Make Single User > Object & Data) "
            "and bake again")


def _topology_change(original, npoly, nloops, nverts):
    """Words for how the evaluated mesh's faces or corners differ from the mesh's, or None."""
    mesh = original.data
    faces, loops, verts = len(mesh.polygons), len(mesh.loops), len(mesh.vertices)
    if (faces, loops) == (npoly, nloops):
        return None
    if faces != npoly:
        return f"{faces} faces -> {npoly}"
    what = f"the same {faces} faces, but {loops} face corners -> {nloops}"
    return what + (f" and {verts} vertices -> {nverts}" if verts != nverts else "")


def _base_corners(original, faces, verts, loop_vert, loop_poly, label):
    """Evaluated corner -> base corner of an object whose modifiers subdivide it
    (``patching.base_corners``); refused in words where the mapping is not exact."""
    mesh = original.data
    base_vert = read_array(mesh.loops, "vertex_index")
    base_poly = np.repeat(np.arange(len(mesh.polygons)), read_array(mesh.polygons, "loop_total"))
    to_base = patching.base_corners(base_vert, base_poly, loop_vert, loop_poly, faces)
    if to_base is not None:
        return to_base
    change = _topology_change(original, faces, len(loop_poly), verts)
    mods = ", ".join(f"{m.name} ({m.type.replace('_', ' ').title()})"
                     for m in original.modifiers if m.show_viewport) or "none shown"
    raise SceneReadError(
        f"{label}: its modifiers change the topology ({change}) in a way that cannot be "
        f"mapped back onto the mesh (modifiers: {mods}), so "
        "colours cannot be stored on the mesh exactly; apply the modifiers (Modifier > "
        "Apply) or disable them in the viewport for the bake. A Subdivision Surface alone "
        "is baked onto the base mesh's vertices")


def _lamp_points(context, depsgraph):
    """(name, world position) of every lamp that sits somewhere (not the sun)."""
    return [(ob.name, np.array(matrix.translation))
            for ob, light, matrix in rendered_lamps(context, depsgraph) if light.type != "SUN"]


def _inside_out_notes(parts, lamps):
    """Notes on objects that enclose a lamp or another object's emitter with their
    normals pointing away from it: its light reaches only their faces' backs."""
    sources = list(lamps)
    for points, small, tri_patch, _, emit, label in parts:
        lit = np.flatnonzero(emit.max(axis=1) > 0)[:_EMITTER_PROBES]
        for k in lit:
            centre = points[small[tri_patch - tri_patch.min() == k]].mean(axis=(0, 1))
            sources.append((label, centre))
    notes = []
    for points, small, _, _, _, label in parts:
        others = [(n, x) for n, x in sources if n != label]
        if not others:
            continue
        inside = enclosed_facing_outward(points, small, np.array([x for _, x in others]))
        names = list(dict.fromkeys(n for (n, _), hit in zip(others, inside) if hit))
        if names:
            notes.append(f"{label}: encloses {', '.join(names)}, but its normals point "
                         "outward, so that light reaches only the backs of its faces and "
                         "stays shut in; if it is a room, flip its normals (Edit Mode > Mesh "
                         "> Normals > Recalculate Inside)")
    return notes


def _lighting_meshes(context, objects, shown):
    """``objects`` (they receive) and every other mesh Cycles renders, in view-layer order."""
    names = shown | {ob.name for ob in objects}
    out = [ob for ob in context.view_layer.objects if ob.type == "MESH" and ob.name in names]
    return out + [ob for ob in objects if ob not in out]


def rendered_lamps(context, depsgraph):
    """(original object, light datablock, world matrix) of every lamp Cycles renders:
    instances included, and lamps hidden in the viewport (absent from its depsgraph)."""
    shown = rendered(context.view_layer)
    found = set()
    for inst in depsgraph.object_instances:
        ob = inst.object
        if ob.type != "LIGHT" or ob.original.hide_render:
            continue
        if not inst.is_instance:
            if ob.original.name not in shown:
                continue
            found.add(ob.original.name)
        yield ob.original, ob.data, inst.matrix_world.copy()
    for ob in context.view_layer.objects:
        if ob.type == "LIGHT" and ob.name in shown and ob.name not in found:
            yield ob, ob.data, ob.matrix_world.copy()


def read_scene(context, objects, *, patch_size=None):
    """Read every rendered mesh from the evaluated depsgraph; ``objects`` receive colours.

    Parameters
    ----------
    context : bpy.types.Context
    objects : list of mesh objects
        The objects colours are written to (``ObjectPatches.receives``); every other
        mesh enabled for render, hidden in the viewport or not, and every instance
        takes part as geometry that lights, shadows and reflects.
    patch_size : float, optional
        Cut faces into patches no longer than this (world units); ``None``: one patch
        per face.

    Raises
    ------
    SceneReadError
        When nothing can be baked (no meshes, no faces, NaN colours, a modifier that
        changes the topology inexactly, objects sharing one mesh, too many patches).
    """
    if not objects:
        raise SceneReadError("no mesh objects to bake: select or show some meshes")
    _shared_meshes(objects)
    receivers, shown = {ob.name for ob in objects}, rendered(context.view_layer)
    depsgraph = context.evaluated_depsgraph_get()
    parts, placed, notes, cache = [], [], [], {}

    def add(ob_eval, matrix, label, original=None):
        arrays = _mesh_arrays(ob_eval, matrix)
        co, tri, tri_loops, tri_poly, mat_index, loop_poly = arrays[:6]
        npoly = len(mat_index)
        bad = int((~np.isfinite(co)).any(axis=1).sum())
        if bad:
            raise SceneReadError(f"{label}: {bad} vertex position(s) are NaN or inf (a broken "
                                 "import or modifier?); fix or delete those vertices")
        receives = original is not None and original.name in receivers
        to_base = None
        if receives and _topology_change(original, npoly, len(loop_poly), len(co)):
            to_base = _base_corners(original, npoly, len(co), arrays[6], loop_poly, label)
        try:
            cut = _cut(co, tri, tri_loops, tri_poly, loop_poly, npoly, patch_size)
        except ValueError as exc:
            raise SceneReadError(f"{label}: {exc}") from exc
        points, small, tri_patch, patch_poly, mapping, dropped = cut
        if len(small) == 0:
            notes.append(f"{label}: no faces with area, left out")
            return
        if dropped:
            notes.append(f"{label}: {dropped} zero-area face(s) left out of the solve; their "
                         "corners take the colour of their vertices")
        albedo, emit = _materials(ob_eval, label, cache, notes)
        mats = np.clip(mat_index[patch_poly], 0, len(albedo) - 1)
        first = sum(len(p[3]) for p in parts)
        parts.append((points, small, tri_patch + first, albedo[mats], emit[mats], label))
        if original is not None:
            corner_points = np.zeros((len(loop_poly), 3))
            corner_points[tri_loops.ravel()] = co[tri.ravel()]
            if to_base is not None:
                mapping, corner_points = patching.onto_base(mapping, corner_points, to_base)
            placed.append(ObjectPatches(original.name, first, len(mats), *mapping,
                                        receives=receives, linked=_linked(original),
                                        corner_points=corner_points))

    for ob in _lighting_meshes(context, objects, shown):
        ob_eval = ob.evaluated_get(depsgraph)
        if ob_eval == ob and any(m.show_render for m in ob.modifiers):
            notes.append(f"{ob.name}: disabled in viewports, so Blender does not evaluate "
                         "its modifiers here; it takes part without them (enable it in "
                         "viewports to bake them)")
        add(ob_eval, ob_eval.matrix_world, ob.name, ob)
    instances = 0
    for inst in depsgraph.object_instances:
        if (inst.is_instance and inst.object.type == "MESH"
                and inst.parent.original.name in shown):
            add(inst.object, inst.matrix_world.copy(),
                f"{inst.parent.original.name} (instance of {inst.object.name})")
            instances += 1
    if instances:
        notes.append(f"{instances} instance(s) take part as geometry; colours are written "
                     "to real objects only")
    if not any(p.receives for p in placed):
        raise SceneReadError("the objects to bake have no faces")
    patches = _patch_set(parts, notes)
    notes += _inside_out_notes(parts, _lamp_points(context, depsgraph))
    return SceneData(patches, placed, notes, instances)


def _patch_set(parts, notes):
    """One ``PatchSet`` from the objects' parts; checks colours, clamps albedo."""
    names = [label for p in parts for label in [p[5]] * len(p[3])]
    rho = np.concatenate([p[3] for p in parts])
    emission = np.concatenate([p[4] for p in parts])
    bad = ~np.isfinite(rho).all(axis=1) | ~np.isfinite(emission).all(axis=1)
    if bad.any():
        raise SceneReadError(f"{names[np.flatnonzero(bad)[0]]}: a material colour is NaN or "
                             "inf; fix the material's colour values")
    if (rho >= 1).any():
        notes.append(f"{int((rho >= 1).any(axis=1).sum())} patch(es) have albedo >= 1; "
                     "clamped to 0.999 (a surface cannot reflect more than it receives)")
        rho = np.minimum(rho, 0.999)
    for values, what in ((rho, "albedo"), (emission, "emission (a negative strength)")):
        if (values < 0).any():
            notes.append(f"{int((values < 0).any(axis=1).sum())} patch(es) have negative "
                         f"{what}; taken as 0")
    offsets = np.cumsum([0] + [len(p[0]) for p in parts])
    return PatchSet(np.concatenate([p[0] for p in parts]),
                    np.concatenate([p[1] + o for p, o in zip(parts, offsets)]),
                    np.concatenate([p[2] for p in parts]), np.clip(rho, 0, None),
                    np.clip(emission, 0, None), names)
