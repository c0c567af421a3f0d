"""Fixtures for tests that run the add-on in the real bpy module."""

from __future__ import annotations

import pytest

bpy = pytest.importorskip("bpy")

import radiosity_addon  # noqa: E402


def _registered():
    return hasattr(bpy.types.Scene, "radiosity")


@pytest.fixture
def empty_scene():
    """A factory-fresh empty scene with the add-on registered from this checkout."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not _registered():
        radiosity_addon.register()
    yield bpy.context.scene


@pytest.fixture
def cornell(empty_scene):
    """The built-in Cornell box at a coarse patch size (fast), as (scene, mesh objects)."""
    from radiosity_addon.blender.builtin_scenes import build_cornell_box

    objects = build_cornell_box(bpy.context, patch_size=0.05)
    empty_scene.radiosity.rays_per_patch = 256
    return empty_scene, objects
