"""The bake as typed stages, Blender-free; data goes one way:

    patches -> form factors (``Geometry``) -> emission (``Emission``) -> solution
    (``Solution``) -> vertex light (``VertexLight``) -> colours (``ObjectColours``)
    -> report (dict)

One emission rule serves the still bake and every daylight frame: each source's
direct irradiance at the patches is estimated with shadow rays (lamps, the sun,
emissive patches) or through the form-factor rays that escaped (the world, a sky),
and the system carries only the light reflected after that first bounce:

    G B1 = rho H_direct / pi,    B = Le + B1,

so ``F @ Le`` (the noisy few hits a small emitter gets from shooting) never enters
(``core/emitters.py``). ``blender/bake.py`` reads the scene, runs these stages on
its worker thread and writes the colours.
"""

from __future__ import annotations

import hashlib
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from itertools import islice

import numpy as np

from . import backsides, formfactors, probes, refine, seams
from . import contact as near_rule
from .contact import FrameLight, near_contact, short_hits
from .emitters import emitter_irradiance, emitter_irradiance_at
from .ffcache import cached_form_factors
from .gather import NearContact, gather_irradiance
from .history import max_unshot_power
from .lamps import COVER_REACH, LitPoints, direct_irradiance, irradiance_at
from .raycast import RayCaster
from .solvers import SolveError, choose_method
from .solvers import solve as solve_system
from .solvers.base import BREAKDOWN, CANCELLED, DIVERGED, Cancelled
from .system import RadiositySystem

# Histories longer than this are thinned where they are stored (the plot needs no more).
_HISTORY_POINTS = 400
# Light at vertices is evaluated this fraction of the way from each corner's vertex
# towards its face's centre: inside the face, and near enough to the vertex that the
# light there is the vertex's (by a box 1 cm above the floor the light changes within
# millimetres); at least _PULL_FLOOR times the lift of a ray leaving there
# (``RayCaster.offsets``). On a concave seam (``core.seams``), where the other surface
# is as near, _SEAM_PULL: a gather's rays must not start against it.
_CORNER_PULL = 0.002
_PULL_FLOOR = 4.0
_SEAM_PULL = 0.02
# Weight, in a corner's mean, of a patch of the other kind (covered or open).
_COVERED_WEIGHT = 1e-3
# Entries of the gather matrix per block of its product.
_GATHER_BLOCK = 1 << 18


class BakeError(RuntimeError):
    """The bake stopped; the message is meant for the user."""


# -- form factors ------------------------------------------------------------------
@dataclass(frozen=True)
class Geometry:
    """What the geometry alone decides: the patches solved for (the given ones, then a
    back patch for each face whose back rays reach: ``core.backsides``), their form
    factors, the ray caster of their traced triangles, which patches are covered by a
    nearby back side, and notes."""

    patches: object  # PatchSet
    form_factors: object  # formfactors.FormFactors
    caster: RayCaster
    covered: np.ndarray  # (n,) bool
    source: str  # "computed", "disk cache" or "memory"
    notes: tuple = ()


def geometry_key(patches, settings):
    """(digest of the patch geometry, the form-factor settings): the stores' key."""
    h = hashlib.sha1()
    for a in (patches.vertices, patches.triangles, patches.tri_patch):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest(), tuple(settings.form_factor_key().items())


class FormFactorStore:
    """The last ``Geometry`` kept in memory, so a re-solve skips the form factors."""

    def __init__(self):
        self._key, self._geometry = None, None

    def get(self, key, patches):
        """The stored ``Geometry`` (source "memory", no notes) if ``key`` matches, else
        None; its patches are ``patches`` (as read: their materials may have changed) with
        the stored back sides."""
        if self._geometry is None or key != self._key:
            return None
        return replace(self._geometry, source="memory", notes=(),
                       patches=backsides.like(patches, self._geometry.patches))

    def put(self, key, geometry):
        self._key, self._geometry = key, geometry

    def clear(self):
        self._key, self._geometry = None, None

    def describe(self):
        """``{"patches", "settings"}`` of what is stored, or None."""
        if self._geometry is None:
            return None
        return {"patches": self._geometry.form_factors.n, "settings": dict(self._key[1])}


@contextmanager
def _memory_refusal():
    """Turn a ``MemoryError`` into a ``BakeError`` that says what to change."""
    try:
        yield
    except MemoryError as exc:  # FormFactorMemoryError says what to change; others do not
        raise BakeError(str(exc) or "out of memory computing form factors: use fewer "
                        "patches or raise the memory budget") from exc


def form_factors(patches, settings, *, progress=None) -> Geometry:
    """Form factors of ``patches`` per ``settings`` (``BakeSettings``), from the disk
    cache when it holds them, with the covered patches and the flipped-normal notes.

    Faces whose back rays reach from the open get a back patch first (``backsides``):
    the stages after this one take ``Geometry.patches``, which are then more than
    ``patches`` (the same object when no back is reached)."""
    kw = dict(estimator=settings.estimator, rays_per_patch=settings.rays_per_patch,
              reciprocity=settings.reciprocity, storage=settings.storage,
              memory_budget=settings.memory_budget_bytes)
    with _memory_refusal():
        formfactors.plan_form_factors(patches, **kw)  # before even the caster is built
    caster = backsides.ray_caster(patches)
    notes = []  # a damaged cache entry, replaced; the back sides
    if patches.back_of is None:
        faces = np.flatnonzero(backsides.reached(patches, caster, seed=settings.seed))
        if len(faces):
            patches = backsides.with_back_sides(patches, faces)
            caster = backsides.ray_caster(patches)
            notes.append(f"{len(faces)} faces reflect light from their back side too (it is "
                         "reached from outside: single-plane surfaces)")
            with _memory_refusal():
                formfactors.plan_form_factors(patches, **kw)

    def compute():
        with _memory_refusal():
            return formfactors.compute_form_factors(patches, seed=settings.seed,
                                                    caster=caster, progress=progress, **kw)

    ff, hit = cached_form_factors(patches, compute, cache_dir=settings.cache_dir or None,
                                  settings=settings.form_factor_key(), notes=notes)
    prim, back, dist = probes.back_probes(patches, patches.centroid, patches.normal, caster)
    return Geometry(patches, ff, caster, probes.covered(patches, back, dist),
                    "disk cache" if hit else "computed",
                    tuple(notes + probes.facing_notes(patches, prim, back)))


# -- emission ----------------------------------------------------------------------
@dataclass(frozen=True)
class Light:
    """The light of a still or of one frame: core ``Lamp`` s and a sky, which is None,
    a uniform radiance (3,) or a radiance per sky bin (``skydirs.NBINS``, 3)."""

    lamps: list = field(default_factory=list)
    sky: np.ndarray = None

    @property
    def world(self):
        """The sky as one uniform radiance (3,) (a world colour), or None: what the
        gather's escaping rays take."""
        return self.sky if self.sky is not None and np.ndim(self.sky) == 1 else None


@dataclass(frozen=True)
class Emission:
    """Direct irradiance (n, 3) per patch from each kind of source, and the emitted
    radiance ``Le`` of the materials."""

    Le: np.ndarray
    lamps: np.ndarray
    emitters: np.ndarray
    sky: np.ndarray
    sources: dict = field(default_factory=dict)  # what contributed, for the report

    @property
    def shadow_rayed(self):
        """The part estimated with shadow rays (lamps and emitters), which vertex light
        evaluates again at the corners."""
        return self.lamps + self.emitters

    @property
    def direct(self):
        return self.lamps + self.emitters + self.sky

    def rhs(self, rho):
        """The right-hand side rho H_direct / pi of the system for B1 = B - Le."""
        return rho * self.direct / np.pi


def sky_irradiance(ff, sky) -> np.ndarray:
    """Irradiance (n, 3) from a sky through the escaped rays of form factors ``ff``.

    ``sky`` is a uniform radiance (3,) or one per sky bin (NBINS, 3); without
    ``ff.sky_bins`` only a uniform sky can be applied (from ``ff.sky``).
    """
    L = np.asarray(sky, dtype=np.float64)
    if L.ndim == 1 or ff.sky_bins is None:
        if L.ndim == 2 and not np.allclose(L, L[0]):
            raise ValueError("these form factors kept no escape directions (sky_bins): "
                             "only a uniform sky can light them; re-shoot them")
        return np.pi * np.outer(np.asarray(ff.sky, dtype=np.float64), L.reshape(-1, 3)[0])
    bins = ff.sky_bins
    if hasattr(bins, "matmul"):
        return np.pi * np.asarray(bins.matmul(L.astype(bins.dtype)), dtype=np.float64)
    return np.pi * (np.asarray(bins, dtype=np.float64) @ L)


def emitter_light(patches, ff, caster, *, samples, seed=0) -> np.ndarray:
    """(n, 3) direct irradiance from the emissive patches, over the patches' open parts."""
    if not patches.emission.any():
        return np.zeros((patches.n, 3))
    return ff.open_mean(emitter_irradiance(patches, caster, samples=samples, seed=seed))


