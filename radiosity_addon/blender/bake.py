"""The bake itself, shared by the operators, the panel and the batch scripts.

A bake is a ``BakeJob``: phases that touch Blender (read the scene, light it, write
colours) run on the main thread; the heavy ones (form factors, solve) may run on a
worker thread while the UI polls ``step``. Everything is computed before anything is
written, and writes are undone if one fails, so on error or cancel the scene is as it
was. The last form factors are kept in memory, keyed by the patch geometry and the
estimator settings, so a re-solve after a material or light change skips them.
"""

from __future__ import annotations

import hashlib
import threading
import time

import numpy as np

from ..core import formfactors
from ..core.emitters import emitter_irradiance, emitter_irradiance_at
from ..core.ffcache import cached_form_factors
from ..core.gather import gather_irradiance
from ..core.history import max_unshot_power
from ..core.lamps import irradiance_at
from ..core.patches import PatchError
from ..core.raycast import RayCaster
from ..core.sampling import tangent_frames
from ..core.solvers import METHODS, SolveError, choose_method, solve
from ..core.solvers.base import CANCELLED, Cancelled
from ..core.system import RadiositySystem
from . import attributes
from .lighting import has_light, lamp_samples, light_scene
from .scene_read import SceneReadError, read_scene

RUNNING, FINISHED = "RUNNING", "FINISHED"
# Phases of each kind of job; the threaded ones never touch bpy.
MODES = {
    "bake": ("read", "form_factors", "lighting", "solve", "gather", "write"),
    "resolve": ("read", "form_factors", "lighting", "solve", "gather", "write"),
    "form_factors": ("read", "form_factors"),
    "compare": ("read", "form_factors", "lighting", "compare"),
}
THREADED = {"form_factors", "solve", "gather", "compare"}
# Settings that change the form factors (with the geometry, the key of the stores).
FF_KEYS = ("estimator", "rays_per_patch", "seed", "reciprocity", "storage")
# Histories longer than this are thinned where they are stored (the plot needs no more).
_HISTORY_POINTS = 400
# Objects hit from behind by more than this fraction of probe rays get a note.
_BACK_FRACTION = 0.75
# Direct light at vertices is evaluated this fraction of the way from each corner's
# vertex towards its face's centre: inside the face, off the seam with its neighbours.
_CORNER_PULL = 0.02

# Final-gather rays per corner: as many as a patch's form-factor rays (the 4 corners of
# a vertex then gather about what its 4 patches shot), within these bounds: against
# Cycles, 64 rays per corner were noisier in the sun room than the patches' own
# indirect light, 256 were not, and more changed little in the Cornell box.
GATHER_RAYS_RANGE = (64, 256)

_STORE = {}  # the last form factors: key, ff, caster, covered
# Weight, in a corner's mean, of a patch of the other kind (covered or open).
_COVERED_WEIGHT = 1e-3


class BakeError(RuntimeError):
    """The bake stopped; the message is meant for the user."""


def settings_dict(settings):
    """The settings as a plain dict; attributes ``settings`` lacks take their defaults."""
    from .properties import RadiositySettings

    props = RadiositySettings.bl_rna.properties
    out = {}
    for prop in props:
        key = prop.identifier
        if key in ("rna_type", "name", "last_report", "collection"):
            continue
        default = (set(prop.default_flag) if getattr(prop, "is_enum_flag", False)
                   else getattr(prop, "default", None))
        value = getattr(settings, key, default)
        out[key] = sorted(value, key=list(METHODS).index) if key == "compare_methods" else value
    out["collection"] = getattr(settings, "collection", None)
    return out


def stored_form_factors():
    """What the in-memory store holds: ``{"patches", "settings"}``, or None."""
    if not _STORE:
        return None
    return {"patches": _STORE["ff"].n, "settings": dict(zip(FF_KEYS, _STORE["key"][1]))}


def clear_stored_form_factors():
    """Forget the form factors kept for re-solving."""
    _STORE.clear()


def _geometry_key(patches, s):
    h = hashlib.sha1()
    for a in (patches.vertices, patches.triangles, patches.tri_patch):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest(), tuple(s[k] for k in FF_KEYS)


