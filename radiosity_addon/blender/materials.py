"""Read diffuse albedo and emission from Blender materials, saying what was guessed."""

from __future__ import annotations

import numpy as np

DEFAULT_ALBEDO = (0.8, 0.8, 0.8)


def _rgb(value):
    return tuple(float(c) for c in value[:3])


def _input(node, *names):
    for name in names:
        sock = node.inputs.get(name)
        if sock is not None:
            return sock
    return None


def _srgb_to_linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def image_average(image):
    """Average linear RGB of an image's pixels, or None if it has none (missing file)."""
    if image.size[0] == 0 or image.size[1] == 0:
        return None
    px = np.empty(image.size[0] * image.size[1] * image.channels, dtype=np.float32)
    image.pixels.foreach_get(px)
    rgb = px.reshape(-1, image.channels)[:, :3].astype(np.float64)
    # Byte images hold their colour space's values; shading works in linear RGB.
    if not image.is_float and image.colorspace_settings.name == "sRGB":
        rgb = _srgb_to_linear(rgb)
    return tuple(float(c) for c in rgb.mean(axis=0))


def _colour_of(sock, notes, what):
    """A socket's colour: its default, or the average colour of a linked image texture."""
    if not sock.is_linked:
        return _rgb(sock.default_value)
    src = sock.links[0].from_node
    if src.type == "TEX_IMAGE":
        average = image_average(src.image) if src.image is not None else None
        if average is not None:
            return average
        notes.append(f"{what} comes from an image texture without pixels (no image, or its "
                     "file is missing); its unlinked value was used")
        return _rgb(sock.default_value)
    notes.append(f"{what} is driven by a '{src.type}' node that cannot be read; "
                 f"its unlinked value was used")
    return _rgb(sock.default_value)


def _surface_shader(material):
    tree = material.node_tree
    if tree is None:
        return None
    out = next((n for n in tree.nodes if n.type == "OUTPUT_MATERIAL" and n.is_active_output), None)
    out = out or next((n for n in tree.nodes if n.type == "OUTPUT_MATERIAL"), None)
    if out is None or not out.inputs["Surface"].is_linked:
        return None
    return out.inputs["Surface"].links[0].from_node


def read_material(material):
    """(albedo rgb, emission rgb, notes) of a material; ``notes`` lists what was guessed.

    Principled BSDF: base colour, emission colour x strength. Emission shader: colour x
    strength with zero albedo. Diffuse BSDF: colour. Anything else: the viewport
    colour, with a note.
    """
    notes = []
    if material is None:
        return DEFAULT_ALBEDO, (0.0, 0.0, 0.0), ["no material: default grey 0.8 used"]
    node = _surface_shader(material)
    if node is None:
        return _rgb(material.diffuse_color), (0.0, 0.0, 0.0), [
            "no shader connected to the output: viewport colour used"]
    if node.type == "BSDF_PRINCIPLED":
        albedo = _colour_of(_input(node, "Base Color"), notes, "Base Color")
        e_col = _colour_of(_input(node, "Emission Color", "Emission"), notes, "Emission Color")
        strength = _input(node, "Emission Strength")
        s = float(strength.default_value) if strength is not None else 1.0
        return albedo, tuple(c * s for c in e_col), notes
    if node.type == "EMISSION":
        col = _colour_of(_input(node, "Color"), notes, "Color")
        s = float(_input(node, "Strength").default_value)
        return (0.0, 0.0, 0.0), tuple(c * s for c in col), notes
    if node.type == "BSDF_DIFFUSE":
        return _colour_of(_input(node, "Color"), notes, "Color"), (0.0, 0.0, 0.0), notes
    return _rgb(material.diffuse_color), (0.0, 0.0, 0.0), [
        f"shader '{node.type}' is not read: viewport colour used"]
