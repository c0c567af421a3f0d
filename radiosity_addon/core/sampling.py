"""Low-discrepancy sample points on patches and cosine-distributed directions.

Every patch gets the same Kronecker (R4) sequence with its own random Cranley-Patterson
shift: the points of one patch are stratified over its area and hemisphere (error falls
faster than 1/sqrt(N)), while patches stay independent of each other. Everything is
vectorised over all rays of a batch of patches at once.
"""

from __future__ import annotations

import numpy as np

# Generalised golden ratio for 4 dimensions: root of x^5 = x + 1.
_PHI4 = 1.1673039782614187
_ALPHA = np.array([_PHI4 ** -(d + 1) for d in range(4)]) % 1.0


def r4_sequence(count, shifts):
    """(len(shifts) * count, 4) points: ``count`` R4 points per shift, patch-major."""
    k = np.arange(1, count + 1, dtype=np.float64)[:, None] * _ALPHA  # (count, 4)
    return ((shifts[:, None, :] + k[None]) % 1.0).reshape(-1, 4)


class PatchSampler:
    """Area-uniform points on a patch set's triangles, grouped by patch."""

    def __init__(self, patches):
        self.patches = patches
        order = np.argsort(patches.tri_patch, kind="stable")
        self.tri_sorted = order
        tp = patches.tri_patch[order]
        frac = patches.tri_area[order] / patches.area[tp]
        # cum[t] = patch index + fraction of that patch's area up to and including t.
        ends = np.cumsum(frac)
        starts_of_patch = np.concatenate([[0.0], np.cumsum(np.bincount(tp, frac))])[:-1]
        self.cum = tp + (ends - starts_of_patch[tp])
        self.cum[np.r_[tp[1:] != tp[:-1], True]] = tp[np.r_[tp[1:] != tp[:-1], True]] + 1.0
        self.width = frac
        v = patches.vertices[patches.triangles]
        cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        self.tri_normal = cross / np.linalg.norm(cross, axis=1, keepdims=True).clip(1e-300)
        self.frames = tangent_frames(patches.normal)

    def points(self, patch_ids, u1, u2):
        """Points (m, 3), their triangles (m,) for patch ids with uniforms u1, u2 in [0, 1)."""
        key = patch_ids + u1
        pos = np.searchsorted(self.cum, key, side="right")
        pos = np.minimum(pos, len(self.cum) - 1)
        tri = self.tri_sorted[pos]
        lo = self.cum[pos] - self.width[pos]
        a = np.clip((key - lo) / self.width[pos], 0.0, 1.0)
        s = np.sqrt(a)
        v = self.patches.vertices[self.patches.triangles[tri]]
        p = (v[:, 0] * (1 - s)[:, None] + v[:, 1] * (s * (1 - u2))[:, None]
             + v[:, 2] * (s * u2)[:, None])
        return p, tri


def tangent_frames(normals):
    """(n, 3, 3) orthonormal frames whose third row is the normal."""
    n = np.asarray(normals, dtype=np.float64)
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t = np.cross(n, helper)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(n, t)
    return np.stack([t, b, n], axis=1)


def cosine_directions(frames, u3, u4):
    """Cosine-weighted unit directions in each ray's frame (Malley's method)."""
    r = np.sqrt(u3)
    phi = 2.0 * np.pi * u4
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1.0 - u3))], axis=1)
    return np.einsum("mk,mkj->mj", local, frames)
