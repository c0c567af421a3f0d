"""Compare the add-on with Cycles: error against seconds, per vertex, in Blender's units.

    python blender_scripts/compare_cycles.py --scene cornell --patch-size 0.05 [options]
    python blender_scripts/compare_cycles.py --scene FILE.blend ...
    blender -b --python blender_scripts/compare_cycles.py -- --scene sun_room ...

``--scene`` is ``cornell`` (the built-in box), a key of ``example_scenes.SCENES``
(``sun_room``, ``many_objects``, ``floor_<lamp>``) or of ``accuracy_scenes.SCENES``
(``acc_window_table``, ``acc_lamps``, ``acc_sun_and_lamp``: the accuracy benchmark's),
of ``contact_scenes.SCENES`` (``contact_sun``: for tuning the near-contact rule) or a
.blend file (its visible meshes). The same meshes are baked

- by the add-on, at each of ``--rays`` rays per patch, into a POINT colour attribute;
- by Cycles: DIFFUSE bake with pass_filter {DIRECT, INDIRECT, COLOR} into a POINT
  colour attribute, at each of ``--cycles-samples``; the mean of ``--reference-runs``
  bakes at ``--reference-samples`` (other seeds) is the converged reference.

Both sides then hold the outgoing radiance of a Lambertian surface, albedo x
irradiance / pi (``docs/units.md``). Cycles' DIFFUSE pass leaves emission out, so on
emitting faces the add-on is scored on its reflected part: its value minus the emission
it writes there (``vertex_emission``). Cycles' mesh emitters shine from both faces while
the add-on's shine from the front only, so emitters are made one-sided in Cycles (a
Backfacing mask on the emission strength, in memory only). Principled materials get
Specular IOR Level 0 unless ``--keep-specular``: the add-on models Lambertian surfaces,
and the specular layer takes energy from the diffuse one.

Per run: seconds (wall clock of the bake call) and the *field error* (``tools.lab.scoring``:
sqrt(sum w |ours - ref|^2 / sum w |ref|^2) over the RGB vectors, w the vertex's share of
the faces' area). The headline is the field error over every vertex off the concave
seams (a vertex through which another surface passes in front of its face: Cycles'
vertex bake starts its rays on that surface and leaks dark there; found from the
geometry); the same over every vertex, over the seams alone and over the interior (off
seams and mesh boundaries) are secondary, with the per-vertex relative RMS (the earlier
headline: |ours - ref| / |ref| per vertex, area-weighted, without emitting and enclosed
vertices), its max, the bias ``sum w (ours - ref) / sum w ref`` and the field error net
of the reference's own noise. Writes DIR/<label>.json, DIR/<label>.npz
(every baked value, to re-score) and DIR/<label>.png (error against seconds, one curve
for Cycles and one for the add-on) and prints a Markdown table. ``--vertex-light`` adds
the add-on with the light averaged over the patches (its vertex settings off) as a
third side and curve; ``--setting NAME=VALUE`` sets one of the add-on's settings for
its runs (e.g. ``indirect_at_vertices=false``).

``--cycles-from LABEL`` bakes only the add-on side and takes the Cycles runs and the
reference from DIR/LABEL.json + .npz, an earlier run of the same scene (it refuses
another scene: other scene name or patch size recorded, other objects, vertex counts or
vertex areas). The JSON records that run's label and command under "cycles_from", the
add-on's settings and the checkout's commit, and the complete command of this run.
``--rescore`` re-scores a saved run without baking.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import load_addon, script_args  # noqa: E402

CYCLES_ATTR = "CyclesBake"
# Result sides: Cycles, the add-on, and the add-on with the light averaged over patches.
SIDES = ("cycles", "addon", "addon_per_patch")
# The bake's settings that evaluate light at the vertices (Smooth domain): "addon" runs
# with their defaults, "addon_per_patch" with all of them off.
VERTEX_SETTINGS = ("direct_at_vertices", "indirect_at_vertices")
ADDON_ATTR = "Radiosity"
# Per-vertex relative errors are taken against max(|ref|, this fraction of the mean |ref|).
REL_FLOOR = 0.01
# The built-in Cornell box's patch size when none is given (metres).
CORNELL_PATCH_SIZE = 0.05


def _ints(text):
    return [int(v) for v in text.split(",") if v]


# ---------------------------------------------------------------- scene preparation

def lambertian_principled(materials):
    """Set Specular IOR Level 0 on Principled BSDFs (pure Lambertian diffuse)."""
    for mat in materials:
        for node in (mat.node_tree.nodes if mat and mat.node_tree else []):
            if node.type == "BSDF_PRINCIPLED" and "Specular IOR Level" in node.inputs:
                node.inputs["Specular IOR Level"].default_value = 0.0


def one_sided_emitters(materials):
    """Mask emission strengths by (1 - Backfacing) so emitters shine from the front only."""
    for mat in materials:
        tree = mat.node_tree if mat else None
        for node in list(tree.nodes if tree else []):
            sock = (node.inputs.get("Emission Strength") if node.type == "BSDF_PRINCIPLED"
                    else node.inputs.get("Strength") if node.type == "EMISSION" else None)
            if sock is None or sock.is_linked or sock.default_value == 0:
                continue
            geo = tree.nodes.new("ShaderNodeNewGeometry")
            front = tree.nodes.new("ShaderNodeMath")
            front.operation = "SUBTRACT"
            front.inputs[0].default_value = 1.0
            tree.links.new(geo.outputs["Backfacing"], front.inputs[1])
            scaled = tree.nodes.new("ShaderNodeMath")
            scaled.operation = "MULTIPLY"
            scaled.inputs[1].default_value = sock.default_value
            tree.links.new(front.outputs[0], scaled.inputs[0])
            tree.links.new(scaled.outputs[0], sock)


def set_cycles(scene, samples, bounces=64, seed=0):
    """CPU path tracing at ``samples`` per point, no clamping, no denoising, no adaptivity."""
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = int(samples)
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.seed = int(seed)
    c.max_bounces = c.diffuse_bounces = int(bounces)
    c.glossy_bounces = c.transmission_bounces = c.volume_bounces = 0
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.caustics_reflective = c.caustics_refractive = False
    scene.render.bake.target = "VERTEX_COLORS"


def _point_attribute(ob, name):
    attr = ob.data.color_attributes.get(name)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT_COLOR":
        if attr is not None:
            ob.data.color_attributes.remove(attr)
        attr = ob.data.color_attributes.new(name, "FLOAT_COLOR", "POINT")
    return attr


def read_colours(objects, name):
    """(sum of vertices, 3) RGB of POINT attribute ``name``, objects concatenated."""
    out = []
    for ob in objects:
        attr = ob.data.color_attributes[name]
        rgba = np.empty(len(attr.data) * 4, dtype=np.float32)
        attr.data.foreach_get("color", rgba)
        out.append(rgba.reshape(-1, 4)[:, :3].astype(np.float64))
    return np.concatenate(out)


def cycles_bake(context, objects, samples, *, seed=0, bounces=64, name=CYCLES_ATTR):
    """Cycles DIFFUSE (direct + indirect, x colour) bake to POINT colours: (values, seconds)."""
    import bpy

    set_cycles(context.scene, samples, bounces, seed)
    for ob in objects:
        ob.data.color_attributes.active_color = _point_attribute(ob, name)
    for ob in context.view_layer.objects:
        ob.select_set(ob in objects)
    context.view_layer.objects.active = objects[0]
    t = time.perf_counter()
    bpy.ops.object.bake(type="DIFFUSE", pass_filter={"DIRECT", "INDIRECT", "COLOR"},
                        target="VERTEX_COLORS")
    return read_colours(objects, name), time.perf_counter() - t


# Settings the script sets itself for every add-on run.
SCRIPT_SETTINGS = ("rays_per_patch", "attribute_name", "domain", "seed", "cache_dir")


def configure_addon(scene_settings, rays, *, name=ADDON_ATTR, seed=0, per_patch=False,
                    overrides=None):
    """The add-on's ``BakeSettings`` for a run at ``rays`` rays per patch.

    From the scene's ``scene_settings``: the ``VERTEX_SETTINGS`` take their defaults,
    or with ``per_patch`` are all off (the light averaged over the patches around each
    vertex); then ``overrides`` (name: value, from ``--setting``) apply.
    """
    from dataclasses import replace

    from radiosity_addon.blender.properties import bake_settings
    from radiosity_addon.core.settings import BakeSettings

    defaults = BakeSettings()
    changes = {key: False if per_patch else getattr(defaults, key) for key in VERTEX_SETTINGS}
    changes.update(rays_per_patch=int(rays), attribute_name=name, domain="POINT", seed=seed,
                   cache_dir="")
    return replace(bake_settings(scene_settings), **{**changes, **(overrides or {})})


def parse_setting(text):
    """``NAME=VALUE`` of ``--setting`` as (name, value) of a ``BakeSettings`` field."""
    from dataclasses import replace

    from radiosity_addon.core.settings import BakeSettings

    name, sep, raw = text.partition("=")
    known = BakeSettings.__dataclass_fields__
    if not sep or name not in known:
        raise ValueError(f"--setting {text!r}: expected NAME=VALUE with NAME one of the "
                         f"add-on's settings ({', '.join(known)})")
    if name in SCRIPT_SETTINGS:
        raise ValueError(f"--setting {text!r}: the script sets {name} itself")
    kind = known[name].type
    bools = {"1": True, "true": True, "on": True, "0": False, "false": False, "off": False}
    try:
        value = (bools[raw.lower()] if kind == "bool" else int(raw) if kind == "int"
                 else float(raw) if kind == "float" else tuple(raw.split(",")) if kind == "tuple"
                 else raw)
        replace(BakeSettings(), **{name: value})  # checks the range or the choices
    except (KeyError, ValueError, TypeError) as exc:
        raise ValueError(f"--setting {text!r}: not a valid {kind} value ({exc})") from None
    return name, value


def addon_bake(context, objects, rays, *, name=ADDON_ATTR, seed=0, per_patch=False,
               overrides=None):
    """The add-on's bake at ``rays`` rays per patch (``configure_addon``): (values,
    seconds, report)."""
    from radiosity_addon.blender.bake import bake, clear_stored_form_factors

    clear_stored_form_factors()  # each run pays for its form factors
    settings = configure_addon(context.scene.radiosity, rays, name=name, seed=seed,
                               per_patch=per_patch, overrides=overrides)
    t = time.perf_counter()
    report = bake(context, objects, settings)
    return read_colours(objects, name), time.perf_counter() - t, report


# ---------------------------------------------------------------- error measures

def vertex_weights(objects):
    """Per vertex: its share of the faces' area, whether a face around it emits,
    whether it lies on a mesh boundary (an edge with one face), and its object's index."""
    from radiosity_addon.blender.materials import read_material
    from radiosity_addon.blender.scene_read import read_array

    weights, emits, boundary, owner = [], [], [], []
    for k, ob in enumerate(objects):
        mesh = ob.data
        npoly, nv = len(mesh.polygons), len(mesh.vertices)
        area = read_array(mesh.polygons, "area", np.float64)
        total = read_array(mesh.polygons, "loop_total")
        mat_index = read_array(mesh.polygons, "material_index")
        loop_vert = read_array(mesh.loops, "vertex_index")
        loop_edge = read_array(mesh.loops, "edge_index")
        edge_verts = read_array(mesh.edges, "vertices", width=2)
        # World-space area: scale by the object's matrix (uniform scale assumed here).
        scale = abs(np.linalg.det(np.array(ob.matrix_world)[:3, :3])) ** (2 / 3)
        slots = [s.material for s in ob.material_slots] or [None]
        emitting = np.array([max(read_material(m)[1]) > 0 for m in slots])
        face_emits = emitting[np.clip(mat_index, 0, len(slots) - 1)]
        loop_poly = np.repeat(np.arange(npoly), total)
        weights.append(np.bincount(loop_vert, (scale * area / total)[loop_poly], minlength=nv))
        emits.append(np.bincount(loop_vert, face_emits[loop_poly], minlength=nv) > 0)
        open_edges = np.bincount(loop_edge, minlength=len(mesh.edges)) == 1
        on_edge = np.zeros(nv, dtype=bool)
        on_edge[edge_verts.reshape(-1, 2)[open_edges].ravel()] = True
        boundary.append(on_edge)
        owner.append(np.full(nv, k))
    return (np.concatenate(weights), np.concatenate(emits), np.concatenate(boundary),
            np.concatenate(owner))


