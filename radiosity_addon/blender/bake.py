"""The bake itself, shared by the operators, the panel and the batch scripts.

A ``BakeJob`` reads the scene (bpy, main thread), runs the stages of ``core.pipeline``
(on a worker thread while the UI polls ``step``) and writes the colours (bpy), all or
nothing: on error or cancel the scene is as it was. The last form factors are kept in
memory, so a re-solve after a material or light change skips them.
"""

from __future__ import annotations

import time

from ..core import pipeline
from ..core.progress import Progress, expected_seconds, learn_stage
from ..core.patches import PatchError
from ..core.pipeline import BakeError
from ..core.settings import SettingsError
from . import attributes
from .lighting import has_light, scene_lamps, world_radiance
from .patching import coarse_mesh_notes
from .properties import bake_settings
from .scene_read import SceneReadError, read_scene
from .stepping import FINISHED, RUNNING, Stepped
# Phases of each kind of job; the threaded ones never touch bpy.
MODES = {
    "bake": ("read", "form_factors", "lighting", "solve", "gather", "write"),
    "resolve": ("read", "form_factors", "lighting", "solve", "gather", "write"),
    "form_factors": ("read", "form_factors"),
    "compare": ("read", "form_factors", "lighting", "compare"),
}
THREADED = {"form_factors", "lighting", "solve", "gather", "compare"}

_STORE = pipeline.FormFactorStore()


def stored_form_factors():
    """What the in-memory store holds: ``{"patches", "settings"}``, or None."""
    return _STORE.describe()


def clear_stored_form_factors():
    """Forget the form factors kept for re-solving."""
    _STORE.clear()


