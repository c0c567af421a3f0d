"""Ray origins and directions: rectangles found, both origin paths uniform on the patch."""

import numpy as np
import pytest

from radiosity_addon.core.patches import PatchSet
from radiosity_addon.core.sampling import RaySampler
from tools.lab.grids import patch_set, quad_grid


def _rotated(grids, seed=3):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return [(v @ q.T, t, p) for v, t, p in grids]


def _triangle_and_l_shape():
    # One triangle, and an L of three unit squares: neither is a rectangle.
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0],
                  [0, 0, 1], [2, 0, 1], [2, 1, 1], [1, 1, 1], [1, 2, 1], [0, 2, 1]], float)
    t = np.array([[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 7], [3, 7, 8]])
    return PatchSet(v, t, np.array([0, 1, 1, 1, 1]), np.full(2, 0.5), np.zeros(2))


def test_rectangles_are_found_in_any_orientation():
    grids = [quad_grid((0, 0, 0), (2, 0, 0), (0, 1, 0), 4, 2, group=2),
             quad_grid((0, 0, 1), (0, 1, 0), (1, 0, 0), 3, 3, group=3)]
    for scene in (patch_set(grids), patch_set(_rotated(grids))):
        assert RaySampler(scene, 8, np.zeros(3), 0.0).rect.all()
    assert not RaySampler(_triangle_and_l_shape(), 8, np.zeros(3), 0.0).rect.any()


@pytest.mark.parametrize("scene", [patch_set(_rotated([quad_grid((0, 0, 0), (2, 0, 0),
                                                                  (0, 1, 0), 2, 2, 2)])),
                                   _triangle_and_l_shape()], ids=["rectangle", "triangles"])
def test_origins_cover_the_patch_evenly_and_directions_are_cosine(scene):
    N = 4096
    sampler = RaySampler(scene, N, np.zeros(3), 0.0)
    shifts = np.random.default_rng(0).random((scene.n, 4))
    o, d = sampler.rays(0, scene.n, shifts)
    for p in range(scene.n):
        mine = slice(p * N, (p + 1) * N)
        # Uniform over the area: the mean point is the centroid.
        np.testing.assert_allclose(o[mine].mean(axis=0), scene.centroid[p], atol=2e-3)
        # Cosine-distributed about the normal: E[cos] = 2/3, unit length.
        cos = d[mine] @ scene.normal[p]
        assert cos.min() > 0 and cos.mean() == pytest.approx(2 / 3, abs=2e-3)
        np.testing.assert_allclose(np.linalg.norm(d[mine], axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("scene", [patch_set([quad_grid((0, 0, 0), (2, 0, 0), (0, 1, 0), 2, 1)]),
                                   _triangle_and_l_shape()], ids=["rectangles", "triangles"])
def test_a_part_of_the_rays_is_the_same_part_of_the_whole_set(scene):
    N = 1000
    sampler = RaySampler(scene, N, np.zeros(3), 1e-6)
    shifts = np.random.default_rng(1).random((scene.n, 4))
    whole = [np.array(a).reshape(scene.n, N, 3) for a in sampler.rays(0, scene.n, shifts)]
    for k0, k1 in ((0, 300), (300, 999), (999, 1000)):
        part = [np.array(a).reshape(scene.n, k1 - k0, 3)
                for a in sampler.rays(0, scene.n, shifts, None, k0, k1)]
        for got, want in zip(part, whole):
            np.testing.assert_array_equal(got, want[:, k0:k1])


def test_samplers_of_the_same_patches_share_their_tables():
    # The back-side probes, the form factors and the lamps sample the same patches:
    # the tables are built once for the same centre and lifts, and are those a fresh
    # build gives; another centre or lift builds its own.
    import gc
    import weakref

    from radiosity_addon.core import sampling

    scene = _triangle_and_l_shape()
    centre, lift = np.array([0.1, 0.2, 0.3]), np.full(5, 1e-6)
    first = RaySampler(scene, 8, centre, lift)
    second = RaySampler(scene, 64, centre.copy(), lift.copy(), 0.5)
    assert second.rect_table is first.rect_table and second.table is first.table
    fresh = vars(sampling._build_tables(scene, centre, lift))
    for name, value in fresh.items():
        got = getattr(second, name)
        for a, b in zip(*(v if isinstance(v, tuple) else (v,) for v in (got, value))):
            np.testing.assert_array_equal(a, b)
    assert RaySampler(scene, 8, centre, 2 * lift).table is not first.table
    assert RaySampler(scene, 8, centre + 1.0, lift).rect_table is not first.rect_table
    gone = weakref.ref(scene)
    del scene
    gc.collect()
    assert gone() is None and not any(e[0]() is None for e in sampling._TABLES.values())
