"""The daylight tests' scene: the window room with a sun keyed from 9:00 to 16:00 (coarse)."""

from __future__ import annotations

import datetime as dt

import bpy

FRAMES = (1, 4)


def window_room_animation(frames=FRAMES, patch_size=0.5, rays=128):
    """Add the animated window room to the current scene; return (mesh objects, sun)."""
    from radiosity_addon.blender import daylight

    objects, sun = daylight.build_window_room(bpy.context, patch_size)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = frames
    daylight.animate_sun(sun, 48.0, 2.0, dt.date(2024, 10, 15), (9, 16), frames, utc_offset=2,
                         clear_day=True)
    scene.radiosity.rays_per_patch = rays
    scene.radiosity.method = "direct"
    return objects, sun