def vertex_emission(objects):
    """Per vertex (objects concatenated): the emission (3,) the add-on writes there, the
    mean over the vertex's corners of their face's emission colour x strength (as
    ``blender.attributes.per_domain`` spreads a face's value over its vertices; faces of
    no area have no patch and do not count)."""
    from radiosity_addon.blender.materials import read_material
    from radiosity_addon.blender.scene_read import read_array

    out = []
    for ob in objects:
        mesh = ob.data
        nv = len(mesh.vertices)
        area = read_array(mesh.polygons, "area", np.float64)
        total = read_array(mesh.polygons, "loop_total")
        mat_index = read_array(mesh.polygons, "material_index")
        loop_vert = read_array(mesh.loops, "vertex_index")
        slots = [s.material for s in ob.material_slots] or [None]
        emission = np.array([read_material(m)[1] for m in slots], dtype=np.float64)
        face = emission[np.clip(mat_index, 0, len(slots) - 1)]
        loop_poly = np.repeat(np.arange(len(area)), total)
        w = (area > 0)[loop_poly].astype(np.float64)
        sums = np.stack([np.bincount(loop_vert, w * face[loop_poly, c], minlength=nv)
                         for c in range(3)], axis=1)
        wsum = np.bincount(loop_vert, w, minlength=nv)
        out.append(sums / np.where(wsum > 0, wsum, 1.0)[:, None])
    return np.concatenate(out) if out else np.zeros((0, 3))


