"""Patches: the surfaces the radiosity system is solved on, as plain NumPy arrays.

A patch is a set of coplanar (or nearly coplanar) triangles with one reflectivity and
one emitted radiosity per colour channel. Everything downstream (ray casting, form
factors, solvers, writing colours back) only needs the arrays held here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class PatchError(ValueError):
    """The patch arrays cannot describe a radiosity scene (message says why)."""


@dataclass
class PatchSet:
    """Triangles grouped into patches, with per-patch material.

    Parameters
    ----------
    vertices : (nv, 3) float
        World-space vertex positions.
    triangles : (nt, 3) int
        Vertex indices of each triangle; winding gives the front side
        (counter-clockwise seen from the front, as in Blender).
    tri_patch : (nt,) int
        Patch index of each triangle, in ``0..n-1``; every patch owns a triangle.
    rho : (n, 3) or (n,) float
        Diffuse reflectivity (albedo) per patch and channel, in [0, 1].
    emission : (n, 3) or (n,) float
        Emitted radiosity (W/m^2, or any consistent unit) per patch and channel.
    names : list of str, optional
        A label per patch's owner (object name), for messages only.
    back_of : (nt,) int, optional
        Per triangle, -1 for a traced one, else the traced triangle whose back side it is
        (reversed; ``core.backsides``). Traced triangles come first and are all the ray
        caster holds. Default: every triangle is traced.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    tri_patch: np.ndarray
    rho: np.ndarray
    emission: np.ndarray
    names: list = field(default_factory=list)
    back_of: np.ndarray = None

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.triangles = np.ascontiguousarray(self.triangles, dtype=np.int64).reshape(-1, 3)
        self.tri_patch = np.ascontiguousarray(self.tri_patch, dtype=np.int64).reshape(-1)
        nt = len(self.triangles)
        if nt == 0:
            raise PatchError("no triangles: the scene has no faces to light")
        if len(self.tri_patch) != nt:
            raise PatchError(f"tri_patch has {len(self.tri_patch)} entries for {nt} triangles")
        if self.triangles.min() < 0 or self.triangles.max() >= len(self.vertices):
            raise PatchError("a triangle refers to a vertex that does not exist")
        if not np.isfinite(self.vertices).all():
            raise PatchError("vertex positions contain NaN or inf")
        n = int(self.tri_patch.max()) + 1 if nt else 0
        if self.tri_patch.min() < 0 or len(np.unique(self.tri_patch)) != n:
            raise PatchError("patch indices must cover 0..n-1 with no gaps")
        self.rho = _per_patch(self.rho, n, "rho")
        self.emission = _per_patch(self.emission, n, "emission")
        if (self.rho < 0).any() or (self.rho > 1).any():
            raise PatchError("reflectivity must lie in [0, 1]")
        if (self.emission < 0).any():
            raise PatchError("emission must be non-negative")
        if self.back_of is not None:
            self.back_of = np.ascontiguousarray(self.back_of, dtype=np.int64).reshape(-1)
            traced = int((self.back_of < 0).sum())
            if len(self.back_of) != nt or (self.back_of[:traced] >= 0).any() or \
                    (self.back_of[traced:] >= traced).any():
                raise PatchError("back_of must give -1 for the traced triangles, which come "
                                 "first, and a traced triangle for each back one")
        self._geometry()

    @property
    def n(self) -> int:
        """Number of patches."""
        return len(self.area)

    def _geometry(self):
        v = self.vertices[self.triangles]
        cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        self.tri_area = 0.5 * np.linalg.norm(cross, axis=1)
        n = len(self.rho)
        self.area = np.bincount(self.tri_patch, self.tri_area, minlength=n)
        # Area-weighted normal of each patch: robust for slightly non-planar quads.
        summed = np.zeros((n, 3))
        np.add.at(summed, self.tri_patch, 0.5 * cross)
        length = np.linalg.norm(summed, axis=1)
        self.normal = summed / np.where(length > 0, length, 1.0)[:, None]
        self.centroid = np.zeros((n, 3))
        np.add.at(self.centroid, self.tri_patch, v.mean(axis=1) * self.tri_area[:, None])
        self.centroid /= np.where(self.area > 0, self.area, 1.0)[:, None]
        if (self.area <= 0).any():
            bad = np.flatnonzero(self.area <= 0)
            raise PatchError(
                f"{len(bad)} patch(es) have zero area (first: patch {bad[0]}"
                f"{' of ' + self.names[bad[0]] if len(self.names) > bad[0] else ''}); "
                "remove degenerate faces before baking")
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        self.extent = float(np.linalg.norm(hi - lo))

    def reordered(self, order) -> "PatchSet":
        """The same patches renumbered: new patch p is old patch ``order[p]``
        (e.g. ``ordering.ranges_order(self.centroid, ranges)``)."""
        order = np.asarray(order, dtype=np.int64)
        if len(order) != self.n or not np.array_equal(np.sort(order), np.arange(self.n)):
            raise PatchError(f"order must be a permutation of the {self.n} patches")
        inverse = np.empty_like(order)
        inverse[order] = np.arange(self.n)
        names = [self.names[i] for i in order] if len(self.names) == self.n else self.names
        return PatchSet(self.vertices, self.triangles, inverse[self.tri_patch],
                        self.rho[order], self.emission[order], names, self.back_of)

    def emitters(self) -> np.ndarray:
        """Indices of patches that emit in any channel."""
        return np.flatnonzero(self.emission.max(axis=1) > 0)


def _per_patch(values, n, what):
    a = np.asarray(values, dtype=np.float64)
    if a.ndim == 1:
        a = np.repeat(a[:, None], 3, axis=1)
    if a.shape != (n, 3):
        raise PatchError(f"{what} must have shape ({n}, 3) or ({n},), got {a.shape}")
    if not np.isfinite(a).all():
        raise PatchError(f"{what} contains NaN or inf")
    return np.ascontiguousarray(a)


@dataclass
class ObjectPatches:
    """Where one object's patches sit in the patch arrays, and how they map to its corners.

    ``loops``, ``patch`` and ``weight`` list (face corner, local patch, weight) triples:
    a corner's colour is the weighted mean of its patches'. ``corner_points`` (corners,
    3) are the world positions of the corners' vertices. Instances have no corners.
    ``receives``: colours are asked for (else it only lights, shadows and reflects);
    ``linked``: its data comes from a library (read-only).
    """

    name: str
    first_patch: int
    patches: int
    loops: np.ndarray
    patch: np.ndarray
    weight: np.ndarray
    receives: bool = True
    linked: bool = False
    corner_points: np.ndarray = None

    @property
    def writable(self):
        """Colours are written to it: it receives and is not linked from a library."""
        return self.receives and not self.linked

    @property
    def mapping(self):
        return self.loops, self.patch, self.weight
