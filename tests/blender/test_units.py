"""Small comparisons with Cycles that fail on a units error (a bias above 10%).

Each light source alone over a white floor (``example_scenes.FLOOR_LAMPS``), then the
Cornell box (mesh emission and interreflection): the add-on's bake against a Cycles
DIFFUSE bake of the same vertices, at few samples and coarse patches. Noise and patch
discretisation stay well below 10% here; a wrong factor (pi, 4, 4 pi) does not.
"""

from __future__ import annotations

import os
import sys

import pytest

bpy = pytest.importorskip("bpy")

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "blender_scripts"))
import compare_cycles  # noqa: E402

from tools.lab import example_scenes  # noqa: E402

MAX_BIAS = 0.10


def _bias(context, objects, rays, samples):
    result = compare_cycles.compare(context, objects, cycles_samples=[],
                                    reference_samples=samples, rays=(rays,),
                                    progress=lambda *a: None)
    return result["addon"][0]["bias_every"]


@pytest.mark.parametrize("lamp", sorted(example_scenes.FLOOR_LAMPS))
def test_each_light_source_in_cycles_units(empty_scene, lamp):
    objects = example_scenes.build_floor(bpy.context, lamp, patch_size=0.25)
    bias = _bias(bpy.context, objects, rays=128, samples=64)
    assert abs(bias) < MAX_BIAS, f"{lamp}: bias {bias:+.3f} against Cycles"


def test_cornell_box_emission_and_bounces_in_cycles_units(cornell):
    scene, objects = cornell
    bias = _bias(bpy.context, objects, rays=256, samples=128)
    assert abs(bias) < MAX_BIAS, f"Cornell box: bias {bias:+.3f} against Cycles"