def seam_vertices(objects):
    """Per vertex (objects concatenated): whether it lies on a concave seam, another
    surface passing through it in front of its face, and whether it is enclosed (its
    hemisphere sees back faces only): two boolean arrays (``tools.lab.scoring``)."""
    from radiosity_addon.blender.scene_read import read_array
    from tools.lab.scoring import concave_seams, enclosed_vertices, triangulate

    meshes = []
    for ob in objects:
        mesh = ob.data
        co = read_array(mesh.vertices, "co", np.float64, width=3).reshape(-1, 3)
        matrix = np.array(ob.matrix_world)
        start = read_array(mesh.polygons, "loop_start")
        total = read_array(mesh.polygons, "loop_total")
        loop_vert = read_array(mesh.loops, "vertex_index")
        tris, _ = triangulate([loop_vert[a:a + k] for a, k in zip(start, total)])
        meshes.append((co @ matrix[:3, :3].T + matrix[:3, 3], tris))
    return concave_seams(meshes), enclosed_vertices(meshes)


def error_measures(values, ref, weight, relative=None):
    """The field error ("err"), the bias ``sum w (ours - ref) / sum w ref`` over all
    channels, and over the vertices ``relative`` (a mask, default all) the earlier
    per-vertex relative error: its area-weighted RMS ("rel_rms") and max ("max")."""
    from tools.lab.scoring import field_error, relative_errors

    out = {"err": field_error(values, ref, weight),
           "bias": float((weight[:, None] * (values - ref)).sum()
                         / (weight[:, None] * ref).sum())}
    m = np.ones(len(weight), dtype=bool) if relative is None else relative
    if m.any():
        rel = relative_errors(values[m], ref[m], weight[m], REL_FLOOR)
        out.update(rel_rms=float(np.sqrt((weight[m] * rel ** 2).sum() / weight[m].sum())),
                   max=float(rel.max()))
    return out


