"""Both sides of a surface in a Blender bake: a building of single-plane walls gets back
patches where its outside is seen, writes its meshes' corners as before, and its shading
device comes out as under a thick wall."""

from __future__ import annotations

import json
import re

import bpy
import numpy as np

from radiosity_addon.blender.bake import bake
from tools.lab import backside_scenes


def _bake(empty_scene, build, thick):
    """(report, patches minus faces, mean colour of the device's top) of one bake."""
    objects = backside_scenes.build(bpy.context, 0.5, thick=thick)
    s = empty_scene.radiosity
    s.rays_per_patch = 128
    report = bake(bpy.context, objects, s)
    faces = sum(len(ob.data.polygons) for ob in objects)
    for ob in objects:
        c = build.colours(ob)
        assert len(c) == len(ob.data.vertices) and np.isfinite(c).all() and (c >= 0).all()
    top = next(ob for ob in objects if ob.name.startswith("DeviceTop"))
    light = float(build.colours(top).mean())
    for ob in list(bpy.data.objects):  # the meshes and the sun
        bpy.data.objects.remove(ob)
    return report, report["patches"] - faces, light


def test_single_plane_walls_bake_both_sides(empty_scene, build):
    report, extra, single = _bake(empty_scene, build, False)
    note = next(n for n in report["notes"] if "back side" in n)
    assert extra == int(re.match(r"(\d+) faces", note).group(1)) > 0
    json.dumps(report)
    _, _, thick = _bake(empty_scene, build, True)
    assert abs(single / thick - 1) < 0.03
