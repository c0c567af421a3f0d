"""The Daylight panel: its settings, the Bake Daylight operator, live relighting."""

from __future__ import annotations

import bpy
import numpy as np
import pytest

from radiosity_addon.blender import daylight, daylight_panel, handlers
from radiosity_addon.blender.bake import BakeError
from radiosity_addon.core import sky as skymodels
from tools.lab.blender_scenes import colour_values, window_room_animation
from tools.lab.weather import seville


@pytest.fixture
def room(empty_scene, tmp_path):
    objects, sun = window_room_animation(frames=(1, 3))
    sun.animation_data_clear()
    p = empty_scene.radiosity_day
    p.frame_start, p.frame_end = 1, 3
    p.hour_first, p.hour_last = 9.0, 15.0
    p.month, p.day = 10, 15
    p.work_plane = bpy.data.objects["Floor"]
    empty_scene.radiosity.cache_dir = str(tmp_path / "ffcache")
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "room.blend"))
    return empty_scene, objects, sun


def test_bake_daylight_operator_stores_frames_without_touching_the_sun(room):
    scene, objects, sun = room
    rotation = tuple(sun.rotation_euler)
    assert bpy.ops.radiosity.bake_daylight() == {"FINISHED"}
    assert tuple(sun.rotation_euler) == rotation and sun.animation_data is None
    report = daylight_panel._report(scene)
    assert report["solved_frames"] == [1, 2, 3]
    lines = daylight_panel.result_lines(report)
    assert any(line.endswith("lx mean") for line in lines)
    assert any(line.endswith("% mean") for line in lines)
    floor = bpy.data.objects["Floor"]
    scene.frame_set(1)
    morning = colour_values(floor)
    scene.frame_set(2)
    assert not np.allclose(morning, colour_values(floor))
    scene.radiosity_day.show = "LUX"
    assert daylight_panel.legend_scale(scene) == (10.0, 100000.0, True, "Illuminance (lx)")
    scene.radiosity_day.show = "DF"
    assert daylight_panel.legend_scale(scene)[3] == "Daylight factor (%)"


def test_hour_change_relights_from_the_kept_solver(room):
    scene, objects, _ = room
    assert bpy.ops.radiosity.bake_daylight() == {"FINISHED"}
    floor = bpy.data.objects["Floor"]
    before = colour_values(floor)
    p = scene.radiosity_day
    p.hour = 10.5  # the update re-solves
    assert p.relit_lux > 0
    after = colour_values(floor)
    assert not np.allclose(before, after)
    assert daylight_panel.relight(scene) < 30.0


@pytest.mark.parametrize("change, message", [
    (dict(day=31, month=2), "does not exist"),
    (dict(frame_start=5, frame_end=2), "frame range"),
    (dict(sky="EPW", epw_path="/nonexistent.epw"), "weather file"),
    (dict(hour_first=0.0, hour_last=3.0), "below the horizon"),
])
def test_bad_settings_are_refused_in_words(room, change, message):
    scene = room[0]
    p = scene.radiosity_day
    for key, value in change.items():
        setattr(p, key, value)
    with pytest.raises(BakeError, match=message):
        daylight_panel.daylight_settings(scene)
    with pytest.raises(RuntimeError, match=message):  # the operator reports it
        bpy.ops.radiosity.bake_daylight()
    assert daylight.relighter(scene) is None