def time_to_reach(runs, target, key):
    """Seconds a side needs to reach error ``target``: log-log interpolation along its
    runs (in increasing time), None if none of them gets that low."""
    a = sorted(runs, key=lambda r: r["seconds"])
    ts = np.array([r["seconds"] for r in a])
    es = np.minimum.accumulate(np.array([r[key] for r in a]))
    if not (es <= target).any():
        return None
    k = int(np.argmax(es <= target))
    if k == 0 or es[k] >= es[k - 1]:
        return float(ts[k])
    f = np.log(es[k - 1] / target) / np.log(es[k - 1] / es[k])
    return float(np.exp(np.log(ts[k - 1]) + f * np.log(ts[k] / ts[k - 1])))


def speedups(cycles_runs, addon_runs, key):
    """Cycles' seconds over the add-on's at the same error, from both sides' runs.

    For each run of one side: its error, its seconds, the seconds the other side needs
    for that error (``time_to_reach``) and the ratio Cycles / add-on (None when the
    other side never gets that low in its runs).
    """
    out = []
    for side, runs, other in (("cycles", cycles_runs, addon_runs),
                              ("addon", addon_runs, cycles_runs)):
        for run in runs:
            t = time_to_reach(other, run[key], key)
            ratio = None if t is None else (run["seconds"] / t if side == "cycles"
                                            else t / run["seconds"])
            out.append({"run": f"{side} {run.get('samples', run.get('rays'))}",
                        "error": run[key], "seconds": run["seconds"],
                        "other_seconds": t, "ratio": ratio})
    return out


# ---------------------------------------------------------------- the comparison

def build_scene(context, which, patch_size=None):
    """Mesh objects of the scene to compare (a built-in name or a .blend path)."""
    import bpy

    if which.endswith(".blend"):
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(which))
        load_addon()
        from radiosity_addon.blender.scene_read import bakeable_objects

        return bakeable_objects(bpy.context)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    load_addon()
    if which == "cornell":
        from tools.lab.blender_scenes import build_cornell_box

        return build_cornell_box(bpy.context, patch_size or CORNELL_PATCH_SIZE)
    from tools.lab import accuracy_scenes, contact_scenes, example_scenes

    if which in accuracy_scenes.SCENES:
        return accuracy_scenes.SCENES[which](bpy.context, patch_size)
    if which in contact_scenes.SCENES:
        return contact_scenes.SCENES[which](bpy.context, patch_size)
    return example_scenes.build(bpy.context, which, patch_size)


def addon_side(context, objects, rays, *, vertex_light=False, overrides=None, repeat=1,
               progress=print):
    """The add-on's bakes at each of ``rays``: (meta, arrays) parts of ``compare``'s input.

    ``vertex_light`` adds, for each run, the bake with the light averaged over the
    patches (side "addon_per_patch", ``addon_bake(per_patch=True)``); ``overrides``
    (name: value) apply to every run. Each bake runs ``repeat`` times and keeps its
    fastest time (a shared machine's other work only ever adds time); the values are
    the same each time (same seed).
    """
    sides = ("addon", "addon_per_patch") if vertex_light else ("addon",)
    runs, values = {side: [] for side in sides}, {side: [] for side in sides}
    for r in rays:
        for side in sides:
            v, seconds, report = min(
                (addon_bake(context, objects, r, overrides=overrides,
                            per_patch=side == "addon_per_patch") for _ in range(repeat)),
                key=lambda bake: bake[1])
            values[side].append(v)
            runs[side].append({"rays": r, "seconds": seconds, "patches": report["patches"],
                               "method": report["method"],
                               "iterations": report["iterations"],
                               "phases": report["seconds"], "notes": report["notes"]})
            progress(f"{side} {r} rays/patch: {seconds:.2f} s")
    from radiosity_addon.blender.properties import bake_settings

    # The "addon" runs' settings (the last one's rays).
    settings = (configure_addon(context.scene.radiosity, rays[-1], overrides=overrides)
                if rays else bake_settings(context.scene.radiosity))
    n = len(values["addon"][0]) if rays else 0
    meta = {**runs, "addon_settings": settings.as_dict(),
            "addon_repeat": repeat, "code": code_version()}
    return meta, {f"{side}_values": np.array(v).reshape(-1, n, 3)
                  for side, v in values.items()}


