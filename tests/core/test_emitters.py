"""Direct light gathered from emissive patches against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity_addon.core.emitters import emitter_irradiance
from radiosity_addon.core.patches import PatchSet
from radiosity_addon.core.raycast import RayCaster

_SQUARE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)


def _scene(extra_vertices=(), extra_tris=(), radiance=(1.0, 2.0, 3.0)):
    v = np.r_[_SQUARE, _SQUARE + [0, 0, 1], np.reshape(extra_vertices, (-1, 3))]
    tris = [[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6], *extra_tris]
    tp = [0, 0, 1, 1] + [2] * len(extra_tris)
    n = max(tp) + 1
    emission = np.zeros((n, 3))
    emission[1] = radiance
    return PatchSet(v, tris, tp, np.full(n, 0.5), emission)


def test_facing_squares_irradiance():
    ps = _scene()
    H = emitter_irradiance(ps, RayCaster(ps.vertices, ps.triangles), samples=2048)
    # Patch-averaged irradiance = pi L F (receiver to emitter), F = 0.19982.
    np.testing.assert_allclose(H[0] / np.pi, 0.19982 * np.array([1, 2, 3]), rtol=0.01)
    assert (H[1] == 0).all()  # the emitter faces away from nothing it can see


def test_blocker_casts_a_shadow():
    # A 1 x 0.5 plate half-way between the squares hides half the emitter from each point.
    plate = np.array([[-1, -1, 0.5], [2, -1, 0.5], [2, 0.5, 0.5], [-1, 0.5, 0.5]], float)
    ps = _scene(plate, [[8, 10, 9], [8, 11, 10]])
    H = emitter_irradiance(ps, RayCaster(ps.vertices, ps.triangles), samples=1024)
    open_ps = _scene()
    H_open = emitter_irradiance(open_ps, RayCaster(open_ps.vertices, open_ps.triangles),
                                samples=1024)
    assert 0.05 * H_open[0, 0] < H[0, 0] < 0.6 * H_open[0, 0]
    assert np.isfinite(H).all()


def test_no_emitters_no_light():
    ps = _scene(radiance=(0, 0, 0))
    H = emitter_irradiance(ps, RayCaster(ps.vertices, ps.triangles), samples=16)
    assert (H == 0).all()


@pytest.mark.parametrize("samples", [1, 7, 64])
def test_any_sample_count(samples):
    ps = _scene()
    H = emitter_irradiance(ps, RayCaster(ps.vertices, ps.triangles), samples=samples)
    assert H.shape == (2, 3) and np.isfinite(H).all()


def test_point_version_at_the_centre():
    # Below the centre of the unit emitter at height 1: H = pi L F, F = 4 x corner factor
    # of a 0.5 x 0.5 rectangle at unit height = 0.23938.
    from radiosity_addon.core.emitters import emitter_irradiance_at

    ps = _scene()
    caster = RayCaster(ps.vertices, ps.triangles)
    pts = [[0.5, 0.5, 0.0], [5.0, 5.0, 0.0]]
    H = emitter_irradiance_at(pts, [[0, 0, 1], [0, 0, 1]], ps, caster, samples=4096)
    np.testing.assert_allclose(H[0] / np.pi, 0.23938 * np.array([1, 2, 3]), rtol=0.01)
    assert H.shape == (2, 3) and np.isfinite(H).all() and (H[1] < H[0]).all()
    dark = emitter_irradiance_at(pts, [[0, 0, -1], [0, 0, -1]], ps, caster, samples=16)
    assert (dark == 0).all()
