"""Form factors: analytic cases, closed boxes, reciprocity, occlusion, storage, memory."""

import numpy as np
import pytest

from radiosity_addon.core import skydirs
from radiosity_addon.core.formfactors import compute, shooting
from radiosity_addon.core.formfactors import (FormFactorMemoryError, apply_reciprocity,
                                              compute_form_factors, plan_storage, shoot)
from radiosity_addon.core.formfactors.quadrature import quadrature
from radiosity_addon.core.solvers.base import Cancelled
from tools.lab.grids import (CUBE_ADJACENT, CUBE_OPPOSITE, box_grids, cube_face_errors,
                             cube_scene, patch_set, quad_grid)

# Unit squares: z = 0 facing up, and the one they see.
FLOOR = quad_grid((0, 0, 0), (1, 0, 0), (0, 1, 0), 1, 1)
CEILING = quad_grid((0, 0, 1), (0, 1, 0), (1, 0, 0), 1, 1)  # faces down
WALL = quad_grid((0, 0, 0), (0, 1, 0), (0, 0, 1), 1, 1)  # x = 0, faces +x


def f01(ff):
    return float(ff.matrix.row(0)[1])


@pytest.mark.parametrize("other, exact", [(CEILING, CUBE_OPPOSITE), (WALL, CUBE_ADJACENT)])
def test_unit_squares_match_the_analytic_values(other, exact):
    scene = patch_set([FLOOR, other])
    assert f01(quadrature(scene, rule=6)) == pytest.approx(exact, rel=2e-4)
    assert f01(quadrature(scene, rule=3)) == pytest.approx(exact, rel=1e-2)
    # Shooting: within 3 standard deviations of its measured spread at 4096 rays.
    assert f01(shoot(scene, 4096, seed=3)) == pytest.approx(exact, abs=0.015)


def test_shooting_is_unbiased_and_beats_independent_sampling():
    scene = patch_set([FLOOR, CEILING])
    est = np.array([f01(shoot(scene, 1024, seed=s)) for s in range(24)])
    assert est.mean() == pytest.approx(CUBE_OPPOSITE, abs=3 * est.std() / np.sqrt(24))
    assert est.std() < np.sqrt(CUBE_OPPOSITE * (1 - CUBE_OPPOSITE) / 1024)


def test_a_patch_inside_a_closed_box_sums_to_one():
    cube = cube_scene(4)
    ff = shoot(cube, 256)
    np.testing.assert_allclose(ff.row_sums(), 1.0, atol=1e-6)
    assert ff.sky.max() == 0 and ff.stats["back_hits"] == 0
    assert np.allclose(ff.matrix.diagonal(), 0)
    np.testing.assert_allclose(quadrature(cube).row_sums(), 1.0, atol=1e-4)


