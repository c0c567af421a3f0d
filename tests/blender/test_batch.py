"""blender_scripts/bake.py as a separate process: options, report, errors, farm chunks."""

from __future__ import annotations

import datetime as dt
import json
import os
import shlex
import subprocess
import sys

import bpy
import numpy as np
import pytest

from radiosity_addon.core import frame_cache
from tools.lab.blender_scenes import window_room_animation
from tools.lab.scripts import BAKE_SCRIPT as SCRIPT, digest, run_bake

_run, _digest = run_bake, digest


def test_help():
    out = _run("--help")
    assert out.returncode == 0
    assert "--frames" in out.stdout and "--report" in out.stdout


def test_bake_writes_output_and_report_never_the_input(cornell_blend, tmp_path):
    before = _digest(cornell_blend)
    report = tmp_path / "out" / "report.json"
    out = _run(cornell_blend, "--rays", 64, "--method", "gauss_seidel", "--tol", 1e-3,
               "--report", report, "--cache", tmp_path / "ff")
    assert out.returncode == 0, out.stderr
    assert _digest(cornell_blend) == before
    assert (tmp_path / "cornell_baked.blend").exists()
    assert "form factors" in out.stderr  # progress lines
    r = json.loads(report.read_text())
    assert r["settings"]["rays_per_patch"] == 64 and r["settings"]["method"] == "gauss_seidel"
    assert {"read_scene", "form_factors", "solve"} <= set(r["seconds"])
    assert r["history"] and "max_rA" in r["history"][0]
    again = _run(cornell_blend, "--rays", 64, "--no-save", "--report", report,
                 "--cache", tmp_path / "ff", "--vertex-gather", "off")
    assert again.returncode == 0
    r = json.loads(report.read_text())
    assert r["form_factors"]["cache_hit"] and not r["settings"]["indirect_at_vertices"]
    assert "vertex_gather_rays" not in r["lighting"]


@pytest.mark.parametrize("args, message", [
    (["--objects", "NoSuchThing"], "no object named NoSuchThing"),
    (["--output", "{blend}"], "--in-place"),
    (["--method", "bogus"], "--method bogus"),
])
def test_failures_exit_nonzero_with_one_line(cornell_blend, args, message):
    out = _run(cornell_blend, *[a.format(blend=cornell_blend) for a in args])
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert lines[-1].startswith("bake.py: error:") and message in lines[-1]
    assert "Traceback" not in out.stderr


def test_bad_option_values_exit_2():
    out = _run("--vertex-gather", "maybe")
    assert out.returncode == 2 and "expected on or off" in out.stderr


def test_missing_file_is_a_clear_error(tmp_path):
    out = _run(tmp_path / "nope.blend")
    assert out.returncode == 1 and "no such file" in out.stderr


