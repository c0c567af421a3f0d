"""Reading the scene in the real bpy module: evaluated meshes in world space, instances,
what takes part, materials, subdivided patches."""

from __future__ import annotations

import json
import math

import bpy
import numpy as np
import pytest

from radiosity_addon.blender import attributes
from radiosity_addon.blender.materials import read_material
from radiosity_addon.blender.scene_read import SceneReadError, read_scene, taking_part


def test_evaluated_mesh_in_world_space(empty_scene, build):
    ob = build.add_mesh("Plane", *build.grid(1.0, 2), build.material("Grey"))
    ob.location = (1.0, 2.0, 3.0)
    ob.rotation_euler = (0.0, 0.0, math.pi / 2)
    mod = ob.modifiers.new("Lift", "DISPLACE")  # no texture: every vertex moves along
    mod.strength, mod.mid_level = 0.2, 0.0      # its normal by strength
    bpy.context.view_layer.update()
    patches = read_scene(bpy.context, [ob]).patches
    assert np.allclose(patches.vertices[:, 2], 3.2)
    assert np.allclose(patches.vertices[:, :2].min(axis=0), [0.5, 1.5])
    assert patches.area.sum() == pytest.approx(1.0)


def test_instances_take_part_as_geometry(lamp_panel, build):
    props = bpy.data.collections.new("Props")
    cube = build.add_mesh("Cube", [(x, y, z) for x in (0, 0.2) for y in (0, 0.2)
                                   for z in (0, 0.2)],
                          [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6),
                           (0, 2, 6, 4), (1, 5, 7, 3)], build.material("Box"), collection=props)
    empty = bpy.data.objects.new("Instancer", None)
    empty.instance_type, empty.instance_collection = "COLLECTION", props
    bpy.context.scene.collection.objects.link(empty)
    floor = build.add_mesh("Floor", *build.grid(2.0, 2), build.material("Grey"))
    meshes = taking_part(bpy.context)
    assert cube not in meshes
    data = read_scene(bpy.context, meshes)
    assert data.instances == 1
    assert data.patches.n == 4 + 4 + 6
    assert any("1 instance(s) take part as geometry" in n for n in data.notes)
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert "Radiosity" not in cube.data.attributes
    assert "Radiosity" in floor.data.attributes


def test_hidden_and_disabled_objects_are_left_out(lamp_panel, build):
    obs = [build.add_mesh(f"P{k}", *build.grid(1.0, 1)) for k in range(4)]
    obs[0].hide_set(True)
    obs[1].hide_render = True
    obs[2].hide_viewport = True
    meshes = taking_part(bpy.context)
    assert set(meshes) == {lamp_panel, obs[3]}


def test_sources(lamp_panel, build):
    group = bpy.data.collections.new("Group")
    bpy.context.scene.collection.children.link(group)
    inside = build.add_mesh("Inside", *build.grid(1.0, 1), collection=group)
    build.add_mesh("Outside", *build.grid(1.0, 1))
    assert taking_part(bpy.context, "COLLECTION", group) == [inside]
    with bpy.context.temp_override(selected_objects=[inside]):
        assert taking_part(bpy.context, "SELECTED") == [inside]
    with pytest.raises(SceneReadError, match="none is set"):
        taking_part(bpy.context, "COLLECTION", None)


