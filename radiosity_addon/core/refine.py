"""Adaptive refinement: split patches only where the light is not resolved.

A level of the bake solves on a patch set; ``indicators`` then marks the patches whose
mean hides a variation the error target cares about, and ``split`` cuts each marked
patch's triangles into four by their edge midpoints (one patch per new triangle). The
refinement oracle follows the idea of hierarchical radiosity (Hanrahan, Salzman and
Aupperle, "A rapid hierarchical radiosity algorithm", 1991): refine where a patch's
light, or what it sends, varies more than the tolerance allows. Three signs:

- **direct light**: the direct irradiance of lamps and emitters at points inside the
  patch differs from their mean (a shadow or penumbra boundary crosses it);
- **near contact**: rays from the patch hit a surface closer than a fraction of the
  patch's size or of the size of the patch they hit (a gap smaller than a patch: the
  floor under a box standing 1 cm above it);
- **change between levels**: a patch made at the last split whose reflected light
  differs from its parent's (a steep gradient of the gathered light).

The mesh is never changed: each object's ``mapping`` (corner, local patch, weight) is
carried to the children, a parent's weight shared among them in proportion to area
over squared distance from the corner, so a corner still takes its colour from the
patches next to it. ``corner_error`` measures the change between two estimates of the
light at the corners, which is how the bake estimates its own error.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .emitters import emitter_irradiance_at
from .lamps import irradiance_at
from .patches import PatchSet
from .sampling import tangent_frames

# Sub-points of a patch's triangles for the direct-light test: each triangle vertex this
# fraction of the way to the triangle's centroid (inside the patch, off its seams).
_POINT_PULL = 0.15
# Shadow samples per sub-point of the direct-light test.
_POINT_SAMPLES = 16
# A change within this many standard deviations of the form factors' noise is taken as
# noise (``indicators``).
_DETECT = 2.0
# Rays per patch of the near-contact test.
_CONTACT_RAYS = 12
# A hit closer than this times sqrt(area) (of the patch, or of the one hit) is near contact.
CONTACT_REACH = 0.3
# A corner's error is relative to its value, or to this fraction of the mean if darker.
DARK = 0.05
# More patches than this are not made (the mesh reader's limit too).
MAX_PATCHES = 200_000
# Patches are not split below this fraction of the scene's extent (float32 ray offsets).
_MIN_SIZE = 1e-4


def split(patches, objects, which):
    """Cut the patches ``which`` (bool (n,) or indices) into one patch per quarter
    triangle.

    Returns
    -------
    PatchSet
        The new patches: the others unchanged, in the same order, each split patch
        replaced in place by its children (so every object's range stays contiguous).
    list
        ``objects`` with ``first_patch``, ``patches`` and ``mapping`` for the new set
        (``dataclasses.replace`` of each).
    parent : (n',) int
        The old patch of each new patch.
    """
    n = patches.n
    mark = np.zeros(n, dtype=bool)
    mark[np.asarray(which)] = True
    tri_mark = mark[patches.tri_patch]
    old_tris = np.flatnonzero(~tri_mark)
    cut = np.flatnonzero(tri_mark)
    v = patches.vertices[patches.triangles[cut]]  # (c, 3, 3)
    m01, m12, m20 = 0.5 * (v[:, 0] + v[:, 1]), 0.5 * (v[:, 1] + v[:, 2]), 0.5 * (v[:, 2] + v[:, 0])
    # Six points per cut triangle: its corners, then its edge midpoints; four children
    # in the parent's winding.
    pts = np.stack([v[:, 0], v[:, 1], v[:, 2], m01, m12, m20], axis=1).reshape(-1, 3)
    local = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]])
    base = len(patches.vertices) + 6 * np.arange(len(cut))
    kids = (local[None] + base[:, None, None]).reshape(-1, 3)
    kid_owner = np.repeat(patches.tri_patch[cut], 4)  # old patch of each child triangle
    # New indices: an unsplit patch keeps one slot, a split one gets one per child
    # triangle, in the old order.
    slots = np.where(mark, np.bincount(kid_owner, minlength=n), 1)
    start = np.concatenate([[0], np.cumsum(slots)])
    new_of_old = start[patches.tri_patch[old_tris]]
    order = np.argsort(kid_owner, kind="stable")
    # Each child's rank among the children of its patch.
    rank = np.empty(len(kid_owner), dtype=np.int64)
    first_kid = np.searchsorted(kid_owner[order], kid_owner[order], side="left")
    rank[order] = np.arange(len(kid_owner)) - first_kid
    kid_patch = start[kid_owner] + rank
    parent = np.repeat(np.arange(n), slots)
    new = PatchSet(np.concatenate([patches.vertices, pts]),
                   np.concatenate([patches.triangles[old_tris], kids]),
                   np.concatenate([new_of_old, kid_patch]),
                   patches.rho[parent], patches.emission[parent],
                   [patches.names[p] for p in parent] if len(patches.names) == n else [])
    return new, [_carry(o, new, start) for o in objects], parent


def _carry(o, new, start):
    """Object ``o`` with its range and corner mapping on the split patch set."""
    first, last = int(start[o.first_patch]), int(start[o.first_patch + o.patches])
    loops, patch, weight = o.mapping
    # Every child of each mapped parent, with the parent's weight shared out.
    count = start[o.first_patch + 1:o.first_patch + o.patches + 1] - \
        start[o.first_patch:o.first_patch + o.patches]
    k = count[patch]
    rows = np.repeat(np.arange(len(patch)), k)
    child = np.repeat(start[o.first_patch + patch] - first, k) + \
        (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k))
    share = new.area[first + child]
    if o.corner_points is not None:
        d = new.centroid[first + child] - o.corner_points[loops[rows]]
        share = share / (np.einsum("ij,ij->i", d, d) + 1e-6 * new.area[first + child])
    total = np.bincount(rows, share, minlength=len(patch))
    w = weight[rows] * share / total[rows]
    return replace(o, first_patch=first, patches=last - first, loops=loops[rows],
                   patch=child, weight=w)


# -- where to refine -----------------------------------------------------------------
def _sub_points(patches, rows=None):
    """Points inside each patch (6 per triangle: its corners and its edge midpoints, each
    ``_POINT_PULL`` of the way to the centroid; only the patches ``rows``, bool (n,), if
    given), their patch and the patch's normal."""
    tris = np.arange(len(patches.triangles)) if rows is None else \
        np.flatnonzero(rows[patches.tri_patch])
    v = patches.vertices[patches.triangles[tris]]
    c = v.mean(axis=1, keepdims=True)
    v = np.concatenate([v, 0.5 * (v + np.roll(v, -1, axis=1))], axis=1)
    pts = (v + _POINT_PULL * (c - v)).reshape(-1, 3)
    owner = np.repeat(patches.tri_patch[tris], 6)
    return pts, owner, patches.normal[owner]


def direct_variation(patches, caster, lamps, *, seed=0, rows=None):
    """(n,) largest deviation of the direct irradiance (lamps and emitters, RGB norm) at
    points inside each patch from its least-squares plane over those points (only at the
    patches ``rows``, bool (n,), if given: zero at the others).

    A variation linear across a patch is what its mean resolves: the vertex light is
    taken at the vertices themselves, and what other surfaces gather from the patch
    averages a linear variation out (to first order in the patch's size over their
    distance; nearer surfaces are the near-contact rule's). What the plane misses (a
    shadow or penumbra edge, the peak under a lamp) is what splitting resolves.
    """
    if rows is not None and not rows.any():
        return np.zeros(patches.n)
    pts, owner, nrm = _sub_points(patches, rows)
    H = np.zeros((len(pts), 3))
    if lamps:
        H += irradiance_at(pts, nrm, caster, lamps, samples=_POINT_SAMPLES, seed=seed + 101)
    if patches.emission.any():
        H += emitter_irradiance_at(pts, nrm, patches, caster, samples=_POINT_SAMPLES,
                                   seed=seed + 103)
    fit = _plane_fit(pts - patches.centroid[owner], patches.normal[owner], owner, H,
                     np.ones(len(pts)), patches.n)
    out = np.zeros(patches.n)
    np.maximum.at(out, owner, np.linalg.norm(H - fit, axis=1))
    return out


def _plane_fit(offset, normal, group, values, weight, groups):
    """The weighted least-squares fit a + b u + c v of ``values`` (m, k) within each
    ``group`` (m,) of points at ``offset`` (m, 3) from a point of their group, u and v
    along the tangents of their group's mean ``normal`` (m, 3) (one frame a group, also
    on a curved surface); a group of fewer than three points, or degenerate, gets its
    weighted mean. Returns the fitted values (m, k)."""
    mean = _group_sums(group, normal, np.ones(len(group)), groups)
    mean /= np.maximum(np.linalg.norm(mean, axis=1), 1e-300)[:, None]
    mean[~mean.any(axis=1)] = (0.0, 0.0, 1.0)  # no points: any frame
    frame = tangent_frames(mean)[group]
    X = np.stack([np.ones(len(offset)), np.einsum("ij,ij->i", offset, frame[:, 0]),
                  np.einsum("ij,ij->i", offset, frame[:, 1])], axis=1)
    wX = X * weight[:, None]
    # Sums per group by bincount (``np.add.at`` is many times slower).
    XtX = np.stack([_group_sums(group, X, wX[:, a], groups) for a in range(3)], axis=1)
    XtY = np.stack([_group_sums(group, values, wX[:, a], groups) for a in range(3)], axis=1)
    # Scale-free conditioning test: a group on a line or a point falls back to its mean.
    scale = np.maximum(XtX[:, 1, 1] + XtX[:, 2, 2], 1e-150)
    flat = XtX[:, 1, 1] * XtX[:, 2, 2] - XtX[:, 1, 2] ** 2
    solid = flat / scale ** 2 > 1e-6
    coef = np.zeros_like(XtY)
    coef[:, 0] = XtY[:, 0] / np.maximum(XtX[:, 0, 0], 1e-300)[:, None]
    coef[solid] = _solve3(XtX[solid], XtY[solid])
    return np.einsum("ik,ikc->ic", X, coef[group])


def _group_sums(group, values, weight, groups):
    """(groups, k) sums of ``weight`` (m,) times ``values`` (m, k) within each group."""
    return np.stack([np.bincount(group, weight * values[:, c], minlength=groups)
                     for c in range(values.shape[1])], axis=1)


def _solve3(A, Y):
    """Solutions of the 3 x 3 systems A (g, 3, 3) X = Y (g, 3, k) by the adjugate:
    LAPACK's batched solve of many tiny systems is far slower."""
    cof = np.empty_like(A)
    for i in range(3):
        for j in range(3):
            r, c = [k for k in range(3) if k != i], [k for k in range(3) if k != j]
            cof[:, j, i] = (-1) ** (i + j) * (A[:, r[0], c[0]] * A[:, r[1], c[1]]
                                               - A[:, r[0], c[1]] * A[:, r[1], c[0]])
    det = np.einsum("gj,gj->g", A[:, 0], cof[:, :, 0])
    return np.einsum("gij,gjk->gik", cof, Y) / det[:, None, None]


def reflected_noise(ff, reflected):
    """(N,) standard deviation (RGB norm) of each patch's gathered reflected light from
    its form factors' rays, ``reflected`` (N, 3) the solved B1 of all patches: one ray
    from patch i brings the B1 of the patch it hits, so the estimate's variance is
    (sum_j F_ij B_j^2 - (sum_j F_ij B_j)^2) / rays, the rays that leave the scene
    counted as bringing nothing (the sky's light per ray is not kept)."""
    B = np.asarray(reflected, dtype=np.float64)
    mean = ff.matmul(B)
    var = np.maximum(ff.matmul(B * B) - mean * mean, 0.0).sum(axis=1)
    return np.sqrt(var / max(1, ff.rays_per_patch))


def near_contact(patches, caster, *, seed=0, reach=CONTACT_REACH):
    """(n,) bool: the patch, or a patch it sees, is closer to the other than ``reach``
    times its own size (the square root of its area).

    ``_CONTACT_RAYS`` cosine-distributed rays from each patch's centroid.
    """
    n, K = patches.n, _CONTACT_RAYS
    rng = np.random.default_rng(seed + 107)
    u = rng.random((n, K, 2))
    r, phi = np.sqrt(u[..., 0]), 2 * np.pi * u[..., 1]
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u[..., 0])], axis=-1)
    dirs = np.einsum("nkj,nji->nki", local, tangent_frames(patches.normal)).reshape(-1, 3)
    lift = caster.offsets(patches.centroid)[:, None] * patches.normal
    origins = np.repeat(patches.centroid + lift, K, axis=0)
    prim, dist = caster.hit(origins, dirs)
    hit = prim >= 0
    src = np.repeat(np.arange(n), K)[hit]
    j = patches.tri_patch[prim[hit]]
    d = dist[hit].astype(np.float64)
    size = np.sqrt(patches.area)
    close_self = d < reach * size[src]
    close_other = d < reach * size[j]
    out = np.zeros(n, dtype=bool)
    out[src[close_self | close_other]] = True
    out[j[close_other]] = True
    return out


