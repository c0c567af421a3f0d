"""core.backsides: back patches where rays from the open reach a face's back, and none
in closed scenes."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity_addon.core import backsides, pipeline
from radiosity_addon.core.formfactors import shoot
from radiosity_addon.core.gather import gather_irradiance
from radiosity_addon.core.polygon_ff import patch_pair_form_factors
from radiosity_addon.core.settings import BakeSettings
from tools.lab import accuracy_scenes, backside_scenes, cornell, refine_scenes, window_room
from tools.lab.cornell import SceneObject, grid_quad

SETTINGS = BakeSettings(rays_per_patch=256, estimator="shooting")


def _plate(name, z, size, cuts, colour=(0.5, 0.5, 0.5), emission=0.0):
    """A square plate at height ``z`` facing up."""
    h = size / 2
    v, f = grid_quad([[-h, -h, z], [h, -h, z], [h, h, z], [-h, h, z]], cuts, cuts)
    return SceneObject(name, v, f, colour, (1.0, 1.0, 1.0), emission)


@pytest.mark.parametrize("objects", [cornell.cornell_box(0.1), window_room.window_room(0.5),
                                     refine_scenes.floor_and_box(),
                                     accuracy_scenes.window_table_objects(0.5)],
                         ids=["cornell", "window_room", "floor_and_box", "window_table"])
def test_closed_scenes_get_no_back_patches(objects):
    patches = cornell.to_patches(objects)
    assert not backsides.reached(patches, backsides.ray_caster(patches)).any()
    g = pipeline.form_factors(patches, SETTINGS)
    assert g.patches is patches and g.patches.back_of is None


def test_back_patches_reverse_their_faces():
    patches = cornell.to_patches([_plate("Floor", 0.0, 2.0, 2), _plate("Plate", 0.5, 1.0, 1)])
    both = backsides.with_back_sides(patches, [4])
    assert both.n == 6 and (both.tri_patch[:len(patches.triangles)] < 5).all()
    assert backsides.traced(both) == len(patches.triangles)
    np.testing.assert_allclose(both.normal[5], -patches.normal[4])
    np.testing.assert_allclose(both.area[5], patches.area[4])
    np.testing.assert_array_equal(both.rho[5], patches.rho[4])
    assert not both.emission[5].any()
    rows = backsides.back_rows(both, -1)[:len(patches.triangles)]  # the traced ones
    np.testing.assert_array_equal(rows[patches.tri_patch == 4], [5, 5])
    assert (rows[patches.tri_patch != 4] == -1).all()


def test_a_plate_over_a_floor_reflects_from_below():
    """The floor's rays reach the plate's underside: it gets a back patch, which the
    floor's form factors then count instead of absorbing them; an emitter stays one-sided."""
    objects = [_plate("Floor", 0.0, 4.0, 4), _plate("Plate", 0.5, 1.0, 1),
               _plate("Lamp", 1.0, 0.4, 1, emission=10.0)]
    patches = cornell.to_patches(objects)
    g = pipeline.form_factors(patches, SETTINGS)
    assert g.patches.n == patches.n + 1  # the plate's underside, not the lamp's back
    assert g.patches.names[-1] == "Plate"
    ff = shoot(g.patches, 4096, caster=g.caster)
    # The floor's central patches see the underside as the exact integral says.
    centre = np.flatnonzero(np.linalg.norm(patches.centroid[:16, :2], axis=1) < 1.0)
    F = np.asarray(ff.matmul(np.eye(g.patches.n)))
    exact = patch_pair_form_factors(g.patches, centre, np.full(4, patches.n))
    np.testing.assert_allclose(F[centre, patches.n], exact, rtol=0.05)


def test_single_plane_wall_lights_the_shading_device_as_a_thick_one():
    """A shading device under a single-plane wall, outside: with back patches its light
    is within 2% of the thick wall's, and was more than 10% darker without."""
    single, n_single = backside_scenes.device_light(False, SETTINGS)
    before, n_before = backside_scenes.device_light(False, SETTINGS, both_sides=False)
    thick, _ = backside_scenes.device_light(True, SETTINGS)
    assert n_single > n_before
    for name in ("DeviceTop", "Device"):
        assert abs(single[name].mean() / thick[name].mean() - 1) < 0.02
        assert before[name].mean() < 0.9 * thick[name].mean()


def test_the_gather_sees_back_patches_as_its_matrix_does():
    """Under a plate, the floor's gathered light comes from the plate's back patch; the
    daylight frames' gather matrix takes the same rays to the same columns."""
    patches = cornell.to_patches([_plate("Floor", 0.0, 4.0, 4), _plate("Plate", 0.5, 1.0, 1)])
    g = pipeline.form_factors(patches, SETTINGS)
    P = g.patches
    B = np.zeros((P.n, 3))
    B[-1] = 1.0  # only the underside shines
    points = np.array([[0.0, 0.0, 0.0], [1.5, 1.5, 0.0]])
    normals = np.tile([0.0, 0.0, 1.0], (2, 1))
    H = gather_irradiance(points, normals, P, g.caster, B, rays=1024)
    M = pipeline.gather_matrix(P, points, normals, g.caster, rays=1024)
    np.testing.assert_allclose(M.irradiance(B), H, rtol=1e-5)
    # 0.5 m under the centre of a 1 m square of unit radiance: pi F = 1.741 (exact);
    # far from it, much less.
    assert abs(H[0, 0] - 1.741) < 0.05 and H[1, 0] < 0.5


def test_the_memory_store_keeps_the_back_sides_with_new_materials():
    objects = [_plate("Floor", 0.0, 4.0, 4), _plate("Plate", 0.5, 1.0, 1)]
    patches = cornell.to_patches(objects)
    g = pipeline.form_factors(patches, SETTINGS)
    store = pipeline.FormFactorStore()
    key = pipeline.geometry_key(patches, SETTINGS)
    store.put(key, g)
    objects[1].base_color = (0.9, 0.1, 0.1)
    repainted = cornell.to_patches(objects)
    got = store.get(key, repainted)
    assert got.form_factors is g.form_factors and got.patches.n == g.patches.n
    np.testing.assert_array_equal(got.patches.back_of, g.patches.back_of)
    np.testing.assert_array_equal(got.patches.rho[-1], [0.9, 0.1, 0.1])
