"""Fixtures for tests that run the add-on in the real bpy module."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import radiosity_addon  # noqa: E402
from tools.lab.blender_scenes import (add_mesh, build_cornell_box,  # noqa: E402
                                     colour_values, material, square_grid)


def _registered():
    return hasattr(bpy.types.Scene, "radiosity")


@pytest.fixture
def empty_scene():
    """A factory-fresh empty scene with the add-on registered from this checkout."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not _registered():
        radiosity_addon.register()
    from radiosity_addon.blender.bake import clear_stored_form_factors

    clear_stored_form_factors()  # form factors of the previous test's scene
    yield bpy.context.scene


@pytest.fixture
def cornell(empty_scene):
    """The Cornell box at a coarse patch size (fast), as (scene, mesh objects)."""
    objects = build_cornell_box(bpy.context, patch_size=0.05)
    empty_scene.radiosity.rays_per_patch = 256
    return empty_scene, objects


@pytest.fixture
def build():
    """Scene-building helpers (``tools.lab.blender_scenes``) and ``colours``, for tests."""
    return SimpleNamespace(material=material, add_mesh=add_mesh, grid=square_grid,
                           colours=colour_values)


@pytest.fixture
def lamp_panel(empty_scene):
    """A 0.4 m emissive panel facing down, 1 m above the origin (the scene's only light)."""
    empty_scene.radiosity.rays_per_patch = 128
    return add_mesh("Lamp", *square_grid(0.4, 2, z=1.0, down=True),
                    material("Emitter", (0, 0, 0), (1, 1, 1), 10.0))


@pytest.fixture
def cornell_blend(cornell, tmp_path):
    """The ``cornell`` scene saved as a .blend, for the batch script."""
    path = tmp_path / "cornell.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path

