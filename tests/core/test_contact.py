"""The near-contact rule (core/contact.py): no leak under a box 1 cm above a lit floor,
the daylight frames' linear form equal to the still gather, and its one shadow ray a
point for all lamps unbiased."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity_addon.core import contact, pipeline
from radiosity_addon.core.gather import gather_irradiance
from radiosity_addon.core.lamps import Lamp, LitPoints, irradiance_at
from radiosity_addon.core.settings import BakeSettings
from tools.lab.refine_scenes import floor_and_box, scene

LAMP = Lamp("POINT", (1.0, 1.0, 1.0), 400.0, position=(1.2, 0.4, 1.4), radius=0.05)
# A second, coloured lamp: the frames' and the still's one-ray lamp choice must agree.
SUN = Lamp("SUN", (1.0, 0.8, 0.5), 3.0, direction=(-0.4, 0.3, -1.0), angle=0.02)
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


@pytest.mark.parametrize("lamps", [[LAMP], [LAMP, SUN]], ids=["one lamp", "two lamps"])
def test_frames_take_the_still_gathers_light(solved, lamps):
    """``GatherMatrix`` + ``FrameLight``: the still gather with the rule, to rounding."""
    patches, _, g, reflected, vl = solved
    K, sky = 64, np.array([0.2, 0.3, 0.5])
    near = contact.near_contact(patches, g.caster, lamps, reflected, sky, rays=K, seed=5)
    still = gather_irradiance(vl.points, vl.normals, patches, g.caster, reflected, sky,
                              rays=K, seed=5, near=near)
    gm = pipeline.gather_matrix(patches, vl.points, vl.normals, g.caster, rays=K, seed=5,
                                short=contact.short_hits(patches, g.caster))
    assert len(gm.short[0]) > 0
    frame = contact.FrameLight(patches, g.caster, gm.m, gm.short, rays=K, seed=5)
    for _ in range(2):  # a later frame reuses the kept points and samples
        H = gm.irradiance(reflected, sky) + frame.irradiance(lamps, reflected, sky)
        np.testing.assert_allclose(H, still, rtol=1e-4, atol=1e-5 * np.abs(still).max())


def test_one_ray_for_all_lamps_is_unbiased(solved):
    """``LitPoints.irradiance(one_ray=True)``: the mean over a floor is the per-lamp
    estimate's, with and without shadows and with coloured lamps, its spread not much
    larger, and the points lit by neither lamp's sample stay dark."""
    patches, _, g, _, _ = solved
    rng = np.random.default_rng(7)
    x = np.c_[rng.uniform(-1.0, 1.0, (40000, 2)), np.zeros(40000)]
    n = np.tile([0.0, 0.0, 1.0], (len(x), 1))
    white = [LAMP, Lamp("SUN", (1.0, 1.0, 1.0), 3.0, direction=(-0.4, 0.3, -1.0))]
    per_lamp = irradiance_at(x, n, g.caster, white, samples=1, seed=2)
    one = LitPoints(x, n, g.caster, samples=1, seed=2).irradiance(white, one_ray=True)
    unshadowed = [Lamp(**{**vars(lp), "cast_shadow": False}) for lp in white]
    open_one = LitPoints(x, n, g.caster, samples=1, seed=2).irradiance(unshadowed,
                                                                       one_ray=True)
    open_all = irradiance_at(x, n, g.caster, unshadowed, samples=1, seed=2)
    np.testing.assert_allclose(open_one.mean(axis=0), open_all.mean(axis=0), rtol=0.01)
    np.testing.assert_allclose(one.mean(axis=0), per_lamp.mean(axis=0), rtol=0.02)
    assert one[:, 0].std() < 1.3 * per_lamp[:, 0].std()
    assert not one[per_lamp.sum(axis=1) == 0].any()
    coloured = [LAMP, SUN]
    k, E = LitPoints(x, n, g.caster, samples=1, seed=2).irradiance(coloured, sparse=True,
                                                                  one_ray=True)
    dense = LitPoints(x, n, g.caster, samples=1, seed=2).irradiance(coloured, one_ray=True)
    np.testing.assert_array_equal(dense[k], E)
    np.testing.assert_allclose(dense.mean(axis=0), irradiance_at(
        x, n, g.caster, coloured, samples=1, seed=2).mean(axis=0), rtol=0.02)


def test_following_a_share_of_the_short_hits_keeps_the_mean(solved):
    """Russian roulette below the first level (``contact.KEEP``): the radiance at short
    hits near the box's rim, averaged over seeds, is the one that follows every hit."""
    patches, _, g, reflected, _ = solved
    x = np.array([[u, 0.0, 0.0] for u in np.linspace(-0.33, -0.27, 12)])
    patch = np.full(len(x), int(np.argmin(np.linalg.norm(patches.centroid - [-0.3, 0, 0],
                                                         axis=1))))
    ray = np.arange(64 * len(x)) * 8

    def radiance(keep):
        out = []
        for seed in range(32):
            cp = contact.contact_points(patches, g.caster, ray, 8, np.repeat(x, 64, axis=0),
                                        np.repeat(patch, 64), seed=seed, keep=keep)
            levels = list(cp.first.levels())
            assert [b.keep for b in levels] == [1.0] + [keep] * (len(levels) - 1)
            direct = contact.lamp_light(cp, patches, g.caster, [LAMP], seed=seed)
            out.append(contact.radiance(cp, patches, reflected, None, direct)[:, 0])
        out = np.concatenate(out)
        return out.mean(), out.std() / np.sqrt(len(out))

    (every, e1), (share, e2) = radiance(1.0), radiance(contact.KEEP)
    assert abs(share - every) < 3.0 * np.hypot(e1, e2), (share, every, e1, e2)


def test_no_short_hits_change_nothing(solved):
    patches, _, g, reflected, vl = solved
    near = contact.near_contact(patches, g.caster, [LAMP], reflected, None, rays=32, seed=0,
                                reach=0.0)
    a = gather_irradiance(vl.points, vl.normals, patches, g.caster, reflected, rays=32)
    b = gather_irradiance(vl.points, vl.normals, patches, g.caster, reflected, rays=32,
                          near=near)
    np.testing.assert_array_equal(a, b)
