"""Daylight frames: sky through escape directions, sun by shadow rays, block vs sequential."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity_addon.core import daylight, formfactors, pipeline, sky
from radiosity_addon.core.skydirs import NBINS
from radiosity_addon.core.lamps import Lamp
from radiosity_addon.core.raycast import RayCaster
from tools.lab import cornell, window_room


def _setup(objects, rays=256):
    patches = cornell.to_patches(objects)
    caster = RayCaster(patches.vertices, patches.triangles)
    ff = formfactors.shoot(patches, rays, caster=caster)
    return patches, caster, ff


@pytest.fixture(scope="module")
def room():
    return _setup(window_room.window_room(patch_size=0.5))


def _sun(elevation_deg, azimuth_deg=180.0, strength=100.0):
    from radiosity_addon.core.sun_position import direction

    return Lamp(kind="SUN", color=(1, 1, 1), power=strength,
                direction=-direction(azimuth_deg, elevation_deg))


def test_unobstructed_floor_has_daylight_factor_100_and_cosine_sun():
    floor = [o for o in window_room.window_room(patch_size=0.5) if o.name == "Floor"]
    patches, caster, ff = _setup(floor, rays=512)
    solver = daylight.FrameSolver(patches, ff, caster, method="direct")
    df = solver.daylight_factor()
    np.testing.assert_allclose(df, 100.0, rtol=0.02)
    res = solver.solve([pipeline.Light([_sun(30.0)])])
    np.testing.assert_allclose(res.irradiance[0], 50.0, rtol=1e-6)  # 100 sin 30
    np.testing.assert_allclose(res.lux[0], 683 * 50.0, rtol=1e-6)


def test_room_daylight_factor_falls_with_depth(room):
    patches, caster, ff = room
    df = daylight.FrameSolver(patches, ff, caster, method="direct").daylight_factor()
    floor = np.array([nm == "Floor" for nm in patches.names])
    y = patches.centroid[floor, 1]
    near, far = df[floor][y < 1.5].mean(), df[floor][y > 4.5].mean()
    assert 0.5 < far < near < 30.0
    assert (df >= 0).all()


def test_sun_through_the_window_lights_a_patch_of_floor(room):
    patches, caster, ff = room
    solver = daylight.FrameSolver(patches, ff, caster, method="direct")
    res = solver.solve([pipeline.Light([_sun(35.0)]),
                        pipeline.Light(sky=sky.cie_overcast(100.0))])
    floor = np.array([nm == "Floor" for nm in patches.names])
    sunlit = res.lux[0][floor]
    # A 2 x 1.5 m window in a 4 x 6 m floor: a sunlit spot, the rest in shade.
    lit = sunlit > 0.5 * 683 * 100 * np.sin(np.radians(35))
    assert 0 < lit.sum() < 0.4 * floor.sum()
    assert (res.radiance >= 0).all() and np.isfinite(res.radiance).all()


def test_block_and_sequential_solves_agree(room):
    patches, caster, ff = room
    lights = [pipeline.Light([_sun(e)], sky=sky.cie_clear(
        -_sun(e).direction, 20.0)) for e in (10.0, 30.0, 50.0)]
    block = daylight.FrameSolver(patches, ff, caster, method="direct").solve(lights)
    seq = daylight.FrameSolver(patches, ff, caster, method="gauss_seidel",
                               tol=1e-9).solve(lights, mode="sequential")
    np.testing.assert_allclose(seq.radiance, block.radiance, rtol=1e-5,
                               atol=1e-7 * block.radiance.max())
    assert len(block.solves) == 1 and len(seq.solves) == 3
    # Warm starts: later frames need fewer sweeps than the first.
    assert seq.solves[2]["iterations"] <= seq.solves[0]["iterations"]


def test_a_scaled_light_starts_from_the_solved_one(room):
    """The start E + c (B1_k - E_k): for a light that is a solved one at half the
    strength it is that light's solution halved, so CG has nothing left to do; the
    solution is the one a solve from E finds."""
    patches, caster, ff = room
    overcast = sky.cie_overcast(30.0)
    full = pipeline.Light([_sun(30.0, strength=100.0)], sky=overcast)
    half = pipeline.Light([_sun(30.0, strength=50.0)], sky=0.5 * overcast)
    solver = daylight.FrameSolver(patches, ff, caster, method="cg", tol=1e-6)
    res = solver.solve([full, half], mode="sequential")
    assert [sv["start"] for sv in res.solves] == ["emission", "solved lights"]
    alone = daylight.FrameSolver(patches, ff, caster, method="cg", tol=1e-6).solve(
        [half], mode="sequential")
    assert alone.solves[0]["start"] == "emission" and alone.solves[0]["iterations"] > 2
    assert res.solves[1]["iterations"] <= 1
    np.testing.assert_allclose(res.radiance[1], alone.radiance[0], rtol=0,
                               atol=1e-5 * alone.radiance[0].max())


def test_a_moving_sun_starts_from_the_frame_before(room):
    """Frames of a moving sun start from their emission plus the interreflected
    light of the frame that fits best: fewer iterations than from E, same solution."""
    patches, caster, ff = room
    lights = [pipeline.Light([_sun(e, azimuth_deg=a)], sky=sky.cie_clear(
        -_sun(e, azimuth_deg=a).direction, 20.0)) for e, a in ((30.0, 150.0), (33.0, 160.0),
                                                               (35.0, 170.0))]
    solver = daylight.FrameSolver(patches, ff, caster, method="cg", tol=1e-6)
    res = solver.solve(lights, mode="sequential")
    cold = [daylight.FrameSolver(patches, ff, caster, method="cg", tol=1e-6).solve(
        [lt], mode="sequential") for lt in lights]
    assert [sv["start"] for sv in res.solves] == ["emission"] + ["solved lights"] * 2
    for k in (1, 2):
        assert res.solves[k]["iterations"] < cold[k].solves[0]["iterations"]
        np.testing.assert_allclose(res.radiance[k], cold[k].radiance[0], rtol=0,
                                   atol=1e-5 * cold[k].radiance[0].max())


def test_solved_lights_start_has_the_bounce_of_the_miss_as_residual():
    """x0 = E + c (B1_k - E_k) has the residual rho F (E - c E_k), with k the kept
    light that fits best and c the ratio of the powers; the last ones are kept."""
    from radiosity_addon.core.system import RadiositySystem

    rng = np.random.default_rng(2)
    n = 60
    F = rng.random((n, n))
    F *= 0.9 / F.sum(axis=1, keepdims=True)
    rho = rng.uniform(0.2, 0.8, (n, 3))
    area = rng.uniform(0.5, 1.5, n)
    G = [np.eye(n) - rho[:, c, None] * F for c in range(3)]

    def solved(E):
        return np.stack([np.linalg.solve(G[c], E[:, c]) for c in range(3)], axis=1)

    kept = daylight.SolvedLights(area)
    assert kept.start(np.ones((n, 3))) is None  # nothing kept
    lights = rng.random((daylight._KEEP_SOLVED + 3, n, 3))
    for E in lights:
        kept.add(E, solved(E))
    assert len(kept) == daylight._KEEP_SOLVED
    E = 2.0 * lights[-2] + 0.01 * rng.random((n, 3))
    k, c, miss = kept.fit(E)
    assert k == daylight._KEEP_SOLVED - 2 and miss < 1e-3
    np.testing.assert_allclose(c, (area @ E) / (area @ lights[-2]))
    x0 = kept.start(E)
    system = RadiositySystem(F, rho, E, area)
    np.testing.assert_allclose(system.residual(x0), rho * (F @ (E - c * lights[-2])),
                               atol=1e-5)
    dark = np.zeros((n, 3))  # no power: every c is 0, nothing to start from
    dark[0], dark[1] = area[1], -area[0]
    assert kept.fit(dark)[2] == 1.0 and kept.start(dark) is None
    assert kept.start(np.zeros((n, 3))) is None


def test_non_uniform_sky_needs_escape_directions(room):
    patches, caster, ff = room
    bare = formfactors.FormFactors(ff.matrix, ff.sky, ff.rays_per_patch)
    with pytest.raises(ValueError, match="sky_bins"):
        pipeline.sky_irradiance(bare, sky.cie_overcast(1.0))
    np.testing.assert_allclose(pipeline.sky_irradiance(bare, sky.uniform([1, 1, 1]))[:, 0],
                               np.pi * ff.sky)


def test_plane_stats_area_weighted():
    s = daylight.plane_stats([1.0, 3.0], np.array([3.0, 1.0]))
    assert s == {"min": 1.0, "mean": 1.5, "max": 3.0}


def test_false_colour_scale_and_legend(tmp_path):
    from radiosity_addon.core import falsecolour
    from tools.lab.png_reader import read_png

    c = falsecolour.srgb([0.0, 50.0, 100.0, 1e9], 0.0, 100.0)
    np.testing.assert_allclose(c[0], falsecolour._SCALE[0] / 255)
    np.testing.assert_allclose(c[2], c[3])  # clipped above hi
    lin = falsecolour.colours([10.0, 1000.0], 10.0, 1000.0, log=True)
    assert (lin >= 0).all() and (lin <= 1).all() and lin[0, 2] > lin[0, 0]
    assert list(falsecolour.ticks(10.0, 1000.0, log=True)) == [10, 20, 50, 100, 200, 500, 1000]
    path = tmp_path / "legend.png"
    falsecolour.save_legend(path, 10.0, 1000.0, title="lux", log=True)
    img = read_png(path)
    assert img.shape[:2] == (360, 120)
    assert len(np.unique(img[40:340, 20, :3].reshape(-1, 3), axis=0)) > 50  # a smooth bar


def test_frame_cache_merges_chunks_and_drops_other_keys(tmp_path):
    import threading

    from radiosity_addon.core import frame_cache

    path = tmp_path / "anim.npz"
    values = {f: np.full((4, 3), float(f)) for f in range(1, 9)}

    def chunk(a, b, key="k"):
        fr = list(range(a, b + 1))
        frame_cache.store(path, {"key": key}, fr, {"radiance": [values[f] for f in fr]},
                          static={"df": np.arange(4.0)})

    threads = [threading.Thread(target=chunk, args=ab) for ab in ((1, 3), (4, 6), (7, 8))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    res = frame_cache.load(path)
    assert list(res.frames) == list(range(1, 9))
    for f in range(1, 9):
        np.testing.assert_array_equal(res.arrays["radiance"][res.index(f)], values[f])
    np.testing.assert_array_equal(res.static["df"], np.arange(4.0))
    assert res.index(42) is None
    assert not [p for p in tmp_path.iterdir() if p.name != "anim.npz"]  # no lock, no temp
    chunk(2, 2, key="other scene")
    assert list(frame_cache.load(path).frames) == [2]


def test_a_failing_frame_is_skipped_and_reported(room):
    patches, caster, ff = room
    bad = np.full((sky.skydirs.NBINS, 3), np.nan)
    lights = [pipeline.Light(sky=sky.cie_overcast(10.0)), pipeline.Light(sky=bad),
              pipeline.Light(sky=sky.cie_overcast(20.0))]
    solver = daylight.FrameSolver(patches, ff, caster, method="direct")
    with pytest.raises(ValueError, match="non-finite"):
        solver.solve(lights)
    res = solver.solve(lights, skip_failed=True)
    assert res.solved == [0, 2] and list(res.failed) == [1]
    np.testing.assert_allclose(res.radiance[1], 2 * res.radiance[0], rtol=1e-9)


def test_clear_day_lights_follow_the_sun():
    import datetime as dt

    tz = dt.timezone(dt.timedelta(hours=2))
    times = [dt.datetime(2024, 10, 15, h, tzinfo=tz) for h in (4, 10, 14)]
    night, morning, noon = daylight.clear_day(48.0, 2.0, times)
    assert night.lamps == [] and night.sky is None
    for light in (morning, noon):
        (sun,) = light.lamps
        assert sun.kind == "SUN" and sun.direction[2] < 0
        assert sky.horizontal_irradiance(light.sky)[0] > 0
    assert noon.lamps[0].power > morning.lamps[0].power


def test_average_daylight_factor_agrees_with_the_bre_formula(room):
    # BRE (Littlefair 1988) average daylight factor: DF = T W theta / (A (1 - R^2)), T = 1
    # (an open window), W its area, theta = 90 degrees of visible sky, A the room's total
    # surface area and R its area-weighted mean reflectance (luminance).
    patches, caster, ff = room
    df = daylight.FrameSolver(patches, ff, caster, method="direct").daylight_factor()
    area = patches.area.sum()
    R = patches.area @ (patches.rho @ daylight.LUMA) / area
    bre = 1.0 * 3.0 * 90.0 / (area * (1 - R * R))
    floor = np.array([nm == "Floor" for nm in patches.names])
    mean_floor = patches.area[floor] @ df[floor] / patches.area[floor].sum()
    assert mean_floor == pytest.approx(bre, rel=0.1)


def test_sky_irradiance_is_the_same_from_sparse_escape_bins(room):
    from radiosity_addon.core.sparse import CSRMatrix

    patches, caster, ff = room
    sparse = formfactors.FormFactors(ff.matrix, ff.sky, ff.rays_per_patch,
                                     sky_bins=CSRMatrix.from_dense(np.asarray(ff.sky_bins)))
    L = sky.cie_clear([0.3, -0.5, 0.8], 40.0)
    np.testing.assert_allclose(pipeline.sky_irradiance(sparse, L),
                               pipeline.sky_irradiance(ff, L), rtol=1e-5, atol=1e-9)


def test_viewport_legend_layout_spans_the_scale_with_labelled_ticks():
    from radiosity_addon.core import falsecolour

    quads, labels = falsecolour.legend_layout(10.0, 100000.0, title="lx", log=True,
                                              origin=(20, 30), size=(24, 200), steps=16)
    assert len(quads) == 16
    assert quads[0][0][1] == 30 and quads[-1][0][3] == 230
    np.testing.assert_allclose(quads[0][1], falsecolour.srgb(10.0 ** 1.125, 10, 1e5, log=True),
                               atol=1e-9)
    texts = [t for _, _, t in labels]
    assert texts[-1] == "lx" and "10" in texts and "100000" in texts
    ys = [y for _, y, t in labels if t == "10"] + [y for _, y, t in labels if t == "100000"]
    assert ys == [30, 230]


def test_kept_sun_rays_give_the_still_bakes_sun(room):
    """The frames' sun (points kept, only the facing patches traced) is
    ``lamps.direct_irradiance`` of the same points, for any sun direction."""
    from radiosity_addon.core.lamps import direct_irradiance

    patches, caster, ff = room
    rays = daylight.SunRays(patches, caster, 32, seed=3)
    for elevation, azimuth in ((35.0, 180.0), (10.0, 250.0), (60.0, 120.0)):
        sun = _sun(elevation, azimuth)
        np.testing.assert_allclose(rays.irradiance(sun),
                                   direct_irradiance(patches, caster, [sun], samples=32, seed=3),
                                   rtol=0, atol=1e-9)
    solver = daylight.FrameSolver(patches, ff, caster, method="direct", samples=32, seed=3)
    light = pipeline.Light([_sun(35.0)], sky.cie_overcast(10.0))
    em = solver.emission(light)
    still = pipeline.emission(patches, ff, caster, light, samples=32, seed=3)
    np.testing.assert_allclose(em.direct, still.direct, rtol=0, atol=1e-9)


def test_blocked_gather_product_equals_one_pass():
    """``GatherMatrix.irradiance`` by blocks of rows: empty rows, rows across blocks."""
    rng = np.random.default_rng(0)
    m, n = 3000, 200
    lengths = rng.integers(0, 300, m)
    lengths[[0, 5, m - 1]] = 0
    indptr = np.r_[0, np.cumsum(lengths)]
    column = rng.integers(0, n + 16, indptr[-1]).astype(np.int32)
    weight = rng.random(indptr[-1]).astype(np.float32)
    g = pipeline.GatherMatrix(m, n, indptr, column, weight, 64)
    B, L = rng.random((n, 3)), rng.random(3)
    H = g.irradiance(B, L)
    table = np.zeros((3, n + NBINS))
    table[:, :n], table[:, n:] = B.T, L[:, None]
    rows = np.repeat(np.arange(m), lengths)
    expect = np.stack([np.bincount(rows, weight * table[c, column], minlength=m)
                       for c in range(3)], axis=1)
    np.testing.assert_allclose(H, expect, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("mode", ["block", "sequential"])
def test_a_solve_stops_when_progress_raises(room, mode):
    from radiosity_addon.core.solvers.base import Cancelled

    patches, caster, ff = room
    solver = daylight.FrameSolver(patches, ff, caster, method="cg", tol=1e-6)
    calls = []

    def progress(fraction):
        calls.append(fraction)
        if len(calls) > 3:  # inside the solve: after the frames' light
            raise Cancelled("stopped")

    lights = [pipeline.Light([_sun(35.0)]), pipeline.Light([_sun(20.0)])]
    with pytest.raises(Cancelled):
        solver.solve(lights, mode, progress=progress)
    assert all(0.0 <= f <= 1.0 for f in calls)


def test_kept_sun_rays_give_the_still_bakes_disc_sun(room):
    """A disc sun (Blender's default 0.526 degrees, and a wide one): the kept points
    and disc offsets, turned to each frame's sun, give ``direct_irradiance``'s
    estimate from the same rays; a second seed (the estimate drawn again) agrees
    within its noise."""
    from dataclasses import replace

    from radiosity_addon.core.lamps import direct_irradiance

    patches, caster, ff = room
    rays = daylight.SunRays(patches, caster, 32, seed=3)
    for angle in (np.radians(0.526), np.radians(20.0)):
        for elevation, azimuth in ((35.0, 180.0), (10.0, 250.0), (60.0, 120.0)):
            sun = replace(_sun(elevation, azimuth), angle=float(angle))
            kept = rays.irradiance(sun)
            np.testing.assert_allclose(
                kept, direct_irradiance(patches, caster, [sun], samples=32, seed=3),
                rtol=0, atol=1e-9)
    # Unbiased: kept rays of eight seeds against one dense redrawn estimate.
    sun = replace(_sun(10.0, 250.0), angle=float(np.radians(20.0)))
    kept = np.mean([daylight.SunRays(patches, caster, 32, seed=s).irradiance(sun)[:, 0]
                    for s in range(8)], axis=0)
    dense = direct_irradiance(patches, caster, [sun], samples=1024, seed=11)[:, 0]
    total = patches.area @ dense
    assert abs(patches.area @ kept - total) < 0.02 * total
    assert daylight.SunRays.serves(replace(_sun(30.0), angle=0.01))


def test_frame_gather_equals_the_gather_matrix():
    """``FrameGather``: frames prepared together, a frame alone, empty rows, a uniform
    and a per-bin sky, none: ``GatherMatrix.irradiance``'s sums."""
    rng = np.random.default_rng(1)
    m, n = 2000, 300
    lengths = rng.integers(0, 200, m)
    lengths[[0, 7, m - 1]] = 0
    indptr = np.r_[0, np.cumsum(lengths)]
    column = np.concatenate([np.sort(rng.choice(n + NBINS, k, replace=False))
                             for k in lengths]).astype(np.int32)
    weight = rng.random(indptr[-1]).astype(np.float32)
    g = pipeline.GatherMatrix(m, n, indptr, column, weight, 64)
    fg = daylight.FrameGather(g)
    B = rng.random((3, n, 3)) - 0.1  # negative B1 is clipped, as the matrix's
    skies = [rng.random(3), rng.random((NBINS, 3)), None]
    together = fg.frames(B, skies)
    for k in range(3):
        want = g.irradiance(B[k], skies[k])
        np.testing.assert_allclose(together[:, k], want, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(fg.irradiance(B[k], skies[k]), want, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(fg.irradiance(B[k] + 0.01, skies[k]),
                                   g.irradiance(B[k] + 0.01, skies[k]), rtol=1e-5, atol=1e-9)
    assert fg.m == m and len(fg.column) == len(column)


def test_disc_sun_grazing_the_floor_and_from_below(room):
    """A disc sun whose cone only grazes the floor (its centre below the floor's horizon
    by less than the disc's half-angle) and one from below: finite, and the still
    bake's estimate from the same rays."""
    from dataclasses import replace

    from radiosity_addon.core.lamps import direct_irradiance

    patches, caster, _ = room
    rays = daylight.SunRays(patches, caster, 16, seed=2)
    for elevation in (-1.0, -89.0):
        sun = replace(_sun(elevation), angle=float(np.radians(4.0)))
        H = rays.irradiance(sun)
        assert np.isfinite(H).all()
        np.testing.assert_allclose(H, direct_irradiance(patches, caster, [sun], samples=16,
                                                        seed=2), rtol=0, atol=1e-9)


def test_corner_rays_ahead_and_batched_ends_equal_a_frame_alone():
    """``FrameCorners.lamp_lights``: the corners' shadow rays of the frames traced ahead
    on a worker thread give each frame's ``light`` exactly, closing early is safe, and
    the near-contact rule's ray ends of all frames in one product (``FrameLight.ends``)
    give each frame's to rounding."""
    from radiosity_addon.core.settings import BakeSettings
    from tools.lab.refine_scenes import floor_and_box, scene

    settings = BakeSettings(rays_per_patch=128, estimator="shooting")
    patches, meshes = scene(floor_and_box(face=1.0))
    g = pipeline.form_factors(patches, settings)
    corners = pipeline.FrameCorners(patches, meshes, g, settings)
    assert corners.gather is not None and len(corners.gather.short[0]) > 0
    reflected = np.full((patches.n, 3), 0.2)
    lights = [pipeline.Light([_sun(e, a)], sky.cie_overcast(5.0))
              for e, a in ((40.0, 180.0), (25.0, 100.0), (60.0, 300.0))]
    lights.append(pipeline.Light(sky=sky.cie_overcast(5.0)))  # no lamp
    frames = np.stack([reflected * (1.0 + 0.5 * k) for k in range(len(lights))])
    ends = corners.contact.ends(frames, [lt.sky for lt in lights])
    ahead = corners.lamp_lights(lights, [1] * len(lights))
    try:
        for k, light in enumerate(lights):
            lamps = next(ahead)
            got = corners.light(light, frames[k], lamps=lamps)
            alone = corners.light(light, frames[k], 1)
            np.testing.assert_array_equal(got.direct, alone.direct)
            np.testing.assert_array_equal(got.indirect, alone.indirect)
            # The ray ends of all frames in one product: the same to rounding.
            batched = corners.light(light, frames[k], lamps=lamps, ends=ends[:, k])
            np.testing.assert_allclose(batched.indirect, alone.indirect, rtol=1e-12,
                                       atol=1e-12 * np.abs(alone.indirect).max())
        with pytest.raises(StopIteration):
            next(ahead)
    finally:
        ahead.close()
    early = corners.lamp_lights(lights * 4, [1] * (4 * len(lights)))
    next(early)
    early.close()  # the rest cancelled or waited for