def test_daylight_chunks_in_two_processes_match_one_run(empty_scene, tmp_path):
    _, sun = window_room_animation()
    sun.animation_data_clear()  # the script keys it from the place and the date instead
    sun.data.animation_data_clear()
    blend = tmp_path / "room.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    common = [blend, "--daylight", "--sky", "CIE_CLEAR", "--cache", tmp_path / "ff",
              "--no-save", "--no-daylight-factor", "--location", 48, 2, "--date",
              "2024-10-15", "--hours", 9, 16, "--utc-offset", 2, "--clear-day"]
    one = _run(*common, "--results", tmp_path / "one.npz")
    assert one.returncode == 0, one.stderr
    procs = [subprocess.Popen([sys.executable, SCRIPT, *map(str, common), "--frames", f,
                               "--results", tmp_path / "chunks.npz"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for f in ("1-2", "3-4")]
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    a, b = frame_cache.load(tmp_path / "one.npz"), frame_cache.load(tmp_path / "chunks.npz")
    assert list(b.frames) == [1, 2, 3, 4]
    np.testing.assert_allclose(b.arrays["radiance"], a.arrays["radiance"], rtol=1e-6)
    lux = a.arrays["lux"]
    assert lux[2].mean() > 2 * lux[0].mean()  # the keyed sun climbs from 9:00 to 14:40
    lit = tmp_path / "room_lit.blend"
    out = _run(blend, "--daylight", "--attach", "--results", tmp_path / "chunks.npz",
               "--output", lit)
    assert out.returncode == 0, out.stderr
    bpy.ops.wm.open_mainfile(filepath=str(lit))
    assert bpy.context.scene["radiosity_daylight"] == "//chunks.npz"


def _attributes(path, suffixes):
    """{(object, attribute): (n, 4) values} of the saved .blend at ``path``."""
    bpy.ops.wm.open_mainfile(filepath=str(path))
    out = {}
    for ob in bpy.data.objects:
        if ob.type != "MESH":
            continue
        for attr in ob.data.color_attributes:
            if any(attr.name.endswith(s) for s in suffixes):
                values = np.empty(4 * len(attr.data), dtype=np.float32)
                attr.data.foreach_get("color", values)
                out[ob.name, attr.name] = values.reshape(-1, 4)
    return out


def test_attach_of_chunks_writes_the_daylight_factor_of_one_run(empty_scene, tmp_path):
    window_room_animation(frames=(1, 2))
    blend = tmp_path / "room.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    common = [blend, "--daylight", "--sky", "CIE_OVERCAST", "--cache", tmp_path / "ff"]
    one = _run(*common, "--results", tmp_path / "one.npz", "--output", tmp_path / "one.blend")
    assert one.returncode == 0, one.stderr
    for frames in ("1", "2"):
        chunk = _run(*common, "--frames", frames, "--results", tmp_path / "chunks.npz",
                     "--no-save")
        assert chunk.returncode == 0, chunk.stderr
    out = _run(blend, "--daylight", "--attach", "--results", tmp_path / "chunks.npz",
               "--output", tmp_path / "attached.blend")
    assert out.returncode == 0, out.stderr
    single = _attributes(tmp_path / "one.blend", ("_df", "_df_fc"))
    attached = _attributes(tmp_path / "attached.blend", ("_df", "_df_fc"))
    assert single and set(attached) == set(single)
    for key, values in single.items():
        np.testing.assert_allclose(attached[key], values, rtol=1e-6, atol=1e-9)
    assert max(v[:, 0].max() for (_, name), v in single.items() if name.endswith("_df")) > 0


def test_the_saved_blend_keeps_the_report_for_the_panel(cornell_blend, tmp_path):
    from radiosity_addon.blender.panel import last_report

    out = _run(cornell_blend, "--rays", 64, "--output", tmp_path / "baked.blend")
    assert out.returncode == 0, out.stderr
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "baked.blend"))
    report = last_report(bpy.context.scene.radiosity)
    assert report["mode"] == "bake" and report["rays"] > 0 and report["history"]
    assert report["settings"]["rays_per_patch"] == 64
    assert report["output"] == str(tmp_path / "baked.blend")


def test_notes_go_to_stderr_one_line_each(empty_scene, build, tmp_path):
    # A floor of albedo 1 under a lamp: the bake notes it.
    build.add_mesh("Floor", *build.grid(1.0, 2), build.material("White", (1.0, 1.0, 1.0)))
    build.add_mesh("Lamp", *build.grid(0.4, 1, z=1.0, down=True),
                   build.material("Emitter", (0, 0, 0), (1, 1, 1), 10.0))
    blend = tmp_path / "noted.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    report = tmp_path / "noted.json"
    out = _run(blend, "--rays", 32, "--no-save", "--report", report)
    assert out.returncode == 0, out.stderr
    notes = json.loads(report.read_text())["notes"]
    printed = [ln for ln in out.stderr.splitlines() if ln.startswith("bake.py: note: ")]
    assert len(printed) == len(notes)
    assert [ln[len("bake.py: note: "):] for ln in printed] == [" ".join(n.split())
                                                                 for n in notes]


def test_gltf_export_from_the_batch_script(cornell_blend, tmp_path):
    glb = tmp_path / "out" / "room.glb"
    out = _run(cornell_blend, "--rays", 32, "--no-save", "--gltf", glb)
    assert out.returncode == 0, out.stderr
    data = glb.read_bytes()
    assert data[:4] == b"glTF" and b"COLOR_0" in data and b"KHR_materials_unlit" in data
    refused = _run(cornell_blend, "--no-save", "--gltf", tmp_path / "room.obj")
    assert refused.returncode == 2 and ".glb or .gltf" in refused.stderr


