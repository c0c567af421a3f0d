"""A daylight frame is a still bake of its sun and sky: the same light at the vertices."""

from __future__ import annotations

import bpy
import numpy as np
import pytest

from radiosity_addon.blender import daylight
from radiosity_addon.blender.bake import bake
from tools.lab.blender_scenes import colour_values, window_room_animation


@pytest.fixture
def room(empty_scene, tmp_path):
    objects, sun = window_room_animation(frames=(1, 3), rays=256)
    world = bpy.data.worlds.new("Sky")
    if world.node_tree is None:
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (0.4, 0.6, 1.0, 1.0)
    bg.inputs["Strength"].default_value = 20.0
    empty_scene.world = world
    empty_scene.radiosity.cache_dir = str(tmp_path / "ffcache")
    return empty_scene, objects


def _rms(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


@pytest.mark.parametrize("frame, sun_angle", [(1, 0.0), (3, 0.0), (2, 0.526)])
def test_frame_equals_the_still_bake_of_its_sun_and_sky(room, tmp_path, frame, sun_angle):
    """Also for a disc sun (Blender's default angle, 0.526 degrees): the frames' kept
    points and disc offsets are the still bake's rays."""
    scene, objects = room
    sun = next(ob for ob in scene.objects if ob.type == "LIGHT" and ob.data.type == "SUN")
    sun.data.angle = np.radians(sun_angle)
    scene.frame_set(frame)
    bake(bpy.context, objects, scene.radiosity)
    still = {ob.name: colour_values(ob) for ob in objects}
    ds = daylight.DaylightSettings(sky="WORLD", daylight_factor=False,
                                   results_path=str(tmp_path / "day.npz"))
    report = daylight.bake_daylight(bpy.context, objects, scene.radiosity, ds)
    assert report["solved_frames"] == [1, 2, 3]
    scene.frame_set(frame)  # the handler writes the stored frame
    for ob in objects:
        got = colour_values(ob)
        # Same form factors, shadow-ray points and gather rays: only the solves differ
        # (a block of all frames against one still).
        assert _rms(got, still[ob.name]) < 1e-3, ob.name
    assert len(report["seconds"]["corner_frames"]) == 3


def test_frames_carry_the_light_at_the_vertices(room, tmp_path):
    """Without the vertex light (per-patch colours only) a frame is visibly off the still."""
    scene, objects = room
    scene.frame_set(2)
    bake(bpy.context, objects, scene.radiosity)
    floor = next(ob for ob in objects if ob.name == "Floor")
    still = colour_values(floor)
    scene.radiosity.direct_at_vertices = False
    ds = daylight.DaylightSettings(sky="WORLD", daylight_factor=False,
                                   results_path=str(tmp_path / "patches.npz"))
    daylight.bake_daylight(bpy.context, objects, scene.radiosity, ds)
    scene.frame_set(1)
    scene.frame_set(2)
    assert _rms(colour_values(floor), still) > 0.02


def test_sequential_frames_and_a_relight_equal_the_still_bake(room, tmp_path):
    """Frames solved one after the other start from the frame before
    (``core.daylight.SolvedLights``), and a relight under a stored frame's sun from
    that frame: both are still the still bake of their sun and sky."""
    scene, objects = room
    scene.frame_set(3)
    bake(bpy.context, objects, scene.radiosity)
    still = {ob.name: colour_values(ob) for ob in objects}
    ds = daylight.DaylightSettings(sky="WORLD", daylight_factor=False, solve_mode="sequential",
                                   results_path=str(tmp_path / "seq.npz"))
    report = daylight.bake_daylight(bpy.context, objects, scene.radiosity, ds)
    assert [f["solve"]["start"] for f in report["per_frame"]] == [
        "emission", "solved lights", "solved lights"]
    scene.frame_set(3)
    for ob in objects:
        assert _rms(colour_values(ob), still[ob.name]) < 1e-3, ob.name
    out = daylight.relighter(scene).relight(bpy.context, preview=False)
    assert out["start"] == "solved lights" and out["iterations"] <= 1
    for ob in objects:
        assert _rms(colour_values(ob), still[ob.name]) < 1e-3, ob.name