def _compute_form_factors(patches, s, caster, progress):
    """Form factors with the estimator settings ``s``, within the memory budget."""
    try:
        return formfactors.compute_form_factors(
            patches, estimator=s["estimator"], rays_per_patch=s["rays_per_patch"],
            reciprocity=s["reciprocity"], storage=s["storage"],
            memory_budget=int(s["memory_budget"] * 2 ** 20), seed=s["seed"], caster=caster,
            progress=progress)
    except MemoryError as exc:  # FormFactorMemoryError says what to change; others do not
        raise BakeError(str(exc) or "out of memory computing form factors: use fewer "
                        "patches or raise the memory budget") from exc


def _back_probes(patches, points, normals, caster):
    """Five probe rays per point, each leaving it along its unit normal or at 45 degrees
    around it: (first triangle hit, whether that is its back, distance), each (5m,).

    ``patches`` holds the triangles ``caster`` traces.
    """
    f = tangent_frames(normals)
    s = np.sqrt(0.5)
    dirs = np.concatenate([f[:, 2]] + [s * f[:, 2] + sign * s * f[:, axis]
                                       for axis in (0, 1) for sign in (1, -1)])
    origins = np.tile(points + 4 * caster.epsilon * normals, (5, 1))
    prim = caster.intersect(origins, dirs)
    hit = np.flatnonzero(prim >= 0)
    v = patches.vertices[patches.triangles[prim[hit]]]
    back = np.zeros(len(prim), dtype=bool)
    back[hit] = (np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]) * dirs[hit]).sum(axis=1) > 0
    return prim, back, caster.distance(origins, dirs)


def covered(patches, back, dist):
    """Which probed points face the back of a surface closer than two patch sizes (a
    lamp hanging 1 mm below the ceiling), by most of their five probes (``_back_probes``'
    answer). Farther backs (a one-sided plate over the floor) leave the point open:
    light still comes in from the sides."""
    near = dist < 2.0 * np.sqrt(np.median(patches.area))
    return (back & near).reshape(5, -1).sum(axis=0) >= 3


def facing_notes(patches, prim, back):
    """Notes on objects whose surfaces are mostly seen from behind (flipped normals).

    ``prim``, ``back`` are ``_back_probes``' answer: an object that most of the probes
    reaching it reach on its back side probably has its normals pointing inwards.
    """
    hit = prim >= 0
    names = np.asarray(patches.names, dtype=object)[patches.tri_patch[prim[hit]]]
    back = back[hit]
    notes = []
    for name in dict.fromkeys(names):
        mine = names == name
        if mine.sum() >= 10 and back[mine].mean() > _BACK_FRACTION:
            notes.append(f"{name}: {100 * back[mine].mean():.0f}% of the rays reaching it hit "
                         "its back side; its normals probably point the wrong way (Edit Mode "
                         "> Mesh > Normals > Recalculate Outside)")
    return notes


def gather_rays(rays_per_patch):
    """Final-gather rays per corner: the form factors' rays per patch, within
    ``GATHER_RAYS_RANGE``."""
    lo, hi = GATHER_RAYS_RANGE
    return int(np.clip(rays_per_patch, lo, hi))


