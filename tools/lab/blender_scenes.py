"""Test and example scenes built as Blender objects: materials, meshes, the Cornell box,
the window room (still and with a keyed sun).

Every builder here adds to the current ``bpy`` scene and returns the mesh objects it made.
"""

from __future__ import annotations

import datetime as dt

import bpy
import numpy as np

from . import cornell, window_room

WHITE = (0.8, 0.8, 0.8)


def colour_values(ob, name="Radiosity"):
    """(n, 3) float64 copy of the colours of attribute ``name`` of mesh object ``ob``."""
    attr = ob.data.color_attributes[name]
    rgba = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", rgba)
    return rgba.reshape(-1, 4)[:, :3].astype(np.float64)


def material(name, base=WHITE, emission=(0.0, 0.0, 0.0), strength=0.0):
    """A rough Principled BSDF material with the given base colour and emission."""
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (*base, 1.0)
    bsdf.inputs["Roughness"].default_value = 1.0
    bsdf.inputs["Emission Color"].default_value = (*emission, 1.0)
    bsdf.inputs["Emission Strength"].default_value = strength
    mat.diffuse_color = (*base, 1.0)
    return mat


def add_mesh(name, vertices, faces, mat=None, collection=None):
    """A mesh object from vertices and faces, linked to ``collection`` (default: the scene)."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(v) for v in vertices], [], [tuple(f) for f in faces])
    mesh.validate()
    ob = bpy.data.objects.new(name, mesh)
    (collection or bpy.context.scene.collection).objects.link(ob)
    if mat is not None:
        mesh.materials.append(mat)
    return ob


def square_grid(size, cuts, z=0.0, down=False):
    """Vertices and quads of a square of side ``size`` at height ``z``, cut ``cuts`` times."""
    t = np.linspace(-size / 2, size / 2, cuts + 1)
    x, y = np.meshgrid(t, t, indexing="ij")
    verts = np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)
    k = np.arange(cuts + 1).reshape(-1, 1) * (cuts + 1) + np.arange(cuts + 1)
    quads = np.stack([k[:-1, :-1], k[1:, :-1], k[1:, 1:], k[:-1, 1:]], axis=-1).reshape(-1, 4)
    return verts, quads[:, ::-1] if down else quads


def add_scene_objects(collection, objects, material_name):
    """``cornell.SceneObject`` list as meshes in ``collection``, one material per colour.

    ``material_name(scene_object, count)`` names a new material (``count`` made so far).
    """
    materials, meshes = {}, []
    for so in objects:
        key = (so.base_color, so.emission_color, so.emission_strength)
        if key not in materials:
            materials[key] = material(material_name(so, len(materials)), *key)
        meshes.append(add_mesh(so.name, so.vertices, so.faces, materials[key], collection))
    return meshes


def new_collection(context, name):
    """A new collection ``name``, linked under the scene's."""
    collection = bpy.data.collections.new(name)
    context.scene.collection.children.link(collection)
    return collection


def build_cornell_box(context, patch_size=0.025):
    """Add the Cornell box (walls, light, two blocks, camera) to the scene; return the meshes."""
    collection = new_collection(context, "Cornell Box")

    def name(so, _):
        label = "Light" if so.emission_strength else {
            cornell.RED: "Red", cornell.GREEN: "Green"}.get(so.base_color, "White")
        return f"Cornell {label}"

    objects = add_scene_objects(collection, cornell.cornell_box(patch_size), name)
    eye, target, fov = cornell.camera()
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.sensor_fit = "VERTICAL"
    cam.data.angle_y = float(fov)
    cam.location = eye.tolist()
    direction = target - eye
    cam.rotation_euler = (np.pi / 2, 0.0, float(np.arctan2(direction[0], -direction[1])) + np.pi)
    collection.objects.link(cam)
    context.scene.camera = cam
    return objects


def build_window_room(context, patch_size=0.25, *, sun_strength=3.0):
    """Add the window room (``window_room``), a sun lamp and a camera: (meshes, sun)."""
    from mathutils import Vector

    collection = new_collection(context, "Window Room")
    objects = add_scene_objects(collection, window_room.window_room(patch_size),
                                lambda so, _: f"Room {so.name}")
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = sun_strength
    sun.data.angle = 0.0
    sun.location = (2.0, -4.0, 5.0)
    collection.objects.link(sun)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.lens = 14.0
    cam.location = (3.7, 5.8, 2.6)
    cam.rotation_euler = (Vector((1.6, 0.0, 0.6)) - cam.location).to_track_quat(
        "-Z", "Y").to_euler()
    collection.objects.link(cam)
    context.scene.camera = cam
    return objects, sun


def window_room_animation(frames=(1, 4), patch_size=0.5, rays=128):
    """The daylight tests' scene: the window room, its sun keyed from 9:00 to 16:00 (coarse).

    Adds it to the current scene and returns (mesh objects, sun).
    """
    from radiosity_addon.blender import daylight

    objects, sun = build_window_room(bpy.context, patch_size)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = frames
    daylight.animate_sun(sun, 48.0, 2.0, dt.date(2024, 10, 15), (9, 16), frames, utc_offset=2,
                         clear_day=True)
    scene.radiosity.rays_per_patch = rays
    scene.radiosity.method = "direct"
    return objects, sun