def indicators(patches, caster, lamps, reflected, *, gathered=None, parent=None,
               parent_gathered=None, noise=None, parent_noise=None, seed=0,
               variation=None):
    """(n,) relative indicator of unresolved light per patch, and (n,) near contact.

    The indicator is the larger of two deviations, each relative to the patch's
    reflected light ``reflected`` (floored at 2% of the scene's mean, so dark corners
    do not dominate):

    - the direct light's deviation from its plane inside the patch, reflected (rho /
      pi) (``direct_variation``; ``variation`` if already known: a refined level
      computes it for its new patches only);
    - after a split (``parent`` (n,): each patch's patch on the level before): how far
      the interreflected light ``gathered`` (the reflected light less its direct part)
      of the children of one patch departs from their own plane (a gradient the split
      did not resolve), and how far their mean moved from their parent's
      (``parent_gathered``; for a patch not split: its change), each net of the form
      factors' noise (``noise``, ``parent_noise``: ``reflected_noise``): a change
      within ``_DETECT`` standard deviations of that noise is no sign of anything.
    """
    B = np.linalg.norm(reflected, axis=1)
    floor = 0.02 * float(np.average(B, weights=patches.area)) + 1e-30
    rho = patches.rho.mean(axis=1)
    if variation is None:
        variation = direct_variation(patches, caster, lamps, seed=seed)
    ind = rho * variation / np.pi
    if parent is not None:
        ind = np.maximum(ind, _family_change(patches, gathered, parent, parent_gathered,
                                             noise, parent_noise))
    return ind / np.maximum(B, floor), near_contact(patches, caster, seed=seed)


