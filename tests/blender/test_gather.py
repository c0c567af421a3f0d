"""Final gather at the vertices (``indirect_at_vertices``): a block on a floor under a sun
and a uniform sky, and the gather estimator on its own."""

from __future__ import annotations

import bpy
import numpy as np
import pytest

from radiosity_addon.blender.bake import bake
from radiosity_addon.core.gather import gather_irradiance
from radiosity_addon.core.patches import PatchSet
from radiosity_addon.core.raycast import RayCaster

RHO = 0.5
SKY = 1.0  # uniform world radiance
SUN = 3.0  # W/m^2, straight down: the block casts no shadow beyond its footprint
PATCH = 0.2  # floor patch size; the block is 2 x 2 patches wide and 2 tall
HALF = 0.2  # the block's half width


def _floor(size, cuts):
    """A floor grid with the faces under the block left out (the contact line is the
    floor's inner boundary, with no corner under the block)."""
    t = np.linspace(-size / 2, size / 2, cuts + 1)
    x, y = np.meshgrid(t, t, indexing="ij")
    verts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    k = np.arange(cuts + 1).reshape(-1, 1) * (cuts + 1) + np.arange(cuts + 1)
    quads = np.stack([k[:-1, :-1], k[1:, :-1], k[1:, 1:], k[:-1, 1:]], axis=-1).reshape(-1, 4)
    centre = verts[quads].mean(axis=1)
    return verts, quads[(np.abs(centre[:, :2]) > HALF).any(axis=1)]


def _block(h):
    """An open-bottomed box standing on the floor, outward normals."""
    a = HALF
    v = [(-a, -a, 0), (a, -a, 0), (a, a, 0), (-a, a, 0),
         (-a, -a, h), (a, -a, h), (a, a, h), (-a, a, h)]
    faces = [(0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7), (4, 5, 6, 7)]
    return v, faces


@pytest.fixture
def block_on_floor(empty_scene, build):
    grey = build.material("Grey", base=(RHO, RHO, RHO))
    floor = build.add_mesh("Floor", *_floor(3.2, 16), grey)
    block = build.add_mesh("Block", *_block(2 * PATCH), grey)
    sun = bpy.data.lights.new("Sun", "SUN")
    sun.energy, sun.angle = SUN, 0.0
    empty_scene.collection.objects.link(bpy.data.objects.new("Sun", sun))
    world = bpy.data.worlds.new("Sky")
    if world.node_tree is None:
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    bg.inputs["Strength"].default_value = SKY
    empty_scene.world = world
    empty_scene.radiosity.rays_per_patch = 256
    return empty_scene, floor, block


def _bake(scene, objects, **settings):
    s = scene.radiosity
    for key, value in settings.items():
        setattr(s, key, value)
    report = bake(bpy.context, objects, s)
    out = []
    for ob in objects:
        attr = ob.data.color_attributes[s.attribute_name]
        rgba = np.empty(len(attr.data) * 4, dtype=np.float32)
        attr.data.foreach_get("color", rgba)
        out.append(rgba.reshape(-1, 4)[:, :3])
    return out, report


def _distance_to_block(floor):
    co = np.empty(3 * len(floor.data.vertices))
    floor.data.vertices.foreach_get("co", co)
    xy = np.abs(co.reshape(-1, 3)[:, :2])
    return np.max(xy, axis=1) - HALF  # square distance from the block's footprint


def _with_and_without_gather(block_on_floor):
    """Floor colours baked with the gather and without, and each vertex's distance
    from the block's footprint."""
    scene, floor, block = block_on_floor
    (on, _), _ = _bake(scene, [floor, block], attribute_name="On")
    (off, _), _ = _bake(scene, [floor, block], attribute_name="Off",
                        indirect_at_vertices=False)
    return on, off, _distance_to_block(floor)


def test_contact_line_darker_with_gather(block_on_floor):
    on, off, d = _with_and_without_gather(block_on_floor)
    contact, away = np.isclose(d, 0.0), np.isclose(d, 2 * PATCH)
    # At the contact line half the sky is behind the block: darker than two patches away,
    # and clearly more so than with the light from the sky and the block per patch.
    dip_on = on[away].mean() - on[contact].mean()
    dip_off = off[away].mean() - off[contact].mean()
    assert dip_on > 0.05 * on[away].mean()
    assert dip_on > 1.3 * dip_off


