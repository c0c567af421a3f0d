"""The near-contact rule (core/contact.py): no leak under a box 1 cm above a lit floor,
and the daylight frames' linear form equal to the still gather."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity_addon.core import contact, pipeline
from radiosity_addon.core.gather import gather_irradiance
from radiosity_addon.core.lamps import Lamp
from radiosity_addon.core.settings import BakeSettings
from tools.lab.refine_scenes import floor_and_box, scene

LAMP = Lamp("POINT", (1.0, 1.0, 1.0), 400.0, position=(1.2, 0.4, 1.4), radius=0.05)
SETTINGS = BakeSettings(rays_per_patch=256, estimator="shooting")


@pytest.fixture(scope="module")
def solved():
    patches, meshes = scene(floor_and_box(face=1.0))
    g = pipeline.form_factors(patches, SETTINGS)
    em = pipeline.emission(patches, g.form_factors, g.caster, pipeline.Light([LAMP]),
                           samples=SETTINGS.lamp_samples())
    sol = pipeline.solve(pipeline.system(patches, g.form_factors, em), em.Le, SETTINGS)
    vl = pipeline.vertex_direct(patches, meshes, g, pipeline.Light([LAMP]), SETTINGS)
    return patches, meshes, g, np.maximum(sol.reflected, 0.0), vl


def test_the_box_bottom_sees_the_gap_not_the_lit_floor(solved):
    """Under the middle of the box the floor is in its shadow: the rule's light there is
    a small part of what the half-lit floor faces' means give."""
    patches, _, g, reflected, _ = solved
    x = np.array([[u, v, 0.01] for u in (-0.1, 0.0, 0.1) for v in (-0.1, 0.1)])
    n = np.tile([0.0, 0.0, -1.0], (len(x), 1))
    leaky = gather_irradiance(x, n, patches, g.caster, reflected, rays=256, seed=3)
    near = contact.near_contact(patches, g.caster, [LAMP], reflected, None, rays=256, seed=3)
    ours = gather_irradiance(x, n, patches, g.caster, reflected, rays=256, seed=3, near=near)
    assert np.all(ours >= 0)
    assert ours.sum() < 0.2 * leaky.sum()


def test_frames_take_the_still_gathers_light(solved):
    """``GatherMatrix`` + ``FrameLight``: the still gather with the rule, to rounding."""
    patches, _, g, reflected, vl = solved
    K, sky = 64, np.array([0.2, 0.3, 0.5])
    near = contact.near_contact(patches, g.caster, [LAMP], reflected, sky, rays=K, seed=5)
    still = gather_irradiance(vl.points, vl.normals, patches, g.caster, reflected, sky,
                              rays=K, seed=5, near=near)
    gm = pipeline.gather_matrix(patches, vl.points, vl.normals, g.caster, rays=K, seed=5,
                                short=contact.short_hits(patches, g.caster))
    assert len(gm.short[0]) > 0
    frame = contact.FrameLight(patches, g.caster, gm.m, gm.short, rays=K, seed=5)
    H = gm.irradiance(reflected, sky) + frame.irradiance([LAMP], reflected, sky)
    np.testing.assert_allclose(H, still, rtol=1e-4, atol=1e-5 * np.abs(still).max())


def test_no_short_hits_change_nothing(solved):
    patches, _, g, reflected, vl = solved
    near = contact.near_contact(patches, g.caster, [LAMP], reflected, None, rays=32, seed=0,
                                reach=0.0)
    a = gather_irradiance(vl.points, vl.normals, patches, g.caster, reflected, rays=32)
    b = gather_irradiance(vl.points, vl.normals, patches, g.caster, reflected, rays=32,
                          near=near)
    np.testing.assert_array_equal(a, b)