def cycles_side(context, objects, materials, *, cycles_samples, reference_samples,
                reference_runs=1, bounces=64, progress=print):
    """Cycles' bakes and its converged reference: (meta, arrays) parts of ``compare``'s input."""
    one_sided_emitters(materials)
    refs, ref_seconds = [], 0.0
    for k in range(reference_runs):
        values, seconds = cycles_bake(context, objects, reference_samples, seed=1000 + k,
                                      bounces=bounces)
        refs.append(values)
        ref_seconds += seconds
        progress(f"reference {reference_samples} samples, seed {1000 + k}: {seconds:.1f} s")
    runs, values = [], []
    for s in cycles_samples:
        v, seconds = cycles_bake(context, objects, s, bounces=bounces)
        values.append(v)
        runs.append({"samples": s, "seconds": seconds})
        progress(f"cycles {s} samples: {seconds:.2f} s")
    meta = {"reference": {"samples": reference_samples, "runs": reference_runs,
                          "seconds": ref_seconds}, "cycles": runs}
    n = len(refs[0])
    return meta, {"reference_runs": np.array(refs),
                  "cycles_values": np.array(values).reshape(-1, n, 3)}


def saved_cycles_side(out_dir, label, objects, scene, patch_size):
    """The Cycles side of the saved comparison ``out_dir``/``label`` (.json + .npz), for
    ``--cycles-from``: (meta, arrays, settings) like ``cycles_side`` plus its settings.

    Raises ValueError unless it was made on the same scene: same ``scene`` and
    ``patch_size`` recorded, same objects, vertex counts per object and vertex areas.
    """
    path = os.path.join(out_dir, label)
    try:
        with open(path + ".json") as fh:
            meta = json.load(fh)
        arrays = dict(np.load(path + ".npz"))
    except FileNotFoundError as exc:
        raise ValueError(f"--cycles-from {label}: no saved comparison ({exc.filename})")
    weight, _, _, owner = vertex_weights(objects)
    names = [ob.name for ob in objects]
    problems = []
    if meta.get("scene") != scene or meta.get("patch_size") != patch_size:
        problems.append(f"it is --scene {meta.get('scene')} --patch-size "
                        f"{meta.get('patch_size')}, this run --scene {scene} "
                        f"--patch-size {patch_size}")
    if meta["objects"] != names:
        problems.append(f"objects {meta['objects']} there, {names} here")
    elif len(arrays["weight"]) != len(weight) or (
            "owner" in arrays and not np.array_equal(arrays["owner"], owner)):
        counts = np.bincount(arrays.get("owner", np.zeros(0, int)), minlength=len(names))
        problems.append(f"vertices per object {counts.tolist()} there, "
                        f"{np.bincount(owner, minlength=len(names)).tolist()} here")
    elif not np.allclose(arrays["weight"], weight, rtol=1e-5, atol=1e-9):
        problems.append("same vertex counts but other vertex areas (other geometry)")
    if problems:
        raise ValueError(f"--cycles-from {label}: not the same scene: " + "; ".join(problems))
    part = {"reference": {k: meta["reference"][k] for k in ("samples", "runs", "seconds")},
            "cycles": [{"samples": r["samples"], "seconds": r["seconds"]}
                       for r in meta["cycles"]],
            "cycles_from": {"label": label, "command": meta.get("command"),
                            **({"origin": meta["cycles_from"]} if "cycles_from" in meta
                               else {})}}
    return part, {k: arrays[k] for k in ("reference_runs", "cycles_values")}, meta["settings"]


def compare(context, objects, *, cycles_samples=(), reference_samples=None,
            reference_runs=1, rays=(256,), keep_specular=False, bounces=64,
            vertex_light=False, overrides=None, repeat=1, saved_cycles=None,
            progress=print):
    """Run every bake; return ``evaluate``'s result dict, with the raw values in "arrays".

    ``saved_cycles`` is a (meta, arrays) pair from ``saved_cycles_side``: the Cycles side
    is taken from it instead of baked (the Cycles options are then unused).
    ``vertex_light``, ``overrides``, ``repeat``: see ``addon_side``.
    """
    materials = {s.material for ob in objects for s in ob.material_slots if s.material}
    if not keep_specular:
        lambertian_principled(materials)
    weight, emits, boundary, owner = vertex_weights(objects)
    emitted = vertex_emission(objects)
    seam, enclosed = seam_vertices(objects)
    addon_meta, addon_arrays = addon_side(context, objects, rays, vertex_light=vertex_light,
                                          overrides=overrides, repeat=repeat,
                                          progress=progress)
    if saved_cycles is None:
        cycles_meta, cycles_arrays = cycles_side(
            context, objects, materials, cycles_samples=cycles_samples,
            reference_samples=reference_samples, reference_runs=reference_runs,
            bounces=bounces, progress=progress)
    else:
        cycles_meta, cycles_arrays = saved_cycles
    meta = {"objects": [ob.name for ob in objects], **cycles_meta, **addon_meta,
            "settings": {"bounces": bounces, "keep_specular": keep_specular,
                         "rel_floor": REL_FLOOR}}
    arrays = {"weight": weight, "emits": emits, "emitted": emitted, "boundary": boundary,
              "owner": owner, "seam": seam, "enclosed": enclosed, **cycles_arrays,
              **addon_arrays}
    return evaluate(meta, arrays)


def code_version():
    """The checkout's commit and the add-on files modified in the working tree."""
    import subprocess

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

    def git(*cmd):
        try:
            return subprocess.run(["git", *cmd], cwd=root, capture_output=True, text=True,
                                  check=True).stdout
        except (OSError, subprocess.CalledProcessError):
            return ""

    status = git("status", "--porcelain", "--", "radiosity_addon")
    return {"commit": git("rev-parse", "HEAD").strip() or None,
            "modified": [line[3:] for line in status.splitlines()]}


