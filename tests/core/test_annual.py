"""Annual metrics: checked against the weather file, the sun's geometry and known answers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from radiosity_addon.core import annual, epw, formfactors, perez, sky
from radiosity_addon.core.raycast import RayCaster

from tools.lab import cornell, window_room
from tools.lab.cornell import SceneObject, grid_quad
from tools.lab.weather import synthetic_lines, write_epw

from test_epw import seville_path


@pytest.fixture(scope="module")
def seville():
    return epw.read_epw(seville_path())


def _scene(objects, rays):
    patches = cornell.to_patches(objects)
    caster = RayCaster(patches.vertices, patches.triangles)
    ff = formfactors.compute_form_factors(patches, estimator="shooting", rays_per_patch=rays,
                                          caster=caster)
    return patches, caster, ff


@pytest.fixture(scope="module")
def open_plane():
    """An unobstructed horizontal 2 x 2 m plane facing up (nothing else in the scene)."""
    v, f = grid_quad([(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0)], 4, 4)
    return _scene([SceneObject("Plane", v, f, (0.5, 0.5, 0.5))], rays=4096)


@pytest.fixture(scope="module")
def room():
    patches, caster, ff = _scene(window_room.window_room(0.5), rays=512)
    floor = np.flatnonzero(np.array([nm == "Floor" for nm in patches.names]))
    return patches, caster, ff, floor


def test_lm83_hours_are_3650_from_8_to_18(seville):
    rows = annual.lm83_hours(seville)
    assert len(rows) == 3650
    assert set(seville.hour[rows]) == set(range(9, 19))  # hours ending 9:00 .. 18:00


def test_perez_sky_integrates_to_the_file_diffuse(seville):
    c = annual.climate(seville)
    horizontal = np.pi * c.sky @ np.where(np.arange(512) >= 256, sky.horizontal_weights(), 0)
    np.testing.assert_allclose(horizontal, c.diffuse_lux, rtol=1e-9, atol=1e-9)
    assert (c.sky >= 0).all()


def test_perez_shapes_overcast_and_clear():
    from radiosity_addon.core import skydirs
    from radiosity_addon.core.sun_position import direction

    sun = np.array([direction(180.0, 40.0)] * 2)
    # Overcast (no direct): brighter at the zenith than at the horizon, as measured skies.
    # Clear (direct 800 W/m^2, diffuse 80): the brightest bin is the one around the sun.
    L = perez.sky_luminance(sun, np.array([40.0, 40.0]), np.array([0.0, 800.0]),
                            np.array([300.0, 80.0]), np.array([36000.0, 10000.0]),
                            np.array([172, 172]))
    d = skydirs.bin_directions()
    zenith, horizon = L[0][d[:, 2] > 0.9].mean(), L[0][(d[:, 2] > 0) & (d[:, 2] < 0.15)].mean()
    assert 1.5 < zenith / horizon < 4.0
    assert d[np.argmax(L[1])] @ sun[1] > 0.98
    eps, delta, cat = perez.clearness_brightness([0.0, 800.0], [300.0, 80.0], [40.0, 40.0],
                                                 [172, 172])
    assert cat[0] == 0 and cat[1] == 7  # overcast and clear categories of table 1


def test_unobstructed_plane_sees_the_file_global_horizontal(open_plane, seville):
    """Hourly illuminance = diffuse + direct normal x sin(elevation) of the file, within 2 %.

    The file's own global horizontal illuminance comes from a separate efficacy model;
    it agrees with that sum to 0.1 % over the year and within 2 % in the median hour,
    and the file's irradiances agree with this sun position within 2 % in 99 % of hours.
    """
    patches, caster, ff = open_plane
    res = annual.annual(patches, ff, caster, np.arange(patches.n), seville)
    c = annual.climate(seville)
    lit = c.global_lux > 0
    expected = c.global_lux[lit, None]
    np.testing.assert_allclose(res.lux[lit], np.broadcast_to(expected, res.lux[lit].shape),
                               rtol=0.02, atol=1.0)
    ghi_lux = seville.data["global_horizontal_illuminance"][c.hours]
    mean = res.lux.mean(axis=1)
    assert abs(mean.sum() / ghi_lux.sum() - 1) < 0.01
    on = ghi_lux > 1000
    assert np.median(np.abs(mean[on] / ghi_lux[on] - 1)) < 0.02
    d = seville.data
    ghi = d["global_horizontal_irradiance"][c.hours]
    model = (d["diffuse_horizontal_irradiance"][c.hours] + d["direct_normal_irradiance"][c.hours]
             * np.maximum(np.sin(np.radians(c.elevation)), 0))
    ok = ghi > 50
    assert np.mean(np.abs(model[ok] / ghi[ok] - 1) < 0.02) > 0.99
    assert res.sda == pytest.approx(1.0)  # far above 300 lux most of the year


def test_sun_under_an_overhang_follows_the_cutoff_angle(seville):
    """A plane at z = 0 under a roof at z = 1 that reaches 1 m south of the points' row.

    A centroid at (x, y) sees the sun exactly when its ray towards the sun meets the
    roof's height outside the roof: from the sun's direction alone.
    """
    v, f = grid_quad([(-0.25, -0.25, 0), (0.25, -0.25, 0), (0.25, 0.25, 0), (-0.25, 0.25, 0)],
                     2, 2)
    rv, rf = grid_quad([(-40, -1, 1), (-40, 40, 1), (40, 40, 1), (40, -1, 1)], 1, 1)
    patches, caster, ff = _scene([SceneObject("Sensor", v, f, (0.5, 0.5, 0.5)),
                                  SceneObject("Roof", rv, rf, (0.0, 0.0, 0.0))], rays=256)
    wp = np.flatnonzero(np.array([nm == "Sensor" for nm in patches.names]))
    res = annual.annual(patches, ff, caster, wp, seville)
    c = annual.climate(seville)
    for k, p in enumerate(wp):
        x, y, _ = patches.centroid[p]
        up = c.sun[:, 2] > 0
        t = np.divide(1.0, c.sun[:, 2], out=np.full(len(c.sun), np.inf), where=up)
        hx, hy = x + t * c.sun[:, 0], y + t * c.sun[:, 1]
        under = (np.abs(hx) <= 40) & (hy >= -1) & (hy <= 40)
        expect = up & ~under & (c.sun_lux > 0)
        seen = res.direct_sun_lux[:, k] > 0
        # Rays that graze the roof's edge may go either way: allow a handful.
        assert np.count_nonzero(seen != expect) <= 3
        assert seen.sum() > 100
        np.testing.assert_allclose(res.direct_sun_lux[seen, k],
                                   c.sun_lux[seen] * c.sun[seen, 2], rtol=1e-4)


def test_metrics_on_known_answers():
    H, m = 3650, 4
    area = np.array([1.0, 1.0, 2.0, 4.0])
    lux = np.full((H, m), 5000.0, dtype=np.float32)
    direct = np.zeros((H, m), dtype=np.float32)
    direct[:300, 3] = 2000.0  # the biggest point: 300 sunny hours
    direct[:250, 2] = 2000.0  # exactly 250 hours: not more than 250
    lux[:1825, 0] = 299.0  # half the hours below 300 -> DA 0.5, still counts
    lux[:1826, 1] = 50.0  # just over half below -> does not count
    r = annual.metrics(lux, direct, area)
    np.testing.assert_allclose(r.da, [0.5, 1 - 1826 / H, 1.0, 1.0])
    assert r.sda == pytest.approx(7.0 / 8.0)
    assert r.ase == pytest.approx(4.0 / 8.0)
    np.testing.assert_allclose(r.udi["low"], [0, 1826 / H, 0, 0])
    np.testing.assert_allclose(r.udi["high"], [1 - 1825 / H, 1 - 1826 / H, 1, 1])
    np.testing.assert_allclose(r.udi["useful"], [1825 / H, 0, 0, 0])


def test_room_metrics_are_sane_and_approximations_small(room, seville):
    patches, caster, ff, floor = room
    res = annual.annual(patches, ff, caster, floor, seville, transmittance=0.6)
    assert 0 <= res.ase <= res.sda <= 1
    assert res.ase > 0  # a south window in Seville lets the sun in
    assert (res.direct_sun_lux <= res.lux + 1e-3).all()
    y = patches.centroid[floor, 1]
    assert res.da[y < 1.5].mean() >= res.da[y > 4.5].mean()
    fine = annual.annual(patches, ff, caster, floor, seville, transmittance=0.6, cluster=1,
                         colour="rgb")
    diff = np.abs(res.lux - fine.lux).sum() / fine.lux.sum()
    assert diff < 0.01, diff
    np.testing.assert_allclose(res.direct_sun_lux, fine.direct_sun_lux)
    assert set(res.seconds) == {"climate", "sun_bins", "solve", "direct_sun", "hours",
                                "metrics"}


def test_bad_inputs_get_messages(room, seville, tmp_path):
    patches, caster, ff, floor = room
    with pytest.raises(ValueError, match="work plane is empty"):
        annual.annual(patches, ff, caster, [], seville)
    with pytest.raises(ValueError, match="is not a patch"):
        annual.annual(patches, ff, caster, [patches.n], seville)
    with pytest.raises(ValueError, match="lists a patch twice"):
        annual.annual(patches, ff, caster, [0, 0], seville)
    with pytest.raises(ValueError, match="no escape directions"):
        annual.annual(patches, dataclasses.replace(ff, sky_bins=None), caster, floor, seville)
    with pytest.raises(ValueError, match="transmittance"):
        annual.annual(patches, ff, caster, floor, seville, transmittance=0.0)
    with pytest.raises(ValueError, match=r"SEVILLA .* km from the site .* max_distance_km"):
        annual.annual(patches, ff, caster, floor, seville, site=(51.5, -0.13))  # London
    night = np.flatnonzero(seville.hour <= 4)
    with pytest.raises(ValueError, match="none of the chosen hours has daylight"):
        annual.annual(patches, ff, caster, floor, seville, hours=night)


def test_direct_light_with_the_sun_down_is_dropped_and_noted(tmp_path):
    w = epw.read_epw(write_epw(tmp_path, synthetic_lines(night_sun=True)))
    c = annual.climate(w, np.arange(8760))
    assert any("below the horizon" in n for n in c.notes)
    assert (c.sun_lux[c.elevation <= 0] == 0).all()


def test_file_without_illuminance_uses_perez_efficacies(tmp_path):
    lines = synthetic_lines()
    body = []
    for ln in lines[8:]:
        f = ln.split(",")
        f[16] = f[17] = f[18] = "999999"
        body.append(",".join(f))
    w = epw.read_epw(write_epw(tmp_path, lines[:8] + body))
    c = annual.climate(w)
    assert any("Perez (1990) luminous efficacies" in n for n in c.notes)
    k = c.diffuse_lux[c.diffuse_lux > 0] / 150.0
    assert ((k > 80) & (k < 170)).all()  # lm/W of daylight's diffuse part


def test_north_offset_turns_the_sun_and_bad_grids_are_refused(seville, room):
    hours = annual.lm83_hours(seville)[:48]
    plain = annual.climate(seville, hours)
    turned = annual.climate(seville, hours, north_offset=90.0)
    # North turned 90 degrees anticlockwise: what was at +Y (north) is now at -X.
    np.testing.assert_allclose(turned.sun[:, 0], -plain.sun[:, 1], atol=1e-12)
    np.testing.assert_allclose(turned.sun[:, 1], plain.sun[:, 0], atol=1e-12)
    patches, caster, ff, floor = room
    with pytest.raises(ValueError, match="must divide the 8 bands"):
        annual.annual(patches, ff, caster, floor, seville, sky_groups=(3, 8))
    with pytest.raises(ValueError, match="sun_bins must be"):
        annual.annual(patches, ff, caster, floor, seville, sun_bins=(0, 8))


@pytest.mark.parametrize("stop_at", ["sun positions", "daylight coefficients", "direct sun"])
def test_progress_reports_each_stage_and_may_stop_the_work(room, seville, stop_at):
    from radiosity_addon.core.solvers.base import Cancelled

    patches, caster, ff, floor = room
    seen = []

    def progress(phase, fraction):
        assert 0.0 <= fraction <= 1.0
        seen.append(phase)
        if phase == stop_at:
            raise Cancelled("stopped")

    with pytest.raises(Cancelled):
        annual.annual(patches, ff, caster, floor, seville, progress=progress)
    order = ["sun positions", "daylight coefficients", "direct sun"]
    assert [p for p in dict.fromkeys(seen)] == order[:order.index(stop_at) + 1]
