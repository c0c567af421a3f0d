"""The persistent frame_change_post handler: registration, playback, save and reload."""

from __future__ import annotations

import bpy
import numpy as np

from radiosity_addon.blender import daylight, handlers
from tools.lab.blender_scenes import colour_values, window_room_animation


def _ours():
    return [h for h in bpy.app.handlers.frame_change_post if handlers._ours(h)]


def _expected(res, name, frame, array="radiance"):
    """What the handler should write on object ``name`` at ``frame``: the frame's
    colours as stored in the attributes' domain."""
    suffix = dict(handlers.PER_FRAME)[array]
    _, first, count = next(o for o in res.meta["elements"] if o[0] == name)
    return res.arrays["element" + suffix][res.index(frame)][first:first + count]


def test_registered_once_and_removed(empty_scene):
    assert len(_ours()) == 1  # by the add-on's register()
    handlers.register()
    handlers.register()
    assert len(_ours()) == 1
    handlers.unregister()
    assert _ours() == []
    handlers.register()
    assert len(_ours()) == 1


def test_scene_without_results_is_left_alone(empty_scene):
    assert handlers.apply_frame(empty_scene) is False
    empty_scene.frame_set(3)  # the handler runs and does nothing


def test_playback_survives_save_and_reload(empty_scene, tmp_path):
    objects, _ = window_room_animation()
    blend = str(tmp_path / "room.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    ds = daylight.DaylightSettings(sky="CIE_CLEAR", daylight_factor=False)
    report = daylight.bake_daylight(bpy.context, objects, empty_scene.radiosity, ds)
    assert report["solved_frames"] == [1, 2, 3, 4]
    assert empty_scene[handlers.PROPERTY] == "//room_daylight.npz"
    bpy.ops.wm.save_mainfile()

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=blend)
    scene = bpy.context.scene
    assert len(_ours()) == 1
    res = handlers.results(handlers.results_path(scene))
    floor = bpy.data.objects["Floor"]
    seen = {}
    for frame in (3, 1, 3):
        scene.frame_set(frame)
        got = colour_values(floor, "Radiosity")
        np.testing.assert_allclose(got, _expected(res, "Floor", frame), rtol=1e-5, atol=1e-6)
        seen.setdefault(frame, got)
        np.testing.assert_array_equal(got, seen[frame])
    assert not np.allclose(seen[1], seen[3])
    np.testing.assert_allclose(colour_values(floor, "Radiosity_lux"),
                               _expected(res, "Floor", 3, "lux"), rtol=1e-5, atol=1e-2)
    # A frame outside the bake keeps the colours of the last baked one shown.
    scene.frame_set(40)
    np.testing.assert_array_equal(colour_values(floor, "Radiosity"), seen[3])


def test_animation_render_shows_each_frames_lighting(empty_scene, tmp_path):
    # What `blender -b scene.blend -a` does: render.render(animation=True).
    from radiosity_addon.blender import display
    from tools.lab.png_reader import read_png

    objects, _ = window_room_animation()
    daylight.bake_daylight(bpy.context, objects, empty_scene.radiosity,
                           daylight.DaylightSettings(sky="CIE_CLEAR", daylight_factor=False,
                                                     results_path=str(tmp_path / "r.npz")))
    display.show(objects, "Radiosity", 0.2)
    s = empty_scene
    s.render.engine, s.cycles.samples, s.cycles.max_bounces = "CYCLES", 1, 0
    s.render.resolution_x = s.render.resolution_y = 24
    s.render.image_settings.file_format = "PNG"

    def still(frame):
        s.frame_set(frame)
        s.render.filepath = str(tmp_path / f"still_{frame}.png")
        bpy.ops.render.render(write_still=True)
        return read_png(s.render.filepath).astype(float)

    s.frame_set(1)
    s.frame_start = s.frame_end = 3
    s.render.filepath = str(tmp_path / "anim_")
    bpy.ops.render.render(animation=True)
    anim = read_png(str(tmp_path / "anim_0003.png")).astype(float)
    np.testing.assert_array_equal(anim, still(3))
    assert np.abs(anim - still(1)).mean() > 1.0


def test_suspended_handler_writes_nothing(empty_scene, tmp_path):
    objects, _ = window_room_animation()
    daylight.bake_daylight(bpy.context, objects, empty_scene.radiosity,
                           daylight.DaylightSettings(sky="CIE_CLEAR", daylight_factor=False,
                                                     results_path=str(tmp_path / "r.npz")))
    floor = bpy.data.objects["Floor"]
    shown = colour_values(floor, "Radiosity")
    with handlers.suspended():
        empty_scene.frame_set(4)
    np.testing.assert_array_equal(colour_values(floor, "Radiosity"), shown)
    empty_scene.frame_set(4)
    assert not np.array_equal(colour_values(floor, "Radiosity"), shown)