# Vertex sets scored (the key suffix): the headline "off_seam" is every vertex off the
# concave seams; "every" is every vertex, "seam" the seams alone, "interior" the
# headline's vertices off the mesh boundaries too.
VERTEX_SETS = ("off_seam", "every", "seam", "interior")
# The field error off the seams; the earlier headline, the per-vertex relative RMS over
# the same set without emitting and enclosed vertices, is "rel_rms_off_seam".
HEADLINE = "err_off_seam"
EARLIER_HEADLINE = "rel_rms_off_seam"


def evaluate(meta, arrays):
    """Error measures of every run in ``meta`` from the raw ``arrays`` of ``compare``.

    Every vertex is scored in the field error ("err_<set>"): the add-on's values on
    emitting faces less the emission it writes there (``arrays["emitted"]``: Cycles'
    DIFFUSE pass has no emission), enclosed vertices (nearly all their rays hit back
    faces: under a box standing on the floor) with what little light they hold. The
    headline set, "off_seam", leaves out only the concave seams (``seam_vertices``:
    there Cycles' vertex bake starts its rays on the other surface and leaks dark);
    ``VERTEX_SETS`` lists the others. The per-vertex relative error ("rel_rms_<set>",
    "max_<set>") leaves out emitting and enclosed vertices too, as it always did (a
    ratio to no light means nothing). A set without light in the reference is not scored.
    """
    result = json.loads(json.dumps(meta))
    weight, refs = arrays["weight"], arrays["reference_runs"]
    ref = refs.mean(axis=0)
    seam, boundary = arrays["seam"], arrays["boundary"]
    every = np.ones(len(weight), dtype=bool)
    sets = {"off_seam": ~seam, "every": every, "seam": seam, "interior": ~seam & ~boundary}
    sets = {name: m for name, m in sets.items() if (ref[m] ** 2).sum() > 0}
    relative = ~arrays["emits"] & ~arrays["enclosed"]

    def measures(values, m):
        return error_measures(values[m], ref[m], weight[m], relative[m])

    noise = {}
    if len(refs) > 1:
        # Spread of one run about the mean, scaled to the mean of all runs.
        for name, m in sets.items():
            spread = [measures(v, m)["err"] for v in refs]
            noise[name] = float(np.mean(spread) / np.sqrt(len(refs) - 1))
    result["reference"]["noise"] = noise
    result["reference"].pop("noise_rms", None)
    sides = [side for side in SIDES if f"{side}_values" in arrays and side in result]
    emitted = arrays["emitted"]
    reflected = {side: arrays[f"{side}_values"] - (0 if side == "cycles" else emitted)
                 for side in sides}
    for side in sides:
        for run, v in zip(result[side], reflected[side]):
            for name, m in sets.items():
                e = measures(v, m)
                # Reference noise is independent of the run's error: remove it in quadrature.
                e["err_net"] = float(np.sqrt(max(e["err"] ** 2 - noise.get(name, 0) ** 2, 0)))
                run.update({f"{k}_{name}": x for k, x in e.items()})
    # Where the error is, off the seams: per object, the last (largest) run of each
    # side, and its share of the squared error.
    per_object, m0 = {}, sets.get("off_seam", np.zeros_like(seam))
    for side in sides:
        if len(reflected[side]):
            d = reflected[side][-1] - ref
            per_object.setdefault("_total", {})[side] = float(
                (weight[m0] * (d[m0] ** 2).sum(axis=1)).sum())
    for k, name in enumerate(result["objects"]):
        m = m0 & (arrays["owner"] == k)
        if not m.any() or not (ref[m] ** 2).sum() > 0:
            continue
        o = {"vertices": int(m.sum())}
        for side in sides:
            if len(reflected[side]):
                v = reflected[side][-1]
                share = (weight[m] * ((v[m] - ref[m]) ** 2).sum(axis=1)).sum()
                o[side] = {**measures(v, m), "share_of_squared_error": float(
                    share / per_object["_total"][side]) if per_object["_total"][side] else 0.0}
        per_object[name] = o
    per_object.pop("_total", None)
    counts = {f"vertices_{name}": int(sets[name].sum()) if name in sets else 0
              for name in VERTEX_SETS}
    keys = [k for k in (HEADLINE, EARLIER_HEADLINE)
            if "off_seam" in sets and all(k in r for r in result["cycles"] + result["addon"])]
    speed = {f"speedup_{k}": speedups(result["cycles"], result["addon"], k) for k in keys}
    if "addon_per_patch" in sides:
        speed.update({f"speedup_{k}_per_patch": speedups(
            result["cycles"], result["addon_per_patch"], k) for k in keys})
    result.update(vertices=len(weight), **counts, per_object_off_seam=per_object,
                  vertices_emitting=int(arrays["emits"].sum()),
                  vertices_enclosed=int(arrays["enclosed"].sum()),
                  **speed, arrays=arrays)
    return result