class BakeJob(Stepped):
    """One bake, ``mode`` one of ``MODES``, advanced phase by phase with ``step``.

    ``objects`` receive colours (every rendered object takes part); ``settings`` is a
    ``BakeSettings`` or the scene's ``RadiositySettings``; ``progress(phase, fraction)``
    is called from whichever thread does the work and may raise ``Cancelled``.

    ``phase``, ``fraction``: the running phase and its own fraction (it may go back);
    ``done``: the whole bake's, never going back (``core.progress``). Each phase's
    result is an attribute (``scene``, ``geometry``, ``light``, ``emission``, ``system``,
    ``solution``, ``vertex_light``, ``colours``, ``compared``, ``refined``; None until
    then); an adaptive bake's solve runs ``pipeline.adaptive``, whose patches it keeps.
    """

    def __init__(self, objects, settings, mode="bake", progress=None):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}")
        try:
            self.settings = bake_settings(settings)
        except SettingsError as exc:
            raise BakeError(str(exc)) from exc
        self.objects, self.mode = list(objects), mode
        self.phases = MODES[mode]
        self.phase, self.fraction = "waiting", 0.0
        self.seconds, self.notes, self.report = {}, [], None
        self.scene = self.geometry = self.light = self.emission = self.system = None
        self.solution = self.vertex_light = self.colours = self.compared = self.refined = None
        self.own_estimate = None
        self._say, self._next = progress or (lambda phase, fraction: None), 0
        self._current, self._lights, self.written = None, None, False
        # Until the scene is read, the patches are counted as faces of the meshes.
        faces = sum(len(getattr(ob.data, "polygons", ())) for ob in self.objects)
        self.tracker = Progress(expected_seconds(self.phases, faces, self.settings))

    @property
    def patches(self):
        """The patches solved for: the scene's, with back sides (``core.backsides``) once
        the form factors are known."""
        return self.scene.patches if self.geometry is None else self.geometry.patches

    @property
    def done(self):
        """The whole bake's fraction done, 0..1, never going back."""
        return self.tracker.fraction

    def seconds_left(self):
        return self.tracker.seconds_left()

    # -- driving -------------------------------------------------------------------
    cancelled_text = "bake cancelled"

    def progress(self, phase, fraction):
        if self._current is not None:
            self.tracker.update(self._current, fraction)
        super().progress(phase, fraction)

    def step(self, context, threaded=True):
        """Advance the job; return ``RUNNING`` or ``FINISHED`` (then ``report`` is set).

        Main-thread phases run here; with ``threaded`` the others start on a worker
        thread and later calls poll it. Raises ``BakeError`` or ``Cancelled``. Once
        the colours are written the job finishes even if cancelled since.
        """
        if self._busy():
            return RUNNING
        if self._next == len(self.phases):
            if self.report is None:
                if self._cancel and self.written:
                    self.notes.append("cancel came after the colours were written: the bake "
                                      "finished (Edit > Undo removes it)")
                self.report = self._report()
            return FINISHED
        self._stop_if_cancelled()
        name = self.phases[self._next]
        self._next += 1
        if threaded and name in THREADED:
            # No context: a worker must not touch bpy.
            self._start(lambda: self._timed(name, None), f"radiosity {name}")
        else:
            self._timed(name, context)
        return RUNNING

    def _timed(self, name, context):
        t = time.perf_counter()
        self._current = name
        self.tracker.update(name, 0.0)
        getattr(self, "_" + name)(context)
        took = time.perf_counter() - t
        self.seconds[name] = self.seconds.get(name, 0.0) + took
        self.tracker.finish(name)
        if self.scene is not None:
            n, t = self.patches.n, len(self.patches.triangles)
            if name == "read":
                self.tracker.plan(expected_seconds(self.phases, n, self.settings, triangles=t))
            if name != "form_factors" or self.geometry.source == "computed":
                learn_stage(name, took, n, t, self.settings)

    def _reporter(self, phase, part=0, parts=1):
        """``progress`` for ``phase``, its fraction counted as part ``part`` of ``parts``."""
        return lambda f: self.progress(phase, (part + f) / parts)

    # -- phases --------------------------------------------------------------------
    def _read(self, context):
        self.progress("read scene", 0.0)
        s = self.settings
        try:
            self.scene = read_scene(context, self.objects,
                                    patch_size=s.patch_size_or_none)
        except (SceneReadError, PatchError) as exc:
            raise BakeError(str(exc)) from exc
        self.notes += self.scene.notes
        if self.mode == "form_factors":
            return
        if not has_light(context, self.scene):
            raise BakeError("nothing emits light: add a lamp or give a material emission "
                            "(strength > 0) before baking")
        linked, receiving = self.scene.linked_receivers()
        if linked:
            self.notes.append(f"{', '.join(linked)}: linked from a library (read-only): "
                              "taking part in the lighting, but nothing is written to it")
        # The lights are read here, on the main thread, so that lighting can run on the worker.
        notes = []
        self._lights = (scene_lamps(context, notes), world_radiance(context, notes))
        self.notes += notes
        if self.mode == "compare":
            return
        if len(linked) == receiving:
            raise BakeError("every object to bake is linked from a library and read-only: "
                            "make them local (Object > Relations > Make Local) to bake them")
        try:
            attributes.check_all_writable([context.scene.objects[p.name] for p in
                                           self.scene.objects if p.writable],
                                          s.attribute_name, s.domain)
        except attributes.ColourAttributeError as exc:
            raise BakeError(str(exc)) from exc

    def _form_factors(self, _):
        self.progress("form factors", 0.0)
        key = pipeline.geometry_key(self.patches, self.settings)
        self.geometry = _STORE.get(key, self.scene.patches)
        if self.geometry is None:
            if self.mode == "resolve":
                raise BakeError("no stored form factors match this scene: its geometry or "
                                "the form-factor settings changed since they were computed; "
                                "use Bake or Compute Form Factors first")
            self.geometry = pipeline.form_factors(self.patches, self.settings,
                                                  progress=self._reporter("form factors"))
            _STORE.put(key, self.geometry)
        self.notes += self.geometry.notes

    def _lighting(self, _):
        self.progress("lighting", 0.0)
        lamps, L = self._lights
        self.light = pipeline.Light(lamps, L if (L > 0).any() else None)
        s, g = self.settings, self.geometry
        if s.refines and self.mode != "compare":
            return  # each level of the refinement computes its own
        self.emission = pipeline.emission(self.patches, g.form_factors, g.caster, self.light,
                                          samples=s.lamp_samples(g.form_factors.rays_per_patch),
                                          seed=s.seed)
        self.system = pipeline.system(self.patches, g.form_factors, self.emission)
        if self.mode != "compare":
            self.vertex_light = pipeline.vertex_direct(self.patches, self.scene.objects, g,
                                                       self.light, s)
            self.notes += coarse_mesh_notes(self.patches, self.scene.objects, g.caster,
                                            lamps, s.seed)

    def _solve(self, _):
        self.progress("solve", 0.0)
        if self.settings.refines:  # the levels of an adaptive bake, gather included
            r = self.refined = pipeline.adaptive(
                self.scene.patches, self.scene.objects, self.light, self.settings,
                geometry=self.geometry, progress=self.progress, spent=sum(self.seconds.values()))
            self.scene.patches, self.scene.objects = r.patches, r.objects
            for name in ("geometry", "emission", "system", "solution", "vertex_light", "colours"):
                setattr(self, name, getattr(r, name))
            return
        self.solution = pipeline.solve(self.system, self.emission.Le, self.settings,
                                       progress=self._reporter("solve"))

    def _gather(self, _):
        if self.refined is not None:  # gathered at every level
            return
        if self.vertex_light is not None and self.settings.indirect_at_vertices:
            self.progress("gather at vertices", 0.0)
        self.vertex_light, self.own_estimate = pipeline.gather_with_estimate(
            self.patches, self.vertex_light, self.geometry, self.light, self.solution,
            self.settings, self.emission, self.scene.objects,
            self._reporter("gather at vertices"))
        self.colours = pipeline.colours(self.patches, self.scene.objects, self.geometry,
                                        self.system, self.emission, self.solution,
                                        self.vertex_light, self.settings)

    def _compare(self, _):
        methods = self.settings.compare_methods or ("jacobi",)
        self.compared = pipeline.compare(
            self.system, self.emission.Le, self.settings,
            lambda m, f: self._reporter(f"compare {m}", methods.index(m), len(methods))(f))

    def _write(self, context):
        self.progress("write colours", 0.0)
        name, domain = self.settings.attribute_name, self.settings.domain
        obs = []
        for c in self.colours:
            ob = context.scene.objects.get(c.name)
            if ob is None:
                raise BakeError(f"{c.name} was removed during the bake; nothing was written")
            obs.append(ob)
        try:
            attributes.write_all(obs, name, domain,
                                 [(c.values, c.mapping, c.extra) for c in self.colours])
        except attributes.ColourAttributeError as exc:
            raise BakeError(str(exc)) from exc
        self.written = True

    # -- report --------------------------------------------------------------------
    def _report(self):
        sources = None if self.emission is None else {
            **self.emission.sources, **(self.vertex_light.sources if self.vertex_light else {})}
        return pipeline.report(self.mode, self.settings, self.patches, self.scene,
                               self.geometry, self.seconds, self.notes, sources=sources,
                               solution=self.solution, compared=self.compared,
                               estimate=(self.refined.estimate if self.refined
                                         else self.own_estimate))


def bake(context, objects, settings, progress=None, mode="bake"):
    """Bake into the colour attribute of ``objects`` (``BakeJob``'s arguments, and the bpy
    ``context``); return the report dict. Nothing is written if ``progress`` cancels."""
    return BakeJob(objects, settings, mode, progress).run(context)