def lighting_only(system, B, emission):
    """Light arriving at each patch, H, with B = emission + rho H.

    Where rho > 0 this is exact, lamps included; at rho = 0 only F B (the light from
    other surfaces) is known.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = (B - emission) / system.rho
    return np.where(system.rho > 0, direct, system.FB(B))


def thin_history(history):
    """At most about ``_HISTORY_POINTS`` evenly spaced records, the last one kept."""
    step = max(1, -(-len(history) // _HISTORY_POINTS))  # ceiling division
    return history[::step] + ([history[-1]] if (len(history) - 1) % step else [])


class BakeJob:
    """One bake, ``mode`` one of ``MODES``, advanced phase by phase with ``step``.

    Parameters
    ----------
    objects : list of mesh objects
    settings : the scene's ``RadiositySettings`` (or anything with its attributes)
    mode : str
    progress : callable(phase: str, fraction: float), optional
        Called from whichever thread does the work; may raise ``Cancelled``.
    instancers : collection of str
        Names of objects whose instances take part as geometry.
    """

    def __init__(self, objects, settings, mode="bake", progress=None, instancers=()):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}")
        self.s = settings_dict(settings)
        self.objects, self.mode, self.instancers = list(objects), mode, set(instancers)
        self.phases = MODES[mode]
        self.phase, self.fraction = "waiting", 0.0
        self.seconds = {}
        self.notes = []
        self.report = None
        self._say = progress
        self._next = 0
        self._cancel = False
        self._thread = None
        self._error = None

    # -- driving -------------------------------------------------------------------
    def cancel(self):
        """Ask the job to stop at its next progress report; nothing will be written."""
        self._cancel = True

    def progress(self, phase, fraction):
        """Record progress (any thread); raise ``Cancelled`` once ``cancel`` was called."""
        self.phase, self.fraction = phase, float(fraction)
        if self._say is not None:
            self._say(phase, fraction)
        if self._cancel:
            raise Cancelled("bake cancelled")

    def step(self, context, threaded=True):
        """Advance the job; return ``RUNNING`` or ``FINISHED`` (then ``report`` is set).

        Main-thread phases run here; with ``threaded`` the others start on a worker
        thread and later calls poll it. Raises ``BakeError`` or ``Cancelled``.
        """
        if self._thread is not None:
            if self._thread.is_alive():
                return RUNNING
            self._thread = None
            if self._error is not None:
                raise self._error
        if self._cancel:
            raise Cancelled("bake cancelled")
        if self._next == len(self.phases):
            if self.report is None:
                self.report = self._report()
            return FINISHED
        name = self.phases[self._next]
        self._next += 1
        if threaded and name in THREADED:
            self._thread = threading.Thread(target=self._worker, args=(name,), daemon=True,
                                            name=f"radiosity {name}")
            self._thread.start()
        else:
            self._timed(name, context)
        return RUNNING

    def run(self, context):
        """Run every phase on this thread; return the report."""
        while self.step(context, threaded=False) == RUNNING:
            pass
        return self.report

    def _worker(self, name):
        try:
            self._timed(name, None)  # no context: a worker must not touch bpy
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            self._error = exc

    def _timed(self, name, context):
        t = time.perf_counter()
        getattr(self, "_" + name)(context)
        self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t

    # -- phases --------------------------------------------------------------------
    def _read(self, context):
        self.progress("read scene", 0.0)
        s = self.s
        try:
            self.scene = read_scene(context, self.objects, instancers=self.instancers,
                                    patch_size=s["patch_size"] if s["patching"] == "SUBDIVIDE"
                                    else None)
        except (SceneReadError, PatchError) as exc:
            raise BakeError(str(exc)) from exc
        self.patches = self.scene.patches
        self.notes += self.scene.notes
        self.key = _geometry_key(self.patches, s)
        if self.mode == "form_factors":
            return
        if not has_light(context, self.scene):
            raise BakeError("nothing emits light: add a lamp or give a material emission "
                            "(strength > 0) before baking")
        linked = [p.name for p in self.scene.objects if not p.writable]
        if linked:
            self.notes.append(f"{', '.join(linked)}: linked from a library (read-only): "
                              "taking part in the lighting, but nothing is written to it")
        if self.mode == "compare":
            return
        if len(linked) == len(self.scene.objects):
            raise BakeError("every object to bake is linked from a library and read-only: "
                            "make them local (Object > Relations > Make Local) to bake them")
        for p in self.scene.objects:
            if p.writable:
                try:
                    attributes.check_writable(context.scene.objects[p.name], s["attribute_name"],
                                              s["domain"])
                except attributes.ColourAttributeError as exc:
                    raise BakeError(str(exc)) from exc

    def _form_factors(self, _):
        self.progress("form factors", 0.0)
        if _STORE.get("key") == self.key:
            self.ff, self.caster, self.ff_source = _STORE["ff"], _STORE["caster"], "memory"
            self.covered = _STORE["covered"]
            return
        if self.mode == "resolve":
            raise BakeError("no stored form factors match this scene: its geometry or the "
                            "form-factor settings changed since they were computed; use Bake "
                            "or Compute Form Factors first")
        patches, s = self.patches, self.s
        self.caster = RayCaster(patches.vertices, patches.triangles)
        self.ff, hit = cached_form_factors(
            patches, lambda: _compute_form_factors(
                patches, s, self.caster, lambda f: self.progress("form factors", f)),
            cache_dir=s["cache_dir"] or None, settings={k: s[k] for k in FF_KEYS})
        self.ff_source = "disk cache" if hit else "computed"
        prim, back, dist = _back_probes(patches, patches.centroid, patches.normal, self.caster)
        self.notes += facing_notes(patches, prim, back)
        self.covered = covered(patches, back, dist)
        _STORE.clear()
        _STORE.update(key=self.key, ff=self.ff, caster=self.caster, covered=self.covered)

    def _lighting(self, context):
        self.progress("lighting", 0.0)
        self.lighting = light_scene(context, self.scene, caster=self.caster,
                                    form_factors=self.ff)
        self.notes += self.lighting.notes
        # The first bounce from emissive patches is gathered with shadow rays, not
        # carried by F (core/emitters.py): the system solves B1 = B - Le.
        p = self.patches
        samples = lamp_samples(context, self.ff)
        # Averaged over the patches' open parts, like the lamps' (``FormFactors.open``).
        H_e = self.ff.open_mean(emitter_irradiance(p, self.caster, samples=samples,
                                                   seed=self.s["seed"]))
        self.lighting.sources["emitter_samples"] = samples if p.emission.any() else 0
        self.system = RadiositySystem(self.ff, p.rho,
                                      self.lighting.emission - p.emission + p.rho * H_e / np.pi,
                                      p.area)
        # Direct irradiance per patch (lamps + emitters; the world stays per patch).
        self.direct = self.lighting.lamp_irradiance + H_e
        self.corners = self.corner_direct = None
        if (self.mode != "compare" and self.s["domain"] == "POINT"
                and self.s.get("direct_at_vertices", True)):
            self.corners = self._corner_points()
            self.corner_direct = self._corner_direct(samples)

    def _corner_frames(self, o):
        """Corners of object ``o`` with a patch: (indices, points pulled slightly towards
        their face's centre, the face's unit normal)."""
        p = self.patches
        sl = slice(o.first_patch, o.first_patch + o.patches)
        nl = len(o.corner_points)
        centre = attributes.corner_means(p.centroid[sl], o.mapping, nl)
        normal = attributes.corner_means(p.normal[sl], o.mapping, nl)
        length = np.linalg.norm(normal, axis=1)
        has = np.bincount(o.loops, o.weight, minlength=nl) > 0
        idx = np.flatnonzero(has & (length > 1e-12))
        x = o.corner_points[idx]
        return idx, x + _CORNER_PULL * (centre[idx] - x), normal[idx] / length[idx, None]

    def _corner_mapping(self, o):
        """``o.mapping`` with each corner's weights moved to patches of its own kind."""
        loops, patch, weight = o.mapping
        cov = self.covered[o.first_patch:o.first_patch + o.patches]
        if not cov.any() or o.corner_points is None:
            return o.mapping
        idx, x, nrm = self._corner_frames(o)
        corner_cov = np.zeros(len(o.corner_points), dtype=bool)
        corner_cov[idx] = covered(self.patches,
                                  *_back_probes(self.patches, x, nrm, self.caster)[1:])
        return loops, patch, weight * np.where(cov[patch] == corner_cov[loops], 1.0,
                                               _COVERED_WEIGHT)

    def _corner_points(self):
        """Where light at vertices is evaluated: (objects, [(their corners, indices of
        the corners evaluated)], points, normals) over the writable objects with corners,
        or None. Points and normals are ``_corner_frames``', objects concatenated."""
        targets = [o for o in self.scene.objects if o.writable and o.corner_points is not None]
        if not targets:
            return None
        frames = [self._corner_frames(o) for o in targets]
        where = [(len(o.corner_points), f[0]) for o, f in zip(targets, frames)]
        return (targets, where, np.concatenate([f[1] for f in frames]),
                np.concatenate([f[2] for f in frames]))

    def _corner_direct(self, samples):
        """(points, 3) direct irradiance (lamps and emitters) at ``self.corners``' points,
        or None when nothing but the world lights the scene.

        Each corner is evaluated at its vertex pulled slightly towards its face's centre,
        with the face's normal: a vertex shared by faces of different orientation gets
        each face's light, and the seam itself (where rays leak) is avoided.
        """
        p, lamps = self.patches, self.lighting.lamps
        if self.corners is None or (not lamps and not p.emission.any()):
            return None
        # An interior vertex has about 4 corners: together they take about ``samples``.
        N = max(8, -(-samples // 4))
        pts, nrms = self.corners[2:]
        seed = self.s["seed"]
        H = (irradiance_at(pts, nrms, self.caster, lamps, samples=N, seed=seed)
             + emitter_irradiance_at(pts, nrms, p, self.caster, samples=N, seed=seed))
        self.lighting.sources["vertex_light_samples"] = N
        return H

    def _corner_light(self):
        """{object name: (corners, 3) irradiance at its corners} that replaces its
        patches' (the direct light; with the gather, all light arriving), or None."""
        parts = [h for h in (getattr(self, "corner_direct", None),
                             getattr(self, "corner_indirect", None)) if h is not None]
        if not parts:
            return None
        H = sum(parts)
        targets, where = self.corners[:2]
        out, first = {}, 0
        for o, (nl, idx) in zip(targets, where):
            Hc = np.zeros((nl, 3))
            Hc[idx] = H[first:first + len(idx)]
            first += len(idx)
            out[o.name] = Hc
        return out

    def _solve_with(self, method, phase):
        # Progress: how far the residual has come down, in decades, towards the target.
        target = self.s["tolerance"] * max_unshot_power(self.system.E, self.system.area)
        start = {}

        def on_record(rec):
            err = rec["max_rA"]
            start.setdefault("err", err)
            span = np.log(start["err"] / target) if start["err"] > target > 0 else 0.0
            done = np.log(start["err"] / err) / span if span > 0 and err > 0 else 1.0
            self.progress(phase, float(np.clip(done, 0.0, 1.0)))

        try:
            result = solve(self.system, method, tol=self.s["tolerance"],
                           maxiter=self.s["max_iterations"] or None, callback=on_record)
        except SolveError as exc:
            raise BakeError(str(exc)) from exc
        if result.info == CANCELLED:
            raise Cancelled("bake cancelled")
        if not np.isfinite(result.B).all():
            raise BakeError(f"the solve produced non-finite values: {result.message}")
        result.B = result.B + self.patches.emission
        return result

    def _solve(self, _):
        self.progress("solve", 0.0)
        method, self.reason = self.s["method"], "chosen in the settings"
        if method == "auto":
            method, self.reason = choose_method(self.system, self.s["tolerance"])
        self.result = self._solve_with(method, "solve")

    def _gather(self, _):
        """Final gather at the corners (``indirect_at_vertices``): the light arriving
        from other surfaces and from a uniform world, from the solved radiosity.

        A ray takes the reflected part B - Le of the patch whose front it hits (the
        emitters' own light is in the direct term, by shadow rays), nothing from a back
        side, the world's radiance when it leaves the scene.
        """
        self.corner_indirect = None
        if getattr(self, "corners", None) is None or not self.s.get("indirect_at_vertices",
                                                                    True):
            return
        self.progress("gather at vertices", 0.0)
        p, K = self.patches, gather_rays(self.s["rays_per_patch"])
        self.corner_indirect = gather_irradiance(
            *self.corners[2:], p, self.caster, np.maximum(self.result.B - p.emission, 0.0),
            self.lighting.sources.get("world_radiance"), rays=K, seed=self.s["seed"],
            progress=lambda f: self.progress("gather at vertices", f))
        self.lighting.sources["vertex_gather_rays"] = K

    def _compare(self, _):
        self.compared = {}
        for method in self.s["compare_methods"] or ["jacobi"]:
            try:
                r = self._solve_with(method, f"compare {method}")
            except BakeError as exc:
                self.compared[method] = {"message": str(exc), "converged": False,
                                         "history": []}
                continue
            self.compared[method] = {"message": r.message, "converged": r.converged,
                                     "iterations": r.iterations, "seconds": r.seconds,
                                     "history": thin_history(r.history)}

    def _write(self, context):
        self.progress("write colours", 0.0)
        s, B, patches = self.s, self.result.B, self.patches
        rho, radiosity = patches.rho, s["output"] == "RADIOSITY"
        full = B if radiosity else lighting_only(self.system, B, patches.emission)
        # Light evaluated at the corners replaces the patches' own (before the vertex
        # mean): their direct term or, with the gather, all light arriving, so that a
        # patch keeps only its emission. For lighting only, where rho = 0 no term was
        # known per patch: none is replaced.
        scale = rho if radiosity else (rho > 0).astype(np.float64)
        corner_light = self._corner_light()
        if corner_light is None:
            values = full
        elif getattr(self, "corner_indirect", None) is not None:
            values = patches.emission.copy() if radiosity else np.where(rho > 0, 0.0, full)
        else:
            values = full - scale * self.direct / np.pi
        targets = [p for p in self.scene.objects if p.writable]
        obs = []
        for p in targets:
            ob = context.scene.objects.get(p.name)
            if ob is None:
                raise BakeError(f"{p.name} was removed during the bake; nothing was written")
            obs.append(ob)
        saved = attributes.snapshot(obs, s["attribute_name"])
        try:
            for p, ob in zip(targets, obs):
                sl = slice(p.first_patch, p.first_patch + p.patches)
                mapping = self._corner_mapping(p)
                extra = None
                if corner_light is not None and p.name in corner_light:
                    Hc = corner_light[p.name]
                    extra = attributes.corner_means(scale[sl], mapping, len(Hc)) * Hc / np.pi
                elif corner_light is not None:  # no corners: keep the patch values
                    values[sl] = full[sl]
                attributes.write_colors(ob, s["attribute_name"], values[sl], s["domain"],
                                        mapping, extra)
        except Exception as exc:
            attributes.restore(obs, s["attribute_name"], saved)
            if isinstance(exc, attributes.ColourAttributeError):
                raise BakeError(str(exc)) from exc
            raise

    # -- report --------------------------------------------------------------------
    def _report(self):
        s, ff = self.s, getattr(self, "ff", None)
        seconds = {"read_scene": self.seconds.get("read", 0.0),
                   "form_factors": self.seconds.get("form_factors", 0.0)}
        for phase, key in (("lighting", "lighting"), ("solve", "solve"),
                           ("gather", "vertex_gather"), ("compare", "compare"),
                           ("write", "write_colours")):
            if phase in self.seconds:
                seconds[key] = self.seconds[phase]
        seconds["total"] = sum(self.seconds.values())
        report = {
            "mode": self.mode,
            "settings": {k: v for k, v in s.items() if k != "collection"},
            "patches": self.patches.n,
            "objects": [p.name for p in self.scene.objects],
            "instances": self.scene.instances,
            "rays": ff.stats.get("rays", 0),
            "form_factors": {**{k: v for k, v in ff.stats.items() if k != "seconds"},
                             "cache_hit": self.ff_source == "disk cache",
                             "source": self.ff_source},
            "density": ff.stats.get("density"),
            "memory_bytes": ff.stats.get("bytes"),
            "seconds": seconds,
            "notes": self.notes,
        }
        if self.mode == "form_factors":
            return report
        report["lighting"] = self.lighting.sources
        if self.mode == "compare":
            report["compare"] = self.compared
            return report
        r = self.result
        report.update(method=r.method, method_reason=self.reason, iterations=r.iterations,
                      converged=r.converged, message=r.message, history=r.history,
                      output=s["output"])
        return report


def bake(context, objects, settings, progress=None, mode="bake", instancers=()):
    """Bake radiosity of ``objects`` into their colour attribute; return the report dict.

    Parameters
    ----------
    context : bpy.types.Context
    objects : list of mesh objects
    settings : the scene's ``RadiositySettings`` (or anything with the same attributes)
    progress : callable(phase: str, fraction: float), optional
        May raise ``core.solvers.Cancelled`` to stop; nothing is written then.
    mode : str
        ``"bake"``, ``"resolve"``, ``"form_factors"`` or ``"compare"`` (see ``MODES``).
    instancers : collection of str
        Names of objects whose instances take part as geometry.
    """
    return BakeJob(objects, settings, mode, progress, instancers).run(context)