def _family_change(patches, gathered, parent, parent_gathered, noise, parent_noise):
    """(n,) the change of ``indicators``: each patch's departure from its family's plane
    and its family's move from the parent, net of noise (RGB norm)."""
    n = patches.n
    k = np.bincount(parent, minlength=len(parent_gathered))
    size = k[parent]
    area = patches.area
    # The family's plane through its area-weighted centroid: offsets from it.
    total = np.maximum(np.bincount(parent, area, minlength=len(k)), 1e-300)[:, None]
    centre = _group_sums(parent, patches.centroid, area, len(k)) / total
    fit = _plane_fit(patches.centroid - centre[parent], patches.normal, parent,
                     gathered, area, len(k))
    mean = _group_sums(parent, gathered, area, len(k)) / total
    sig = np.zeros(n) if noise is None else noise
    psig = np.zeros(len(k)) if parent_noise is None else parent_noise
    # A residual from a plane through k values keeps (k - 3) / k of each one's variance;
    # the family's mean has its children's variance over k (equal areas).
    resid = np.sum((gathered - fit) ** 2, axis=1)
    resid -= _DETECT ** 2 * sig ** 2 * np.maximum(size - 3, 0) / np.maximum(size, 1)
    resid[size < 4] = 0.0
    mean_sig2 = np.bincount(parent, sig ** 2, minlength=len(k)) / np.maximum(k, 1) ** 2
    moved = np.sum((mean - parent_gathered) ** 2, axis=1)
    moved -= _DETECT ** 2 * (mean_sig2 + psig ** 2)
    return np.sqrt(np.maximum(np.maximum(resid, 0.0), np.maximum(moved, 0.0)[parent]))