def emission(patches, ff, caster, light, *, samples, seed=0, emitters=None,
             lamp_light=None, covers=COVER_REACH) -> Emission:
    """The direct light of ``light`` (a ``Light``) and of the emissive patches.

    ``samples`` shadow-ray points per patch for the lamps (and the emitters unless
    ``emitters``, their ``emitter_light``, is given: it is the same for every frame;
    ``lamp_light``, the lamps' irradiance over the open parts, may be given likewise).
    The lamps' light is the mean over each patch's exposed part (``covers``:
    ``lamps.direct_irradiance``): what the rest of the scene sees of it.
    """
    n = patches.n
    sources = {"emissive_patches": int((patches.emission > 0).any(axis=1).sum())}
    if emitters is None:
        emitters = emitter_light(patches, ff, caster, samples=samples, seed=seed)
        sources["emitter_samples"] = samples if patches.emission.any() else 0
    H_lamps = np.zeros((n, 3))
    if light.lamps:
        H_lamps = lamp_light if lamp_light is not None else ff.open_mean(
            direct_irradiance(patches, caster, light.lamps, samples=samples, seed=seed,
                              covers=covers))
        sources.update(lamps=len(light.lamps), lamp_samples=samples,
                       lamp_kinds=sorted({lp.kind for lp in light.lamps}),
                       lamp_irradiance_max=float(H_lamps.max()))
    H_sky = np.zeros((n, 3))
    if light.sky is not None:
        H_sky = sky_irradiance(ff, light.sky)
        if np.ndim(light.sky) == 1:
            sources.update(world_radiance=np.asarray(light.sky, dtype=float).tolist(),
                           sky_mean=float(np.mean(ff.sky)))
    if not (np.isfinite(H_lamps).all() and np.isfinite(H_sky).all()):
        raise ValueError("the lamps, the sun or the sky gave non-finite irradiance")
    return Emission(patches.emission, H_lamps, emitters, H_sky, sources)


def system(patches, ff, emission_) -> RadiositySystem:
    """G B1 = rho H_direct / pi over ``patches``."""
    return RadiositySystem(ff, patches.rho, emission_.rhs(patches.rho), patches.area)


# -- solution ----------------------------------------------------------------------
@dataclass(frozen=True)
class Solution:
    """The solved system: ``reflected`` = B1 (n, 3), ``emitted`` = Le, the solver's
    result (method, iterations, history, message) and why the method was chosen."""

    result: object  # solvers.SolveResult
    reflected: np.ndarray
    emitted: np.ndarray
    reason: str = "chosen in the settings"

    @property
    def radiance(self):
        """B = Le + B1: the light leaving every patch."""
        return self.emitted + self.reflected


def solve(system_, emitted, settings, *, method=None, progress=None, strict=True, x0=None):
    """Solve ``system_`` with ``method`` (default the settings'; "auto" chooses), from
    ``x0`` (B1, (n, 3)) if given.

    ``progress(fraction)``, how far the residual has come down in decades towards the
    target, may raise ``Cancelled``. A NaN, or with ``strict`` a breakdown or
    divergence, raises ``BakeError``: such a solution is never written.
    """
    method = settings.method if method is None else method
    reason = "chosen in the settings"
    if method == "auto":
        method, reason = choose_method(system_, settings.tolerance)
    target = settings.tolerance * max_unshot_power(system_.E, system_.area)
    start = {}

    def on_record(rec):
        err = rec["max_rA"]
        start.setdefault("err", err)
        span = np.log(start["err"] / target) if start["err"] > target > 0 else 0.0
        done = np.log(start["err"] / err) / span if span > 0 and err > 0 else 1.0
        if progress is not None:
            progress(float(np.clip(done, 0.0, 1.0)))

    try:
        result = solve_system(system_, method, tol=settings.tolerance, x0=x0,
                              maxiter=settings.max_iterations or None, callback=on_record)
    except SolveError as exc:
        raise BakeError(str(exc)) from exc
    if result.info == CANCELLED:
        raise Cancelled("bake cancelled")
    if not np.isfinite(result.B).all():
        raise BakeError(f"the solve produced non-finite values: {result.message}")
    if strict and result.info in (BREAKDOWN, DIVERGED):
        raise BakeError(f"the solve failed ({result.message}), so nothing was written: "
                        "choose another method (direct or gauss_seidel), or auto")
    return Solution(result, result.B, emitted, reason)


def compare(system_, emitted, settings, progress=None) -> dict:
    """Solve ``system_`` with each of ``settings.compare_methods`` (default Jacobi) in
    turn: {method: message, converged, iterations, seconds and thinned history}.

    ``progress(method, fraction)`` gets each method's own fraction; a method that
    fails gets its message and ``converged`` False, the others still run.
    """
    out = {}
    for method in settings.compare_methods or ("jacobi",):
        say = None if progress is None else (lambda f, m=method: progress(m, f))
        try:
            r = solve(system_, emitted, settings, method=method, progress=say,
                      strict=False).result
        except BakeError as exc:
            out[method] = {"message": str(exc), "converged": False, "history": []}
            continue
        out[method] = {"message": r.message, "converged": r.converged,
                       "iterations": r.iterations, "seconds": r.seconds,
                       "history": thin_history(r.history)}
    return out