def _documented_commands():
    """The commands of docs/batch.md's Examples, continuation lines joined."""
    doc = open(os.path.join(os.path.dirname(SCRIPT), "..", "docs", "batch.md")).read()
    text = doc.split("## Examples", 1)[1].split("\n## ", 1)[0]
    lines = [ln.strip() for ln in text.splitlines() if ln.startswith("    ")]
    joined = " ".join(ln[:-1] if ln.endswith("\\") else ln + "\n" for ln in lines)
    return [c.strip() for c in joined.split("\n") if c.strip() and not c.strip().startswith("#")]


def _script_arguments(command):
    """The .blend and the options of a documented command, whichever way it runs."""
    words = shlex.split(command)
    if words[0] == "python":
        return words[2:]
    return [words[2]] + words[words.index("--") + 1:]


def test_documented_cache_examples_hit_the_cache(cornell_blend, tmp_path):
    runs = [_script_arguments(c) for c in _documented_commands() if "--cache" in c]
    assert len(runs) >= 2
    sources = []
    for k, words in enumerate(runs):
        if k == 1:  # "after changing a material"
            bpy.ops.wm.open_mainfile(filepath=str(cornell_blend))
            bsdf = next(n for m in bpy.data.materials if m.node_tree
                        for n in m.node_tree.nodes if "Base Color" in n.inputs)
            bsdf.inputs["Base Color"].default_value = (0.2, 0.3, 0.4, 1.0)
            bpy.ops.wm.save_mainfile()
        words = [str(cornell_blend) if w == "room.blend" else
                 w.replace("/tmp/ffcache", str(tmp_path / "ff")).replace(
                     "out/", str(tmp_path / "out") + "/") for w in words]
        out = _run(*words)
        assert out.returncode == 0, (words, out.stderr)
        report = words[words.index("--report") + 1]
        sources.append(json.loads(open(report).read())["form_factors"]["source"])
    assert sources == ["computed"] + ["disk cache"] * (len(runs) - 1)


def test_daylight_frames_under_the_weather_files_perez_sky(empty_scene, tmp_path):
    """``--sky PEREZ --weather FILE.epw``: the frames show the file's hours (its sun and
    Perez sky, the panel's ``site_light``); wrong combinations are refused before any
    work, a day without daylight writes nothing."""
    from radiosity_addon.blender import daylight_panel
    from radiosity_addon.core import epw
    from tools.lab.weather import synthetic_lines, write_epw

    _, sun = window_room_animation(frames=(1, 3))
    sun.animation_data_clear()
    blend = tmp_path / "room.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    weather = write_epw(tmp_path, synthetic_lines())
    report = tmp_path / "day.json"
    common = [blend, "--daylight", "--sky", "PEREZ", "--weather", weather, "--date",
              "2019-06-21", "--cache", tmp_path / "ff", "--no-save", "--no-daylight-factor"]
    out = _run(*common, "--hours", 9, 17, "--report", report, "--results", tmp_path / "p.npz")
    assert out.returncode == 0, out.stderr
    r = json.loads(report.read_text())
    assert r["daylight"]["sky"] == "PEREZ" and r["solved_frames"] == [1, 2, 3]
    path, perez = daylight_panel.site_light((37.42, -5.9, 1.0, 0.0), dt.date(2019, 6, 21),
                                            {1: 9.0, 2: 13.0, 3: 17.0}, epw.read_epw(weather))
    assert {int(f): v for f, v in r["daylight"]["perez_by_frame"].items()} == perez
    res = frame_cache.load(tmp_path / "p.npz")
    assert (res.arrays["lux"].mean(axis=1) > 0).all()
    for args, code, message in (
            (["--sky", "PEREZ", "--daylight"], 2, "--weather"),
            (["--daylight", "--sky", "PEREZ", "--weather", weather], 2, "--date"),
            (["--sky", "CIE_CLEAR", "--weather", weather, "--daylight"], 2, "go together")):
        bad = _run(blend, *args)
        assert bad.returncode == code and message in bad.stderr.strip().splitlines()[-1]
    night = _run(*common, "--hours", 0, 4, "--results", tmp_path / "night.npz")
    assert night.returncode == 1 and "no daylight" in night.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "night.npz").exists()
