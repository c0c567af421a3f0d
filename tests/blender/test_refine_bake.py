"""An adaptive bake in Blender: the error target refines the patches (the meshes stay as
they were), writes every corner, and reports its own error estimate; the batch option
sets it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import bpy
import numpy as np

from radiosity_addon.blender.bake import bake
from tools.lab.blender_scenes import build_cornell_box

SCRIPT = os.path.join(os.path.dirname(__file__), "..", "..", "blender_scripts", "bake.py")


def test_error_target_refines_and_reports_its_estimate(empty_scene, build):
    objects = build_cornell_box(bpy.context, patch_size=0.14)
    faces = {ob.name: len(ob.data.polygons) for ob in objects}
    s = empty_scene.radiosity
    s.rays_per_patch = 128
    plain = bake(bpy.context, objects, s)
    own = plain["estimated_error"]  # a bake without refinement: noise and patch means
    assert own["levels"] == 1 and own["noise"] > 0 and own["discretisation"] >= 0
    assert own["total"] >= own["noise"]
    s.error_target = 0.05  # the first level's own estimate meets it: no refinement
    first = bake(bpy.context, objects, s)["estimated_error"]
    assert first["levels"] == 1 and first["total"] <= 0.05, first
    assert first["stopped"].startswith("error target met on the first level")
    s.error_target = max(0.005, round(0.5 * first["total"], 3))  # one it does not meet
    report = bake(bpy.context, objects, s)
    est = report["estimated_error"]
    assert report["patches"] > plain["patches"]
    assert est["levels"] >= 2 and est["total"] == est["history"][-1]["estimated_error"]
    assert est["next_level"]["patches"] >= report["patches"]
    assert [h["patches"] for h in est["history"]][0] == plain["patches"]
    for ob in objects:
        assert len(ob.data.polygons) == faces[ob.name]  # the mesh is never changed
        c = build.colours(ob)
        assert np.isfinite(c).all() and (c >= 0).all()
    json.dumps(report)  # the report stays JSON


def test_batch_error_target_option(empty_scene, tmp_path):
    build_cornell_box(bpy.context, patch_size=0.2)
    blend = tmp_path / "box.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    report = tmp_path / "r.json"
    out = subprocess.run([sys.executable, SCRIPT, str(blend), "--rays", "64", "--no-save",
                          "--error-target", "0.05", "--report", str(report)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    r = json.loads(report.read_text())
    assert r["settings"]["error_target"] == 0.05 and r["estimated_error"]["levels"] >= 1
    bad = subprocess.run([sys.executable, SCRIPT, str(blend), "--no-save",
                          "--error-target", "2"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "--error-target" in bad.stderr