def thin_history(history):
    """At most about ``_HISTORY_POINTS`` evenly spaced records, the last one kept."""
    step = max(1, -(-len(history) // _HISTORY_POINTS))  # ceiling division
    return history[::step] + ([history[-1]] if (len(history) - 1) % step else [])


# -- light at the corners ----------------------------------------------------------
# ``objects`` below are the scene's per-object patch ranges: each has ``name``,
# ``first_patch``, ``patches``, ``mapping`` (corner, local patch, weight), ``loops``,
# ``weight``, ``writable`` and ``corner_points`` (corners, 3) or None.
def corner_means(values, mapping, corners):
    """(corners, k) weighted means of per-patch ``values`` (npatch, k) at each corner.

    ``mapping`` is (corner, patch, weight) triples; corners without a patch get zeros.
    """
    loops, patch, weight = mapping
    values = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    out = np.stack([np.bincount(loops, weight * values[patch, c], minlength=corners)
                    for c in range(values.shape[1])], axis=1)
    cw = np.bincount(loops, weight, minlength=corners)
    return out / np.where(cw > 0, cw, 1.0)[:, None]


@dataclass(frozen=True)
class CornerFrame:
    """Where light is evaluated on one object: the ``index`` of its corners that have a
    patch (of ``corners``), each at its vertex pulled slightly towards its face's
    centre (``points``), with the face's unit normal, and whether it lies on a concave
    seam (``seam``, ``core.seams``)."""

    name: str
    corners: int
    index: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    seam: np.ndarray


def corner_frame(patches, o, caster) -> CornerFrame:
    """``CornerFrame`` of object ``o`` on ``patches``; ``caster`` (their ``RayCaster``)
    finds the corners on concave seams."""
    sl = slice(o.first_patch, o.first_patch + o.patches)
    nl = len(o.corner_points)
    centre = corner_means(patches.centroid[sl], o.mapping, nl)
    normal = corner_means(patches.normal[sl], o.mapping, nl)
    length = np.linalg.norm(normal, axis=1)
    has = np.bincount(o.loops, o.weight, minlength=nl) > 0
    idx = np.flatnonzero(has & (length > 1e-12))
    x = o.corner_points[idx]
    towards, normal = centre[idx] - x, normal[idx] / length[idx, None]
    away = np.linalg.norm(towards, axis=1)
    pull = np.clip(_PULL_FLOOR * caster.offsets(x) / np.where(away > 0, away, 1.0),
                   _CORNER_PULL, _SEAM_PULL)
    seam = seams.on_seams(x, _SEAM_PULL * towards, normal, caster)
    pull[seam] = _SEAM_PULL
    points = x + pull[:, None] * towards
    # A face that is not flat (a quad on a sphere) has its centre off its triangles: a
    # point pulled towards it lies under the surface, and its shadow rays start inside
    # the object. Such a point is moved up onto the plane of its corner's own triangle
    # (above it, in a fold that rises, it can stay), and every corner takes its own
    # triangle's normal, as a renderer shades the triangulated face; on a flat face
    # nothing changes.
    tri = _corner_triangles(patches, o, idx, x)
    v = patches.vertices[patches.triangles[np.maximum(tri, 0)]]
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    size = np.linalg.norm(cross, axis=1)
    own = np.flatnonzero((tri >= 0) & (size > 0))
    n = cross[own] / size[own, None]
    below = np.minimum(np.einsum("ij,ij->i", points[own] - x[own], n), 0.0)
    points[own] -= below[:, None] * n
    normal[own] = n
    return CornerFrame(o.name, nl, idx, points, normal, seam)


def _corner_triangles(patches, o, idx, x):
    """Per corner ``idx`` of object ``o`` (at ``x``): a triangle, of the patch its
    mapping weighs most, that has the corner's vertex among its own (-1 if none)."""
    loops, patch, weight = o.mapping
    order = np.lexsort((-weight, loops))
    first = np.r_[True, loops[order][1:] != loops[order][:-1]]
    main = np.full(len(o.corner_points), -1)
    main[loops[order][first]] = patch[order][first] + o.first_patch
    main = main[idx]
    by_patch = np.argsort(patches.tri_patch, kind="stable")
    start = np.searchsorted(patches.tri_patch[by_patch], np.arange(patches.n + 1))
    count = np.where(main >= 0, start[main + 1] - start[main], 0)
    found = np.full(len(idx), -1)
    tol = (2e-9 * max(patches.extent, 1e-300)) ** 2
    for j in range(int(count.max()) if len(count) else 0):
        rows = np.flatnonzero((count > j) & (found < 0))
        t = by_patch[start[main[rows]] + j]
        d = np.min(np.sum((patches.vertices[patches.triangles[t]] - x[rows, None]) ** 2,
                          axis=2), axis=1)
        found[rows[d <= tol]] = t[d <= tol]
    return found


def _frames_by_name(vertex_light):
    """{object name: its ``CornerFrame``} of ``vertex_light`` ({} without one)."""
    return {} if vertex_light is None else {f.name: f for f in vertex_light.frames}


def corner_mapping(patches, o, geometry, frame=None):
    """``o.mapping`` with each corner's weights moved to patches of its own kind
    (covered or open), so a lamp's covered top does not darken the ceiling's vertices.
    ``frame`` is ``o``'s ``CornerFrame`` if the caller has it (else it is built)."""
    loops, patch, weight = o.mapping
    cov = geometry.covered[o.first_patch:o.first_patch + o.patches]
    if not cov.any() or o.corner_points is None:
        return o.mapping
    f = frame if frame is not None else corner_frame(patches, o, geometry.caster)
    corner_cov = np.zeros(f.corners, dtype=bool)
    corner_cov[f.index] = probes.covered(
        patches, *probes.back_probes(patches, f.points, f.normals, geometry.caster)[1:])
    return loops, patch, weight * np.where(cov[patch] == corner_cov[loops], 1.0,
                                           _COVERED_WEIGHT)


@dataclass(frozen=True)
class VertexLight:
    """Irradiance at the corners of ``frames`` (their points concatenated): ``direct``
    from lamps and emitters, ``indirect`` gathered from the surfaces and the world;
    each (m, 3) or None."""

    frames: tuple
    direct: np.ndarray = None
    indirect: np.ndarray = None
    sources: dict = field(default_factory=dict)

    @property
    def points(self):
        return np.concatenate([f.points for f in self.frames])

    @property
    def normals(self):
        return np.concatenate([f.normals for f in self.frames])

    def at_corners(self):
        """{object name: (corners, 3) irradiance} that replaces its patches' light, or None."""
        parts = [h for h in (self.direct, self.indirect) if h is not None]
        if not parts:
            return None
        H, out, first = sum(parts), {}, 0
        for f in self.frames:
            Hc = np.zeros((f.corners, 3))
            Hc[f.index] = H[first:first + len(f.index)]
            first += len(f.index)
            out[f.name] = Hc
        return out


def vertex_direct(patches, objects, geometry, light, settings, *, samples=None, seed=None):
    """``VertexLight`` with the direct light of lamps and emitters at the corners of the
    writable ``objects``, or None when the settings evaluate no light at vertices.

    Each corner is evaluated at its vertex pulled slightly towards its face's centre,
    with the face's normal: a vertex shared by faces of different orientation gets
    each face's light, and the seam itself (where rays leak) is avoided. ``samples``
    and ``seed`` default to the settings'.
    """
    if settings.domain != "POINT" or not settings.direct_at_vertices:
        return None
    frames = tuple(corner_frame(patches, o, geometry.caster) for o in objects
                   if o.writable and o.corner_points is not None)
    if not frames:
        return None
    vl = VertexLight(frames)
    if not light.lamps and not patches.emission.any():
        return vl
    N = samples or settings.vertex_samples(geometry.form_factors.rays_per_patch)
    seed, caster = settings.seed if seed is None else seed, geometry.caster
    pts, nrms = vl.points, vl.normals
    H = (irradiance_at(pts, nrms, caster, light.lamps, samples=N, seed=seed)
         + emitter_irradiance_at(pts, nrms, patches, caster, samples=N, seed=seed))
    return VertexLight(frames, H, None, {"vertex_light_samples": N})


def vertex_gather(patches, vertex_light, geometry, light, solution, settings, progress=None,
                  *, rays=None, seed=None, near=True):
    """``vertex_light`` with the light of the other surfaces and a uniform world gathered
    at its corners (``indirect_at_vertices``).

    A ray takes the reflected part B1 of the patch whose front it hits (the emitters'
    own light is in the direct term, by shadow rays), nothing from a back side, the
    world's radiance when it leaves the scene; with ``near`` a ray hitting a patch
    nearer than its size (the square root of its area) takes the light at the hit point
    instead of the patch's mean (``core.contact``: no leaks at near contact). ``rays``
    and ``seed`` default to the settings'.
    """
    if vertex_light is None or not settings.indirect_at_vertices:
        return vertex_light
    K = rays or settings.gather_rays
    seed = settings.seed if seed is None else seed
    world = light.world
    reflected = np.maximum(solution.reflected, 0.0)
    rule = (near_contact(patches, geometry.caster, light.lamps, reflected, world, rays=K,
                         seed=seed) if near else None)
    H = gather_irradiance(vertex_light.points, vertex_light.normals, patches, geometry.caster,
                          reflected, world, rays=K, seed=seed, progress=progress, near=rule)
    return replace(vertex_light, indirect=H,
                   sources={**vertex_light.sources, "vertex_gather_rays": K})


# Every NOISE_SHARE-th corner's light is evaluated again for a one-level bake's own
# error estimate (``one_level_estimate``), or more of them so that at least
# _CHECKED_CORNERS are (fewer corners give a spread too wide to estimate by: with 128
# of a 2000-corner room checked, its estimates over seeds spread about twice as wide).
NOISE_SHARE = 16
_CHECKED_CORNERS = 256
# Of every _HIT_STRIDE rays of a point, one short hit has the near-contact rule run
# deeper (``_regather``): that check's cost at a fraction of its rays.
_HIT_STRIDE = 8
# Of every _IND_STRIDE far hits one has its indirect light gathered at the hit, by
# _IND_RAYS rays (``_regather``): the indirect part of the patch-mean check.
_IND_STRIDE = 4
_IND_RAYS = 8
# The one-level check's seed is the bake's plus _CHECK_SEED (``_checked_light``), clear
# of the seeds of an adaptive level's two halves (the bake's and the next): sharing
# one, on a scene whose every corner is checked, the noise came out low. The second of
# the patch-mean check's two independent gathers adds _SECOND_CHECK, clear of the
# seeds the first derives from its own.
_CHECK_SEED = 1009
_SECOND_CHECK = 101
# Levels of short hits the near-contact check traces beyond the rule's (``_regather``).
_DEEPER = 2
# A gather ray's hit counts as everything-short for the patch-mean check (``_regather``):
# every front hit then comes to ``radiance_at``, which sorts out the truly short ones.
_EVERY_HIT = 1e30


def _regather(patches, pts, nrms, geometry, light, reflected, shadow_rayed, *, rays, seed,
              indirect=None):
    """The gather at ``pts`` as ``vertex_gather`` does it (same rays, same near-contact
    rule), and what the patch means cost there.

    At every hit y of a ray that is not short, the patch mean's direct part (lamps and
    emitters, ``shadow_rayed``) is replaced by the direct light at y itself, one shadow
    sample (the final gather with direct light recomputed at the hit, cf. Wallace,
    Cohen and Greenberg, "A two-pass solution to the rendering equation"); at one in
    ``_IND_STRIDE`` of them its indirect part, ``indirect`` (n, 3) (the irradiance the
    solve gave the patch from the others and the sky), by the light gathered at y from
    the patches (``_IND_RAYS`` rays). At a short hit, which takes the near-contact
    rule's light already, the rule is evaluated ``_DEEPER`` levels deeper on one ray in
    ``_HIT_STRIDE``, its first levels the same rays as the rule's: what its stop costs.

    Returns (H (m, 3), the change (m, 3)): irradiance. The change holds the noise of
    where its rays land and of its samples; a call with another seed has independent
    noise, so the product of the two changes estimates the square of what the patch
    means cost on average (``_checked_light``).
    """
    m, K, caster = len(pts), max(_HIT_STRIDE, int(rays)), geometry.caster
    world = light.world
    rule = near_contact(patches, caster, light.lamps, reflected, world, rays=K, seed=seed)
    # The gather's table holds float32: a hit not short returns exactly its entry.
    table = reflected.astype(np.float32).astype(np.float64)
    origins = pts + caster.offsets(pts)[:, None] * nrms
    change = np.zeros((m, 3))

    def radiance_at(points, normals, patch, ray):
        L = table[patch]
        far = np.linalg.norm(points - origins[ray // K], axis=1) >= rule.reach * rule.size[patch]
        if not far.all():
            close = ~far
            L[close] = rule.radiance_at(points[close], normals[close], patch[close], ray[close])
            deeper(points, patch, ray, close & (ray % _HIT_STRIDE == 0))
        x, nx, j, r = points[far], normals[far], patch[far], ray[far]
        E = np.zeros((len(x), 3))
        if light.lamps:
            E += irradiance_at(x, nx, caster, light.lamps, samples=1, seed=seed + 11)
        if patches.emission.any():
            E += emitter_irradiance_at(x, nx, patches, caster, samples=1, seed=seed + 13)
        add(r, patches.rho[j] * (E - shadow_rayed[j]) / K)
        if indirect is not None:
            sel = r % _IND_STRIDE == 0
            Hy = gather_irradiance(x[sel], nx[sel], patches, caster, reflected, world,
                                   rays=_IND_RAYS, seed=seed + 23)
            add(r[sel], patches.rho[j[sel]] * (Hy - indirect[j[sel]]) * (_IND_STRIDE / K))
        return L

    def add(ray, dH):
        # By columns: np.add.at is several times slower.
        for c in range(3):
            change[:, c] += np.bincount(ray // K, dH[:, c], minlength=m)

    def deeper(points, patch, ray, sel):
        # The rule stops BOUNCES levels deep; the same rays _DEEPER levels further
        # measure what the stop costs. The first BOUNCES levels are the same rays and
        # shadow samples in both (``contact.truncated``): only what lies beyond differs.
        if not sel.any():
            return
        cp = near_rule.contact_points(patches, caster, ray[sel], K, points[sel], patch[sel],
                                      bounces=near_rule.BOUNCES + _DEEPER, seed=seed + 17,
                                      reach=rule.reach)
        direct = (near_rule.emitter_light(cp, patches, caster, seed=seed + 19)
                  + near_rule.lamp_light(cp, patches, caster, light.lamps, seed=seed + 19))
        stop = near_rule.truncated(cp, near_rule.BOUNCES)
        dL = (near_rule.radiance(cp, patches, reflected, world, direct)
              - near_rule.radiance(stop, patches, reflected, world,
                                   direct[:sum(len(b.patch) for b in stop.first.levels())]))
        add(ray[sel], dL * (_HIT_STRIDE * np.pi / K))

    near = NearContact(radiance_at, rule.size, _EVERY_HIT)
    H = gather_irradiance(pts, nrms, patches, caster, reflected, world, rays=K, seed=seed,
                          near=near)
    return H, change


def _corner_scales(patches, objects, vl, domain):
    """Per corner of ``vl`` (a ``VertexLight`` of ``objects``): its weight (its share of
    the faces' area; 0 on a concave seam, which the accuracy benchmark's headline leaves
    out), its reflectance (3,), so that errors are taken on the written colours as the
    benchmark weighs them; and the factor by which the vertex mean of a POINT bake
    divides the corners' squared noise (its corners' light is independent: sum_v W_v
    sum_c a_c^2 |C_c|^2 / sum_v W_v |V_v|^2, a_c = 1 / (the vertex's corners), as
    ``blender.attributes.per_domain`` averages them, V_v = sum_c a_c C_c)."""
    m, off = len(vl.normals), ~np.concatenate([f.seam for f in vl.frames])
    writable = [o for o in objects if o.writable and o.corner_points is not None]
    if len(writable) != len(vl.frames):
        return off.astype(np.float64), np.ones((m, 3)), 1.0
    w, rho, vertex, base = [], [], [], 0
    for o, f in zip(writable, vl.frames):
        sl = slice(o.first_patch, o.first_patch + o.patches)
        w.append(np.bincount(o.loops, o.weight, minlength=f.corners)[f.index])
        rho.append(corner_means(patches.rho[sl], o.mapping, f.corners)[f.index])
        _, inverse = np.unique(o.corner_points[f.index], axis=0, return_inverse=True)
        vertex.append(base + inverse.ravel())
        base += int(inverse.max()) + 1 if len(inverse) else 0
    w, rho, vertex = np.concatenate(w) * off, np.concatenate(rho), np.concatenate(vertex)
    if domain != "POINT" or not len(w):
        return w, rho, 1.0
    C = rho * sum(h for h in (vl.direct, vl.indirect) if h is not None)
    W = np.bincount(vertex, w)
    a = 1.0 / np.bincount(vertex)[vertex]
    V = np.stack([np.bincount(vertex, a * C[:, k], minlength=len(W)) for k in range(3)], 1)
    with np.errstate(invalid="ignore", over="ignore"):  # light too large: NaN, refused
        spread = np.bincount(vertex, a * a * np.einsum("ij,ij->i", C, C), minlength=len(W))
        whole = float(np.sum(W * np.einsum("ij,ij->i", V, V)))
        factor = float(np.sum(W * spread) / whole) if whole > 0 else 1.0
    return w, rho, factor


def one_level_estimate(patches, vertex_light, geometry, light, solution, settings,
                       emission_=None, objects=None, *, share=NOISE_SHARE, scales=None):
    """A bake without refinement's own error estimate (``report["estimated_error"]``),
    without a reference or a second level: its corner light's noise and what its patch
    means cost.

    Every ``share``-th corner's direct and gathered light (or more of them, so that at
    least ``_CHECKED_CORNERS`` are) is evaluated again with other seeds (the same
    samples and rays). Two independent estimates of equal variance
    differ by sqrt(2) times the error of either: the noise is the field error of the
    difference over sqrt(2). The gather taken again sees patch means; at each hit not
    short the hit patch's mean is replaced by the light at the hit (its direct part,
    and at some hits its indirect part), and at a short one (which takes the light at
    the hit point already, ``core.contact``) the near-contact rule is run deeper
    (``_regather``); the change, taken twice with independent noise and multiplied, is
    the discretisation. Both are field errors over those corners' reflected light,
    sqrt(sum w |change|^2 / sum w |C|^2), off the concave seams (the accuracy
    benchmark's headline measure); with ``objects`` (the scene's per-object ranges) w
    is each corner's share of the faces' area and C its colour, and a POINT bake's
    noise is that of its vertex means (``_corner_scales``); the total is their root sum
    of squares. ``emission_`` (the bake's ``Emission``) gives the patches' direct light;
    without it the discretisation is None. ``scales`` is ``_corner_scales`` of these
    corners if the caller has it. ``estimate_seconds`` is what the estimate took. None
    without light at the corners.
    """
    vl, start = vertex_light, time.perf_counter()
    if vl is None or (vl.direct is None and vl.indirect is None):
        return None
    checked = _checked_light(patches, vl, geometry, light, solution, settings, emission_,
                             share, vl.indirect is not None)
    return _estimate(patches, vl, settings, objects, checked, time.perf_counter() - start,
                     scales)


def gather_with_estimate(patches, vertex_light, geometry, light, solution, settings,
                         emission_, objects, progress=None):
    """(``vertex_gather``'s ``VertexLight``, ``one_level_estimate``'s dict), the same
    as the two one after the other, the estimate's rays traced on a thread of its own
    while the gather's are: both spend much of their time in NumPy on one core."""
    vl = vertex_light
    if vl is None or not settings.indirect_at_vertices:
        vl = vertex_gather(patches, vl, geometry, light, solution, settings, progress)
        return vl, one_level_estimate(patches, vl, geometry, light, solution, settings,
                                      emission_, objects)
    geometry.caster.commit()  # before two threads trace

    def checked():
        start = time.perf_counter()
        return (_checked_light(patches, vl, geometry, light, solution, settings, emission_,
                               NOISE_SHARE, True), time.perf_counter() - start)

    with ThreadPoolExecutor(max_workers=1) as side:
        again = side.submit(checked)
        gathered = vertex_gather(patches, vl, geometry, light, solution, settings, progress)
        light_again, seconds = again.result()
    return gathered, _estimate(patches, gathered, settings, objects, light_again, seconds)


def _checked_light(patches, vl, geometry, light, solution, settings, emission_, share,
                   gathered):
    """``one_level_estimate``'s corners (every ``share``-th of ``vl``'s) and their light
    evaluated again: (share, again (c, 3), two independent estimates (c, 3) of what the
    patch means cost there or None), ``gathered`` whether ``vl`` has (or is to have)
    gathered light. Only the corners' points and normals and ``vl.sources`` are read.

    The second estimate comes from a gather of half the rays, with other seeds: its
    noise is independent of the first's, which is all the product of the two needs
    (it then estimates the squared change; fewer rays widen only its spread)."""
    share = max(1, min(share, len(vl.normals) // _CHECKED_CORNERS))
    pts, nrms = vl.points[::share], vl.normals[::share]
    seed, caster = settings.seed + _CHECK_SEED, geometry.caster
    again = np.zeros((len(pts), 3))
    if vl.direct is not None:
        N = vl.sources.get("vertex_light_samples") or settings.vertex_samples(
            geometry.form_factors.rays_per_patch)
        again += (irradiance_at(pts, nrms, caster, light.lamps, samples=N, seed=seed)
                  + emitter_irradiance_at(pts, nrms, patches, caster, samples=N, seed=seed))
    halves = None
    if gathered:
        K = vl.sources.get("vertex_gather_rays") or settings.gather_rays
        reflected = np.maximum(solution.reflected, 0.0)
        if emission_ is None:
            world = light.world
            rule = near_contact(patches, caster, light.lamps, reflected, world, rays=K,
                                seed=seed)
            again += gather_irradiance(pts, nrms, patches, caster, reflected, world, rays=K,
                                       seed=seed, near=rule)
        else:
            # The irradiance the solve gave each patch from the others and the sky.
            ind = np.pi * np.asarray(geometry.form_factors.matmul(reflected)) + emission_.sky
            H, first = _regather(patches, pts, nrms, geometry, light, reflected,
                                 emission_.shadow_rayed, rays=K, seed=seed, indirect=ind)
            _, second = _regather(patches, pts, nrms, geometry, light, reflected,
                                  emission_.shadow_rayed, rays=max(_HIT_STRIDE, K // 2),
                                  seed=seed + _SECOND_CHECK, indirect=ind)
            again += H
            halves = (first, second)
    elif emission_ is not None:
        halves = (np.zeros((len(pts), 3)), np.zeros((len(pts), 3)))
    return share, again, halves


def _estimate(patches, vl, settings, objects, checked, seconds, scales=None):
    """``one_level_estimate``'s dict from ``checked`` (``_checked_light``) and the
    corner light ``vl``; ``seconds`` what the checked light took; ``scales`` the
    corners' ``_corner_scales`` if known."""
    start = time.perf_counter()
    share, again, halves = checked
    if scales is None:
        scales = ((np.ones(len(vl.normals)), np.ones((len(vl.normals), 3)), 1.0)
                  if objects is None else _corner_scales(patches, objects, vl, settings.domain))
    w, rho, spread = scales
    w, rho = w[::share], rho[::share]
    first = sum(h[::share] for h in (vl.direct, vl.indirect) if h is not None)
    disc_sq = None if halves is None else np.einsum("ij,ij->i", rho * halves[0],
                                                    rho * halves[1])
    stopped = ("one level: the patches' error estimated from the light at the gather's hits"
               if disc_sq is not None else
               "one level: the patches' error is not estimated (no patch light given)")
    with np.errstate(invalid="ignore", over="ignore"):
        noise_sq = np.sum((rho * (first - again)) ** 2, axis=1) / 2.0
        noise = np.sqrt(spread) * refine.squared_field_error(noise_sq, rho * first, w)
        disc = None if disc_sq is None else refine.squared_field_error(disc_sq, rho * first, w)
        total = float(np.hypot(noise, disc or 0.0))
        error = _standard_error(w * (spread * noise_sq + (0.0 if disc_sq is None else disc_sq)),
                                rho * first, w, total)
    if not all(np.isfinite(x) for x in (noise, disc or 0.0, total, error,
                                        float(np.sum(first)))):
        noise = disc = total = error = None  # too large for float64 sums
        stopped = "the corner light is too large to estimate its error"
    return {"total": total, "noise": noise, "discretisation": disc, "standard_error": error,
            "target": None, "levels": 1, "corners_checked": len(again), "stopped": stopped,
            "estimate_seconds": seconds + time.perf_counter() - start}


def _standard_error(terms, reference, weights, total):
    """The standard error of ``total``, an estimate sqrt(sum terms / sum w |reference|^2)
    from the checked corners' ``terms`` (each w times its squared change): the spread
    of the sum over the corners checked, as if each were drawn anew (their rays, their
    samples and which corners they are), carried to the root (d sqrt(x) = dx / 2
    sqrt(x))."""
    m = len(terms)
    whole = float(np.sum(weights * np.einsum("ij,ij->i", reference, reference)))
    if m < 2 or whole <= 0 or total <= 0:
        return 0.0
    spread_sum = np.sqrt(m / (m - 1) * float(np.sum((terms - terms.mean()) ** 2)))
    return float(spread_sum / whole / (2.0 * total))


# -- colours -----------------------------------------------------------------------
@dataclass(frozen=True)
class ObjectColours:
    """What is written to one object: per-patch ``values`` (patches, 3), the corner
    ``mapping`` and light added at the corners, ``extra`` (corners, 3) or None."""

    name: str
    values: np.ndarray
    mapping: tuple
    extra: np.ndarray = None


def lighting_only(system_, solution):
    """Light arriving at each patch, H, with B = Le + rho H.

    Where rho > 0 this is exact, lamps included; at rho = 0 only F B (the light from
    other surfaces) is known.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = solution.reflected / system_.rho
    return np.where(system_.rho > 0, direct, system_.FB(solution.radiance))


def colours(patches, objects, geometry, system_, emission_, solution, vertex_light, settings):
    """``ObjectColours`` of every writable object in ``objects``."""
    rho, radiosity = patches.rho, settings.output == "RADIOSITY"
    full = solution.radiance if radiosity else lighting_only(system_, solution)
    # Light evaluated at the corners replaces the patches' own (before the vertex
    # mean): their direct term or, with the gather, all light arriving, so that a
    # patch keeps only its emission. For lighting only, where rho = 0 no term was
    # known per patch: none is replaced.
    scale = rho if radiosity else (rho > 0).astype(np.float64)
    corner_light = vertex_light.at_corners() if vertex_light is not None else None
    frames = _frames_by_name(vertex_light)
    if corner_light is None:
        values = full
    elif vertex_light.indirect is not None:
        values = patches.emission.copy() if radiosity else np.where(rho > 0, 0.0, full)
    else:
        values = full - scale * emission_.shadow_rayed / np.pi
    out = []
    for o in objects:
        if not o.writable:
            continue
        sl = slice(o.first_patch, o.first_patch + o.patches)
        mapping = corner_mapping(patches, o, geometry, frames.get(o.name))
        extra = None
        if corner_light is not None and o.name in corner_light:
            Hc = corner_light[o.name]
            extra = corner_means(scale[sl], mapping, len(Hc)) * Hc / np.pi
        elif corner_light is not None:  # no corners: keep the patch values
            values[sl] = full[sl]
        out.append(ObjectColours(o.name, values[sl], mapping, extra))
    return out


# -- adaptive refinement ------------------------------------------------------------
# Levels of refinement at most, and the sample boost of the vertex light at most.
MAX_LEVELS = 6
_MAX_BOOST = 4
# The oracle's tolerance when only a time budget is set.
_BUDGET_TARGET = 0.01
# A level makes at most this many times the patches of the one before (a runaway guard:
# the oracle's worst patches are split first).
MAX_GROWTH = 4


@dataclass(frozen=True)
class Refined:
    """The last level of an adaptive bake: its patches and objects (finer than the
    mesh's faces where refined), every stage's result on them, and ``estimate``: the
    bake's own error estimate (``report["estimated_error"]``)."""

    patches: object
    objects: list
    geometry: Geometry
    emission: Emission
    system: RadiositySystem
    solution: Solution
    vertex_light: VertexLight
    colours: list
    estimate: dict


def off_seams(colour_list, vertex_light):
    """(corners,) 1 where a corner of ``written_corners(colour_list)`` lies off the
    concave seams of ``vertex_light``'s frames, 0 on them (all 1 without frames)."""
    frames = _frames_by_name(vertex_light)
    out = []
    for c in colour_list:
        loops, _, _ = c.mapping
        keep = np.ones(len(c.extra) if c.extra is not None else int(loops.max()) + 1)
        f = frames.get(c.name)
        if f is not None and f.corners == len(keep):
            keep[f.index[f.seam]] = 0.0
        out.append(keep)
    return np.concatenate(out) if out else np.zeros(0)


def written_corners(colour_list, reflected=False):
    """(corners, 3) values written at every corner of ``colour_list`` (``ObjectColours``)
    and (corners,) their weights (the mapping's), concatenated. ``reflected``: only the
    light added at the corners where there is some (the patch values then hold only the
    emission), as the accuracy benchmark scores emitting faces."""
    vals, wts = [], []
    for c in colour_list:
        loops, _, weight = c.mapping
        corners = len(c.extra) if c.extra is not None else int(loops.max()) + 1
        if reflected and c.extra is not None:
            vals.append(c.extra)
        else:
            v = corner_means(c.values, c.mapping, corners)
            vals.append(v + (c.extra if c.extra is not None else 0.0))
        wts.append(np.bincount(loops, weight, minlength=corners))
    return np.concatenate(vals), np.concatenate(wts)


@dataclass(frozen=True)
class _Kept:
    """What a level leaves for the next one to reuse (``_level``): per patch of its
    ``Geometry`` the direct irradiance of lamps and emitters over the whole patch, its
    B1, and the two half-budget vertex lights with their samples. ``parent`` (the old
    patch of each new front patch) and ``fresh`` (the new ones made by the split) are
    set when the next level's patches are made."""

    lamps: np.ndarray
    emitters: np.ndarray
    reflected: np.ndarray
    halves: tuple
    samples: int
    parent: np.ndarray = None
    fresh: np.ndarray = None


def _carried(old, parent, fresh, n, compute):
    """(n, 3) per geometry patch: ``old`` of each front patch's parent where not
    ``fresh``, ``compute(rows)`` at the fresh ones and the back patches after the
    fronts."""
    rows = np.ones(n, dtype=bool)
    rows[:len(fresh)] = fresh
    out = compute(rows)
    keep = np.flatnonzero(~rows)
    out[keep] = old[parent[keep]]
    return out


def _vertex_direct(patches, objects, geometry, light, settings, N, seed, before):
    """``vertex_direct`` at ``N`` samples, taking the values of ``before`` (the same
    half of the level before, at ``N`` samples too) at the corners whose evaluation
    point and normal did not move (their patches were not split)."""
    if before is None or before.direct is None:
        return vertex_direct(patches, objects, geometry, light, settings, samples=N, seed=seed)
    frames = tuple(corner_frame(patches, o, geometry.caster) for o in objects
                   if o.writable and o.corner_points is not None)
    if len(frames) != len(before.frames) or not all(
            a.name == b.name and np.array_equal(a.index, b.index)
            for a, b in zip(frames, before.frames)):
        return vertex_direct(patches, objects, geometry, light, settings, samples=N, seed=seed)
    vl = VertexLight(frames)
    pts, nrms = vl.points, vl.normals
    moved = np.flatnonzero((pts != before.points).any(axis=1)
                           | (nrms != before.normals).any(axis=1))
    H = before.direct.copy()
    if len(moved):
        x, nx, caster = pts[moved], nrms[moved], geometry.caster
        H[moved] = (irradiance_at(x, nx, caster, light.lamps, samples=N, seed=seed)
                    + emitter_irradiance_at(x, nx, patches, caster, samples=N, seed=seed))
    return VertexLight(frames, H, None, {"vertex_light_samples": N})


def _level(patches, objects, light, settings, geometry, boost, progress, kept=None):
    """One level: form factors (unless given), emission, solve, vertex light as two
    independent halves (their mean kept) and the colours of each.

    With ``kept`` (the level before's ``_Kept``, its ``parent`` and ``fresh`` set) the
    direct light of the patches not split, their B1 as the solver's start and the
    vertex direct light at corners whose patches were not split are taken from it.
    Returns the level's results and its own ``_Kept``.
    """
    say = progress or (lambda phase, f: None)
    if geometry is None:
        geometry = form_factors(patches, settings, progress=lambda f: say("form factors", f))
    patches, ff = geometry.patches, geometry.form_factors  # back sides included
    caster, samples = geometry.caster, settings.lamp_samples(ff.rays_per_patch)

    def lamps_at(rows=None):
        if not light.lamps:
            return np.zeros((patches.n, 3))
        return direct_irradiance(patches, caster, light.lamps, samples=samples,
                                 seed=settings.seed, rows=rows, covers=COVER_REACH)

    def emitters_at(rows=None):
        if not patches.emission.any():
            return np.zeros((patches.n, 3))
        return emitter_irradiance(patches, caster, samples=samples, seed=settings.seed,
                                  rows=rows)

    if kept is None:
        raw_lamps, raw_em = lamps_at(), emitters_at()
    else:
        raw_lamps = _carried(kept.lamps, kept.parent, kept.fresh, patches.n, lamps_at)
        raw_em = _carried(kept.emitters, kept.parent, kept.fresh, patches.n, emitters_at)
    em = emission(patches, ff, caster, light, samples=samples, seed=settings.seed,
                  emitters=ff.open_mean(raw_em), lamp_light=ff.open_mean(raw_lamps))
    em = replace(em, sources={**em.sources, "emitter_samples":
                              samples if patches.emission.any() else 0})
    sys_ = system(patches, ff, em)
    x0 = None
    if kept is not None:  # the level before's B1 as the start
        x0 = np.array(sys_.E, dtype=np.float64)
        x0[:len(kept.fresh)] = kept.reflected[kept.parent]
    sol = solve(sys_, em.Le, settings, progress=lambda f: say("solve", f), x0=x0)
    N = max(4, settings.vertex_samples(ff.rays_per_patch) * boost // 2)
    K = max(16, settings.gather_rays * boost // 2)

    def half(k, progress_=None):
        seed = settings.seed + k
        before = kept.halves[k] if kept is not None and kept.samples == N else None
        vl_ = _vertex_direct(patches, objects, geometry, light, settings, N, seed, before)
        return vertex_gather(patches, vl_, geometry, light, sol, settings, progress_,
                             rays=K, seed=seed)

    # The second half on a thread beside the first (both are much NumPy on one core);
    # progress, which may cancel, is reported from this thread only.
    caster.commit()  # before two threads trace
    with ThreadPoolExecutor(max_workers=1) as side:
        other = side.submit(half, 1)
        halves = [half(0, lambda f: say("gather at vertices", f)), other.result()]
    vl = halves[0]
    if vl is not None:
        def mean(a, b):
            return None if a is None else 0.5 * (a + b)
        a, b = halves
        vl = replace(a, direct=mean(a.direct, b.direct), indirect=mean(a.indirect, b.indirect),
                     sources={**a.sources, "vertex_light_samples": 2 * N,
                              "vertex_gather_rays": 2 * K})
    out = [colours(patches, objects, geometry, sys_, em, sol, v, settings)
           for v in (vl, *halves)]
    return (geometry, em, sys_, sol, vl, out), _Kept(raw_lamps, raw_em, sol.reflected,
                                                      tuple(halves), N)


def adaptive(patches, objects, light, settings, *, geometry=None, progress=None, spent=0.0,
             reuse=True):
    """Bake level by level, splitting only where the light is not resolved
    (``core.refine``), to ``settings.error_target`` or ``settings.time_budget``.

    Each level computes form factors, emission, the solve and the vertex light on its
    patches; the vertex light is two independent half-budget estimates (other seeds),
    whose difference measures the noise, and the change of the written corner colours
    from the previous level measures the discretisation error (the error roughly halves
    with each split, so what remains is about the last change). With an Error Target
    every level also takes a one-level bake's own estimate (``one_level_estimate``)
    and the bake stops at the first level whose own estimate meets the target (that
    estimate is then the one reported, the change's in ``discretisation_from_change``).
    When the noise is the larger part the next level doubles the vertex samples instead
    of only splitting; when the noise alone stays above the target at the most samples,
    the bake stops (splitting does not lower it).

    A refined level reuses what the split did not change (``reuse``; False recomputes
    everything, to measure what that saves): the direct light of the patches not split
    and their oracle's direct-light variation, the previous B1 as the solver's start, the
    vertex direct light at corners whose patches were not split. The form factors are
    shot anew for every patch.

    ``geometry`` is the first level's form factors if already computed; ``spent`` the
    seconds the bake spent before (counted against the time budget); ``progress(phase,
    fraction)`` may raise ``Cancelled``.
    """
    from .history import level_record

    start = time.perf_counter() - spent
    target = settings.error_target or _BUDGET_TARGET
    budget = settings.time_budget
    say = progress or (lambda phase, f: None)
    boost, level, prev, records, stopped = 1, 0, None, [], None
    costs, predicted, kept, carried, check_seconds = [], None, None, None, 0.0
    while True:
        t = time.perf_counter()
        say(f"level {level}", 0.0)
        (geometry, em, sys_, sol, vl, (cols, ca, cb)), leaves = _level(
            patches, objects, light, settings, geometry, boost, progress, kept)
        costs.append((patches.n, time.perf_counter() - t))
        # In the accuracy benchmark's field measure (emitting faces on their reflected
        # light: their emission would hide the error of the rest; the concave seams left
        # out, as its headline), as the one-level estimate.
        C, w = written_corners(cols, reflected=True)
        w = w * off_seams(cols, vl)
        corner_noise = 0.5 * refine.field_error(written_corners(ca, True)[0],
                                                written_corners(cb, True)[0], w)
        # The noise of what is written: a POINT attribute holds vertex means, whose
        # corners' noise is independent (``_corner_scales``, as the one-level estimate
        # takes it). The change between levels is taken over the corners, so its noise
        # is the corners'.
        scales = None if vl is None else _corner_scales(patches, objects, vl, settings.domain)
        noise = corner_noise * (1.0 if scales is None else np.sqrt(scales[2]))
        disc = change = None
        if prev is not None:
            change = refine.field_error(C, prev["corners"], w)
            change = float(np.sqrt(max(change ** 2 - corner_noise ** 2
                                       - prev["corner_noise"] ** 2, 0.0)))
            # What remains after a change d, if each level shrinks the error by q, is
            # d q / (1 - q). q is measured from the last two changes, within [1/4, 3/4]:
            # 1/4 is second-order convergence in the patch size where everything is
            # split; a partial split leaves the error of the rest, so q is often above
            # the 1/2 of first order, and 2/3 is assumed until two changes are known.
            q = 2.0 / 3.0
            if prev.get("change"):
                q = float(np.clip(change / prev["change"], 0.25, 0.75))
            disc = change * q / (1.0 - q)
        total = float(np.hypot(noise, disc or 0.0))
        est = {"total": total, "noise": noise, "discretisation": disc}
        # Each level's own estimate, in the accuracy benchmark's field measure
        # (``one_level_estimate``: the noise and the patch means' cost at the gather's
        # hits): where it meets the target there is nothing to refine for. On a refined
        # level it is the level's own error, where the change from the level before
        # measures the level before's; it only ever stops a bake sooner. Its rays are
        # traced on a thread beside the oracle's (both are mostly NumPy on one core).
        stamp, checking = time.perf_counter() - start, None
        # Past the first level the target counts as met once two changes are known: a
        # single change between two levels can fall below the noise by chance while the
        # error is still large. Met so, the level's own check would change nothing.
        met_change = bool(settings.error_target and prev is not None
                          and prev.get("change") is not None and total <= target)
        if settings.error_target and not met_change:
            geometry.caster.commit()  # before two threads trace
            side = ThreadPoolExecutor(max_workers=1)
            checking = side.submit(one_level_estimate, patches, vl, geometry, light, sol,
                                   settings, em, objects, scales=scales)
            side.shutdown(wait=False)
        # What the next level would be: the oracle, unless the bake stops here anyway
        # (met by the changes), when the next level is taken to grow as the last did
        # (the oracle's rays would be spent on that figure alone).
        if not met_change:
            front = sol.reflected[:patches.n]  # the back patches follow the fronts
            # The oracle's change test is on the interreflected light alone (the direct
            # light's variation is its own test), with the form factors' noise.
            gathered = (sol.reflected - em.rhs(geometry.patches.rho))[:patches.n]
            b_noise = refine.reflected_noise(geometry.form_factors,
                                             sol.reflected)[:patches.n]
            # The oracle's direct-light variation: a patch not split keeps its own.
            variation = refine.direct_variation(patches, geometry.caster, light.lamps,
                                                seed=settings.seed + level,
                                                rows=None if carried is None else carried[1])
            if carried is not None:
                variation[~carried[1]] = carried[0][~carried[1]]
            family = {} if prev is None else {
                "gathered": gathered, "parent": prev["parent"],
                "parent_gathered": prev["gathered"], "noise": b_noise,
                "parent_noise": prev["b_noise"]}
            ind, contact = refine.indicators(patches, geometry.caster, light.lamps, front,
                                             seed=settings.seed + level,
                                             variation=variation, **family)
        own = None if checking is None else checking.result()
        check_seconds += (own or {}).get("estimate_seconds") or 0.0
        if own and (own["total"] is None or own["discretisation"] is None):
            own = None
        # Met only with the estimate's own uncertainty: it is a sampled sum over some
        # of the corners, and below the target by less than its standard error it may
        # as well be above.
        met_own = bool(own) and own["total"] + (own.get("standard_error") or 0.0) <= target
        if own and (prev is None or met_own):
            est = {**{k: own[k] for k in ("total", "noise", "discretisation",
                                          "standard_error")},
                   "discretisation_from_change": disc}
            total = est["total"]
        records.append(level_record(level, stamp, patches.n, est,
                                    level_seconds=costs[-1][1], predicted_seconds=predicted,
                                    checked=own and own["total"]))
        # A level's seconds, extrapolated along the line through the last two levels (a
        # fixed part and a part per patch), proportional to the patches before that.
        (n1, t1), (n0, t0) = costs[-1], costs[-2] if len(costs) > 1 else (0, 0.0)
        slope = max((t1 - t0) / (n1 - n0), 0.0) if n1 > n0 else t1 / n1
        slope = max(slope, 1e-12)

        def cost(n_):
            return t1 + slope * (n_ - n1)

        elapsed = time.perf_counter() - start
        # The runaway guard: at most MAX_GROWTH times the patches, at most MAX_PATCHES,
        # and with a budget no more patches than the time left would pay for.
        most = min(MAX_GROWTH * patches.n, refine.MAX_PATCHES)
        if budget:
            most = min(most, int(n1 + (budget - elapsed - t1) / slope))
        if met_change:
            wanted = n_next = int(round(n1 * n1 / costs[-2][0]))
        else:
            chosen = refine.choose(patches, ind, contact, target, min_size=0.0)
            wanted = refine.grown(patches, chosen)
            chosen = refine.limit(patches, chosen, ind, contact, max(most, patches.n))
            n_next = refine.grown(patches, chosen)
        next_seconds = cost(n_next)
        noisy = noise > 0.5 * target and noise >= (disc or 0.0)
        if met_own:
            stopped = ("error target met on the first level (its noise and patch-mean "
                       "check, with its standard error)" if prev is None else
                       "error target met (the level's noise and patch-mean check, with its "
                       "standard error)")
        elif met_change:
            stopped = "error target met"
        elif wanted == patches.n and not (noisy and boost < _MAX_BOOST):
            stopped = "nothing left to refine"
        elif level >= MAX_LEVELS:
            stopped = f"{MAX_LEVELS} levels of refinement (the most)"
        elif settings.error_target and noise > target and boost >= _MAX_BOOST:
            # Splitting does not lower the corners' sampling noise, and the samples are at
            # their most: more levels would only cost.
            stopped = (f"the noise alone ({100 * noise:.1f}%) is above the Error Target with "
                       f"{_MAX_BOOST} times the vertex samples; splitting cannot lower it "
                       f"(a larger Error Target stops sooner)")
        elif n_next == patches.n < wanted and not (noisy and boost < _MAX_BOOST):
            stopped = ("the time budget leaves no time for another level" if budget and
                       most <= patches.n else
                       f"the next level would have more than {refine.MAX_PATCHES} patches")
        elif budget and elapsed + next_seconds > budget:
            stopped = "the time budget would be exceeded by the next level"
        if stopped:
            n_next, next_seconds = wanted, cost(wanted)
            break
        if noisy and boost < _MAX_BOOST:
            boost *= 2
        predicted = next_seconds
        prev = {"corners": C, "corner_noise": corner_noise, "gathered": gathered,
                "b_noise": b_noise, "change": change}
        if len(chosen):
            patches, objects, prev["parent"] = refine.split(patches, objects, chosen)
            geometry = None
            fresh = np.isin(prev["parent"], chosen)
        else:  # only the samples grow: the patches and form factors stay
            prev["parent"] = np.arange(patches.n)
            fresh = np.zeros(patches.n, dtype=bool)
        if reuse:
            kept = replace(leaves, parent=prev["parent"], fresh=fresh)
            carried = (variation[prev["parent"]], fresh)
        level += 1
    estimate = {**est, "target": settings.error_target, "time_budget": budget,
                "met": bool(settings.error_target and total <= settings.error_target),
                "levels": level + 1, "stopped": stopped,
                "seconds": time.perf_counter() - start, "estimate_seconds": check_seconds,
                "next_level": {"patches": n_next, "seconds": float(next_seconds)},
                "history": records}
    return Refined(patches, objects, geometry, em, sys_, sol, vl, cols, estimate)


# -- report ------------------------------------------------------------------------
_SECONDS = (("lighting", "lighting"), ("solve", "solve"), ("gather", "vertex_gather"),
            ("compare", "compare"), ("write", "write_colours"))


def report(mode, settings, patches, scene, geometry, seconds, notes, *, sources=None,
           solution=None, compared=None, estimate=None):
    """The report dict of a bake (the keys docs/batch.md lists).

    ``scene`` has ``objects`` (with ``name`` and ``receives``) and ``instances``;
    ``seconds`` maps the job's phases to seconds; ``sources`` is what lit the scene;
    ``estimate`` the adaptive bake's own error estimate (``Refined.estimate``; None: not
    refined).
    """
    ff = geometry.form_factors
    secs = {"read_scene": seconds.get("read", 0.0),
            "form_factors": seconds.get("form_factors", 0.0)}
    secs.update({key: seconds[phase] for phase, key in _SECONDS if phase in seconds})
    secs["total"] = sum(seconds.values())
    out = {
        "mode": mode,
        "settings": settings.as_dict(),
        "patches": patches.n,
        "objects": [p.name for p in scene.objects if p.receives],
        "instances": scene.instances,
        "rays": ff.stats.get("rays", 0),
        "form_factors": {**{k: v for k, v in ff.stats.items() if k != "seconds"},
                         "cache_hit": geometry.source == "disk cache",
                         "source": geometry.source},
        "density": ff.stats.get("density"),
        "memory_bytes": ff.stats.get("bytes"),
        "seconds": secs,
        "notes": list(notes),
        "estimated_error": estimate,
    }
    if sources is not None:
        out["lighting"] = sources
    if compared is not None:
        out["compare"] = compared
    if solution is not None:
        r = solution.result
        out.update(method=r.method, method_reason=solution.reason, iterations=r.iterations,
                   converged=r.converged, message=r.message, history=r.history,
                   output=settings.output)
    return out


# -- light at the corners of daylight frames ---------------------------------------
# The still bake's corner light (``vertex_direct``, ``vertex_gather``) for many lights
# over one geometry: the gather's rays depend on the geometry only, so they are traced
# once and kept as a sparse corner-by-patch matrix (and corner-by-sky-bin for the rays
# that escaped); a frame's indirect light at the corners is then one product, and only
# the lamps' shadow rays are traced per frame.
@dataclass(frozen=True)
class GatherMatrix:
    """The final gather of ``m`` corners as a sparse matrix by rows (pi / K a ray,
    duplicates summed): corner i takes ``weight[t]`` times the radiance of column
    ``column[t]`` for t in ``indptr[i]:indptr[i + 1]``; columns below ``n`` are
    patches (their front was hit), column ``n + k`` sky bin k (the ray escaped).
    ``short``: the rays' short hits (ray index, hit point, patch), when asked for
    (``gather_matrix``)."""

    m: int
    n: int
    indptr: np.ndarray
    column: np.ndarray
    weight: np.ndarray
    rays: int
    short: tuple = None

    def irradiance(self, reflected, sky=None) -> np.ndarray:
        """(m, 3) irradiance from the patches' ``reflected`` radiance B1 (n, 3; the
        emitters' own light is direct) and a ``sky`` (uniform (3,) or per bin (NBINS, 3))."""
        from .skydirs import NBINS

        table = np.zeros((3, self.n + NBINS), np.float32)
        table[:, :self.n] = np.maximum(reflected, 0.0).T
        if sky is not None:
            table[:, self.n:] = np.broadcast_to(np.asarray(sky, dtype=np.float64),
                                                (NBINS, 3)).T
        H = np.zeros((self.m, 3))
        if not len(self.column):
            return H
        # Sums over each non-empty row's entries by reduceat (a weighted bincount is
        # several times slower), in blocks of rows of about _GATHER_BLOCK entries,
        # whose products stay in the cache.
        full = np.flatnonzero(self.indptr[1:] > self.indptr[:-1])
        edges = np.searchsorted(self.indptr[full], np.arange(0, self.indptr[-1],
                                                             _GATHER_BLOCK))
        for k0, k1 in zip(edges, np.r_[edges[1:], len(full)]):
            if k1 <= k0:
                continue
            rows = full[k0:k1]
            a, b = self.indptr[rows[0]], self.indptr[rows[-1] + 1]
            column, weight = self.column[a:b], self.weight[a:b]
            start = self.indptr[rows] - a
            for c in range(3):
                H[rows, c] = np.add.reduceat(np.take(table[c], column) * weight, start)
        return H


def gather_matrix(patches, points, normals, caster, *, rays, seed=0, progress=None,
                  short=None):
    """``GatherMatrix`` of the final gather at ``points``: the rays of
    ``gather.gather_irradiance`` (same lattice, shifts and seed), their hits kept, and
    the short hits that ``short`` (a ``gather.ShortHits``) finds."""
    from .gather import GatherRays
    from .skydirs import bin_index

    bundle = GatherRays(patches, points, normals, caster, rays, seed)
    m, K, n = bundle.m, bundle.K, patches.n
    width = n + 512

    def batch(p0):
        traced = bundle.trace(p0)
        p1, dirs = traced[:2]
        col = traced[4].astype(np.int64)
        close = None
        if short is not None:
            k, x, patch = bundle.short(short, p0, traced)
            close = (p0 * K + k, x, patch)
        escaped = col == n + 1
        col[escaped] = n + bin_index(dirs[escaped])
        keep = col != n  # a back side: black
        key = np.repeat(np.arange(p0, p1, dtype=np.int64), K)[keep] * width + col[keep]
        key, count = np.unique(key, return_counts=True)
        return p1, key, count, close

    keys, counts, found = [], [], []
    for p1, key, count, close in caster.map(batch, bundle.starts()):
        keys.append(key)
        counts.append(count)
        found.append(close)
        if progress is not None:
            progress(p1 / m)
    key = np.concatenate(keys) if keys else np.zeros(0, np.int64)
    count = np.concatenate(counts) if counts else np.zeros(0, np.int64)
    row, col = np.divmod(key, width)  # sorted by row: batches in order, keys sorted
    indptr = np.searchsorted(row, np.arange(m + 1))
    hit = None
    if short is not None:
        hit = (tuple(np.concatenate(a) for a in zip(*found)) if found else
               (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0, np.int64)))
    return GatherMatrix(m, n, indptr, col.astype(np.int32),
                        (count * (np.pi / K)).astype(np.float32), K, hit)


# Frames whose corner shadow rays are traced ahead of their products (each holds a
# few MB of results until it is taken).
_AHEAD_FRAMES = 4


class _Ahead:
    """``fn(*args)`` for each of ``calls``, in order on one worker thread, at most
    ``depth`` ahead of the caller (their results are held until taken); ``next``
    waits for the next result (``FrameCorners.lamp_lights``)."""

    def __init__(self, fn, calls, depth):
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="radiosity ahead")
        self._fn, self._calls = fn, iter(calls)
        self._futures = deque()
        for args in islice(self._calls, max(1, depth)):
            self._futures.append(self._pool.submit(fn, *args))

    def __next__(self):
        if not self._futures:
            raise StopIteration
        for args in islice(self._calls, 1):
            self._futures.append(self._pool.submit(self._fn, *args))
        return self._futures.popleft().result()

    def close(self):
        for f in self._futures:
            f.cancel()
        wait(self._futures)
        self._pool.shutdown(wait=False)


class FrameCorners:
    """What every frame's corner light shares: the corners of the writable ``objects``
    (``vertex_direct``'s), their mappings (``corner_mapping``), the emitters' direct
    light at them and the gather's rays (``gather_matrix``); built once per geometry.

    ``vertex_light`` is None when the settings evaluate no light at vertices (the
    frames then keep their patches' light, as a still bake would).
    """

    def __init__(self, patches, objects, geometry, settings, progress=None):
        self.patches, self.geometry, self.settings = patches, geometry, settings
        self.objects = [o for o in objects if o.writable]
        self.vertex_light = vertex_direct(patches, self.objects, geometry, Light(), settings)
        frames = _frames_by_name(self.vertex_light)
        self.mappings = {o.name: corner_mapping(patches, o, geometry, frames.get(o.name))
                         for o in self.objects}
        self.gather = self.contact = None
        self._lit = None  # the corners made ready for one shadow ray each
        self._scales = {}  # (object, output, corners) -> the corners' mean reflectivity
        if self.vertex_light is not None and settings.indirect_at_vertices:
            caster = geometry.caster
            self.gather = gather_matrix(patches, self.vertex_light.points,
                                        self.vertex_light.normals, caster,
                                        rays=settings.gather_rays, seed=settings.seed,
                                        progress=progress,
                                        short=short_hits(patches, caster))
            self.contact = FrameLight(patches, caster, self.gather.m, self.gather.short,
                                      rays=self.gather.rays, seed=settings.seed)

    def lamp_light(self, light, samples=None):
        """The shadow-ray part of one frame's ``light`` (a ``Light``), which depends on
        its lamps only: (the lamps' direct light at the corners (m, 3) or None, the
        near-contact points' ``FrameLight.lamp_rays`` or None); ``samples`` as
        ``light``'s."""
        vl = self.vertex_light
        if vl is None or not light.lamps:
            return None, None
        s = self.settings
        N = samples or s.vertex_samples(self.geometry.form_factors.rays_per_patch)
        if N > 1:
            direct = irradiance_at(vl.points, vl.normals, self.geometry.caster,
                                   light.lamps, samples=N, seed=s.seed)
        else:  # delta lamps: irradiance_at's set-up kept for every frame (with N
            # samples it would hold N copies of the corners)
            if self._lit is None:
                self._lit = LitPoints(vl.points, vl.normals, self.geometry.caster,
                                      samples=1, seed=s.seed)
            direct = self._lit.irradiance(light.lamps)
        near = self.contact.lamp_rays(light.lamps) if self.gather is not None else None
        return direct, near

    def lamp_lights(self, lights, samples):
        """``lamp_light(lights[k], samples[k])`` for each k in order (``next``), traced
        ahead on a worker thread (its rays on the caster's threads): while the caller
        works on one frame's products, the next frames' shadow rays are traced.
        ``close()`` cancels what has not started and waits for the rest."""
        return _Ahead(self.lamp_light, zip(lights, samples), _AHEAD_FRAMES)

    def light(self, light, reflected, samples=None, lamps=None, gathered=None,
              ends=None) -> VertexLight:
        """``VertexLight`` of one frame: ``light`` (a ``Light``) and its solved B1;
        ``samples`` shadow rays per corner (default the still bake's); ``lamps``: its
        ``lamp_light`` when already traced, ``gathered`` its ``gather.irradiance`` and
        ``ends`` its ``contact.ends`` when already computed (for many frames at once,
        ``daylight.FrameGather.frames``)."""
        vl = self.vertex_light
        if vl is None:
            return None
        direct, near = self.lamp_light(light, samples) if lamps is None else lamps
        if vl.direct is not None:
            direct = vl.direct if direct is None else vl.direct + direct
        if direct is None:
            direct = np.zeros((len(vl.points), 3))
        indirect = None
        if self.gather is not None:
            if gathered is None:
                gathered = self.gather.irradiance(reflected, light.sky)
            indirect = np.maximum(gathered
                                  + self.contact.irradiance(light.lamps, reflected, light.sky,
                                                            near, ends),
                                  0.0)
        return VertexLight(vl.frames, direct, indirect, vl.sources)

    def colours(self, emission_, reflected, irradiance, vertex_light):
        """Per writable object (``name``, mapping, radiance values and extra, illuminance
        irradiance values and extra): what ``colours`` writes, and the irradiance the
        same way (patch irradiance, replaced by the corners' where they were evaluated).
        """
        patches, s = self.patches, self.settings
        rho, radiosity = patches.rho, s.output == "RADIOSITY"
        full = patches.emission + reflected
        if not radiosity:
            ff = self.geometry.form_factors
            with np.errstate(divide="ignore", invalid="ignore"):
                own = reflected / rho
            full = np.where(rho > 0, own, np.pi * np.asarray(ff.matmul(full)))
        scale = rho if radiosity else (rho > 0).astype(np.float64)
        corner_light = vertex_light.at_corners() if vertex_light is not None else None
        if corner_light is None:
            values, H = full, irradiance
        elif vertex_light.indirect is not None:
            values = patches.emission.copy() if radiosity else np.where(rho > 0, 0.0, full)
            H = np.zeros_like(irradiance)
        else:
            values = full - scale * emission_.shadow_rayed / np.pi
            H = irradiance - emission_.shadow_rayed
        out = []
        for o in self.objects:
            sl = slice(o.first_patch, o.first_patch + o.patches)
            mapping = self.mappings[o.name]
            if corner_light is not None and o.name in corner_light:
                Hc = corner_light[o.name]
                key = (o.name, radiosity, len(Hc))  # the same every frame: kept
                if key not in self._scales:
                    self._scales[key] = corner_means(scale[sl], mapping, len(Hc))
                extra = self._scales[key] * Hc / np.pi
                out.append((o.name, mapping, values[sl], extra, H[sl], Hc))
            else:
                out.append((o.name, mapping, full[sl], None, irradiance[sl], None))
        return out