def save(result, out_dir, label):
    """Write ``label``.json, ``label``.npz (raw values) and ``label``.png into ``out_dir``.

    The plot has the headline error (the field error off the concave seams) against
    seconds, one curve for Cycles (samples) and one for the add-on (rays per patch).
    """
    from radiosity_addon.core.plot import save_line_plot

    os.makedirs(out_dir, exist_ok=True)
    arrays = result.pop("arrays", None)
    if arrays is not None:
        np.savez_compressed(os.path.join(out_dir, f"{label}.npz"), **arrays)
    with open(os.path.join(out_dir, f"{label}.json"), "w") as fh:
        json.dump(result, fh, indent=1)
    names = {"cycles": "Cycles (samples)", "addon": "add-on (rays/patch)",
             "addon_per_patch": "add-on, light per patch (rays/patch)"}
    series = [(names[key], [r["seconds"] for r in result[key]],
               [r[HEADLINE] for r in result[key]]) for key in SIDES if key in result]
    save_line_plot(os.path.join(out_dir, f"{label}.png"), series,
                   title=f"{label} vs converged Cycles",
                   xlabel="seconds", ylabel="field error (off concave seams)",
                   logy=True, logx=True)


def _cell(run, key, fmt):
    return "-" if run.get(key) is None else format(run[key], fmt)


def markdown(result):
    """The runs of ``result`` as Markdown tables (for docs/accuracy.md): the runs, the
    speed-ups at equal headline error, and the headline error per object with its
    share of the squared error."""
    cols = [("error", HEADLINE, ".4f"), ("net", "err_net_off_seam", ".4f"),
            ("bias", "bias_off_seam", "+.4f"), ("every vertex", "err_every", ".4f"),
            ("seams only", "err_seam", ".4f"), ("interior", "err_interior", ".4f"),
            ("per-vertex relative RMS (earlier headline)", EARLIER_HEADLINE, ".4f"),
            ("its max", "max_off_seam", ".3f")]
    rows = ["| run | seconds | " + " | ".join(c[0] for c in cols) + " |",
            "|---|---|" + "---|" * len(cols)]
    for side, key, unit in (("Cycles", "cycles", "samples"), ("add-on", "addon", "rays"),
                            ("add-on, per patch", "addon_per_patch", "rays")):
        for r in result.get(key, []):
            rows.append(f"| {side} {r[unit]} {unit} | {r['seconds']:.2f} | "
                        + " | ".join(_cell(r, k, f) for _, k, f in cols) + " |")
    rows += ["", "| run | error | its seconds | the other side's seconds for it | "
             "Cycles / add-on |", "|---|---|---|---|---|"]
    for key, tag in ((f"speedup_{HEADLINE}", ""), (f"speedup_{HEADLINE}_per_patch",
                                                   " vs per patch")):
        for r in result.get(key, []):
            other = "not reached" if r["other_seconds"] is None else f"{r['other_seconds']:.2f}"
            ratio = "-" if r["ratio"] is None else f"{r['ratio']:.1f}x"
            rows.append(f"| {r['run']}{tag} | {r['error']:.4f} | {r['seconds']:.2f} | {other} | "
                        f"{ratio} |")
    sides = [s for s in ("cycles", "addon", "addon_per_patch") if result.get(s)]
    heads = {"cycles": f"Cycles {result['cycles'][-1]['samples']}" if result["cycles"]
             else "", "addon": "add-on", "addon_per_patch": "per patch"}
    rows += ["", "| object | vertices off seams | " + " | ".join(heads[s] for s in sides)
             + " | add-on: share of the squared error | add-on bias |",
             "|---|---|" + "---|" * (len(sides) + 2)]
    for name, o in result.get("per_object_off_seam", {}).items():
        cells = [f"{o[s]['err']:.4f}" for s in sides if s in o]
        a = o.get("addon")
        rows.append(f"| {name} | {o['vertices']} | " + " | ".join(cells)
                    + (f" | {a['share_of_squared_error']:.1%} | {a['bias']:+.4f} |" if a
                       else " | - | - |"))
    return "\n".join(rows)


# Defaults of the Cycles options; with --cycles-from they come from the saved run.
CYCLES_DEFAULTS = {"cycles_samples": [16, 64, 256, 1024], "reference_samples": 4096,
                   "reference_runs": 2, "bounces": 64, "keep_specular": False}


def command_line(args, label):
    """The complete command that reproduces a run of ``args`` (every option spelled out)."""
    parts = ["--scene", args.scene]
    if args.patch_size is not None:
        parts += ["--patch-size", f"{args.patch_size:g}"]
    if args.cycles_from:
        parts += ["--cycles-from", args.cycles_from]
    else:
        parts += ["--cycles-samples", ",".join(map(str, args.cycles_samples)),
                  "--reference-samples", str(args.reference_samples),
                  "--reference-runs", str(args.reference_runs), "--bounces", str(args.bounces)]
        parts += ["--keep-specular"] if args.keep_specular else []
    parts += ["--rays", ",".join(map(str, args.rays))]
    parts += ["--vertex-light"] if args.vertex_light else []
    for text in args.setting:
        parts += ["--setting", text]
    parts += ["--repeat", str(args.repeat)] if args.repeat != 1 else []
    parts += ["--out", args.out, "--label", label]
    return " ".join([".venv/bin/python blender_scripts/compare_cycles.py", *parts])


