"""core.lamps: Cycles' lamp conventions against closed-form irradiance, and shadows."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity_addon.core.lamps import Lamp, direct_irradiance, irradiance_at, spot_attenuation
from radiosity_addon.core.patches import PatchSet
from radiosity_addon.core.raycast import RayCaster
from tools.lab.cornell import grid_quad


def _patches(quads):
    """A PatchSet of (corners, nu, nv) quads, one patch per grid cell."""
    verts, tris, owner, vo, po = [], [], [], 0, 0
    for corners, nu, nv in quads:
        v, f = grid_quad(corners, nu, nv)
        tris.append(np.concatenate([f[:, [0, 1, 2]], f[:, [0, 2, 3]]]) + vo)
        ids = np.arange(len(f)) + po
        owner.append(np.r_[ids, ids])
        verts.append(v)
        vo, po = vo + len(v), po + len(f)
    return PatchSet(np.concatenate(verts), np.concatenate(tris), np.concatenate(owner),
                    np.full(po, 0.5), np.zeros(po))


FLOOR = ([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]], 8, 8)


@pytest.fixture(scope="module")
def floor():
    p = _patches([FLOOR])
    return p, RayCaster(p.vertices, p.triangles)


def _floor_average(f, fine=16):
    """Average of f(points (m, 3)) over each 1/8 cell of FLOOR, by a midpoint rule."""
    t = (np.arange(8 * fine) + 0.5) / (8 * fine) - 0.5
    x, y = np.meshgrid(t, t, indexing="ij")
    vals = f(np.stack([x.ravel(), y.ravel(), 0 * x.ravel()], axis=1)).reshape(8 * fine, -1)
    return vals.reshape(8, fine, 8, fine).mean(axis=(1, 3)).ravel()


def _point_exact(pos, power, r2=0.0):
    def f(x):
        d = pos - x
        d2 = (d ** 2).sum(axis=1)
        return power / (4 * np.pi) * d[:, 2] / np.sqrt(d2) / (d2 + r2)
    return _floor_average(f)


def test_point_lamp_is_power_over_4pi_inverse_square(floor):
    p, caster = floor
    pos = np.array([0.1, -0.2, 2.0])
    H = direct_irradiance(p, caster, [Lamp("POINT", (1, 0.5, 0.25), 100.0, pos)], samples=64)
    np.testing.assert_allclose(H[:, 0], _point_exact(pos, 100.0), rtol=5e-3)
    np.testing.assert_allclose(H[:, 1] / H[:, 0], 0.5)


@pytest.mark.parametrize("soft", [True, False])
def test_point_lamp_radius_keeps_its_power(floor, soft):
    p, caster = floor
    pos = np.array([0.0, 0.0, 3.0])
    lamp = Lamp("POINT", (1, 1, 1), 100.0, pos, radius=0.2, soft_falloff=soft)
    H = direct_irradiance(p, caster, [lamp], samples=64)[:, 0]
    # A sphere is exactly inverse-square outside it; the facing disk adds r^2 to d^2.
    np.testing.assert_allclose(H, _point_exact(pos, 100.0, 0.04 if soft else 0.0), rtol=0.01)


def test_sun_strength_is_irradiance_facing_it(floor):
    p, caster = floor
    d = np.array([0.0, 0.6, -0.8])
    H = direct_irradiance(p, caster, [Lamp("SUN", (1, 1, 1), 3.0, direction=d)])
    np.testing.assert_allclose(H, 3.0 * 0.8)
    # A disc of angular diameter a and radiance S / (pi sin^2(a / 2)) gives S facing it.
    H = direct_irradiance(p, caster, [Lamp("SUN", (1, 1, 1), 3.0, direction=(0, 0, -1),
                                           angle=0.2)], samples=64)
    np.testing.assert_allclose(H, 3.0, rtol=1e-3)


def test_area_lamp_emits_its_power_one_sided():
    # A closed box around a small downward square lamp: all its power lands on the box.
    p = _patches([([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1]], 6, 6),
                  ([[-1, -1, 1], [-1, 1, 1], [1, 1, 1], [1, -1, 1]], 6, 6),
                  ([[-1, -1, -1], [-1, -1, 1], [1, -1, 1], [1, -1, -1]], 6, 6),
                  ([[-1, 1, -1], [1, 1, -1], [1, 1, 1], [-1, 1, 1]], 6, 6),
                  ([[-1, -1, -1], [-1, 1, -1], [-1, 1, 1], [-1, -1, 1]], 6, 6),
                  ([[1, -1, -1], [1, -1, 1], [1, 1, 1], [1, 1, -1]], 6, 6)])
    caster = RayCaster(p.vertices, p.triangles)
    for shape in ("SQUARE", "DISK"):
        lamp = Lamp("AREA", (1, 1, 1), 10.0, (0, 0, 0.5), (0, 0, -1), shape=shape, size=0.3)
        H = direct_irradiance(p, caster, [lamp], samples=64)[:, 0]
        assert (H * p.area).sum() == pytest.approx(10.0, rel=0.01)
        # One-sided: the ceiling above the lamp gets nothing.
        assert H[36:72].max() == 0


def test_spot_mask_is_cycles_smoothstep():
    lamp = Lamp("SPOT", (1, 1, 1), 1.0, direction=(0, 0, -1), spot_size=np.radians(60),
                spot_blend=0.5)
    angles = np.radians([0, 10, 20, 25, 29.9, 31])
    rays = np.stack([np.sin(angles), 0 * angles, -np.cos(angles)], axis=1)
    cos_half = np.cos(np.radians(30))
    t = np.clip((np.cos(angles) - cos_half) / ((1 - cos_half) * 0.5), 0, 1)
    np.testing.assert_allclose(spot_attenuation(lamp, rays), t * t * (3 - 2 * t))
    hard = Lamp("SPOT", (1, 1, 1), 1.0, direction=(0, 0, -1), spot_size=np.radians(60))
    np.testing.assert_array_equal(spot_attenuation(hard, rays), [1, 1, 1, 1, 1, 0])


def test_shadow_and_use_shadow_off():
    # A blocker square between a point lamp and the floor's centre.
    blocker = ([[-0.1, -0.1, 1], [-0.1, 0.1, 1], [0.1, 0.1, 1], [0.1, -0.1, 1]], 1, 1)
    p = _patches([FLOOR, blocker])
    caster = RayCaster(p.vertices, p.triangles)
    lamp = Lamp("POINT", (1, 1, 1), 100.0, (0, 0, 2))
    H = direct_irradiance(p, caster, [lamp])[:64, 0]
    centre = np.linalg.norm(p.centroid[:64, :2], axis=1) < 0.1
    assert H[centre].max() == 0 and H[~centre].min() > 0
    lamp.cast_shadow = False
    H = direct_irradiance(p, caster, [lamp])[:64, 0]
    assert H[centre].min() > 0


def _half_covered(height):
    """One 1 m floor patch whose x < 0 half lies under a one-sided plate (facing down)
    ``height`` above it."""
    plate = ([[-0.5, -0.5, height], [-0.5, 0.5, height], [0.0, 0.5, height],
              [0.0, -0.5, height]], 1, 1)
    p = _patches([([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]], 1, 1),
                  plate])
    return p, RayCaster(p.vertices, p.triangles)


def test_covers_average_over_the_exposed_part():
    """With ``covers`` a patch's light is the mean over its part not under a surface
    close in front of it (what the rest of the scene sees), the whole patch's otherwise,
    and when the cover is farther than ``covers`` patch sizes."""
    sun = Lamp("SUN", (1, 1, 1), 2.0, direction=(0, 0, -1))
    p, caster = _half_covered(0.01)
    whole = direct_irradiance(p, caster, [sun], samples=64)[0, 0]
    exposed = direct_irradiance(p, caster, [sun], samples=64, covers=1.0)[0, 0]
    assert whole == pytest.approx(1.0, rel=0.05)
    assert exposed == pytest.approx(2.0, rel=1e-6)
    p, caster = _half_covered(2.0)
    np.testing.assert_array_equal(direct_irradiance(p, caster, [sun], samples=64, covers=1.0),
                                  direct_irradiance(p, caster, [sun], samples=64))
    # Every point covered: the plain mean.
    cover = ([[-0.5, -0.5, 0.01], [-0.5, 0.5, 0.01], [0.5, 0.5, 0.01], [0.5, -0.5, 0.01]], 1, 1)
    q = _patches([FLOOR, cover])
    c = RayCaster(q.vertices, q.triangles)
    lamp = Lamp("POINT", (1, 1, 1), 100.0, (0, 0, 2))
    np.testing.assert_array_equal(direct_irradiance(q, c, [lamp], samples=16, covers=1.0),
                                  direct_irradiance(q, c, [lamp], samples=16))


@pytest.mark.parametrize("angle", [0.0, 0.1])
def test_daylight_suns_take_the_exposed_part_as_the_still_bake(angle):
    """A daylight frame's sun (``daylight.SunRays``) is the still bake's
    ``direct_irradiance(covers=COVER_REACH)`` on a half-covered patch, point and disc sun."""
    from radiosity_addon.core.daylight import SunRays
    from radiosity_addon.core.lamps import COVER_REACH

    p, caster = _half_covered(0.01)
    sun = Lamp("SUN", (1, 1, 1), 2.0, direction=(0.2, 0.1, -1.0), angle=angle)
    still = direct_irradiance(p, caster, [sun], samples=64, seed=3, covers=COVER_REACH)
    np.testing.assert_allclose(SunRays(p, caster, 64, seed=3).irradiance(sun), still,
                               rtol=0, atol=1e-9)
    assert still[0, 0] > direct_irradiance(p, caster, [sun], samples=64, seed=3)[0, 0]


def test_back_faces_and_empty_lamp_list(floor):
    p, caster = floor
    below = Lamp("POINT", (1, 1, 1), 100.0, (0, 0, -1))
    assert direct_irradiance(p, caster, [below]).max() == 0
    assert direct_irradiance(p, caster, []).shape == (p.n, 3)
    with pytest.raises(ValueError):
        Lamp("HEMI", (1, 1, 1), 1.0)


def test_radiance_factors_follow_cycles():
    """eval_fac = invarea / pi (Cycles 5.0 ``scene/light.cpp`` and ``kernel/light/area.h``)."""
    c = (1.0, 0.5, 0.25)
    area = Lamp("AREA", c, 8.0, shape="ELLIPSE", size=2.0, size_y=1.0)
    assert area.area == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(area.radiance(), np.multiply(c, 8.0 / (np.pi * np.pi / 2)))
    raw = Lamp("AREA", c, 8.0, size=2.0, normalize=False)
    np.testing.assert_allclose(raw.radiance(), np.multiply(c, 8.0 / np.pi))
    point = Lamp("POINT", c, 8.0, radius=0.5)
    np.testing.assert_allclose(point.radiance(), np.multiply(c, 8.0 / (4 * np.pi * 0.25 * np.pi)))
    sun = Lamp("SUN", c, 3.0, angle=0.1)
    np.testing.assert_allclose(sun.radiance(), np.multiply(c, 3.0 / (np.pi * np.sin(0.05) ** 2)))


def test_irradiance_at_points_matches_closed_form_and_shadows():
    blocker = ([[-0.1, -0.1, 1], [-0.1, 0.1, 1], [0.1, 0.1, 1], [0.1, -0.1, 1]], 1, 1)
    p = _patches([FLOOR, blocker])
    caster = RayCaster(p.vertices, p.triangles)
    pts = np.array([[0.0, 0.0, 0.0], [0.3, 0.2, 0.0], [0.3, 0.2, 0.0]])
    nrm = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, -1.0]])
    lamp = Lamp("POINT", (1, 1, 1), 100.0, (0, 0, 2))
    H = irradiance_at(pts, nrm, caster, [lamp])[:, 0]
    d2 = 0.13 + 4.0
    assert H[0] == 0 and H[2] == 0
    assert H[1] == pytest.approx(100 / (4 * np.pi) * 2 / np.sqrt(d2) / d2, rel=1e-4)


def test_annual_suns_take_the_exposed_part_as_the_still_bake():
    """The annual metrics' sun on the patches is the still bake's
    ``direct_irradiance(covers=COVER_REACH)`` too, per unit of its strength."""
    from radiosity_addon.core import annual, formfactors
    from radiosity_addon.core.lamps import COVER_REACH

    p, caster = _half_covered(0.01)
    ff = formfactors.shoot(p, 64, caster=caster)
    sun = Lamp("SUN", (1, 1, 1), 1.0, direction=(0.2, 0.1, -1.0))
    still = direct_irradiance(p, caster, [sun], samples=64, seed=3, covers=COVER_REACH)
    np.testing.assert_allclose(annual._sun_on_patches(p, ff, caster, sun, 64, 3),
                               ff.open_mean(still)[:, 0], rtol=0, atol=1e-12)
