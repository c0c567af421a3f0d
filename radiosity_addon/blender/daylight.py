"""Blender side of the daylight animation bake.

Form factors are computed (or taken from the disk cache) once, by the ordinary bake
pipeline (``bake.BakeJob`` in ``form_factors`` mode). Then, per frame, the scene is
moved to that frame with ``scene.frame_set`` (keyframes, drivers and other add-ons
that move the sun are evaluated) and its lamps and sky are read; only the emission
side changes, by the still bake's rule (``core.pipeline.emission``). All frames are
solved as one block, or one after the other, each started from a frame solved before
(``core.daylight``), and stored in one results file (``core.frame_cache``) that the
``frame_change_post`` handler (``handlers``) plays back.

Attributes written (``A`` the bake's attribute name): ``A`` the radiance (as a bake),
``A_lux`` the illuminance in lux (in R, G and B), ``A_lux_fc`` its false colour, and,
once for the animation, ``A_df`` the daylight factor in percent and ``A_df_fc`` its
false colour. Legends go next to the results file as PNG images.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import math
import os
import time
from dataclasses import asdict, dataclass

import bpy
import numpy as np

from ..core import daylight as core_daylight
from ..core import falsecolour, frame_cache, pipeline, sun_position
from ..core import sky as skymodels
from ..core.ffcache import cache_key
from ..core.sparse import one_blas_thread
from . import attributes, handlers, lighting
from .bake import BakeError, BakeJob
from .stepping import FINISHED, RUNNING, Stepped

SKIES = ("WORLD", "CIE_OVERCAST", "CIE_CLEAR", "PEREZ", "NONE")
# Horizontal illuminance of the overcast sky when none is given: the 10 klx design sky.
OVERCAST_LUX = 10000.0


@dataclass
class DaylightSettings:
    """What the animation bake needs besides its ``BakeSettings``.

    Attributes
    ----------
    frame_start, frame_end : int or None
        Frames to bake (inclusive); default the scene's frame range.
    sky : {"WORLD", "CIE_OVERCAST", "CIE_CLEAR", "PEREZ", "NONE"}
        The world colour as a uniform sky, a CIE sky model, or the Perez all-weather
        sky of a weather file's hour (``perez_by_frame``).
    sky_lux : float
        Horizontal illuminance (lux) of a CIE sky, sky only; 0: 10 klx overcast, or the
        typical clear-sky value for the sun's elevation (``sky.clear_day_illuminance``).
    sky_colour : (3,) float
        Colour of a CIE sky (its luminance is set by ``sky_lux``).
    ground_albedo : float
        A diffuse ground below the horizon of a CIE sky, lit by the sky and the sun.
    work_plane : str
        Object whose illuminance min / mean / max are reported per frame.
    solve_mode : {"block", "sequential"}
    shadow_samples : int or None
        Shadow-ray points per patch for the lamps; None (the default) takes the still
        bake's ``BakeSettings.lamp_samples``, so that a frame is that still bake
        (emissive patches always take it).
    results_path : str
        Results file; default ``<blend name>_daylight.npz`` next to the .blend.
    daylight_factor : bool
        Also solve under the CIE overcast sky for the daylight factor.
    lux_range, df_range : (float, float)
        Ends of the false-colour scales (lux on a log scale, percent on a linear one).
    sun_path : dict or None
        {frame: [dx, dy, dz, strength]}: the sun of those frames (the direction its
        light travels, W/m^2), in place of the scene's sun lamp, which is not moved
        (the panel's site, date and hours); None: the sun lamp as animated.
    perez_by_frame : dict or None
        {frame: [sx, sy, sz, elevation, direct normal W/m^2, diffuse horizontal W/m^2,
        diffuse horizontal lux, day of year]}: the hour of a weather file each frame
        shows under the Perez sky (``core.perez.sky_luminance``; (sx, sy, sz) towards
        the sun, elevation in degrees).
    """

    frame_start: int = None
    frame_end: int = None
    sky: str = "WORLD"
    sky_lux: float = 0.0
    sky_colour: tuple = (1.0, 1.0, 1.0)
    ground_albedo: float = 0.0
    work_plane: str = ""
    solve_mode: str = "block"
    shadow_samples: int = None
    results_path: str = ""
    daylight_factor: bool = True
    lux_range: tuple = (10.0, 100000.0)
    df_range: tuple = (0.0, 10.0)
    sun_path: dict = None
    perez_by_frame: dict = None

    def __post_init__(self):
        if self.sky not in SKIES:
            raise ValueError(f"sky must be one of {', '.join(SKIES)}, not {self.sky!r}")
        if self.sky == "PEREZ" and not self.perez_by_frame:
            raise ValueError("the Perez sky needs the weather of every frame "
                             "(perez_by_frame): choose a weather file")
        if self.solve_mode not in ("block", "sequential"):
            raise ValueError("solve_mode must be 'block' or 'sequential'")
        for name, lo, hi in (("sky_lux", 0.0, math.inf), ("ground_albedo", 0.0, 1.0),
                             ("shadow_samples", 1, math.inf)):
            value = getattr(self, name)
            if value is None and name == "shadow_samples":
                continue
            if not lo <= value <= hi:  # NaN fails too
                raise ValueError(f"{name} must lie in [{lo}, {hi}], not {value!r}")


def default_results_path(scene_path=None):
    """``<blend>_daylight.npz`` next to the saved .blend (or in the temp folder)."""
    path = scene_path if scene_path is not None else bpy.data.filepath
    if not path:
        return os.path.join(bpy.app.tempdir or "/tmp", "radiosity_daylight.npz")
    return os.path.splitext(path)[0] + "_daylight.npz"


def animate_sun(sun_object, latitude, longitude, date, hours, frames, *, utc_offset=0.0,
                north_offset=0.0, clear_day=False):
    """Keyframe ``sun_object``'s rotation to follow the sun from ``hours[0]`` to ``hours[1]``.

    ``date`` is a ``datetime.date``, ``hours`` local clock hours (e.g. (7, 19)) spread
    evenly over ``frames`` (first, last); positions from ``core.sun_position``. With
    ``clear_day`` the lamp's strength is keyed too, to the clear-day direct normal
    illuminance (``sky.clear_day_illuminance``) / 683 W/m^2.
    Returns the (frame, azimuth, elevation) keyed.
    """
    from mathutils import Vector

    f0, f1 = frames
    tz = dt.timezone(dt.timedelta(hours=utc_offset))
    start = dt.datetime.combine(date, dt.time(), tzinfo=tz)
    keyed = []
    for f in range(f0, f1 + 1):
        hour = hours[0] + (hours[1] - hours[0]) * (f - f0) / max(1, f1 - f0)
        p = sun_position.solar_position(start + dt.timedelta(hours=hour), latitude, longitude)
        towards = sun_position.direction(p.azimuth, p.elevation, north_offset)
        sun_object.rotation_mode = "XYZ"
        sun_object.rotation_euler = Vector((-towards).tolist()).to_track_quat("-Z", "Y").to_euler()
        sun_object.keyframe_insert("rotation_euler", frame=f)
        if clear_day:
            direct, _ = skymodels.clear_day_illuminance(p.elevation)
            sun_object.data.energy = direct / core_daylight.LUMINOUS_EFFICACY
            sun_object.data.keyframe_insert("energy", frame=f)
        keyed.append((f, p.azimuth, p.elevation))
    return keyed


def turn_sun(sun_object, latitude, longitude, date, hour, *, utc_offset=0.0,
             north_offset=0.0):
    """Turn ``sun_object`` (not keyed) to the sun at local clock ``hour`` of ``date``;
    return (azimuth, elevation) in degrees."""
    from mathutils import Vector

    tz = dt.timezone(dt.timedelta(hours=utc_offset))
    when = dt.datetime.combine(date, dt.time(), tzinfo=tz) + dt.timedelta(hours=hour)
    p = sun_position.solar_position(when, latitude, longitude)
    towards = sun_position.direction(p.azimuth, p.elevation, north_offset)
    sun_object.rotation_mode = "XYZ"
    sun_object.rotation_euler = Vector((-towards).tolist()).to_track_quat("-Z", "Y").to_euler()
    return p.azimuth, p.elevation


def _sky(context, ds, lamps, notes):
    """(NBINS, 3) sky radiance of the current frame, or None."""
    if ds.sky == "NONE":
        return None
    if ds.sky == "WORLD":
        L = lighting.world_radiance(context, notes)
        return skymodels.uniform(L) if (L > 0).any() else None
    suns = [lp for lp in lamps if lp.kind == "SUN"]
    towards = -suns[0].direction if suns else None
    given = ds.sky_lux
    if ds.sky == "PEREZ":
        sky = perez_sky(ds.perez_by_frame.get(context.scene.frame_current), ds.sky_colour)
        if sky is None:
            return None
    elif ds.sky == "CIE_CLEAR":
        if towards is None:
            return None  # night, or no sun lamp: a clear sky without its sun is dark
        lux = given or skymodels.clear_day_illuminance(
            math.degrees(math.asin(np.clip(towards[2], -1, 1))))[1]
        sky = skymodels.cie_clear(towards, lux / core_daylight.LUMINOUS_EFFICACY,
                                  ds.sky_colour)
    else:
        lux = given or OVERCAST_LUX
        sky = skymodels.cie_overcast(lux / core_daylight.LUMINOUS_EFFICACY, ds.sky_colour)
    if ds.ground_albedo > 0:
        horizontal = skymodels.horizontal_irradiance(sky)
        for sun in suns:
            horizontal = horizontal + sun.color * sun.power * max(0.0, -sun.direction[2])
        sky = skymodels.with_ground(sky, ds.ground_albedo, horizontal)
    return sky


def perez_sky(hour, colour=(1.0, 1.0, 1.0)):
    """(NBINS, 3) radiance (W m^-2 sr^-1) of the Perez sky of ``hour`` (an entry of
    ``DaylightSettings.perez_by_frame``), or None for an hour without diffuse light."""
    from ..core import perez

    if hour is None:
        raise ValueError("no weather-file hour is given for this frame")
    sx, sy, sz, elevation, direct, diffuse, lux, day = (float(v) for v in hour)
    if not (diffuse > 0 and lux > 0):
        return None
    L = perez.sky_luminance([[sx, sy, sz]], [elevation], [direct], [diffuse], [lux], [day])[0]
    return (L / core_daylight.LUMINOUS_EFFICACY)[:, None] * np.asarray(colour, dtype=float)


def frame_light(context, ds, notes):
    """The lamps (all of them, the sun included) and the sky at the current frame."""
    lamps = lighting.scene_lamps(context, notes)
    entry = (ds.sun_path or {}).get(context.scene.frame_current)
    if entry is not None:
        from ..core.lamps import Lamp

        suns = [lp for lp in lamps if lp.kind == "SUN"]
        colour = suns[0].color if suns else (1.0, 1.0, 1.0)
        lamps = [lp for lp in lamps if lp.kind != "SUN"]
        if entry[3] > 0:
            lamps.append(Lamp(kind="SUN", color=colour, power=float(entry[3]),
                              direction=np.asarray(entry[:3], dtype=np.float64)))
    if ds.sky.startswith("CIE") or ds.sky == "PEREZ":
        # These skies have a horizon: the earth hides a sun below it.
        lamps = [lp for lp in lamps if lp.kind != "SUN" or lp.direction[2] < 0]
    return pipeline.Light(lamps, _sky(context, ds, lamps, notes))


def _results_key(patches, s, ds):
    """Key of the results: geometry, materials, form-factor, solve and daylight settings."""
    light = {k: v for k, v in asdict(ds).items()
             if k not in ("frame_start", "frame_end", "results_path", "work_plane")}
    settings = {"ff": s.form_factor_key(), "daylight": light,
                "solve": {"method": s.method, "tolerance": s.tolerance,
                          "max_iterations": s.max_iterations},
                "write": {"attribute_name": s.attribute_name, "domain": s.domain,
                          "output": s.output, "direct_at_vertices": s.direct_at_vertices,
                          "indirect_at_vertices": s.indirect_at_vertices},
                "rho": _digest(patches.rho), "le": _digest(patches.emission)}
    return cache_key(patches, settings)


def _digest(a):
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float64).tobytes()).hexdigest()


def bake_daylight(context, objects, settings, ds, progress=None,
                  blend_path=None, job=None):
    """Bake the daylight animation of ``objects``; return the report dict.

    ``job``: a ``BakeJob`` of mode "form_factors" of these objects already run (the
    panel's operator steps it in its modal), else one is run here.

    Frames whose light cannot be read or computed are reported in
    ``report["failed_frames"]``; every other frame is solved and stored.
    ``blend_path`` is the .blend the scene will be saved as (default: the open one):
    the results file is found relative to it, and placed next to it by default.
    """
    return DaylightBake(context, objects, settings, ds, progress, blend_path,
                        job).run(context)


class DaylightBake(Stepped):
    """``bake_daylight`` in steps, for a modal operator: ``step`` runs the next one
    (the solves and the gather rays on a worker thread when ``threaded``) and returns
    ``stepping.RUNNING`` or ``stepping.FINISHED`` (then ``report`` is set).

    ``cancel`` stops it at the next progress report, and raises ``Cancelled`` from
    ``step``: until the last step (``store``) nothing is written (the colour
    attributes, the results file, the scene's link to it and the relighter are as
    they were), and the scene is back at its frame.
    """

    STEPS = ("form_factors", "read_frames", "solve_frames", "daylight_factor", "corners",
             "corner_frames", "store")
    THREADED = ("solve_frames", "daylight_factor", "corners")

    def __init__(self, context, objects, settings, ds, progress=None,
                 blend_path=None, job=None):
        self.objects, self.settings, self.ds = objects, settings, ds
        self.blend_path = bpy.data.filepath if blend_path is None else blend_path
        self.job, self._progress = job, progress
        self._say = progress or (lambda phase, fraction: None)
        self.phase, self.fraction, self.report = "form factors", 0.0, None
        self.seconds, self._next = {}, 0
        self._t0 = time.perf_counter()

    @property
    def done(self):
        """Fraction of the steps done, 0..1."""
        return (self._next - 1 + self.fraction) / len(self.STEPS) if self._next else 0.0

    cancelled_text = "daylight bake cancelled"

    def cancel(self):
        super().cancel()
        if self.job is not None:
            self.job.cancel()

    def step(self, context, threaded=True):
        if self._busy():
            return RUNNING
        if self._next == len(self.STEPS):
            return FINISHED
        self._stop_if_cancelled()
        name = self.STEPS[self._next]
        if name == "corner_frames" and threaded and self._frame < len(self._lights_solved):
            self._corner_frame(context, 1)  # one frame a step: bpy meshes, main thread
            return RUNNING
        self._next += 1
        if threaded and name in self.THREADED:
            # No context: a worker must not touch bpy.
            self._start(lambda: getattr(self, "_" + name)(None), f"radiosity daylight {name}")
        else:
            getattr(self, "_" + name)(context)
        return FINISHED if self._next == len(self.STEPS) else RUNNING

    # -- steps -----------------------------------------------------------------------
    def _form_factors(self, context):
        if self.job is None:
            self.job = BakeJob(self.objects, self.settings, "form_factors", self._progress)
            self.job.run(context)
        job, scene = self.job, context.scene
        self.s, self.patches, self.data, self.geometry = (job.settings, job.patches,
                                                          job.scene, job.geometry)
        names = [self.s.attribute_name + x for x in ("", "_lux", "_lux_fc", "_df", "_df_fc")]
        self.targets = [p for p in self.data.objects if p.writable]
        for p in self.targets:
            for name in names:
                try:
                    attributes.check_writable(scene.objects[p.name], name, self.s.domain)
                except attributes.ColourAttributeError as exc:
                    raise BakeError(str(exc)) from exc
        self.seconds = {"read_scene": job.seconds.get("read", 0.0),
                        "form_factors": job.seconds.get("form_factors", 0.0)}

    def _read_frames(self, context):
        t, ds, scene = time.perf_counter(), self.ds, context.scene
        first = scene.frame_start if ds.frame_start is None else ds.frame_start
        last = scene.frame_end if ds.frame_end is None else ds.frame_end
        self.frames = list(range(first, last + 1))
        if not self.frames:
            raise BakeError(f"no frames to bake: frame range {first}-{last} is empty")
        current, self.notes, self.lights, self.failed = scene.frame_current, [], [], {}
        with handlers.suspended():  # the old results must not be written while stepping
            try:
                for k, f in enumerate(self.frames):
                    self.progress("read frames", k / len(self.frames))
                    scene.frame_set(f)
                    try:
                        self.lights.append(frame_light(context, ds, self.notes))
                    except Exception as exc:  # noqa: BLE001 - one frame fails, the others go on
                        self.failed[f] = f"{type(exc).__name__}: {exc}"
                        self.lights.append(None)
            finally:
                scene.frame_set(current)
        self.seconds["read_frames"] = time.perf_counter() - t

    def _solve_frames(self, _):
        t, s, g, ds = time.perf_counter(), self.s, self.geometry, self.ds
        self.progress("solve frames", 0.0)
        still_samples = s.lamp_samples(g.form_factors.rays_per_patch)
        self.solver = core_daylight.FrameSolver(
            self.patches, g.form_factors, g.caster, method=s.method, tol=s.tolerance,
            maxiter=s.max_iterations or None,  # 0: the method's
            samples=ds.shadow_samples or still_samples, emitter_samples=still_samples,
            seed=s.seed)
        readable = [i for i, lt in enumerate(self.lights) if lt is not None]
        self.res = res = self.solver.solve(
            [self.lights[i] for i in readable], ds.solve_mode, skip_failed=True,
            progress=lambda f: self.progress("solve frames", f))
        for i, msg in res.failed.items():
            self.failed[self.frames[readable[i]]] = msg
        self.done_frames = [self.frames[readable[i]] for i in res.solved]
        self._lights_solved = [self.lights[readable[i]] for i in res.solved]
        self._frame, self._elements = 0, []
        self.seconds["frames"] = time.perf_counter() - t

    def _daylight_factor(self, _):
        t = time.perf_counter()
        self.df = None
        if self.ds.daylight_factor:
            self.progress("daylight factor", 0.0)
            self.df = self.solver.daylight_factor(
                progress=lambda f: self.progress("daylight factor", f))
        self.seconds["daylight_factor"] = time.perf_counter() - t

    def _corners(self, _):
        t = time.perf_counter()
        self.progress("light at vertices", 0.0)
        self.corners = pipeline.FrameCorners(
            self.patches, self.data.objects, self.geometry, self.s,
            progress=lambda f: self.progress("light at vertices", f))
        if self.corners.gather is not None:  # the frames' gather products in one
            self.corners.gather = core_daylight.FrameGather(self.corners.gather)
        self.seconds["corners"] = time.perf_counter() - t

    def _corner_frame(self, context, count):
        """The colours of the next ``count`` solved frames."""
        k, res = self._frame, self.res
        self.progress("colours of the frames", k / len(self._lights_solved))
        part = slice(k, k + count)
        some = core_daylight.SolvedFrames(res.radiance[part], res.irradiance[part],
                                          res.lux[part], shadow_rayed=res.shadow_rayed[part])
        self._elements.append(frame_elements(context.scene, self.corners, some,
                                             self._lights_solved[part], self.ds.lux_range))
        self._frame = min(len(self._lights_solved), k + count)

    def _corner_frames(self, context):
        left = len(self._lights_solved) - self._frame
        if left:  # a synchronous run: all frames at once
            self._corner_frame(context, left)
        parts = self._elements
        if parts:
            self.elements = {key: (parts[0][0][key] if key == "objects"
                                   else np.concatenate([e[key] for e, _ in parts]))
                             for key in parts[0][0]}
        else:
            self.elements = frame_elements(context.scene, self.corners, self.res, [],
                                           self.ds.lux_range)[0]
        self.seconds["corner_frames"] = [sec for _, secs in parts for sec in secs]

    def _store(self, context):
        # Nothing before this step changed the scene or the files: cancelling stops here.
        self.progress("store", 0.0)
        scene, ds, s, res, df = context.scene, self.ds, self.s, self.res, self.df
        t, done, patches = time.perf_counter(), self.done_frames, self.patches
        path = (bpy.path.abspath(ds.results_path) if ds.results_path
                else default_results_path(self.blend_path))
        lo, hi = ds.lux_range
        meta = {"key": _results_key(patches, s, ds), "attribute": s.attribute_name,
                "domain": s.domain, "units": {"radiance": "W m^-2 sr^-1", "lux": "lx"},
                "lux_range": [lo, hi], "df_range": list(ds.df_range),
                "objects": [[p.name, p.first_patch, p.patches] for p in self.targets]}
        static = {}
        for k, p in enumerate(self.targets):
            for part, a in zip(("loops", "patch", "weight"), p.mapping):
                static[f"map{k}.{part}"] = a
        if df is not None:
            static["df"] = df.astype(np.float32)
        elements = self.elements
        meta["elements"] = elements["objects"]
        if done:
            fc = falsecolour.colours(res.lux, lo, hi, log=True)
            frame_cache.store(path, meta, done, {
                "radiance": res.radiance.astype(np.float32), "lux": res.lux.astype(np.float32),
                "lux_fc": fc.astype(np.float32),
                **{"element" + suffix: elements[suffix] for _, suffix in handlers.PER_FRAME}},
                static)
        stem = os.path.splitext(path)[0]
        falsecolour.save_legend(stem + "_lux_legend.png", lo, hi, title="lux", log=True)
        if df is not None:
            falsecolour.save_legend(stem + "_df_legend.png", *ds.df_range, title="DF %")
        attach(scene, path, self.blend_path)
        stored = handlers.results(path)
        if stored is not None:
            if df is not None:
                handlers.write_values(scene, stored, {
                    "_df": df, "_df_fc": falsecolour.colours(df, *ds.df_range)})
            handlers.show_frame(scene, stored, scene.frame_current)
        seconds = self.seconds
        seconds["store"] = time.perf_counter() - t
        seconds["total"] = time.perf_counter() - self._t0
        if done:
            _relighters[scene.session_uid] = Relighter(self.solver, self.corners, ds, meta)
        self.report = _report(self.job, ds, self.frames, done, self.failed, res, df, seconds,
                              path, self.notes)


class Relighter:
    """What a daylight bake leaves for live relighting: the frame solver (form factors,
    ray caster, emitters' light), the corners' gather matrix and the daylight
    settings. ``relight`` solves the scene's light as it is now (the sun moved, the
    hour or date changed) and writes its colours; nothing is stored in the results."""

    # A preview: fewer shadow rays and a looser solve than the bake's frames, so
    # that dragging the hour stays interactive.
    PREVIEW_SAMPLES, PREVIEW_CORNER_SAMPLES, PREVIEW_TOLERANCE = 16, 8, 1e-2

    def __init__(self, solver, corners, ds, meta):
        self.solver, self.corners, self.ds, self.meta = solver, corners, ds, meta
        self.preview = core_daylight.FrameSolver(
            solver.patches, solver.ff, solver.caster, method=solver.method,
            tol=max(solver.tol, self.PREVIEW_TOLERANCE), maxiter=solver.maxiter,
            samples=min(solver.samples, self.PREVIEW_SAMPLES),
            emitter_samples=solver.emitter_samples, seed=solver.seed)
        self.preview._emitters = solver._emitters  # the same every light: reused
        # The bake's frames and every light relit since, preview or not, are solutions
        # of the one system: all serve the next relight's start.
        self.preview.solved = solver.solved

    def relight(self, context, preview=True):
        """Re-solve under the lamps and sky of the current state and write the colours;
        return {"seconds", "lux", "iterations", "start"} (the solver's iterations and
        where it started: "emission" or "solved lights", ``core.daylight.SolvedLights``).
        ``preview``: with ``PREVIEW_*`` shadow rays and tolerance (else the bake's).
        Raises ``BakeError`` if the objects changed."""
        t = time.perf_counter()
        scene = context.scene
        for name, _, count in self.meta["elements"]:
            ob = scene.objects.get(name)
            if ob is None or count != (len(ob.data.vertices) if self.meta["domain"] == "POINT"
                                       else len(ob.data.loops)):
                raise BakeError(f"{name} was removed or edited since the daylight bake: "
                                "bake daylight again")
        light = frame_light(context, self.ds, [])
        solver = self.preview if preview else self.solver
        res = solver.solve([light], "sequential")
        elements, _ = frame_elements(scene, self.corners, res, [light], self.ds.lux_range,
                                     self.PREVIEW_CORNER_SAMPLES if preview else None)
        with handlers.suspended():
            handlers.write_domain(scene, self.meta, {suffix: elements[suffix][0]
                                                     for _, suffix in handlers.PER_FRAME})
        return {"seconds": time.perf_counter() - t, "lux": res.lux[0],
                "iterations": res.solves[0]["iterations"], "start": res.solves[0]["start"]}


_relighters = {}  # scene's session_uid -> Relighter of its last daylight bake


def relighter(scene):
    """The ``Relighter`` of ``scene``'s last daylight bake in this session, or None."""
    return _relighters.get(scene.session_uid)


# Frames whose gather products are computed together (``FrameGather.frames``): their
# columns side by side, a few MB per frame at 10 000 patches.
_GATHER_FRAMES = 8


def frame_elements(scene, corners, res, lights, lux_range, corner_samples=None):
    """The colours of every solved frame in the attributes' domain, as a still bake of
    that frame's light writes them (``pipeline.FrameCorners``: the corners' direct
    light by shadow rays, their gathered light by one product).

    Returns ({"objects": [[name, first, count]], "": (F, E, 3) radiance, "_lux": (F, E, 3)
    illuminance, "_lux_fc": (F, E, 3) its false colour}, seconds per frame), E the
    attribute elements (points or corners) of all objects, in ``corners.objects``' order;
    the frames of a chunk of ``_GATHER_FRAMES``, computed together, share its seconds
    equally.
    """
    with one_blas_thread():  # beside the corners' rays traced ahead (``core.sparse``)
        return _frame_elements(scene, corners, res, lights, lux_range, corner_samples)


def _frame_elements(scene, corners, res, lights, lux_range, corner_samples):
    domain, Le = corners.settings.domain, corners.patches.emission
    meshes = [scene.objects[o.name].data for o in corners.objects]
    sizes = [len(m.vertices) if domain == "POINT" else len(m.loops) for m in meshes]
    first = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    F, E = len(lights), int(first[-1])
    radiance, lux = np.zeros((F, E, 3), np.float32), np.zeros((F, E, 3), np.float32)
    seconds, parts = np.zeros(F), [[] for _ in corners.objects]
    batched = isinstance(corners.gather, core_daylight.FrameGather)
    t = time.perf_counter()
    # The frames' shadow rays at the corners are traced ahead, on a worker thread,
    # while this thread computes the gather products and the colours.
    rays = corners.lamp_lights(lights, [1 if delta_lamps(lt) else corner_samples
                                        for lt in lights])
    try:
        for c0 in range(0, F, _GATHER_FRAMES):
            chunk = slice(c0, c0 + _GATHER_FRAMES)
            gathered = ends = None
            if batched:
                skies = [lt.sky for lt in lights[chunk]]
                gathered = corners.gather.frames(res.radiance[chunk] - Le, skies)
                ends = corners.contact.ends(res.radiance[chunk] - Le, skies)
            for k in range(c0, min(F, c0 + _GATHER_FRAMES)):
                reflected = res.radiance[k] - Le
                vl = corners.light(lights[k], reflected, lamps=next(rays),
                                   gathered=None if gathered is None else gathered[:, k - c0],
                                   ends=None if ends is None else ends[:, k - c0])
                emission = pipeline.Emission(Le, res.shadow_rayed[k], np.zeros_like(Le),
                                             np.zeros_like(Le))
                for j, part in enumerate(corners.colours(emission, reflected,
                                                         res.irradiance[k], vl)):
                    parts[j].append(part)
            # A chunk's frames are computed together (one product, their rays traced
            # ahead of them): each takes an equal share of its time.
            seconds[chunk] += (time.perf_counter() - t) / len(lights[chunk])
            t = time.perf_counter()
    finally:
        rays.close()
    # Each object's frames go to its domain together, radiance and illuminance (their
    # values side by side as channels): its mesh is read once for all of them.
    t = time.perf_counter()
    for j, frames in enumerate(parts):
        if not frames:
            continue
        n_el, mapping = sizes[j], frames[0][1]
        values = np.concatenate([f[2] for f in frames]
                                + [core_daylight.illuminance(f[4])[:, None] for f in frames],
                                axis=1)
        extra = (None if frames[0][3] is None else np.concatenate(
            [f[3] for f in frames]
            + [core_daylight.illuminance(f[5])[:, None] for f in frames], axis=1))
        per = attributes.per_domain(meshes[j], values, domain, mapping, extra)
        radiance[:, first[j]:first[j + 1]] = per[:, :3 * F].reshape(n_el, F, 3).transpose(1, 0, 2)
        lux[:, first[j]:first[j + 1]] = per[:, 3 * F:].T[:, :, None]
    share = (time.perf_counter() - t) / max(1, F)
    seconds = [float(sec + share) for sec in seconds]
    fc = falsecolour.colours(lux[..., 0], *lux_range, log=True).astype(np.float32)
    objects = [[o.name, int(first[j]), int(sizes[j])] for j, o in enumerate(corners.objects)]
    return {"objects": objects, "": radiance, "_lux": lux, "_lux_fc": fc}, seconds


def delta_lamps(light):
    """Whether every lamp of ``light`` lights a point from one direction (a sun of
    angular size zero, a point or spot of radius zero): then one shadow ray per corner
    gives what any number of them gives."""
    return all((lp.kind == "SUN" and lp.angle <= 0)
               or (lp.kind in ("POINT", "SPOT") and lp.radius <= 0) for lp in light.lamps)


def attach(scene, path, blend_path=None):
    """Make ``scene`` play back the results at ``path`` (relative to ``blend_path`` if saved).

    The animation's daylight factor, if the file holds one, is written at once (the
    ``_df`` and ``_df_fc`` attributes: no frame change writes them), so farm chunks
    attached afterwards give what one run gives. Returns the results read, or None if
    there is no readable file yet.
    """
    blend_path = bpy.data.filepath if blend_path is None else blend_path
    stored = path
    if blend_path:
        rel = os.path.relpath(os.path.abspath(path), os.path.dirname(os.path.abspath(blend_path)))
        stored = "//" + rel.replace(os.sep, "/")
    scene[handlers.PROPERTY] = stored
    res = handlers.results(os.path.abspath(path))
    if res is not None and "df" in res.static:
        df = res.static["df"]
        handlers.write_values(scene, res, {
            "_df": df, "_df_fc": falsecolour.colours(df, *res.meta["df_range"])})
    return res


def _work_plane(data, name):
    for p in data.objects:
        if p.name == name:
            return slice(p.first_patch, p.first_patch + p.patches)
    raise BakeError(f"work plane '{name}' is not among the baked objects")


def frame_seconds(seconds, res):
    """``first`` (form factors, the corners' gather rays and frame one), ``later`` (the
    median of the other frames: shadow rays at patches and corners, one gather product,
    a share of the block solve or its own solve) and their ``ratio``; None without frames."""
    per = [e + c for e, c in zip(res.seconds["emission"], seconds["corner_frames"])]
    if not per:
        return None
    if res.seconds["solve"]:
        per = [p + sv for p, sv in zip(per, res.seconds["solve"])]
    else:
        per = [p + (res.seconds.get("block_solve") or 0.0) / len(per) for p in per]
    first = seconds["form_factors"] + seconds["corners"] + per[0]
    later = float(np.median(per[1:])) if len(per) > 1 else None
    return {"first": first, "later": later,
            "ratio": None if later is None else later / first}


def _report(job, ds, frames, done, failed, res, df, seconds, path, notes):
    patches = job.patches
    plane = _work_plane(job.scene, ds.work_plane) if ds.work_plane else None
    per_frame = []
    for k, f in enumerate(done):
        entry = {"frame": f, "emission_seconds": res.seconds["emission"][k]}
        if res.seconds["solve"]:
            entry["solve_seconds"] = res.seconds["solve"][k]
            entry["solve"] = res.solves[k]
        if plane is not None:
            entry["work_plane_lux"] = core_daylight.plane_stats(res.lux[k][plane],
                                                                patches.area[plane])
        per_frame.append(entry)
    report = {
        "mode": "daylight",
        "settings": job.settings.as_dict(),
        "daylight": asdict(ds),
        "patches": patches.n,
        "objects": [p.name for p in job.scene.objects],
        "form_factors": {**{k: v for k, v in job.geometry.form_factors.stats.items()
                            if k != "seconds"},
                         "cache_hit": job.geometry.source == "disk cache",
                         "source": job.geometry.source},
        "frames": frames,
        "solved_frames": done,
        "failed_frames": {str(f): m for f, m in failed.items()},
        "per_frame": per_frame,
        "solves": res.solves,
        "converged": all(sv["converged"] for sv in res.solves),
        "histories": res.histories,
        "seconds": {**seconds, "block_solve": res.seconds.get("block_solve")},
        "frame_seconds": frame_seconds(seconds, res),
        "results_path": path,
        "notes": job.notes + sorted(set(notes)),
    }
    if df is not None:
        report["daylight_factor"] = {"all": core_daylight.plane_stats(df, patches.area)}
        if plane is not None:
            report["daylight_factor"]["work_plane"] = core_daylight.plane_stats(
                df[plane], patches.area[plane])
    return report
