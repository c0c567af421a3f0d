"""Build the add-on's built-in scenes (from ``core``) as Blender objects."""

from __future__ import annotations

import bpy
import numpy as np

from ..core import cornell


def principled_material(name, base, emission=(0, 0, 0), strength=0.0):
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


def mesh_object(collection, name, vertices, faces):
    """A mesh object from vertex and face arrays, linked to ``collection``."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices.tolist(), [], faces.tolist())
    mesh.validate()
    ob = bpy.data.objects.new(name, mesh)
    collection.objects.link(ob)
    return ob


def build_cornell_box(context, patch_size=0.025):
    """Add the Cornell box (walls, light, two blocks, camera) to the scene; return the meshes."""
    collection = bpy.data.collections.new("Cornell Box")
    context.scene.collection.children.link(collection)
    objects, materials = [], {}
    for so in cornell.cornell_box(patch_size):
        key = (so.base_color, so.emission_color, so.emission_strength)
        if key not in materials:
            label = "Light" if so.emission_strength else {
                cornell.RED: "Red", cornell.GREEN: "Green"}.get(so.base_color, "White")
            materials[key] = principled_material(f"Cornell {label}", *key)
        ob = mesh_object(collection, so.name, so.vertices, so.faces)
        ob.data.materials.append(materials[key])
        objects.append(ob)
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