def rescore(objects, out_dir, label):
    """Re-score the saved bakes ``out_dir``/``label`` (the owner index is rebuilt from the
    scene if missing) and save them again."""
    with open(os.path.join(out_dir, f"{label}.json")) as fh:
        meta = json.load(fh)
    arrays = dict(np.load(os.path.join(out_dir, f"{label}.npz")))
    arrays.setdefault("owner", vertex_weights(objects)[3])
    # From the geometry: the rules may have changed since the run was saved.
    arrays["seam"], arrays["enclosed"] = seam_vertices(objects)
    arrays["emitted"] = vertex_emission(objects)
    keep = ("objects", "reference", "settings", "scene", "patch_size", "command",
            "cycles_from", "addon_settings", "addon_repeat", "code", *SIDES)
    result = evaluate({k: meta[k] for k in keep if k in meta}, arrays)
    save(result, out_dir, label)
    return result


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="compare_cycles.py",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="cornell",
                        help="cornell, sun_room, many_objects, acc_lamps, ... or a .blend file")
    parser.add_argument("--patch-size", type=float, default=None,
                        help=f"metres (built-ins; cornell: {CORNELL_PATCH_SIZE})")
    parser.add_argument("--cycles-samples", type=_ints, default=None,
                        help=f"default {','.join(map(str, CYCLES_DEFAULTS['cycles_samples']))}")
    parser.add_argument("--reference-samples", type=int, default=None,
                        help=f"default {CYCLES_DEFAULTS['reference_samples']}")
    parser.add_argument("--reference-runs", type=int, default=None,
                        help=f"default {CYCLES_DEFAULTS['reference_runs']}")
    parser.add_argument("--rays", type=_ints, default=[64, 256, 1024, 4096])
    parser.add_argument("--bounces", type=int, default=None,
                        help=f"Cycles' diffuse bounces, default {CYCLES_DEFAULTS['bounces']}")
    parser.add_argument("--keep-specular", action="store_true", default=None)
    parser.add_argument("--vertex-light", action="store_true",
                        help="also bake with the light averaged over the patches "
                             f"({', '.join(VERTEX_SETTINGS)} off): side 'add-on, per patch'")
    parser.add_argument("--setting", action="append", default=[], metavar="NAME=VALUE",
                        help="an add-on setting for its runs, e.g. "
                             "indirect_at_vertices=false (repeatable)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="bake each add-on run this many times, keep the fastest time")
    parser.add_argument("--cycles-from", metavar="LABEL", default=None,
                        help="take the Cycles runs and the reference from DIR/LABEL.json + "
                             ".npz (an earlier run of the same scene) and bake only the "
                             "add-on")
    parser.add_argument("--out", default="docs/results/accuracy")
    parser.add_argument("--label", default=None, help="output file name (default: scene)")
    parser.add_argument("--rescore", action="store_true",
                        help="re-score DIR/<label>.json + .npz instead of baking")
    args = parser.parse_args(script_args(argv))
    if args.repeat < 1:
        parser.error(f"--repeat {args.repeat}: at least 1")
    if args.cycles_from:
        given = [f"--{k.replace('_', '-')}" for k in CYCLES_DEFAULTS
                 if getattr(args, k) is not None]
        if given:
            parser.error(f"{', '.join(given)}: with --cycles-from the Cycles options come "
                         f"from the saved run")
        if args.rescore:
            parser.error("--rescore re-scores a saved run; it takes no --cycles-from")
    for key, value in CYCLES_DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    if args.scene == "cornell" and args.patch_size is None:
        args.patch_size = CORNELL_PATCH_SIZE
    return parser, args


def main(argv=None):
    parser, args = parse_args(argv)

    import bpy

    label = args.label or os.path.splitext(os.path.basename(args.scene))[0]
    objects = build_scene(bpy.context, args.scene, args.patch_size)
    if args.rescore:
        print(markdown(rescore(objects, args.out, label)))
        return 0
    overrides = {}
    try:
        overrides.update(parse_setting(text) for text in args.setting)
    except ValueError as exc:
        parser.error(str(exc))
    saved = None
    if args.cycles_from:
        try:
            *saved, settings = saved_cycles_side(args.out, args.cycles_from, objects,
                                                 args.scene, args.patch_size)
        except ValueError as exc:
            parser.error(str(exc))
        args.bounces, args.keep_specular = settings["bounces"], settings["keep_specular"]
    result = compare(bpy.context, objects, cycles_samples=args.cycles_samples,
                     reference_samples=args.reference_samples,
                     reference_runs=args.reference_runs, rays=args.rays,
                     keep_specular=args.keep_specular, bounces=args.bounces,
                     vertex_light=args.vertex_light, overrides=overrides,
                     repeat=args.repeat, saved_cycles=saved)
    result.update(scene=args.scene, patch_size=args.patch_size,
                  command=command_line(args, label))
    save(result, args.out, label)
    print(markdown(result))
    for row in result[f"speedup_{HEADLINE}"]:
        ratio = "not reached" if row["ratio"] is None else f"{row['ratio']:.1f}x"
        print(f"{label}: {row['run']}: error {row['error']:.4f} in {row['seconds']:.2f} s; "
              f"the other side: {row['other_seconds']}; Cycles / add-on: {ratio}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
