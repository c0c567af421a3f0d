"""The report's test scene: a sphere in the middle of a closed room (section 5 of Baranoski,
Bramley and Shirley, "Iterative methods for fast radiosity solutions").

A cube of side 6 centred at the origin (z up), each face cut into ``grid`` x ``grid``
square patches facing inwards; a UV sphere of ``sphere_patches`` flat facets facing
outwards at the centre; the light is the ceiling patches whose centres lie in the
central third of the ceiling (the 4 x 4 = 16 central patches at grid 12), emitting
E = 1. The cases differ only in sphere radius and average reflectivity:

=====  ======  =======  =================
case   radius  rho_avg  report's density
=====  ======  =======  =================
A      2       0.24     53%
B      2       0.46     53%
C      2       0.77     53%
D      2       0.88     53%
E      1       0.78     70%
F      1       0.89     70%
=====  ======  =======  =================

Reflectivity: one grey rho per surface, ``SURFACES`` (the floor, the ceiling, each of
the four walls, the light and the sphere), from ``CASES``. rho_avg is the area-weighted
mean, sum rho_i A_i / sum A_i, as in the report; at build time the recorded values are
shifted together (``tools.lab.spectrum.onto_mean``) so that it is met exactly at any
``grid`` and ``sphere_patches``. ``uniform=True`` gives every patch rho_avg instead, and
``sphere_rho`` gives the sphere its own rho with one rho for the whole room solved for
rho_avg.
"""

from __future__ import annotations

import numpy as np

from radiosity_addon.core.patches import PatchSet
from tools.lab.spectrum import onto_mean

#: The surfaces that get their own rho: a real room's six faces, its light and the sphere.
SURFACES = ("floor", "ceiling", "wall_x-", "wall_x+", "wall_y-", "wall_y+", "light", "sphere")

#: The bounds of every fitted rho: above 0, so no row of G is emptied and the density
#: of G is that of F in every case, as the report's (53% in A-D alike).
RHO_BOUNDS = (0.01, 0.99)

#: case -> sphere radius, rho_avg, the report's matrix density, the report's extreme
#: eigenvalues of the symmetrized system (Figures 2 and 3; none for F) and one rho per
#: surface, the output of ``python blender_scripts/paper.py --fit`` (grid 12, 128
#: sphere facets, 8000 rays per patch; ``tools.lab.spectrum.fit_reflectances``) rounded
#: to 4 decimals. F has no target and keeps rho_avg everywhere.
CASES = {
    "A": {"radius": 2.0, "rho_avg": 0.24, "density": 0.53, "report": (0.7049, 1.156),
          "rho": {"floor": 0.0100, "ceiling": 0.5187, "wall_x-": 0.4158, "wall_x+": 0.1207,
                  "wall_y-": 0.0100, "wall_y+": 0.4162, "light": 0.0102, "sphere": 0.2437}},
    "B": {"radius": 2.0, "rho_avg": 0.46, "density": 0.53, "report": (0.4403, 1.312),
          "rho": {"floor": 0.0408, "ceiling": 0.9521, "wall_x-": 0.8255, "wall_x+": 0.0405,
                  "wall_y-": 0.1533, "wall_y+": 0.8241, "light": 0.3537, "sphere": 0.4527}},
    "C": {"radius": 2.0, "rho_avg": 0.77, "density": 0.53, "report": (0.1692, 1.451),
          "rho": {"floor": 0.9900, "ceiling": 0.3954, "wall_x-": 0.0100, "wall_x+": 0.9900,
                  "wall_y-": 0.9900, "wall_y+": 0.9900, "light": 0.0100, "sphere": 0.9900}},
    "D": {"radius": 2.0, "rho_avg": 0.88, "density": 0.53, "report": (0.07221, 1.492),
          "rho": {"floor": 0.9900, "ceiling": 0.2027, "wall_x-": 0.9900, "wall_x+": 0.9900,
                  "wall_y-": 0.9900, "wall_y+": 0.9900, "light": 0.0100, "sphere": 0.9900}},
    "E": {"radius": 1.0, "rho_avg": 0.78, "density": 0.70, "report": (0.1846, 1.352),
          "rho": {"floor": 0.9900, "ceiling": 0.0100, "wall_x-": 0.9900, "wall_x+": 0.7557,
                  "wall_y-": 0.7645, "wall_y+": 0.9900, "light": 0.9900, "sphere": 0.9900}},
    "F": {"radius": 1.0, "rho_avg": 0.89, "density": 0.70, "report": None, "rho": None},
}

