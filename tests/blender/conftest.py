"""Fixtures for tests that run the add-on in the real bpy module."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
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
    from radiosity_addon.blender.bake import clear_stored_form_factors

    clear_stored_form_factors()  # form factors of the previous test's scene
    yield bpy.context.scene


@pytest.fixture
def cornell(empty_scene):
    """The built-in Cornell box at a coarse patch size (fast), as (scene, mesh objects)."""
    from radiosity_addon.blender.builtin_scenes import build_cornell_box

    objects = build_cornell_box(bpy.context, patch_size=0.05)
    empty_scene.radiosity.rays_per_patch = 256
    return empty_scene, objects


def material(name, base=(0.8, 0.8, 0.8), emission=(0.0, 0.0, 0.0), strength=0.0):
    """A Principled BSDF material with the given base colour and emission."""
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (*base, 1.0)
    bsdf.inputs["Emission Color"].default_value = (*emission, 1.0)
    bsdf.inputs["Emission Strength"].default_value = strength
    return mat


def add_mesh(name, vertices, faces, mat=None, collection=None):
    """A mesh object from vertices and faces, linked to ``collection`` (default: the scene)."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(v) for v in vertices], [], [tuple(f) for f in faces])
    mesh.validate()
    ob = bpy.data.objects.new(name, mesh)
    (collection or bpy.context.scene.collection).objects.link(ob)
    if mat is not None:
        mesh.materials.append(mat)
    return ob


def grid(size, cuts, z=0.0, down=False):
    """Vertices and quads of a square of side ``size`` at height ``z``, cut ``cuts`` times."""
    t = np.linspace(-size / 2, size / 2, cuts + 1)
    x, y = np.meshgrid(t, t, indexing="ij")
    verts = np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)
    k = np.arange(cuts + 1).reshape(-1, 1) * (cuts + 1) + np.arange(cuts + 1)
    quads = np.stack([k[:-1, :-1], k[1:, :-1], k[1:, 1:], k[:-1, 1:]], axis=-1).reshape(-1, 4)
    return verts, quads[:, ::-1] if down else quads


def colours(ob, name="Radiosity"):
    """(n, 3) colours of attribute ``name`` of ``ob``."""
    attr = ob.data.color_attributes[name]
    rgba = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", rgba)
    return rgba.reshape(-1, 4)[:, :3]


@pytest.fixture
def build():
    """The scene-building helpers above, for tests (a fixture, so no conftest import)."""
    return SimpleNamespace(material=material, add_mesh=add_mesh, grid=grid, colours=colours)


@pytest.fixture
def lamp_panel(empty_scene):
    """A 0.4 m emissive panel facing down, 1 m above the origin (the scene's only light)."""
    empty_scene.radiosity.rays_per_patch = 128
    return add_mesh("Lamp", *grid(0.4, 2, z=1.0, down=True),
                    material("Emitter", (0, 0, 0), (1, 1, 1), 10.0))
