"""Blender-free scenes with mesh corners, for the adaptive bake's tests and benchmark.

``scene`` gives what ``blender.scene_read`` would: a ``PatchSet`` with one patch per
quad and per-object ranges with their corner mapping (``ObjectPatches``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from radiosity_addon.core import pipeline, refine
from radiosity_addon.core.patches import ObjectPatches
from tools.lab import cornell


def scene(objects):
    """(PatchSet, [ObjectPatches]) of ``cornell.SceneObject`` s: a patch per quad, 4 corners."""
    patches = cornell.to_patches(objects)
    meshes, first = [], 0
    for ob in objects:
        nf = len(ob.faces)
        area = patches.area[first:first + nf]
        meshes.append(ObjectPatches(ob.name, first, nf, np.arange(4 * nf),
                                    np.repeat(np.arange(nf), 4), np.repeat(area, 4),
                                    corner_points=ob.vertices[ob.faces].reshape(-1, 3)))
        first += nf
    return patches, meshes


def uniform(patches, meshes, levels):
    """Every patch split ``levels`` times: the fine reference's patches."""
    for _ in range(levels):
        patches, meshes, _ = refine.split(patches, meshes, np.arange(patches.n))
    return patches, meshes


def floor_and_box(face=0.5, gap=0.01):
    """A 3 x 3 m floor of ``face`` m faces and a 0.6 m box ``gap`` above its middle."""
    v, f = cornell.grid_quad([[-1.5, -1.5, 0], [1.5, -1.5, 0], [1.5, 1.5, 0], [-1.5, 1.5, 0]],
                             int(round(3 / face)), int(round(3 / face)))
    objects = [cornell.SceneObject("Floor", v, f, (0.8, 0.8, 0.8))]
    lo, hi = np.array([-0.3, -0.3, gap]), np.array([0.3, 0.3, gap + 0.6])
    c = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    bottom = np.column_stack([c, np.full(4, lo[2])])[::-1]
    top = np.column_stack([c, np.full(4, hi[2])])
    sides = [np.array([[*c[k], lo[2]], [*c[(k + 1) % 4], lo[2]], [*c[(k + 1) % 4], hi[2]],
                       [*c[k], hi[2]]]) for k in range(4)]
    parts = [cornell.grid_quad(q, 1, 1) for q in [bottom, top, *sides]]
    objects.append(cornell.SceneObject("Box", *cornell.merge(parts), (0.5, 0.5, 0.5)))
    return objects


def bake(patches, meshes, light, settings, *, estimate=False):
    """Written corner values and weights of one bake on ``patches`` (no refinement), and
    with ``estimate`` its own error estimate (``pipeline.one_level_estimate``) third."""
    g = pipeline.form_factors(patches, settings)
    patches = g.patches  # back sides included
    em = pipeline.emission(patches, g.form_factors, g.caster, light,
                           samples=settings.lamp_samples(), seed=settings.seed)
    sys_ = pipeline.system(patches, g.form_factors, em)
    sol = pipeline.solve(sys_, em.Le, settings)
    vl = pipeline.vertex_direct(patches, meshes, g, light, settings)
    vl = pipeline.vertex_gather(patches, vl, g, light, sol, settings)
    out = pipeline.written_corners(
        pipeline.colours(patches, meshes, g, sys_, em, sol, vl, settings))
    if estimate:
        return (*out, pipeline.one_level_estimate(patches, vl, g, light, sol, settings, em,
                                                  meshes))
    return out



def reference(patches, meshes, light, settings, levels, seeds=(0, 5, 10, 15)):
    """A fine reference: the mean of bakes with every patch split ``levels`` times, one
    per seed of ``seeds``. Returns its corner values, their weights and its own noise
    (the bakes' spread over the square root of their number, ``refine.corner_error``)."""
    p, m = uniform(patches, meshes, levels)
    bakes = [bake(p, m, light, replace(settings, seed=s)) for s in seeds]
    R, w, k = np.mean([c for c, _ in bakes], axis=0), bakes[0][1], len(bakes)
    spread = np.sqrt(np.mean([refine.corner_error(c, R, w) ** 2 for c, _ in bakes])
                     * k / (k - 1))
    return R, w, float(spread / np.sqrt(k))


def vertex_field(C, w, patches, meshes):
    """Corner values ``C`` (corners, 3) as written to a POINT attribute: per vertex (the
    corners at one position of one object) the weighted mean, with its weight; vertices
    of emitting faces get weight 0 (the accuracy benchmark compares their reflected part
    only, and these scenes' emitters reflect nothing). For ``refine.field_error``."""
    V, W, first = [], [], 0
    for o in meshes:
        nl = len(o.corner_points)
        c, wc = C[first:first + nl], w[first:first + nl]
        loops, patch, _ = o.mapping
        emits = np.bincount(loops, patches.emission[o.first_patch + patch].any(axis=1),
                            minlength=nl) > 0
        _, vert = np.unique(o.corner_points, axis=0, return_inverse=True)
        vert = vert.ravel()
        wv = np.bincount(vert, wc)
        V.append(np.stack([np.bincount(vert, wc * c[:, k]) for k in range(3)], 1)
                 / np.where(wv > 0, wv, 1.0)[:, None])
        W.append(np.where(np.bincount(vert, emits) > 0, 0.0, wv))
        first += nl
    return np.concatenate(V), np.concatenate(W)
