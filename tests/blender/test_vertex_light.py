"""Direct light evaluated at the vertices (POINT domain): a sun shadow edge on a floor."""

from __future__ import annotations

import bpy
import numpy as np
import pytest

from radiosity_addon.blender.bake import bake

SUN = 3.0  # W/m^2, straight down
RHO = 0.5
EDGE = 0.03  # the blocker's shadow ends at x = EDGE, just past the vertex column x = 0


@pytest.fixture
def shadow_edge(empty_scene, build):
    """A 2 m floor cut 10 x 10 (0.2 m patches) under a black plate whose shadow edge
    crosses the patches of the columns x = 0 and x = 0.2; no world light."""
    floor = build.add_mesh("Floor", *build.grid(2.0, 10),
                           build.material("Grey", base=(RHO, RHO, RHO)))
    plate = np.array([[-3, -3, 0.5], [EDGE, -3, 0.5], [EDGE, 3, 0.5], [-3, 3, 0.5]])
    build.add_mesh("Plate", plate, [(0, 1, 2, 3)], build.material("Black", base=(0, 0, 0)))
    sun = bpy.data.lights.new("Sun", "SUN")
    sun.energy, sun.angle = SUN, 0.0
    empty_scene.collection.objects.link(bpy.data.objects.new("Sun", sun))
    empty_scene.world = None
    s = empty_scene.radiosity
    s.rays_per_patch = 64
    return empty_scene, floor


def _bake(scene, floor, **settings):
    s = scene.radiosity
    for key, value in settings.items():
        setattr(s, key, value)
    bake(bpy.context, [floor, scene.objects["Plate"]], s)
    attr = floor.data.color_attributes[s.attribute_name]
    rgba = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", rgba)
    return rgba.reshape(-1, 4)[:, :3]


def _columns(floor):
    co = np.empty(3 * len(floor.data.vertices))
    floor.data.vertices.foreach_get("co", co)
    x = co.reshape(-1, 3)[:, 0]
    return np.isclose(x, 0.0), np.isclose(x, 0.2), x > 0.5


def test_shadow_edge_at_vertex_resolution(shadow_edge):
    scene, floor = shadow_edge
    lit = RHO * SUN / np.pi  # radiance of the lit floor; the plate reflects nothing
    at_vertices = _bake(scene, floor, attribute_name="Vertex")
    per_patch = _bake(scene, floor, attribute_name="Patch", direct_at_vertices=False)
    shadow, near, far = _columns(floor)
    assert np.isfinite(at_vertices).all() and (at_vertices >= 0).all()
    # Far from the edge both agree with the closed form.
    np.testing.assert_allclose(at_vertices[far], lit, rtol=1e-3)
    np.testing.assert_allclose(per_patch[far], lit, rtol=1e-3)
    # On the lit side next to the edge: exact at the vertices, blurred per patch.
    err_vertex = np.abs(at_vertices[near] - lit).max()
    err_patch = np.abs(per_patch[near] - lit).max()
    assert err_vertex < 1e-3 * lit and err_patch > 0.05 * lit
    # Just inside the shadow: dark at the vertices, half lit per patch.
    assert at_vertices[shadow].max() < 1e-3 * lit < 0.3 * lit < per_patch[shadow].min()
    # Every vertex is a point sample: lit where x > EDGE, dark elsewhere.
    co = np.empty(3 * len(floor.data.vertices))
    floor.data.vertices.foreach_get("co", co)
    expected = np.where(co.reshape(-1, 3)[:, 0] > EDGE, lit, 0.0)
    np.testing.assert_allclose(at_vertices, np.repeat(expected[:, None], 3, 1), atol=1e-3 * lit)


def test_lighting_only_stays_consistent(shadow_edge):
    scene, floor = shadow_edge
    radiosity = _bake(scene, floor, attribute_name="R")
    lighting = _bake(scene, floor, attribute_name="L", output="LIGHTING")
    np.testing.assert_allclose(RHO * lighting, radiosity, rtol=1e-5, atol=1e-7)
    shadow, near, far = _columns(floor)
    np.testing.assert_allclose(lighting[near | far], SUN / np.pi, rtol=1e-3)


def test_flat_domain_unchanged(shadow_edge):
    scene, floor = shadow_edge
    on = _bake(scene, floor, attribute_name="On", domain="CORNER")
    off = _bake(scene, floor, attribute_name="Off", domain="CORNER", direct_at_vertices=False)
    assert len(on) == len(floor.data.loops)
    np.testing.assert_array_equal(on, off)


def test_subdivided_patches(shadow_edge):
    # Patches cut from the faces: corners map to several patches each.
    scene, floor = shadow_edge
    lit = RHO * SUN / np.pi
    c = _bake(scene, floor, attribute_name="Sub", patching="SUBDIVIDE", patch_size=0.07)
    shadow, near, far = _columns(floor)
    assert np.isfinite(c).all()
    np.testing.assert_allclose(c[near | far], lit, rtol=1e-3)
    assert c[shadow].max() < 1e-3 * lit
