"""A display material (colour attribute -> emission) that can be switched on and off.

It is put on object-level material slots, so the meshes' own materials are never
changed; switching it off restores each slot's link exactly as it was.
"""

from __future__ import annotations

import json

import bpy

MATERIAL_NAME = "Radiosity Display"
_KEY = "radiosity_display"


def display_material(attribute_name, exposure=1.0):
    """The shared display material, (re)built to show ``attribute_name`` x ``exposure``."""
    mat = bpy.data.materials.get(MATERIAL_NAME) or bpy.data.materials.new(MATERIAL_NAME)
    if mat.node_tree is None:  # Blender < 5.0 creates materials without nodes
        mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    attr = nodes.new("ShaderNodeAttribute")
    attr.attribute_type = "GEOMETRY"
    attr.attribute_name = attribute_name
    emit = nodes.new("ShaderNodeEmission")
    emit.inputs["Strength"].default_value = exposure
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(attr.outputs["Color"], emit.inputs["Color"])
    links.new(emit.outputs["Emission"], out.inputs["Surface"])
    attr.location, emit.location, out.location = (-400, 0), (-150, 0), (100, 0)
    return mat


def is_shown(ob) -> bool:
    return _KEY in ob


def show(objects, attribute_name, exposure=1.0):
    """Show the baked attribute on ``objects`` instead of their materials."""
    mat = display_material(attribute_name, exposure)
    for ob in objects:
        if is_shown(ob):
            continue
        added = not ob.material_slots
        if added:
            ob.data.materials.append(None)
        links = [slot.link for slot in ob.material_slots]
        for slot in ob.material_slots:
            slot.link = "OBJECT"
            slot.material = mat
        ob[_KEY] = json.dumps({"links": links, "added": added})


def hide(objects):
    """Give ``objects`` back their own materials."""
    for ob in objects:
        if not is_shown(ob):
            continue
        state = json.loads(ob[_KEY])
        for slot, link in zip(ob.material_slots, state["links"]):
            slot.material = None
            slot.link = link
        if state["added"] and len(ob.data.materials) and ob.data.materials[-1] is None:
            ob.data.materials.pop()
        del ob[_KEY]
