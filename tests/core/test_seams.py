"""core.seams: the corners on concave seams, against the accuracy benchmark's rule from
the geometry (``tools.lab.scoring.concave_seams``), and where their light is evaluated."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity_addon.core import pipeline
from radiosity_addon.core.settings import BakeSettings
from tools.lab import cornell
from tools.lab.refine_scenes import floor_and_box, scene
from tools.lab.scoring import concave_seams

SETTINGS = BakeSettings(rays_per_patch=16)


def test_corners_on_concave_seams_are_found_and_kept_off_the_other_surface():
    """A box standing on a floor: the floor's corners under its walls and the box's
    bottom corners are on seams (kept further into their faces); a box 1 cm above the
    floor makes none, and its bottom corners are evaluated near their vertices."""
    for gap, seam in ((0.0, True), (0.01, False)):
        patches, meshes = scene(floor_and_box(face=0.3, gap=gap))
        g = pipeline.form_factors(patches, SETTINGS)
        floor, box = (pipeline.corner_frame(g.patches, o, g.caster) for o in meshes)
        under = np.all(np.abs(meshes[0].corner_points[floor.index][:, :2]) <= 0.3 + 1e-9,
                       axis=1)
        sides = np.abs(box.normals[:, 2]) < 0.5
        low = meshes[1].corner_points[box.index][:, 2] < gap + 1e-9
        assert floor.seam[under & np.any(np.isclose(
            np.abs(meshes[0].corner_points[floor.index][:, :2]), 0.3), axis=1)].all() == seam
        assert box.seam[sides & low].all() == seam and not box.seam[~low].any()
        assert not floor.seam[~under].any()
        pulled = np.linalg.norm(box.points - meshes[1].corner_points[box.index], axis=1)
        assert (pulled[sides & low] > 0.005).all() == seam


@pytest.mark.parametrize("name", ["cornell", "standing", "raised"])
def test_seams_agree_with_the_benchmarks_rule(name):
    """The probes find no seam the benchmark's rule does not, and miss few (the Cornell
    box: 5 of its 380 corners)."""
    objects = {"cornell": lambda: cornell.cornell_box(0.14),
               "standing": lambda: floor_and_box(face=0.3, gap=0.0),
               "raised": lambda: floor_and_box(face=0.3, gap=0.01)}[name]()
    patches, meshes = scene(objects)
    g = pipeline.form_factors(patches, SETTINGS)
    rule = concave_seams([(ob.vertices, np.concatenate([ob.faces[:, [0, 1, 2]],
                                                         ob.faces[:, [0, 2, 3]]]))
                          for ob in objects])
    ours, theirs, first = [], [], 0
    for ob, o in zip(objects, meshes):
        f = pipeline.corner_frame(g.patches, o, g.caster)
        ours.append(f.seam)
        theirs.append(rule[first + ob.faces.ravel()[f.index]])
        first += len(ob.vertices)
    ours, theirs = np.concatenate(ours), np.concatenate(theirs)
    assert not (ours & ~theirs).any()
    assert (theirs & ~ours).sum() <= 0.02 * len(ours)
    assert ours.any() == (name != "raised")
