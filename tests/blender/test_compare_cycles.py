"""compare_cycles.py --cycles-from: the add-on re-baked against a saved Cycles side.

A tiny comparison (one floor under an area lamp, few samples) is saved once; later runs
take its Cycles runs and reference instead of baking them, and refuse another scene.
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "blender_scripts"))
import compare_cycles  # noqa: E402

SCENE = ["--scene", "floor_area", "--patch-size", "0.5"]


def run(out, *args):
    compare_cycles.main(["compare_cycles.py", *args, "--out", str(out)])


def load(out, label):
    with open(out / f"{label}.json") as fh:
        return json.load(fh), dict(np.load(out / f"{label}.npz"))


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A saved comparison with its own Cycles side: (directory, its json, its arrays)."""
    out = tmp_path_factory.mktemp("accuracy")
    run(out, *SCENE, "--cycles-samples", "4,16", "--reference-samples", "16",
        "--rays", "16", "--label", "first")
    return (out, *load(out, "first"))


def test_cycles_from_takes_the_saved_cycles_side(saved):
    out, first, first_arrays = saved
    run(out, *SCENE, "--cycles-from", "first", "--rays", "16,32", "--label", "second")
    second, arrays = load(out, "second")
    for key in ("reference_runs", "cycles_values"):
        np.testing.assert_array_equal(arrays[key], first_arrays[key])
    assert second["reference"] == first["reference"]
    assert [(r["samples"], r["seconds"], r["err_interior"]) for r in second["cycles"]] == [
        (r["samples"], r["seconds"], r["err_interior"]) for r in first["cycles"]]
    assert [r["rays"] for r in second["addon"]] == [16, 32]
    assert second["cycles_from"] == {"label": "first", "command": first["command"]}
    assert "--cycles-samples 4,16 --reference-samples 16" in first["command"]
    assert (f"--scene floor_area --patch-size 0.5 --cycles-from first --rays 16,32 "
            f"--out {out} --label second") in second["command"]
    # The saved run is complete in itself: re-scoring it gives the same numbers.
    run(out, *SCENE, "--label", "second", "--rescore")
    rescored, _ = load(out, "second")
    assert rescored["addon"] == second["addon"] and rescored["cycles"] == second["cycles"]
    assert rescored["cycles_from"] == second["cycles_from"]


@pytest.mark.parametrize("scene, why", [
    (["--scene", "floor_area", "--patch-size", "0.25"], "vertices per object"),
    (["--scene", "floor_point", "--patch-size", "0.5"], "--scene floor_point"),
])
def test_cycles_from_refuses_another_scene(saved, capsys, scene, why):
    out = saved[0]
    with pytest.raises(SystemExit):
        run(out, *scene, "--cycles-from", "first", "--rays", "16", "--label", "other")
    err = capsys.readouterr().err
    assert "--cycles-from first: not the same scene" in err and why in err
    assert not (out / "other.json").exists()


def test_cycles_from_refuses_cycles_options(saved, capsys):
    with pytest.raises(SystemExit):
        run(saved[0], *SCENE, "--cycles-from", "first", "--reference-samples", "64",
            "--label", "other")
    assert "--reference-samples: with --cycles-from" in capsys.readouterr().err


def test_cycles_from_a_missing_run(saved, capsys):
    with pytest.raises(SystemExit):
        run(saved[0], *SCENE, "--cycles-from", "nothing", "--label", "other")
    assert "--cycles-from nothing: no saved comparison" in capsys.readouterr().err


def test_settings_and_the_per_patch_side(saved, capsys):
    out = saved[0]
    run(out, *SCENE, "--cycles-from", "first", "--rays", "16", "--vertex-light",
        "--setting", "tolerance=1e-3", "--repeat", "2", "--label", "third")
    third, arrays = load(out, "third")
    assert third["addon_settings"]["tolerance"] == pytest.approx(1e-3)
    assert third["addon_settings"]["direct_at_vertices"] is True  # the "addon" runs' own
    assert "--vertex-light --setting tolerance=1e-3 --repeat 2" in third["command"]
    assert third["addon_repeat"] == 2
    assert [r["rays"] for r in third["addon_per_patch"]] == [16]
    assert arrays["addon_per_patch_values"].shape == arrays["addon_values"].shape
    with pytest.raises(SystemExit):
        run(out, *SCENE, "--cycles-from", "first", "--setting", "rays_per_patch=8",
            "--label", "other")
    assert "the script sets rays_per_patch itself" in capsys.readouterr().err


def test_seams_and_enclosed_vertices_from_the_geometry():
    """A floor with a wall on its x = 0 edge, a closed box 1 cm above it and an
    open-bottomed box standing on it: the wall's foot and the standing box's feet are
    concave seams, the floor under the standing box is enclosed, the rest is neither."""
    from tools.lab.accuracy_scenes import closed_box
    from tools.lab.cornell import grid
    from tools.lab.example_scenes import _rect, box
    from tools.lab.scoring import concave_seams, enclosed_vertices, triangulate

    parts = [grid(_rect(2, 0.0, (0, 0), (1, 1), 1), 0.25),
             grid(_rect(0, 0.0, (0, 0), (1, 1), 1), 0.25)]
    floating = closed_box("Floating", (0.2, 0.2, 0.01), (0.3, 0.3, 0.2), (0.5,) * 3, 0.1)
    standing = box("Standing", (0.75, 0.75), (0.2, 0.2, 0.2), 0.0, (0.5,) * 3, 0.1)
    parts += [(so.vertices, so.faces) for so in (floating, standing)]
    meshes = [(v, triangulate(f)[0]) for v, f in parts]
    seam, enclosed = concave_seams(meshes), enclosed_vertices(meshes)
    split = np.cumsum([len(v) for v, _ in parts])[:-1]
    (floor, wall, fl, st), (floor_s, wall_s, fl_s, st_s) = (
        [parts[k][0] for k in range(4)], np.split(seam, split))
    np.testing.assert_array_equal(floor_s, np.isclose(floor[:, 0], 0))
    np.testing.assert_array_equal(wall_s, np.isclose(wall[:, 2], 0))
    assert not fl_s.any()  # 1 cm above the floor: no seam
    np.testing.assert_array_equal(st_s, np.isclose(st[:, 2], 0))
    floor_enclosed = np.split(enclosed, split)[0]
    np.testing.assert_array_equal(floor_enclosed, np.all(np.isclose(floor[:, :2], 0.75), axis=1))
    assert not enclosed[split[0]:].any()