# Each room face as (name, corner, u edge, v edge): u x v is the inward normal.
_FACES = (
    ("floor",   (-1, -1, -1), (1, 0, 0), (0, 1, 0)),
    ("ceiling", (-1, -1, 1), (0, 1, 0), (1, 0, 0)),
    ("wall_y-", (-1, -1, -1), (0, 0, 1), (1, 0, 0)),
    ("wall_y+", (-1, 1, -1), (1, 0, 0), (0, 0, 1)),
    ("wall_x-", (-1, -1, -1), (0, 1, 0), (0, 0, 1)),
    ("wall_x+", (1, -1, -1), (0, 0, 1), (0, 1, 0)),
)


def sphere_in_room(case="A", grid=12, sphere_patches=128, *, side=6.0, radius=None,
                   uniform=False, sphere_rho=None, rho_per_patch=None, emission=1.0):
    """Build the sphere-in-room scene of one of the report's cases.

    Parameters
    ----------
    case : {"A", "B", "C", "D", "E", "F"}
        Sets the sphere radius, rho_avg and the rho per surface (see ``CASES``).
    grid : int
        Patches along each edge of each room face (12 in the report: 864 room patches).
    sphere_patches : int
        Facets of the sphere, ``2 k^2`` for k rings of 2k segments (128: 8 x 16).
    side : float
        Edge of the cube.
    radius : float, optional
        Overrides the case's sphere radius (given for a cube of side 6).
    uniform : bool
        Every patch at rho_avg instead of the case's rho per surface.
    sphere_rho : float, optional
        Reflectivity of the sphere, with one rho for the whole room solved for rho_avg.
    rho_per_patch : (n,) float, optional
        One rho per patch (in patch order) instead of one per surface, put back on
        rho_avg exactly (``tools.lab.spectrum.onto_mean``), e.g. the values of
        ``paper.py --fit --per-patch``.
    emission : float
        Emitted radiosity of the light patches.

    Returns
    -------
    patches : PatchSet
        Room patches first (face by face, row-major), then the sphere's.
    meta : dict
        ``case``, ``rho_avg``, ``rho`` (surface -> rho), ``radius``, ``side``,
        ``grid``, ``light`` (patch indices), ``surface`` (the ``SURFACES`` name of
        each patch: a face of the room, ``light`` or ``sphere``), ``faces`` (vertex
        indices of each patch's
        polygon, for building a mesh) and ``report_density``.
    """
    if case not in CASES:
        raise ValueError(f"unknown case {case!r}; choose one of {', '.join(CASES)}")
    if grid < 1:
        raise ValueError("grid must be at least 1")
    if sum((bool(uniform), sphere_rho is not None, rho_per_patch is not None)) > 1:
        raise ValueError("give at most one of uniform, sphere_rho and rho_per_patch")
    rings = int(round(np.sqrt(sphere_patches / 2)))
    if rings < 2 or 2 * rings * rings != sphere_patches:
        raise ValueError(f"sphere_patches must be 2 k^2 with k >= 2 (8, 18, 32, ..., 128), "
                         f"not {sphere_patches}")
    spec = CASES[case]
    rho_avg = spec["rho_avg"]
    radius = spec["radius"] * side / 6.0 if radius is None else float(radius)
    if not 0 < radius < side / 2:
        raise ValueError("the sphere must fit inside the room")

    room_v, room_faces, surface = _room(side, grid)
    sph_v, sph_faces = _uv_sphere(radius, rings)
    vertices = np.vstack([room_v, sph_v])
    faces = room_faces + [[len(room_v) + k for k in f] for f in sph_faces]
    surface += ["sphere"] * len(sph_faces)
    triangles, tri_patch = _triangulate(faces)

    # Areas before materials: the rho that meets rho_avg depends on them.
    probe = PatchSet(vertices, triangles, tri_patch, np.zeros(len(faces)), np.zeros(len(faces)))
    # The central third of the ceiling; half a patch of slack keeps the count exact.
    c = probe.centroid
    half = side / 6.0 - 1e-6 * side
    light = np.flatnonzero((np.array(surface) == "ceiling")
                           & (np.abs(c[:, 0]) < half) & (np.abs(c[:, 1]) < half))
    for i in light:
        surface[i] = "light"
    group = np.array(surface)
    area = {s: float(probe.area[group == s].sum()) for s in SURFACES}

    if sphere_rho is not None:
        room = (rho_avg * sum(area.values()) - sphere_rho * area["sphere"]) \
            / (sum(area.values()) - area["sphere"])
        chosen = dict.fromkeys(SURFACES, room) | {"sphere": float(sphere_rho)}
    elif uniform or spec["rho"] is None:
        chosen = dict.fromkeys(SURFACES, rho_avg)
    else:
        # The light's and the sphere's areas depend on the resolution: one common shift
        # puts the recorded values back on rho_avg exactly.
        values = onto_mean([spec["rho"][s] for s in SURFACES], [area[s] for s in SURFACES],
                           rho_avg, *RHO_BOUNDS)
        chosen = dict(zip(SURFACES, values.tolist()))
    if not all(0 <= v < 1 for v in chosen.values()):
        raise ValueError(f"no reflectivities in [0, 1) reach rho_avg = {rho_avg} with "
                         + ", ".join(f"{k} {v:.3f}" for k, v in chosen.items()))
    rho = np.array([chosen[g] for g in group])
    if rho_per_patch is not None:
        given = np.asarray(rho_per_patch, dtype=np.float64)
        lo, top = RHO_BOUNDS
        if given.shape != rho.shape or not np.all((given >= lo) & (given <= top)):
            raise ValueError(f"rho_per_patch must hold {len(rho)} values in [{lo}, {top}], "
                             f"one per patch of this grid and sphere")
        rho = onto_mean(given, probe.area, rho_avg, *RHO_BOUNDS)
        # Each surface's area-weighted mean stands for it in ``meta``.
        chosen = {s: float(probe.area[group == s] @ rho[group == s] / area[s])
                  for s in SURFACES}
    E = np.zeros(len(faces))
    E[light] = emission

    patches = PatchSet(vertices, triangles, tri_patch, rho, E, names=list(surface))
    meta = {"case": case, "rho_avg": rho_avg, "rho": {k: float(v) for k, v in chosen.items()},
            "radius": radius, "side": side, "grid": grid,
            "sphere_patches": sphere_patches, "light": light.tolist(),
            "surface": surface, "faces": faces, "report_density": spec["density"]}
    return patches, meta