def choose(patches, indicator, contact, target, *, min_size):
    """Patches to split: indicator above ``target`` or near contact, and larger than
    ``min_size`` (the square root of their area, metres)."""
    big = np.sqrt(patches.area) > max(min_size, _MIN_SIZE * patches.extent)
    return np.flatnonzero(big & ((indicator > target) | contact))


def grown(patches, chosen):
    """The patch count after splitting ``chosen`` (one patch per quarter triangle)."""
    tris = np.bincount(patches.tri_patch, minlength=patches.n)[chosen]
    return int(patches.n + (4 * tris - 1).sum())


def limit(patches, chosen, indicator, contact, most):
    """The first of ``chosen`` (near contact first, then by falling indicator) whose
    split leaves at most ``most`` patches: a level's growth bounded, the worst kept."""
    chosen = np.asarray(chosen)
    if grown(patches, chosen) <= most:
        return chosen
    rank = chosen[np.lexsort((-indicator[chosen], ~contact[chosen]))]
    tris = np.bincount(patches.tri_patch, minlength=patches.n)[rank]
    keep = np.searchsorted(patches.n + np.cumsum(4 * tris - 1), most, side="right")
    return np.sort(rank[:keep])


# -- the error at the corners ----------------------------------------------------------
def corner_error(a, b, weights, reference=None):
    """Area-weighted RMS of ``|a - b|`` (m, 3) relative to ``reference`` (default
    ``b``), each corner's denominator at least 5% of the reference's weighted mean (so
    a corner that is nearly black counts by its absolute error, not by an unbounded
    ratio)."""
    ref = b if reference is None else reference
    size = np.linalg.norm(ref, axis=1)
    w = np.asarray(weights, dtype=np.float64)
    if not len(size) or w.sum() <= 0:
        return 0.0
    floor = DARK * np.average(size, weights=w)
    if floor <= 0:
        return 0.0
    rel = np.linalg.norm(a - b, axis=1) / np.maximum(size, floor)
    return float(np.sqrt(np.average(rel * rel, weights=w)))


def field_error(a, b, weights):
    """sqrt(sum w |a - b|^2 / sum w |b|^2) over the corners (RGB vectors): the field
    error, the accuracy benchmark's headline measure, in which a one-level bake
    estimates its own error (``pipeline.one_level_estimate``)."""
    return squared_field_error(np.einsum("ij,ij->i", a - b, a - b), b, weights)


def squared_field_error(diff_sq, reference, weights):
    """``field_error`` from per-corner squared differences ``diff_sq`` (m,), which may
    be an estimate below zero (a product of two independent changes): sqrt(max(sum w
    diff_sq, 0) / sum w |reference|^2)."""
    w = np.asarray(weights, dtype=np.float64)
    total = float(np.sum(w * np.einsum("ij,ij->i", reference, reference)))
    return float(np.sqrt(max(float(np.sum(w * diff_sq)), 0.0) / total)) if total > 0 else 0.0