def test_no_leaks_or_self_hits_far_from_the_origin_and_at_large_scale():
    far = cube_scene(3, side=1000.0, offset=(1e6, -3e6, 2e5))
    ff = shoot(far, 512)
    np.testing.assert_allclose(ff.row_sums(), 1.0, atol=1e-6)
    small = cube_scene(3, side=1e-3, offset=(10.0, 10.0, 10.0))
    np.testing.assert_allclose(shoot(small, 512).row_sums(), 1.0, atol=1e-6)
    # Edges along no axis: a rotated cube.
    q, _ = np.linalg.qr(np.random.default_rng(7).normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    cube = cube_scene(4)
    tilted = patch_set([(cube.vertices @ q.T, cube.triangles, cube.tri_patch)])
    ff = shoot(tilted, 512)
    np.testing.assert_allclose(ff.row_sums(), 1.0, atol=1e-6)
    assert ff.stats["back_hits"] == 0


def test_cube_face_factors_match_the_analytic_values():
    cube = cube_scene(4)
    err = cube_face_errors(cube, quadrature(cube))
    assert max(err[k] for k in ("row_sum_err", "opposite_err", "adjacent_err")) < 2e-4
    err = cube_face_errors(cube, shoot(cube, 1000))
    assert err["row_sum_err"] < 1e-6 and max(err["opposite_err"], err["adjacent_err"]) < 0.02


def test_reciprocity():
    scene = patch_set([quad_grid((0, 0, 0), (2, 0, 0), (0, 1, 0), 2, 1),
                       quad_grid((0, 0, 0.5), (0, 1, 0), (1, 0, 0), 1, 1),
                       quad_grid((0, 0, 0), (0, 1, 0), (0, 0, 1), 1, 2)])
    A = scene.area
    K = A[:, None] * quadrature(scene, rule=6).matrix.to_dense()
    np.testing.assert_allclose(K, K.T, rtol=2e-3, atol=1e-6)
    ff = shoot(scene, 2000)
    for sym in (apply_reciprocity(ff, A),
                compute_form_factors(scene, estimator="shooting", rays_per_patch=2000,
                                     reciprocity=True, storage="csr")):
        K = A[:, None] * sym.matrix.to_dense()
        np.testing.assert_allclose(K, K.T, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(sym.row_sums(), ff.row_sums(), atol=1e-5)
        np.testing.assert_allclose(sym.sky, ff.sky)


def test_a_blocker_removes_exactly_what_it_hides():
    # The ceiling is two halves; a blocker just below covers the x < 1/2 half.
    halves = quad_grid((0, 0, 1), (0, 1, 0), (1, 0, 0), 1, 2)
    open_scene = patch_set([FLOOR, halves])
    # Just below the ceiling, a blocker to x = 0.502 hides x < 1/2 from all the floor.
    blocker = quad_grid((-0.1, -0.1, 0.999), (0, 1.2, 0), (0.602, 0, 0), 1, 1)
    blocked_scene = patch_set([FLOOR, halves, blocker])
    for estimate in (lambda s: quadrature(s, rule=6), lambda s: shoot(s, 8192, seed=1)):
        before = estimate(open_scene).matrix.row(0)
        after = estimate(blocked_scene).matrix.row(0)
        # Symmetric halves (shooting estimates each within about 3% at 8192 rays).
        assert before[1] == pytest.approx(before[2], rel=0.08)
        assert after[1] == 0.0  # the hidden half
        assert after[2] == pytest.approx(before[2], rel=0.01)  # its edge clips a sliver
        assert after[1] + after[2] == pytest.approx(0.5 * CUBE_OPPOSITE, rel=0.05)


@pytest.mark.parametrize("storage", ["dense", "csr"])
def test_rays_starting_inside_a_closed_object_are_dropped(storage):
    # A closed 2 x 1 x 1 room whose floor is two patches; a box without a bottom (the
    # floor closes it) stands on floor patch 0 (x < 1) and covers 0.3 of it.
    not_floor = lambda grids: [g for g in grids if not np.allclose(g[0][:, 2], 0)]  # noqa: E731
    walls = not_floor(box_grids((0, 0, 0), (2, 1, 1), 1))
    floor = quad_grid((0, 0, 0), (2, 0, 0), (0, 1, 0), 2, 1)
    box = not_floor(box_grids((0.2, 0.25, 0.0), (0.8, 0.75, 0.4), 1, inward=False))
    scene = patch_set([floor] + walls + box)
    ff = shoot(scene, 4096, seed=1, storage=storage)
    assert ff.open[0] == pytest.approx(0.7, abs=0.01)
    assert (ff.open[1:] == 1).all()
    # Every row, the covered patch's too, is a whole view of a closed room.
    np.testing.assert_allclose(ff.row_sums(), 1.0, atol=1e-6)
    assert ff.stats["back_hits"] == 0
    assert ff.stats["dropped"] == pytest.approx(0.3 / scene.n, abs=0.01 / scene.n)
    # Reciprocity weighs the covered patch by its open area.
    rec = apply_reciprocity(ff, scene.area)
    np.testing.assert_allclose(rec.row_sums(), 1.0, atol=1e-5)


def test_the_three_counting_routes_agree(monkeypatch):
    # Pair table, every ray tested, and sorted keys: the same counts, back hits and
    # dropped rays (a box on the floor, a one-sided plate over it).
    not_floor = lambda grids: [g for g in grids if not np.allclose(g[0][:, 2], 0)]  # noqa: E731
    scene = patch_set([quad_grid((0, 0, 0), (2, 0, 0), (0, 1, 0), 4, 2)]
                      + not_floor(box_grids((0, 0, 0), (2, 1, 1), 1))
                      + not_floor(box_grids((0.2, 0.25, 0.0), (0.8, 0.75, 0.4), 1, inward=False))
                      + [quad_grid((1.2, 0.2, 0.5), (0.5, 0, 0), (0, 0.5, 0), 1, 1)])
    init = shooting._Shooter.__init__
    runs = {}
    for route in ("pair", "every ray", "sorted"):
        def patched(self, *args, route=route):
            init(self, *args)
            self.pair_table = route == "pair"
            self.dense_keys = route != "sorted"
        monkeypatch.setattr(shooting._Shooter, "__init__", patched)
        runs[route] = shoot(scene, 512, seed=5)
    for route in ("every ray", "sorted"):
        np.testing.assert_array_equal(runs[route].matrix.to_dense(),
                                      runs["pair"].matrix.to_dense())
        np.testing.assert_array_equal(runs[route].open, runs["pair"].open)
        assert runs[route].stats["back_hits"] == runs["pair"].stats["back_hits"] > 0
    assert runs["pair"].stats["dropped"] > 0


def test_the_back_of_an_open_plate_still_absorbs():
    # A one-sided plate facing up hangs over the floor: rays from the floor that meet
    # its back side are absorbed (they did not start inside anything).
    plate = quad_grid((0.25, 0.25, 0.3), (0.5, 0, 0), (0, 0.5, 0), 1, 1)
    ff = shoot(patch_set([FLOOR, plate]), 2048, seed=0)
    assert ff.open[0] == 1 and ff.stats["back_hits"] > 0
    assert ff.row_sums()[0] + ff.sky[0] < 0.9


def test_sparse_and_dense_storage_give_the_same_products():
    cube = cube_scene(5)
    dense = shoot(cube, 300, seed=2, storage="dense")
    csr = shoot(cube, 300, seed=2, storage="csr")
    assert csr.matrix.storage == "csr" and csr.stats["storage"] == "csr"
    np.testing.assert_array_equal(csr.matrix.to_dense(), dense.matrix.to_dense())
    x = np.random.default_rng(0).random((cube.n, 3))
    np.testing.assert_allclose(csr.matmul(x), dense.matmul(x), rtol=1e-5)
    np.testing.assert_allclose(csr.row_sums(), dense.row_sums(), rtol=1e-6)
    np.testing.assert_array_equal(csr.sky_bins.to_dense(), dense.sky_bins)
    assert csr.stats["density"] == pytest.approx(dense.stats["density"])


@pytest.mark.parametrize("rays", [16, 300])  # 16 rays for 150 patches: keys are sorted
def test_counting_routes_and_storages_agree(rays):
    cube = cube_scene(5)
    runs = [shoot(cube, rays, seed=4, storage=s) for s in ("dense", "csr")]
    np.testing.assert_array_equal(runs[0].matrix.to_dense(), runs[1].matrix.to_dense())
    np.testing.assert_allclose(runs[0].row_sums(), 1.0, atol=1e-6)
    assert runs[0].stats["density"] == pytest.approx(runs[1].stats["density"])


@pytest.mark.parametrize("estimate", [lambda s: shoot(s, 1024), quadrature])
def test_sky_is_split_by_direction_bins(estimate):
    ff = estimate(patch_set([FLOOR, CEILING]))
    np.testing.assert_allclose(ff.sky_bins.sum(axis=1), ff.sky, rtol=1e-5)
    assert ff.sky[0] == pytest.approx(1 - CUBE_OPPOSITE, abs=0.02)
    up = skydirs.bin_directions()[:, 2] > 0
    assert ff.sky_bins[0, ~up].sum() == 0 and ff.sky_bins[1, up].sum() == 0
    closed = estimate(cube_scene(2))
    assert closed.sky.max() == 0 and closed.sky_bins.max() == 0


def test_memory_refusal_comes_before_any_allocation(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("computed despite the memory budget")

    monkeypatch.setattr(compute, "shoot", boom)
    cube = cube_scene(4)
    with pytest.raises(FormFactorMemoryError, match="fewer patches.*memory budget"):
        compute_form_factors(cube, estimator="shooting", storage="dense", memory_budget=1000)
    with pytest.raises(FormFactorMemoryError, match="sparse storage"):
        plan_storage(200_000, 256, storage="dense", memory_budget=2 ** 31)
    assert issubclass(FormFactorMemoryError, MemoryError)


@pytest.mark.parametrize("kw", [dict(storage="dense"), dict(storage="csr"),
                                dict(storage="csr", reciprocity=True),
                                dict(storage="dense", reciprocity=True)])
def test_memory_estimate_bounds_the_peak(kw):
    import tracemalloc

    cube = cube_scene(16)  # 1536 patches, 64 rays each: sparse rows
    tracemalloc.start()
    try:
        ff = compute_form_factors(cube, estimator="shooting", rays_per_patch=64, **kw)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert ff.stats["bytes"] < peak <= ff.stats["estimated_bytes"]


def test_storage_and_estimator_choice():
    assert plan_storage(1000, 256)[0] == "dense"
    assert plan_storage(50_000, 256)[0] == "csr"
    assert plan_storage(50_000, 256, memory_budget=2 ** 40, storage="dense")[0] == "dense"
    assert compute_form_factors(cube_scene(3)).estimator == "quadrature"
    ff = compute_form_factors(cube_scene(8), rays_per_patch=64)
    assert ff.estimator == "shooting" and ff.stats["storage"] == "dense"
    assert {"estimator_reason", "storage_reason", "estimated_bytes"} <= set(ff.stats)


def test_progress_reaches_one_and_cancel_propagates():
    cube = cube_scene(8)
    seen = []
    shoot(cube, 1024, progress=seen.append)
    assert len(seen) > 1 and seen[-1] == 1.0 and seen == sorted(seen)

    def cancel(fraction):
        raise Cancelled()

    with pytest.raises(Cancelled):
        shoot(cube, 1024, progress=cancel)
    with pytest.raises(Cancelled):
        quadrature(cube_scene(3), progress=cancel)


def test_rejects_bad_arguments():
    scene = patch_set([FLOOR, CEILING])
    with pytest.raises(ValueError):
        shoot(scene, 0)
    with pytest.raises(ValueError):
        compute_form_factors(scene, estimator="magic")
    with pytest.raises(ValueError):
        compute_form_factors(scene, estimator="quadrature", storage="csr")


def test_a_far_room_with_a_speck_at_the_origin_is_the_room_alone():
    # Ray offsets follow the local geometry: a forgotten 1 cm plane at the world origin
    # does not lift the rays of a room 1e6 m away off its walls (a black bake).
    lo = np.array([1e6, 1e6, 1e6])
    room = box_grids(lo, lo + [4, 3, 2.5], 3)
    speck = quad_grid((0, 0, 0), (0.01, 0, 0), (0, 0.01, 0), 1, 1)
    alone, with_speck = patch_set(room), patch_set(room + [speck])
    n = alone.n
    for estimate in (lambda s: shoot(s, 1024, seed=2), quadrature):
        a, b = estimate(alone), estimate(with_speck)
        np.testing.assert_allclose(b.row_sums()[:n], 1.0, atol=1e-4)
        # Within the shooting noise at 1024 rays (the same rays: in practice equal).
        np.testing.assert_allclose(b.matrix.to_dense()[:n, :n], a.matrix.to_dense(),
                                   atol=0.01)
        assert np.isfinite(b.matrix.to_dense()).all() and np.isfinite(b.sky).all()


@pytest.mark.parametrize("storage", ["dense", "csr"])
def test_a_patch_with_more_rays_than_a_batch_is_shot_in_parts(monkeypatch, storage):
    # Rectangles and a patch of two triangles that is no rectangle (a kite), a box on
    # the floor (dropped rays) and a one-sided plate (back hits): batches of 1000 rays
    # cut each patch's 4096 into parts, with the very same counts as whole patches.
    not_floor = lambda grids: [g for g in grids if not np.allclose(g[0][:, 2], 0)]  # noqa: E731
    kite = (np.array([[1.2, 0.2, 0.6], [1.7, 0.2, 0.6], [1.9, 0.9, 0.6], [1.2, 0.5, 0.6]]),
            np.array([[0, 1, 2], [0, 2, 3]]), np.array([0, 0]))
    scene = patch_set([quad_grid((0, 0, 0), (2, 0, 0), (0, 1, 0), 2, 1)]
                      + not_floor(box_grids((0, 0, 0), (2, 1, 1), 1))
                      + not_floor(box_grids((0.2, 0.25, 0.0), (0.8, 0.75, 0.4), 1, inward=False))
                      + [kite])
    whole = shoot(scene, 4096, seed=5, storage=storage)
    monkeypatch.setattr(shooting, "BATCH_RAYS", 1000)
    seen = []
    parts = shoot(scene, 4096, seed=5, storage=storage, progress=seen.append)
    assert len(seen) == 5 * scene.n and seen == sorted(seen) and seen[-1] == 1.0
    np.testing.assert_array_equal(parts.matrix.to_dense(), whole.matrix.to_dense())
    to_dense = (lambda b: b.to_dense()) if storage == "csr" else np.asarray
    np.testing.assert_array_equal(to_dense(parts.sky_bins), to_dense(whole.sky_bins))
    np.testing.assert_array_equal(parts.open, whole.open)
    assert parts.open.min() < 1 and parts.stats["back_hits"] == whole.stats["back_hits"] > 0
    assert parts.stats["density"] == whole.stats["density"]


def test_the_memory_estimate_holds_for_any_ray_count(monkeypatch):
    # 1600 patches x 10^7 rays: refused before anything is allocated, naming the rays.
    def boom(*a, **k):
        raise AssertionError("computed despite the memory budget")

    monkeypatch.setattr(compute, "shoot", boom)
    with pytest.raises(FormFactorMemoryError, match="shoot fewer rays per patch"):
        compute_form_factors(patch_set([quad_grid((0, 0, 0), (1, 0, 0), (0, 1, 0), 40, 40)]),
                             estimator="shooting", rays_per_patch=10_000_000,
                             memory_budget=512 * 2 ** 20)
    monkeypatch.undo()
    # More rays per patch than a batch holds: the peak stays within the estimate.
    import tracemalloc

    scene = patch_set([FLOOR, CEILING])
    tracemalloc.start()
    try:
        ff = compute_form_factors(scene, estimator="shooting", rays_per_patch=300_000)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= ff.stats["estimated_bytes"]
    assert f01(ff) == pytest.approx(CUBE_OPPOSITE, abs=0.002)


def _digest(ff):
    """sha256 (first 16 hex digits) of a shooting result's matrix, sky bins and open."""
    import hashlib
    h = hashlib.sha256()
    for part in (ff.matrix, ff.sky_bins):
        arrays = ([part.indptr, part.indices, part.data] if hasattr(part, "indptr")
                  else [getattr(part, "array", part)])
        for a in arrays:
            h.update(np.ascontiguousarray(a).tobytes())
    h.update(np.asarray(ff.sky).tobytes())
    h.update(np.asarray(ff.open).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize("k, storage, digest", [
    (2, "csr", "e54b5c2e1fbe1c93"), (2, "dense", "9feb98ccf839df9a"),
    (4, "csr", "a51e397510d8528c")])
def test_the_furnished_room_matrices_are_those_of_the_reference_code(k, storage, digest):
    # Performance work on the shooter must not move a single ray: these digests are
    # those of the code merged at eefee5d (2880 and 11 520 patches, 256 rays), on this
    # machine's embreex. A mismatch means an entry changed (or another Embree build).
    from tools.lab.scale_scenes import furnished_room
    patches, _, _ = furnished_room(k)
    assert _digest(shoot(patches, 256, storage=storage)) == digest


def test_the_ranks_route_gives_the_columns_routes_matrix(monkeypatch):
    # Beyond 65 533 patches the rows are sorted by the ranks of their columns among the
    # batch's: forced on the 11 520-patch room, the matrix is the reference's.
    from tools.lab.scale_scenes import furnished_room
    monkeypatch.setattr(shooting, "_CODES", 0)
    patches, _, _ = furnished_room(4)
    assert _digest(shoot(patches, 256, storage="csr")) == "a51e397510d8528c"


@pytest.mark.parametrize("k, storage, codes, digest", [
    (2, "dense", shooting._CODES, "9feb98ccf839df9a"), (4, "csr", 0, "a51e397510d8528c")])
def test_tracing_by_direction_gives_the_reference_matrices(monkeypatch, k, storage, codes,
                                                           digest):
    # Large scenes trace each batch's rays in order of direction: forced on the small
    # rooms (and with the ranks route of the largest ones), not one ray moves.
    from tools.lab.scale_scenes import furnished_room
    monkeypatch.setattr(shooting, "_ORDER_TRIANGLES", 0)
    monkeypatch.setattr(shooting, "_CODES", codes)
    patches, _, _ = furnished_room(k)
    assert _digest(shoot(patches, 256, storage=storage)) == digest