def test_weather_file_gives_site_and_sky_per_frame(room):
    path = seville()
    if path is None:
        pytest.skip("no EPW sample file installed")
    scene = room[0]
    p = scene.radiosity_day
    p.sky, p.epw_path = "EPW", path
    ds = daylight_panel.daylight_settings(scene)
    assert ds.sky == "PEREZ" and sorted(ds.perez_by_frame) == [1, 2, 3]
    assert all(v[3] >= 0 for v in ds.sun_path.values())
    weather = daylight_panel.weather_file(p)
    for f, entry in ds.perez_by_frame.items():
        sky = daylight.perez_sky(entry)
        # The hour's sky gives an unobstructed horizontal surface the file's diffuse
        # horizontal illuminance, from its diffuse horizontal irradiance's row.
        lux = 683.0 * skymodels.horizontal_irradiance(sky)[0]
        np.testing.assert_allclose(lux, entry[6], rtol=1e-6)
        row = daylight_panel._weather_row(weather, daylight_panel._check(p), 9.0 + 3 * (f - 1))
        assert entry[5] == weather.data["diffuse_horizontal_irradiance"][row]
        assert entry[6] == weather.data["diffuse_horizontal_illuminance"][row]
    lines = daylight_panel.weather_lines(scene)
    assert "UTC +1 h" in lines[0] and "W/m²" in lines[1] and lines[2].endswith("lx (Perez sky)")
    assert bpy.ops.radiosity.bake_daylight() == {"FINISHED"}
    report = daylight_panel._report(scene)
    assert report["daylight"]["sky"] == "PEREZ" and report["solved_frames"] == [1, 2, 3]
    assert all(e["work_plane_lux"]["mean"] > 0 for e in report["per_frame"])
    p.hour = 11.0  # relights under the file's hour
    assert p.relit_lux > 0


def test_weather_file_far_from_the_site_is_refused_in_words(room):
    path = seville()
    if path is None:
        pytest.skip("no EPW sample file installed")
    scene = room[0]
    p = scene.radiosity_day
    p.sky, p.epw_path, p.epw_site = "EPW", path, False
    p.use_sun_position, p.latitude, p.longitude = False, 55.0, 12.0
    with pytest.raises(BakeError, match="km from the site"):
        daylight_panel.daylight_settings(scene)
    p.latitude, p.longitude = 37.4, -5.9  # Seville
    assert daylight_panel.daylight_settings(scene).sky == "PEREZ"


def test_a_broken_weather_file_is_refused_before_any_work(room, tmp_path):
    path = seville()
    if path is None:
        pytest.skip("no EPW sample file installed")
    lines = open(path, encoding="latin-1").read().splitlines()
    cut = tmp_path / "cut.epw"
    cut.write_text("\n".join(lines[:5000]), encoding="latin-1")
    scene = room[0]
    p = scene.radiosity_day
    p.sky, p.epw_path = "EPW", str(cut)
    with pytest.raises(BakeError, match="truncated"):
        daylight_panel.daylight_settings(scene)
    assert daylight.relighter(scene) is None


def _state(scene, path):
    """Everything a cancelled bake must leave as it was."""
    colours = {}
    for ob in scene.objects:
        if ob.type == "MESH":
            for attr in ob.data.color_attributes:
                colours[ob.name, attr.name] = colour_values(ob, attr.name)
    with open(path, "rb") as fh:
        stored = fh.read()
    return (colours, stored, scene.get(handlers.PROPERTY), scene.frame_current,
            daylight.relighter(scene))


@pytest.mark.parametrize("phase", ["form factors done", "solve frames", "light at vertices",
                                   "colours of the frames"])
def test_cancel_at_any_point_leaves_scene_attributes_and_cache_as_they_were(room, phase):
    import time

    from radiosity_addon.blender.scene_read import taking_part
    from radiosity_addon.core.solvers.base import Cancelled

    scene = room[0]
    assert bpy.ops.radiosity.bake_daylight() == {"FINISHED"}
    path = bpy.path.abspath(scene[handlers.PROPERTY])
    scene.frame_set(2)
    before = _state(scene, path)
    p = scene.radiosity_day
    p.hour_first, p.hour_last, p.frame_end = 10.0, 16.0, 4  # another bake: other results
    meshes = taking_part(bpy.context, scene.radiosity.source, scene.radiosity.collection)
    job = daylight_panel.DaylightJob(bpy.context, meshes)
    with pytest.raises(Cancelled):
        for _ in range(100000):
            state = job.step(bpy.context, threaded=True)
            assert state != "FINISHED", f"finished before reaching {phase}"
            if (job._bake is not None) if phase == "form factors done" else job.phase == phase:
                job.cancel()
            time.sleep(0.001)
    after = _state(scene, path)
    assert after[1] == before[1] and after[2:] == before[2:]
    assert after[0].keys() == before[0].keys()
    for key, value in before[0].items():
        np.testing.assert_array_equal(after[0][key], value, err_msg=str(key))
