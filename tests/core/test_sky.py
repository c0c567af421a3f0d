"""Sky models per direction bin: normalisation, shape, ground."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity_addon.core import sky, skydirs


def test_horizontal_weights_sum_to_one_above_the_horizon():
    w = sky.horizontal_weights()
    assert w.sum() == pytest.approx(1.0)
    assert (w[skydirs.bin_directions()[:, 2] < 0] == 0).all()


def test_uniform_sky_gives_pi_l_on_a_horizontal_surface():
    L = np.array([0.2, 0.5, 1.0])
    np.testing.assert_allclose(sky.horizontal_irradiance(sky.uniform(L)), np.pi * L)


def test_cie_overcast_normalised_and_shaped():
    s = sky.cie_overcast(100.0)
    np.testing.assert_allclose(sky.horizontal_irradiance(s), 100.0)
    z = skydirs.bin_directions()[:, 2]
    top, low = s[z.argmax(), 0], s[(z > 0) & (z == z[z > 0].min()), 0][0]
    # Bin means of L_z (1 + 2 z) / 3 over the top and the lowest band; L_z = 9 H / (7 pi).
    lz = 9 * 100.0 / (7 * np.pi)
    assert top == pytest.approx(lz * (1 + 2 * 0.9375) / 3, rel=0.01)
    assert low == pytest.approx(lz * (1 + 2 * 0.0625) / 3, rel=0.01)
    assert (s[z < 0] == 0).all()
    np.testing.assert_allclose(s[:, 0], s[:, 2])  # white by default


def test_cie_clear_is_brightest_around_the_sun():
    sun = np.array([0.0, -np.cos(np.radians(40)), np.sin(np.radians(40))])
    s = sky.cie_clear(sun, 50.0, colour=(0.6, 0.8, 1.0))
    np.testing.assert_allclose(sky.horizontal_irradiance(s), 50.0 * np.array([0.6, 0.8, 1.0]))
    d = skydirs.bin_directions()
    assert d[s[:, 0].argmax()] @ sun > 0.95
    up = d[:, 2] > 0.3
    darkest = d[up][s[up, 0].argmin()]
    assert abs(np.degrees(np.arccos(darkest @ sun)) - 90) < 30
    assert np.isfinite(sky.cie_clear([1.0, 0.0, -0.2], 10.0)).all()  # sun below the horizon


def test_ground_fills_the_lower_hemisphere():
    g = sky.with_ground(np.zeros((skydirs.NBINS, 3)), 0.2, [100.0, 100.0, 100.0])
    z = skydirs.bin_directions()[:, 2]
    np.testing.assert_allclose(g[z < 0], 20.0 / np.pi)
    assert (g[z > 0] == 0).all()


def test_clear_day_illuminance_plausible():
    direct, diffuse = sky.clear_day_illuminance(60.0)
    assert 80_000 < direct < 110_000 and 13_000 < diffuse < 16_000
    assert sky.clear_day_illuminance(-3.0) == (0.0, 0.0)