def _room(side, grid):
    """Vertices, quads (inward winding) and a face name per patch of the cube's six faces."""
    h = side / 2.0
    t = np.linspace(0.0, 1.0, grid + 1)
    verts, quads, names = [], [], []
    for name, corner, u, v in _FACES:
        corner, u, v = (np.asarray(a, dtype=np.float64) for a in (corner, u, v))
        base = len(verts) * (grid + 1) ** 2
        # u and v are unit axes; corner is in units of h, the edges span the full side.
        pts = h * corner + side * (t[:, None, None] * u + t[None, :, None] * v)
        verts.append(pts.reshape(-1, 3))
        k = np.arange(grid)
        i, j = np.meshgrid(k, k, indexing="ij")
        a = base + i * (grid + 1) + j
        quads += np.stack([a, a + grid + 1, a + grid + 2, a + 1], axis=-1).reshape(-1, 4).tolist()
        names += [name] * grid * grid
    return np.vstack(verts), quads, names


def _uv_sphere(radius, rings):
    """A UV sphere of ``rings`` rings and ``2 rings`` segments, facets facing out.

    Like Blender's UV sphere: triangles at the poles, planar trapezoids elsewhere.
    """
    seg = 2 * rings
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]          # inner rings, from the top
    phi = np.linspace(0.0, 2 * np.pi, seg, endpoint=False)
    ring = np.stack([np.sin(theta)[:, None] * np.cos(phi), np.sin(theta)[:, None] * np.sin(phi),
                     np.repeat(np.cos(theta)[:, None], seg, axis=1)], axis=-1).reshape(-1, 3)
    top, bottom = len(ring), len(ring) + 1
    verts = radius * np.vstack([ring, [[0, 0, 1.0]], [[0, 0, -1.0]]])

    def vid(r, s):
        return r * seg + s % seg

    faces = [[top, vid(0, s), vid(0, s + 1)] for s in range(seg)]
    faces += [[vid(r, s), vid(r + 1, s), vid(r + 1, s + 1), vid(r, s + 1)]
              for r in range(rings - 2) for s in range(seg)]
    faces += [[bottom, vid(rings - 2, s + 1), vid(rings - 2, s)] for s in range(seg)]
    return verts, faces


def _triangulate(faces):
    """Fan-triangulate convex polygons: triangles and the patch of each."""
    tris, owner = [], []
    for p, f in enumerate(faces):
        for k in range(1, len(f) - 1):
            tris.append([f[0], f[k], f[k + 1]])
            owner.append(p)
    return np.array(tris, dtype=np.int64), np.array(owner, dtype=np.int64)
