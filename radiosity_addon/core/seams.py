"""Corners on concave seams: another surface passes through the corner's vertex, in
front of its face (a wall's foot on the floor, the floor's edge under a wall, a box's
bottom corners on the floor it stands on).

Light is evaluated at each corner a little inside its face (``pipeline.corner_frame``).
Off the seams that distance is kept small, so the light there is the vertex's; on a
seam the other surface is as near as that distance, and a gather's rays would start
against it, so a seam corner keeps a larger one.
"""

from __future__ import annotations

import numpy as np

# A probe runs at this fraction of its length above the face: a surface through the
# vertex that rises from the face at more than about 14 degrees (a fold, not a gentle
# curve) crosses it, one a little above the face (an object standing 1 cm above the
# floor) does not.
_HEIGHT = 0.25


def on_seams(vertices, towards, normals, caster):
    """(m,) bool: whether each corner's vertex lies on a concave seam.

    Parameters
    ----------
    vertices : (m, 3) float
        The corners' vertices.
    towards : (m, 3) float
        From each vertex a short way into its face (towards its centre): the probe's
        length and, reversed, its direction.
    normals : (m, 3) float
        The faces' unit normals.
    caster : RayCaster

    Notes
    -----
    A probe starts at the vertex plus ``towards``, lifted ``_HEIGHT`` of that length
    off the face, and runs back over the vertex to as far beyond it: a surface through
    the vertex in front of the face stops it. A coplanar neighbour, or one that falls
    away behind a convex edge, lies below it.
    """
    m = len(vertices)
    if not m:
        return np.zeros(0, dtype=bool)
    length = np.linalg.norm(towards, axis=1)
    ok = length > 0
    start = vertices + towards + _HEIGHT * length[:, None] * normals
    direction = -towards / np.where(ok, length, 1.0)[:, None]
    seam = np.zeros(m, dtype=bool)
    rows = np.flatnonzero(ok)
    seam[rows] = ~caster.visible(start[rows], direction[rows], 2.0 * length[rows])
    return seam