def _shader_material(name, node_type, colour, strength=None):
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    tree = mat.node_tree
    for node in [n for n in tree.nodes if n.type != "OUTPUT_MATERIAL"]:
        tree.nodes.remove(node)
    node = tree.nodes.new(node_type)
    node.inputs["Color"].default_value = (*colour, 1.0)
    if strength is not None:
        node.inputs["Strength"].default_value = strength
    tree.links.new(node.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
    return mat


def test_materials(empty_scene, build):
    principled = build.material("P", (0.2, 0.4, 0.6), (1.0, 0.5, 0.25), 4.0)
    emission = _shader_material("E", "ShaderNodeEmission", (0.5, 1.0, 1.0), 3.0)
    diffuse = _shader_material("D", "ShaderNodeBsdfDiffuse", (0.3, 0.3, 0.1))
    for mat, albedo, emitted in [(principled, (0.2, 0.4, 0.6), (4.0, 2.0, 1.0)),
                                 (emission, (0, 0, 0), (1.5, 3.0, 3.0)),
                                 (diffuse, (0.3, 0.3, 0.1), (0, 0, 0))]:
        got = read_material(mat)
        assert np.allclose(got[0], albedo) and np.allclose(got[1], emitted), mat.name
        assert got[2] == [], mat.name


@pytest.mark.parametrize("float_buffer", [True, False])
def test_image_texture_average(empty_scene, build, float_buffer):
    img = bpy.data.images.new("Tex", 4, 2, float_buffer=float_buffer)
    px = np.zeros((2, 4, 4), dtype=np.float32)
    px[..., 3] = 1.0
    px[0, :, 0] = 1.0  # half the pixels pure red, half black
    img.pixels.foreach_set(px.ravel())
    mat = build.material("Textured")
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = img
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    albedo, _, notes = read_material(mat)
    assert albedo == pytest.approx((0.5, 0.0, 0.0), abs=1e-3) and not notes


def test_missing_image_is_reported(empty_scene, build):
    mat = build.material("Lost", (0.3, 0.3, 0.3))
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = bpy.data.images.new("Lost", 4, 4)
    tex.image.source, tex.image.filepath = "FILE", "/nonexistent/texture.png"
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    albedo, _, notes = read_material(mat)
    assert albedo == pytest.approx((0.3, 0.3, 0.3))
    assert any("file is missing" in n for n in notes)


def test_subdivided_patches_cover_the_mesh(empty_scene, build):
    ob = build.add_mesh("Plane", *build.grid(1.0, 2), build.material("Grey"))
    data = read_scene(bpy.context, [ob], patch_size=0.1)
    # Each 0.5 m quad: two triangles with a 0.707 m diagonal, cut 8 x 8 times.
    assert data.patches.n == 4 * 2 * 64
    assert data.patches.area.sum() == pytest.approx(1.0)
    placed = data.objects[0]
    constant = np.full((placed.patches, 3), 0.5)
    for domain in ("POINT", "CORNER"):
        assert np.allclose(attributes.per_domain(ob.data, constant, domain, placed.mapping), 0.5)
    with pytest.raises(SceneReadError, match="choose a larger patch size"):
        read_scene(bpy.context, [ob], patch_size=1e-3)


CUBE_V = [(x, y, z) for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
CUBE_F = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]


def _coarse_floor_under_a_box(scene, build):
    scene.radiosity.rays_per_patch = 64
    light = bpy.data.lights.new("Bulb", "POINT")
    light.energy, light.shadow_soft_size = 200.0, 0.0
    lamp = bpy.data.objects.new("Bulb", light)
    lamp.location = (-0.8, 0.0, 1.0)
    scene.collection.objects.link(lamp)
    floor = build.add_mesh("Floor", *build.grid(2.0, 1), build.material("Floor"))
    floor.data.uv_layers.new(name="UVMap")
    build.add_mesh("Box", [tuple(0.4 * c + o for c, o in zip(v, (0.2, 0, 0.2)))
                           for v in CUBE_V], CUBE_F, build.material("Box"))
    return floor


def _notes(scene):
    return json.loads(scene.radiosity.last_report)["notes"]


def test_a_floor_too_coarse_for_its_shadow_gets_a_note_and_the_opt_in_fixes_it(
        empty_scene, build):
    floor = _coarse_floor_under_a_box(empty_scene, build)
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    coarse = [n for n in _notes(empty_scene) if "too far apart" in n]
    assert len(coarse) == 1 and coarse[0].startswith("Floor: its vertices are too far apart")
    assert "interpolated from 4 vertices" in coarse[0] and "Subdivide for Baking" in coarse[0]
    c = build.colours(floor).mean(axis=1)
    assert c.min() > 0.2 * c.mean()  # no shadow shows on its four vertices
    with bpy.context.temp_override(selected_objects=[floor]):
        assert bpy.ops.radiosity.subdivide_for_baking(cuts=9) == {"FINISHED"}
    assert len(floor.data.vertices) == 121 and "UVMap" in floor.data.uv_layers
    co = np.array([v.co for v in floor.data.vertices])
    assert np.allclose(co[:, 2], 0.0) and np.allclose(np.ptp(co[:, :2], axis=0), 2.0)
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert not [n for n in _notes(empty_scene) if "too far apart" in n]
    c = build.colours(floor).mean(axis=1)
    assert c.min() < 0.2 * c.mean()  # the shadow now shows


def test_subdivide_for_baking_refuses_what_it_would_lose(empty_scene, build):
    floor = _coarse_floor_under_a_box(empty_scene, build)
    floor.modifiers.new("Sculpt", "MULTIRES")
    with bpy.context.temp_override(selected_objects=[floor]):
        with pytest.raises(RuntimeError, match="Floor: not subdivided, its Multiresolution"):
            bpy.ops.radiosity.subdivide_for_baking()
    assert len(floor.data.vertices) == 4
