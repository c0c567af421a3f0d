"""Lamp node trees (Blender 5.1 gives every lamp one): an Emission node into the Light
Output multiplies the lamp's colour x power; anything else is noted. That 5.1's lamps
come with that tree is checked in its own bpy module by ``test_versions.py``."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from radiosity_addon.blender.lighting import scene_lamps, tree_factor  # noqa: E402


def _tree(colour=(1.0, 1.0, 1.0, 1.0), strength=1.0, shader="EMISSION", linked=True,
          driven=None):
    """A lamp tree as plain data: ``shader`` -> Light Output (``linked``), with the
    Emission input ``driven`` by a Blackbody node."""
    inputs = {"Color": {"value": colour, "from": None},
              "Strength": {"value": strength, "from": None},
              "Weight": {"value": 0.0, "from": None}}
    nodes = [{"name": "Emission", "type": shader, "active": False, "inputs": inputs},
             {"name": "Light Output", "type": "OUTPUT_LIGHT", "active": True,
              "inputs": {"Surface": {"value": None, "from": "Emission" if linked else None}}}]
    if driven:
        inputs[driven]["from"] = "Blackbody"
        nodes.append({"name": "Blackbody", "type": "BLACKBODY", "active": False,
                      "inputs": {"Temperature": {"value": 1500.0, "from": None}}})
    return nodes


def test_the_default_tree_changes_nothing_and_says_nothing():
    factor, notes = tree_factor(_tree(), "Bulb")
    assert np.array_equal(factor, [1, 1, 1]) and notes == []


def test_emission_colour_and_strength_multiply_the_lamp():
    factor, notes = tree_factor(_tree((1.0, 0.5, 0.25, 1.0), 2.0), "Bulb")
    assert np.allclose(factor, [2.0, 1.0, 0.5]) and notes == []


def test_what_is_not_modelled_is_noted():
    factor, notes = tree_factor(_tree(shader="BSDF_DIFFUSE"), "Bulb")
    assert np.array_equal(factor, [1, 1, 1])
    assert notes == ["lamp Bulb: its 'BSDF_DIFFUSE' shader is not evaluated; colour x "
                     "power used"]
    factor, notes = tree_factor(_tree(strength=3.0, driven="Color"), "Bulb")
    assert np.array_equal(factor, [3, 3, 3])
    assert notes == ["lamp Bulb: Emission Color is driven by a 'BLACKBODY' node, which is "
                     "not evaluated; its own value is used"]


def test_a_light_output_with_nothing_connected_emits_nothing():
    factor, notes = tree_factor(_tree(linked=False), "Bulb")
    assert np.array_equal(factor, [0, 0, 0]) and "emits nothing" in notes[0]


def test_a_lamps_emission_node_is_read_from_blender(empty_scene):
    light = bpy.data.lights.new("Bulb", "POINT")
    light.energy, light.color = 50.0, (1.0, 1.0, 1.0)
    ob = bpy.data.objects.new("Bulb", light)
    empty_scene.collection.objects.link(ob)
    light.use_nodes = True  # 5.0: opt in; 5.1 lamps always have the tree
    emission = next(n for n in light.node_tree.nodes if n.type == "EMISSION")
    emission.inputs["Strength"].default_value = 2.0
    emission.inputs["Color"].default_value = (1.0, 0.5, 0.0, 1.0)
    notes = []
    lamp, = scene_lamps(bpy.context, notes)
    assert np.allclose(lamp.color * lamp.power, [100.0, 50.0, 0.0]) and notes == []
