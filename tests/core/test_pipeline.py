"""core.pipeline: one emission rule for still and daylight frames; broken solves refused."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity_addon.core import backsides, daylight, pipeline
from radiosity_addon.core.settings import BakeSettings
from radiosity_addon.core.system import RadiositySystem
from tools.lab import cornell


@pytest.fixture(scope="module")
def box():
    patches = cornell.to_patches(cornell.cornell_box(0.1))
    settings = BakeSettings(rays_per_patch=128, method="direct", estimator="shooting")
    return patches, settings, pipeline.form_factors(patches, settings)


def test_rays_per_patch_reaches_the_form_factors(box):
    _, settings, geometry = box
    assert geometry.form_factors.rays_per_patch == settings.rays_per_patch == 128
    assert geometry.source == "computed" and geometry.covered.dtype == bool


def test_still_and_daylight_frame_share_the_emission_rule(box):
    patches, settings, g = box
    light = pipeline.Light()  # the Cornell box's emissive light only
    em = pipeline.emission(patches, g.form_factors, g.caster, light,
                           samples=settings.lamp_samples(), seed=settings.seed)
    assert em.emitters.max() > 0 and not em.lamps.any() and not em.sky.any()
    still = pipeline.solve(pipeline.system(patches, g.form_factors, em), em.Le, settings)
    frames = daylight.FrameSolver(patches, g.form_factors, g.caster, method="direct",
                                  samples=settings.lamp_samples(),
                                  emitter_samples=settings.lamp_samples(),
                                  seed=settings.seed).solve([light, light])
    for k in range(2):
        np.testing.assert_allclose(frames.radiance[k], still.radiance, rtol=1e-6, atol=1e-9)
    # The emitters' own light is direct; what F carries is the reflected part only.
    np.testing.assert_allclose(still.radiance - still.reflected, patches.emission)


def test_a_solve_that_breaks_down_is_refused():
    n = 4
    F = np.full((n, n), 0.2)
    F[1, 2] = np.nan
    system = RadiositySystem(F, np.full(n, 0.5), np.ones(n), np.ones(n))
    for method in ("jacobi", "gauss_seidel"):
        with pytest.raises(pipeline.BakeError, match="nothing was written|non-finite"):
            pipeline.solve(system, np.zeros((n, 1)), BakeSettings(method=method))


def test_store_gives_back_memory_geometry_without_notes(box):
    patches, settings, g = box
    store = pipeline.FormFactorStore()
    key = pipeline.geometry_key(patches, settings)
    assert store.get(key, patches) is None
    store.put(key, g)
    got = store.get(key, patches)
    assert got.source == "memory" and got.notes == () and got.form_factors is g.form_factors
    assert store.describe()["settings"]["rays_per_patch"] == 128
    other = pipeline.geometry_key(patches, BakeSettings(rays_per_patch=64))
    assert store.get(other, patches) is None


def test_a_memory_refusal_comes_before_the_ray_caster_is_built(box, monkeypatch):
    patches, settings, _ = box

    def no_caster(*args, **kw):
        raise AssertionError("the ray caster was built before the memory plan refused")

    monkeypatch.setattr(backsides, "RayCaster", no_caster)
    tight = BakeSettings(rays_per_patch=128, estimator="shooting", storage="dense",
                         memory_budget=0.001)
    with pytest.raises(pipeline.BakeError, match="Memory Budget|memory"):
        pipeline.form_factors(patches, tight)