def test_open_floor_agrees_with_patches(block_on_floor):
    on, off, d = _with_and_without_gather(block_on_floor)
    far = (d > 4 * PATCH) & (d < 1.5 - 1e-6)  # open floor, off the outer boundary
    assert far.sum() > 50
    assert abs(on[far].mean() / off[far].mean() - 1) < 0.02
    assert np.abs(on[far] / off[far] - 1).mean() < 0.03


def test_finite_non_negative_and_reported(block_on_floor):
    scene, floor, block = block_on_floor
    values, report = _bake(scene, [floor, block], attribute_name="On")
    for v in values:
        assert np.isfinite(v).all() and (v >= 0).all()
    assert report["lighting"]["vertex_gather_rays"] == 256  # the rays per patch
    assert report["seconds"]["vertex_gather"] > 0
    _, off = _bake(scene, [floor, block], attribute_name="Off", indirect_at_vertices=False)
    assert "vertex_gather_rays" not in off["lighting"]
    assert off["settings"]["indirect_at_vertices"] is False


def test_lighting_only_with_gather(block_on_floor):
    scene, floor, block = block_on_floor
    (radiosity, _), _ = _bake(scene, [floor, block], attribute_name="R")
    (lighting, _), _ = _bake(scene, [floor, block], attribute_name="L", output="LIGHTING")
    np.testing.assert_allclose(RHO * lighting, radiosity, rtol=1e-5, atol=1e-7)


def test_flat_domain_ignores_gather(block_on_floor):
    scene, floor, block = block_on_floor
    (on, _), _ = _bake(scene, [floor, block], attribute_name="On", domain="CORNER")
    (off, _), _ = _bake(scene, [floor, block], attribute_name="Off", domain="CORNER",
                        indirect_at_vertices=False)
    np.testing.assert_array_equal(on, off)


# -- the estimator on its own -----------------------------------------------------------

def _two_planes():
    """A floor (up) at z = 0 and a ceiling (down) at z = 1, both 100 m wide."""
    v = np.array([[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0],
                  [-50, -50, 1], [50, -50, 1], [50, 50, 1], [-50, 50, 1]], dtype=float)
    t = np.array([[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6]])
    p = PatchSet(v, t, np.array([0, 0, 1, 1]), np.full((2, 3), 0.5), np.zeros((2, 3)))
    return p, RayCaster(p.vertices, p.triangles)


def test_gather_sees_front_radiance_back_black_and_world():
    p, caster = _two_planes()
    radiance = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    x = np.random.default_rng(0).random((200, 3)) * [1, 1, 0]
    up = np.tile([0.0, 0.0, 1.0], (200, 1))
    # Under the ceiling's front: pi L, but for the odd grazing ray of 64 that leaves the
    # 100 m planes for the (black) sky.
    H = gather_irradiance(x + [0, 0, 0.5], up, p, caster, radiance, rays=64)
    np.testing.assert_allclose(H, np.pi * radiance[1] * np.ones((200, 1)), rtol=1.01 / 64)
    np.testing.assert_allclose(H.mean(axis=0), np.pi * radiance[1], rtol=1e-3)
    # Below the floor, facing its back: nothing but the odd grazing ray to the sky.
    world = np.array([2.0, 2.0, 2.0])
    H = gather_irradiance(x - [0, 0, 1], up, p, caster, radiance, world, rays=64)
    assert H.max() < 1.01 * np.pi * 2.0 / 64 and H.mean() < 1e-3 * np.pi * 2.0
    # Above everything, facing up: the world alone.
    H = gather_irradiance(x + [0, 0, 2], up, p, caster, radiance, world, rays=16)
    np.testing.assert_allclose(H, np.pi * 2.0, rtol=1e-12)
    assert gather_irradiance(np.zeros((0, 3)), np.zeros((0, 3)), p, caster, radiance).shape \
        == (0, 3)
