"""core.refine and pipeline.adaptive: splitting keeps the scene, near contact does not
leak, and a bake's own error estimate is within a factor 1.5 of its error against a
fine reference."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from radiosity_addon.core import pipeline, refine
from radiosity_addon.core.lamps import Lamp
from radiosity_addon.core.settings import BakeSettings, SettingsError
from tools.lab import cornell
from tools.lab.refine_scenes import (bake, floor_and_box, reference, scene, uniform,
                                     vertex_field)


LAMP = Lamp("POINT", (1.0, 1.0, 1.0), 400.0, position=(1.2, 0.4, 1.4), radius=0.05)
SETTINGS = BakeSettings(rays_per_patch=256, estimator="shooting")


def test_split_keeps_area_materials_ranges_and_corner_weights():
    patches, meshes = scene(cornell.cornell_box(0.2))
    which = np.arange(0, patches.n, 3)
    new, moved, parent = refine.split(patches, meshes, which)
    assert new.n == patches.n + 7 * len(which)  # a quad's two triangles become eight
    np.testing.assert_allclose(np.bincount(parent, new.area), patches.area)
    np.testing.assert_array_equal(new.rho, patches.rho[parent])
    np.testing.assert_array_equal(new.emission, patches.emission[parent])
    assert new.names == [patches.names[p] for p in parent]
    for old, o in zip(meshes, moved):
        assert (parent[o.first_patch:o.first_patch + o.patches] >= old.first_patch).all()
        assert (parent[o.first_patch:o.first_patch + o.patches]
                < old.first_patch + old.patches).all()
        assert 0 <= o.patch.min() and o.patch.max() < o.patches
        corners = len(o.corner_points)
        np.testing.assert_allclose(np.bincount(o.loops, o.weight, minlength=corners),
                                   np.bincount(old.loops, old.weight, minlength=corners))
    assert sum(o.patches for o in moved) == new.n


def test_oracle_splits_at_the_shadow_and_the_gap_not_the_open_floor():
    patches, meshes = scene(floor_and_box())
    g = pipeline.form_factors(patches, SETTINGS)
    B = np.full((patches.n, 3), 1.0)
    ind, contact = refine.indicators(patches, g.caster, [LAMP], B)
    floor = slice(0, meshes[0].patches)
    under = np.linalg.norm(patches.centroid[floor, :2], axis=1) < 0.5
    assert contact[floor][under].all()  # the floor faces the box's bottom hangs over
    far = np.abs(patches.centroid[floor, :2]).min(axis=1) > 1.0
    assert not contact[floor][far].any()
    chosen = refine.choose(patches, ind, contact, 0.03, min_size=0.0)
    assert 0 < len(chosen) < patches.n


def test_gather_near_contact_keeps_the_box_bottom_dark():
    """A box 1 cm above a lit floor of 1 m faces: its bottom must match a fine-patch
    reference, not the half-lit mean of the floor face it hangs over."""
    light = pipeline.Light([LAMP])
    coarse, meshes = scene(floor_and_box(face=1.0))
    C, w = bake(coarse, meshes, light, SETTINGS)
    R, _ = bake(*uniform(coarse, meshes, 3), light, SETTINGS)
    g = pipeline.form_factors(coarse, SETTINGS)
    em = pipeline.emission(coarse, g.form_factors, g.caster, light,
                           samples=SETTINGS.lamp_samples())
    sys_ = pipeline.system(coarse, g.form_factors, em)
    sol = pipeline.solve(sys_, em.Le, SETTINGS)
    vl = pipeline.vertex_direct(coarse, meshes, g, light, SETTINGS)
    leaky = pipeline.written_corners(pipeline.colours(
        coarse, meshes, g, sys_, em, sol,
        pipeline.vertex_gather(coarse, vl, g, light, sol, SETTINGS, near=False),
        SETTINGS))[0]
    bottom = slice(4 * meshes[0].patches, 4 * meshes[0].patches + 4)  # its four corners
    ours = refine.corner_error(C[bottom], R[bottom], w[bottom])
    leak = refine.corner_error(leaky[bottom], R[bottom], w[bottom])
    assert ours < 0.4 * leak
    assert refine.corner_error(C, R, w) < 0.6 * refine.corner_error(leaky, R, w)


@pytest.mark.parametrize("name", ["cornell", "floor_and_box"])
def test_estimate_within_a_factor_1_5_of_the_error_against_a_fine_reference(name):
    """The measured error is against the mean of 4 fine bakes (one fine bake's noise is
    most of the Cornell box's error)."""
    if name == "cornell":
        objects, light = cornell.cornell_box(0.14), pipeline.Light()
    else:
        objects, light = floor_and_box(), pipeline.Light([LAMP])
    patches, meshes = scene(objects)
    settings = replace(SETTINGS, error_target=0.03)
    out = pipeline.adaptive(patches, meshes, light, settings)
    est = out.estimate
    R, w, _ = reference(patches, meshes, light, replace(SETTINGS, rays_per_patch=1024),
                        3 if name == "floor_and_box" else 2)
    C, _ = pipeline.written_corners(out.colours)
    # The estimate's measure: the field error over the vertex means.
    (V, W), (Rv, _) = vertex_field(C, w, patches, meshes), vertex_field(R, w, patches, meshes)
    measured = refine.field_error(V, Rv, W)
    assert est["discretisation"] is not None
    assert est["history"][-1]["estimated_error"] == est["total"]
    assert measured / 1.5 <= est["total"] <= 1.5 * measured, (est, measured)


def test_settings_refuse_a_target_out_of_range():
    with pytest.raises(SettingsError, match="Error Target"):
        BakeSettings(error_target=0.9)
    with pytest.raises(SettingsError, match="Time Budget"):
        BakeSettings(time_budget=-1.0)
    assert not BakeSettings().refines and BakeSettings(error_target=0.03).refines


def test_limit_keeps_contact_first_then_the_worst_within_the_patch_count():
    patches, _ = scene(cornell.cornell_box(0.14))
    ind = np.linspace(0.0, 1.0, patches.n)
    contact = np.zeros(patches.n, dtype=bool)
    contact[3] = True
    chosen = np.arange(patches.n)
    most = patches.n + 4 * 7  # a quad of two triangles splits into 8 patches
    kept = refine.limit(patches, chosen, ind, contact, most)
    assert refine.grown(patches, kept) <= most and 3 in kept and len(kept) == 4
    assert set(kept) - {3} == set(range(patches.n - len(kept) + 1, patches.n))


def test_a_level_grows_at_most_fourfold_and_records_its_predicted_seconds_and_own_estimate():
    patches, meshes = scene(cornell.cornell_box(0.14))
    out = pipeline.adaptive(patches, meshes, pipeline.Light(),
                            replace(SETTINGS, error_target=0.02, time_budget=3.0))
    hist = out.estimate["history"]
    counts = [h["patches"] for h in hist]
    assert all(b <= pipeline.MAX_GROWTH * a for a, b in zip(counts, counts[1:]))
    assert hist[0]["predicted_seconds"] is None
    assert all(h["predicted_seconds"] > 0 and h["level_seconds"] > 0 for h in hist[1:])
    # Every level takes its own estimate (but a last one whose change already met the
    # target), and none before the last met the target with it.
    assert all(h["checked_error"] is not None for h in hist[:-1])
    assert (hist[-1]["checked_error"] is None) == (out.estimate["stopped"] == "error target met")
    assert all(h["checked_error"] > 0.02 for h in hist[:-1])
    if "patch-mean check" in out.estimate["stopped"]:
        assert out.estimate["total"] == hist[-1]["checked_error"] <= 0.02
    # The budget is kept to within the last level's misprediction.
    last = hist[-1]
    assert out.estimate["seconds"] <= 3.0 + max(0.0, last["level_seconds"]
                                                - (last["predicted_seconds"] or 0.0)) + 0.5


def test_a_refined_level_computes_the_direct_light_of_its_new_patches_only():
    from radiosity_addon.core import backsides
    from radiosity_addon.core.lamps import direct_irradiance
    from radiosity_addon.core.sampling import row_spans

    patches, _ = scene(floor_and_box())
    caster = backsides.ray_caster(patches)
    rows = np.zeros(patches.n, dtype=bool)
    rows[[1, 2, 3, 30, 40]] = True
    full = direct_irradiance(patches, caster, [LAMP], samples=16)
    part = direct_irradiance(patches, caster, [LAMP], samples=16, rows=rows)
    assert np.array_equal(part[rows], full[rows]) and full[rows].max() > 0
    covered = np.zeros(patches.n, dtype=bool)
    for p0, p1 in row_spans(patches.n, 4, rows):
        assert p1 - p0 <= 4
        covered[p0:p1] = True
    assert covered[rows].all() and not covered[41:].any()
    assert not part[~covered].any()


def test_reuse_between_levels_keeps_the_estimate_and_the_error():
    objects, light = floor_and_box(), pipeline.Light([LAMP])
    patches, meshes = scene(objects)
    settings = replace(SETTINGS, error_target=0.05)
    a = pipeline.adaptive(patches, meshes, light, settings, reuse=False)
    b = pipeline.adaptive(patches, meshes, light, settings, reuse=True)
    Ca, w = pipeline.written_corners(a.colours)
    Cb, _ = pipeline.written_corners(b.colours)
    assert a.estimate["levels"] == b.estimate["levels"]
    assert abs(a.patches.n - b.patches.n) < 0.05 * a.patches.n
    assert refine.corner_error(Cb, Ca, w) < 0.05


def test_direct_variation_of_some_patches_matches_the_whole_and_of_none_is_zero():
    from radiosity_addon.core import backsides

    patches, _ = scene(floor_and_box())
    caster = backsides.ray_caster(patches)
    rows = np.zeros(patches.n, dtype=bool)
    assert not refine.direct_variation(patches, caster, [LAMP], rows=rows).any()
    full = refine.direct_variation(patches, caster, [LAMP])
    rows[:patches.n // 2] = True
    part = refine.direct_variation(patches, caster, [LAMP], rows=rows)
    assert not part[~rows].any() and part[rows].max() > 0
    assert np.corrcoef(part[rows], full[rows])[0, 1] > 0.5  # the same test, other samples


def _lamp_bake(built):
    """The lamp scene ``built`` baked to the solve: (meshes, light, geometry, emission,
    solution)."""
    patches, meshes = scene(built)
    light = pipeline.Light([LAMP])
    g = pipeline.form_factors(patches, SETTINGS)
    em = pipeline.emission(g.patches, g.form_factors, g.caster, light,
                           samples=SETTINGS.lamp_samples())
    sol = pipeline.solve(pipeline.system(g.patches, g.form_factors, em), em.Le, SETTINGS)
    return meshes, light, g, em, sol


def test_a_one_level_bake_estimates_its_noise_as_another_seed_measures_it():
    meshes, light, g, em, sol = _lamp_bake(floor_and_box())

    def corner_light(settings):
        vl = pipeline.vertex_direct(g.patches, meshes, g, light, settings)
        vl = pipeline.vertex_gather(g.patches, vl, g, light, sol, settings)
        return vl, vl.direct + vl.indirect

    vl, H = corner_light(SETTINGS)
    est = pipeline.one_level_estimate(g.patches, vl, g, light, sol, SETTINGS)
    _, other = corner_light(replace(SETTINGS, seed=5))
    measured = np.sqrt(np.sum((H - other) ** 2) / 2.0 / np.sum(H * H))
    assert est["levels"] == 1 and est["discretisation"] is None
    assert est["total"] == est["noise"] > 0
    assert measured / 1.5 <= est["noise"] <= 1.5 * measured, (est, measured)
    # With the emission and the objects: the patch means' cost too, on the colours.
    full = pipeline.one_level_estimate(g.patches, vl, g, light, sol, SETTINGS, em, meshes)
    assert full["discretisation"] is not None and full["discretisation"] >= 0
    assert full["total"] == pytest.approx(np.hypot(full["noise"], full["discretisation"]))
    assert 0 < full["noise"] < est["noise"]  # vertex means average their corners' noise


def test_gather_with_estimate_is_the_gather_then_the_estimate():
    """``pipeline.gather_with_estimate`` traces the estimate's rays beside the gather's:
    the same corner light and the same estimate as the two one after the other."""
    meshes, light, g, em, sol = _lamp_bake(floor_and_box())
    vl = pipeline.vertex_direct(g.patches, meshes, g, light, SETTINGS)
    gathered = pipeline.vertex_gather(g.patches, vl, g, light, sol, SETTINGS)
    est = pipeline.one_level_estimate(g.patches, gathered, g, light, sol, SETTINGS, em, meshes)
    both, both_est = pipeline.gather_with_estimate(g.patches, vl, g, light, sol, SETTINGS, em,
                                                   meshes)
    np.testing.assert_array_equal(both.indirect, gathered.indirect)
    np.testing.assert_array_equal(both.direct, gathered.direct)
    assert {k: v for k, v in both_est.items() if k != "estimate_seconds"} == {
        k: v for k, v in est.items() if k != "estimate_seconds"}


def test_the_estimates_standard_error_is_the_spread_of_its_sum_over_the_corners():
    """``pipeline._standard_error`` of sqrt(sum of the corners' terms / the field's sum)
    matches the spread of that root over the corners drawn anew (the terms
    independent, skewed, some below zero as a product of two changes can be)."""
    rng = np.random.default_rng(5)
    m, draws = 400, 3000
    reference, weights = np.ones((m, 3)), np.full(m, 1.0 / m)
    whole = float(np.sum(weights * 3.0))
    totals, errors = [], []
    for _ in range(draws):
        terms = weights * (rng.exponential(0.02, m) + rng.normal(0.0, 0.01, m))
        total = float(np.sqrt(max(terms.sum(), 0.0) / whole))
        totals.append(total)
        errors.append(pipeline._standard_error(terms, reference, weights, total))
    assert np.std(totals) == pytest.approx(np.mean(errors), rel=0.1)
    assert pipeline._standard_error(np.zeros(1), reference[:1], weights[:1], 0.1) == 0.0


def test_the_patch_mean_check_gathers_as_the_bake_does():
    """``pipeline._regather`` returns the bake's own gather (same rays, same near-contact
    rule) besides its estimate of what the patch means cost, which is finite, not all
    zero under a lamp whose shadow crosses 1 m floor faces, and another with another
    seed."""
    from radiosity_addon.core.contact import near_contact
    from radiosity_addon.core.gather import gather_irradiance

    light = pipeline.Light([LAMP])
    patches, meshes = scene(floor_and_box(face=1.0))
    g = pipeline.form_factors(patches, SETTINGS)
    P = g.patches
    em = pipeline.emission(P, g.form_factors, g.caster, light, samples=SETTINGS.lamp_samples())
    sol = pipeline.solve(pipeline.system(P, g.form_factors, em), em.Le, SETTINGS)
    vl = pipeline.vertex_direct(P, meshes, g, light, SETTINGS)
    B1 = np.maximum(sol.reflected, 0.0)
    H, a = pipeline._regather(P, vl.points, vl.normals, g, light, B1, em.shadow_rayed,
                              rays=64, seed=3)
    _, b = pipeline._regather(P, vl.points, vl.normals, g, light, B1, em.shadow_rayed,
                              rays=64, seed=4)
    rule = near_contact(P, g.caster, light.lamps, B1, None, rays=64, seed=3)
    plain = gather_irradiance(vl.points, vl.normals, P, g.caster, B1, None, rays=64, seed=3,
                              near=rule)
    np.testing.assert_allclose(H, plain, rtol=1e-6, atol=1e-9)
    assert np.isfinite(a).all() and np.isfinite(b).all() and np.abs(a).max() > 0
    assert not np.array_equal(a, b)  # other seeds, other rays


def test_a_target_below_the_noise_stops_when_the_samples_are_at_their_most():
    """Splitting does not lower the corners' sampling noise: once the vertex samples are
    at their most and the noise alone is above the target, the bake stops and says so
    (at 1% it went on to 87 000 patches before; at 1% the patch-mean check now reads
    below 1% there and stops it as met, so the target is 0.5%)."""
    patches, meshes = scene(cornell.cornell_box(0.14))
    out = pipeline.adaptive(patches, meshes, pipeline.Light(),
                            replace(SETTINGS, error_target=0.005))
    assert "the noise alone" in out.estimate["stopped"], out.estimate["stopped"]
    # 95 patches: three levels split to about 5000 (the runaway made 87 000).
    assert out.estimate["noise"] > 0.005 and out.patches.n < 100 * patches.n


def test_plane_fit_is_exact_on_a_linear_field_and_the_mean_where_degenerate():
    rng = np.random.default_rng(3)
    normal = np.tile([0.0, 0.0, 1.0], (8, 1))
    offset = np.column_stack([rng.random((8, 2)), np.zeros(8)])
    group = np.repeat([0, 1], 4)
    values = np.column_stack([2 + offset[:, 0] - 3 * offset[:, 1], np.ones(8)])
    fit = refine._plane_fit(offset, normal, group, values, np.ones(8), 3)
    np.testing.assert_allclose(fit, values, atol=1e-12)
    # One point, or points on a line: the mean.
    line = np.column_stack([np.linspace(0, 1, 4), np.zeros(4), np.zeros(4)])
    fit = refine._plane_fit(line, normal[:4], np.zeros(4, int), values[:4, :1] ** 2,
                            np.ones(4), 1)
    np.testing.assert_allclose(fit, np.mean(values[:4, :1] ** 2), atol=1e-12)


def test_reflected_noise_is_the_spread_of_one_ray_over_the_rays():
    from radiosity_addon.core.formfactors.result import FormFactors
    from radiosity_addon.core.matrix import DenseMatrix

    F = np.array([[0.0, 0.5, 0.25], [0.5, 0.0, 0.5], [0.2, 0.2, 0.0]])
    B = np.array([[1.0, 1.0, 1.0], [3.0, 3.0, 3.0], [0.0, 0.0, 0.0]])
    ff = FormFactors(DenseMatrix(F.astype(np.float32)), 1 - F.sum(1), 64)
    # Patch 0's rays: half bring patch 1's B1 (3), the rest 0 (patch 2, the sky).
    mean, square = F @ B[:, 0], F @ B[:, 0] ** 2
    want = np.sqrt(3 * (square - mean ** 2) / 64)
    np.testing.assert_allclose(refine.reflected_noise(ff, B), want, rtol=1e-6)


def test_a_linear_change_within_a_family_and_noise_are_no_sign():
    """After a split, children whose light lies on a plane, or departs from it by less
    than the noise, do not call for another split; a step across them does."""
    patches, meshes = scene(floor_and_box())
    new, _, parent = refine.split(patches, meshes, np.arange(patches.n))
    x = new.centroid[:, 0]
    linear = np.column_stack([1 + 0.2 * x] * 3)
    parent_B = np.stack([np.bincount(parent, new.area * linear[:, c]) /
                         np.bincount(parent, new.area) for c in range(3)], axis=1)
    quiet = refine._family_change(new, linear, parent, parent_B, None, None)
    assert quiet.max() < 1e-9
    rng = np.random.default_rng(0)
    sig = np.full(new.n, 0.05)
    noisy = linear + rng.normal(0, 0.05 / np.sqrt(3), linear.shape)
    assert np.mean(refine._family_change(new, noisy, parent, parent_B, sig,
                                         np.zeros(patches.n)) > 0) < 0.1
    step = linear + np.where(x[:, None] > 0.6, 0.5, 0.0)
    loud = refine._family_change(new, step, parent, parent_B, sig, np.zeros(patches.n))
    assert loud.max() > 0.2


def test_corners_of_a_curved_mesh_are_lit_from_their_own_triangles():
    """A sphere of projected quads (faces that are not flat) in the sun: no corner's
    point lies under its own triangle, and its direct light is the unshadowed cosine
    law, not shadowed by the sphere itself (a point pulled towards a bent face's
    centre lies under the surface)."""
    from tools.lab.accuracy_scenes import sphere

    ob = sphere("Ball", (0.0, 0.0, 1.0), 0.35, (0.8, 0.8, 0.8), 4)
    patches, meshes = scene([ob])
    down = np.array([0.3, 0.2, -1.0]) / np.linalg.norm([0.3, 0.2, -1.0])
    sun = Lamp("SUN", (1.0, 1.0, 1.0), 3.0, direction=down, angle=0.0)
    g = pipeline.form_factors(patches, SETTINGS)
    vl = pipeline.vertex_direct(patches, meshes, g, pipeline.Light([sun]), SETTINGS)
    frame = vl.frames[0]
    v = patches.vertices[patches.triangles]
    normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    # Height of each point over the planes of its vertex's triangles.
    gap = np.einsum("ctk,tk->ct", frame.points[:, None] - v[None, :, 0], normal)
    touching = np.isclose(np.linalg.norm(v[None] - ob.vertices[ob.faces].reshape(-1, 3)
                                         [frame.index][:, None, None], axis=3), 0).any(2)
    assert (np.where(touching, gap, -np.inf).max(axis=1) > -1e-12).all()
    cos = frame.normals @ -down
    lit = cos > 0.1
    np.testing.assert_allclose(vl.direct[lit, 0], 3.0 * cos[lit], rtol=1e-6)

