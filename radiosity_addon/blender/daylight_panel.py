"""The Daylight sub-panel (View3D > Sidebar > Radiosity > Daylight) and its operators.

Settings live in ``scene.radiosity_day`` (``DaylightPanelSettings``): the site (or the
settings of Blender's Sun Position extension, ``scene.sun_pos_properties``, when it is
installed and chosen), the date, the hours spread over a frame range, the sky (CIE
overcast, CIE clear, the world, or a weather file: EPW), the work plane and what the
meshes show. **Bake Daylight** runs ``daylight.bake_daylight`` through the still bake's
modal machinery (``operators.running.JobOperator``: progress bar, Esc, undo). The sun
is not keyed: the path it takes is handed to the bake per frame, so a failed or
cancelled bake leaves the scene as it was. After a bake, changing the hour or the
date re-solves from the kept form factors and gather rays (``daylight.Relighter``).
"""

from __future__ import annotations

import datetime as dt
import math

import bpy
import numpy as np

from ..core import daylight as core_daylight
from ..core import falsecolour
from ..core import sky as skymodels
from ..core import sun_position
from . import daylight, display, handlers
from .bake import BakeError, BakeJob
from .stepping import FINISHED, RUNNING
from .operators.running import JobOperator, running_job, store_report
from .scene_read import SceneReadError
from .panel import _Sidebar

PROPERTY = "radiosity_day"
SKY_ITEMS = (
    ("CIE_OVERCAST", "CIE Overcast", "CIE standard overcast sky (S 011 type 1)"),
    ("CIE_CLEAR", "CIE Clear", "CIE clear sky (S 011 type 12), brightest around the sun"),
    ("WORLD", "World", "The world's background colour, uniform"),
    ("EPW", "Weather File", "Site, sun and sky brightness per hour from an EnergyPlus "
     "weather file (EPW)"),
)


def _sun_position_settings(scene):
    """The Sun Position extension's settings of ``scene``, or None."""
    return getattr(scene, "sun_pos_properties", None)


def site(scene):
    """(latitude, longitude, utc_offset, north_offset in degrees) the panel stands for."""
    p = getattr(scene, PROPERTY)
    sp = _sun_position_settings(scene)
    if p.use_sun_position and sp is not None:
        return (float(sp.latitude), float(sp.longitude), float(sp.UTC_zone),
                math.degrees(float(sp.north_offset)))
    return p.latitude, p.longitude, p.utc_offset, p.north_offset


def frame_hours(p):
    """{frame: local clock hour} over the panel's frame range."""
    f0, f1 = p.frame_start, p.frame_end
    return {f: p.hour_first + (p.hour_last - p.hour_first) * (f - f0) / max(1, f1 - f0)
            for f in range(f0, f1 + 1)}


def _check(p):
    try:
        date = dt.date(p.year, p.month, p.day)
    except ValueError as exc:
        raise BakeError(f"the date {p.year}-{p.month:02d}-{p.day:02d} does not exist") from exc
    if p.frame_end < p.frame_start:
        raise BakeError(f"the frame range {p.frame_start}-{p.frame_end} is empty")
    if p.work_plane is not None and p.work_plane.type != "MESH":
        raise BakeError(f"the work plane '{p.work_plane.name}' is not a mesh")
    return date


def weather_file(p):
    """The ``epw.Weather`` of the panel's weather file (read once per path and file
    date); ``BakeError`` in words if it cannot be read."""
    import os

    from ..core import epw

    path = bpy.path.abspath(p.epw_path)
    if not p.epw_path:
        raise BakeError("weather file: choose an EnergyPlus weather file (.epw)")
    try:
        key = (path, os.stat(path).st_mtime_ns)
    except OSError as exc:
        raise BakeError(f"weather file: cannot read {path!r}: {exc.strerror or exc}") from None
    if _weather_cache.get("key") != key:
        try:
            weather = epw.read_epw(path)
        except (OSError, epw.EPWError) as exc:
            raise BakeError(f"weather file: {exc}") from exc
        _weather_cache.clear()
        _weather_cache.update(key=key, weather=weather)
    return _weather_cache["weather"]


_weather_cache = {}


def weather_site(scene, weather):
    """(latitude, longitude, utc_offset, north_offset) under a weather file: the file's
    site and standard time, or with ``epw_site`` off the panel's site, refused in words
    when it lies more than 100 km from the file's (its climate is not the site's)."""
    from ..core.annual import check_site

    p = getattr(scene, PROPERTY)
    lat, lon, _, north = site(scene)
    if p.epw_site:
        lat, lon = weather.latitude, weather.longitude
    else:
        try:
            check_site(weather, lat, lon)
        except ValueError as exc:
            raise BakeError(str(exc).replace("pass max_distance_km=None to accept it anyway",
                                             "turn on Site from File")) from exc
    return lat, lon, weather.time_zone, north


def sun_path(scene):
    """(DaylightSettings fields for the panel's sky, {frame: [dx, dy, dz, strength]}):
    where the sun stands per frame, and how strong it is, from the panel's settings.

    Under a weather file the sky is the Perez all-weather sky of each frame's hour
    (from the file's direct normal and diffuse horizontal irradiance; its level and
    the sun's from the file's illuminance), the site and clock the file's.

    Raises ``BakeError`` for a date that does not exist, an empty frame range, a work
    plane that is not a mesh, an unreadable weather file, a site far from the file's or
    hours without sun.
    """
    p = getattr(scene, PROPERTY)
    date = _check(p)
    weather = weather_file(p) if p.sky == "EPW" else None
    path, perez = hour_light(scene, date, frame_hours(p), weather)
    if weather is not None and not any(v[3] > 0 or perez[f][6] > 0 for f, v in path.items()):
        raise BakeError("the weather file gives no daylight (no sun, no diffuse light) at "
                        "any hour asked: choose other hours or another date")
    if weather is None and not any(v[3] > 0 for v in path.values()) and p.sky != "WORLD":
        raise BakeError("the sun is below the horizon at every hour asked: choose other "
                        "hours or another date")
    sky = {"EPW": "PEREZ"}.get(p.sky, p.sky)
    fields = {"sky": sky, "sky_lux": 0.0 if p.sky == "EPW" else p.sky_lux,
              "ground_albedo": p.ground_albedo, "sun_path": path,
              "perez_by_frame": perez or None}
    return fields, path


def _weather_row(weather, date, hour):
    """Row of the weather file for the hour of ``date`` around local clock ``hour``
    (EPW hours 1-24 end at that local standard time)."""
    rows = np.flatnonzero((weather.month == date.month) & (weather.day == date.day))
    if not len(rows):
        raise BakeError(f"the weather file has no rows for {date:%d %B}")
    return int(rows[min(len(rows) - 1, max(0, int(hour)))])


def hour_light(scene, date, hours, weather=None):
    """({frame: [dx, dy, dz, sun strength W/m^2]}, {frame: Perez entry}) of the local
    clock ``hours`` ({frame: hour}) of ``date``: the clear-day sun, or under
    ``weather`` the file's sun and the entries of ``DaylightSettings.perez_by_frame``."""
    return site_light(site(scene) if weather is None else weather_site(scene, weather),
                      date, hours, weather)


def site_light(place, date, hours, weather=None):
    """``hour_light`` at ``place`` (latitude, longitude, utc_offset, north_offset): the
    batch script's, which has no panel."""
    lat, lon, utc, north = place
    tz = dt.timezone(dt.timedelta(hours=utc))
    start = dt.datetime.combine(date, dt.time(), tzinfo=tz)
    if weather is not None:
        from ..core.annual import climate

        rows = np.array([_weather_row(weather, date, h) for h in hours.values()])
        levels = climate(weather, rows, ground_albedo=0.0, north_offset=north)
    path, perez = {}, {}
    for k, (f, hour) in enumerate(hours.items()):
        pos = sun_position.solar_position(start + dt.timedelta(hours=hour), lat, lon)
        towards = sun_position.direction(pos.azimuth, pos.elevation, north)
        if weather is not None:
            row, d = rows[k], weather.data
            direct, diffuse = levels.sun_lux[k], levels.diffuse_lux[k]
            if not (np.isfinite(direct) and np.isfinite(diffuse)):
                raise BakeError("the weather file gives no illuminance (direct normal and "
                                "diffuse horizontal) for these hours")
            perez[f] = [*towards.tolist(), float(pos.elevation),
                        float(d["direct_normal_irradiance"][row]),
                        float(d["diffuse_horizontal_irradiance"][row]), float(diffuse),
                        int(row) // 24 + 1]
        else:
            direct, _ = skymodels.clear_day_illuminance(pos.elevation)
        strength = float(direct) / core_daylight.LUMINOUS_EFFICACY if pos.elevation > 0 else 0.0
        path[f] = [*(-towards).tolist(), strength]
    return path, perez


def daylight_settings(scene):
    """``daylight.DaylightSettings`` of the panel's settings (``BakeError`` if they do not fit)."""
    p = getattr(scene, PROPERTY)
    fields, _ = sun_path(scene)
    return daylight.DaylightSettings(
        frame_start=p.frame_start, frame_end=p.frame_end,
        work_plane=p.work_plane.name if p.work_plane is not None else "", **fields)


class DaylightJob:
    """The daylight bake as a job of the modal machinery: the form factors step by
    step (on the worker thread, cancellable), then ``daylight.DaylightBake``'s steps
    (the solves and the gather rays on a worker thread, the colours of one frame a
    step), so that Esc stops it at any point with nothing written."""

    def __init__(self, context, objects):
        self.ds = daylight_settings(context.scene)
        self.objects = objects
        self._ff = BakeJob(objects, context.scene.radiosity, "form_factors", None)
        self._bake, self._cancelled = None, False
        self.phase, self.fraction, self.report = "form factors", 0.0, None
        self.phases = self._ff.phases
        self.tracker = _Share(self)

    @property
    def done(self):
        """The whole bake's fraction done: the form factors count for half."""
        if self._bake is None:
            return 0.5 * self._ff.done
        return 0.5 + 0.5 * self._bake.done

    def cancel(self):
        self._cancelled = True
        self._ff.cancel()
        if self._bake is not None:
            self._bake.cancel()

    def step(self, context, threaded=True):
        if self._bake is None:
            if self._ff.step(context, threaded) != FINISHED:
                self.phase, self.fraction = self._ff.phase, self._ff.fraction
                return RUNNING
            self._bake = daylight.DaylightBake(context, self.objects, context.scene.radiosity,
                                               self.ds, job=self._ff)
            if self._cancelled:  # Esc as the form factors finished
                self._bake.cancel()
        state = self._bake.step(context, threaded)
        self.phase, self.fraction = self._bake.phase, self._bake.fraction
        if state == FINISHED:
            self.report = self._bake.report
        return state

    def run(self, context):
        while self.step(context, threaded=False) != FINISHED:
            pass
        return self.report


class _Share:
    """What the status bar asks of a job's tracker: the share done, in words."""

    def __init__(self, job):
        self.job = job

    def text(self):
        return f"{100 * self.job.done:.0f}%"


class RADIOSITY_OT_bake_daylight(JobOperator, bpy.types.Operator):
    """Bake every frame of the panel's range under the sun and sky of its site, date and hours"""

    bl_idname = "radiosity.bake_daylight"
    bl_label = "Bake Daylight"
    bl_options = {"REGISTER", "UNDO"}
    mode = "daylight"

    def _job(self, context, progress=None):
        meshes = self._objects(context)
        try:
            return DaylightJob(context, meshes)
        except (BakeError, ValueError) as exc:  # reported by the job machinery
            raise SceneReadError(str(exc)) from exc

    def _finished(self, context, report):
        store_report(context, report)
        plane = report["per_frame"][0].get("work_plane_lux") if report["per_frame"] else None
        text = f"Radiosity: {len(report['solved_frames'])} daylight frames"
        if plane is not None:
            text += f", work plane {plane['mean']:.0f} lx mean (first frame)"
        self.report({"INFO"}, text)
        for note in report["notes"]:
            self.report({"WARNING"}, note)
        return {"FINISHED"}


class RADIOSITY_OT_annual_daylight(JobOperator, bpy.types.Operator):
    """Annual sDA300/50% and ASE1000,250h of the work plane from the weather file (LM-83 hours); writes each point's daylight autonomy and sun hours as colour attributes"""

    bl_idname = "radiosity.annual_daylight"
    bl_label = "Annual Metrics"
    bl_options = {"UNDO"}
    mode = "annual"

    def _job(self, context, progress=None):
        from . import annual

        scene = context.scene
        p = getattr(scene, PROPERTY)
        meshes = self._objects(context)
        try:
            annual.check_work_plane(p.work_plane)
            weather = weather_file(p)
            lat, lon, _, north = weather_site(scene, weather)
            job = annual.AnnualBake(context, meshes, scene.radiosity, weather, p.work_plane,
                                    site=None if p.epw_site else (lat, lon),
                                    progress=progress,
                                    transmittance=p.transmittance,
                                    ground_albedo=p.ground_albedo, north_offset=north)
        except (BakeError, ValueError) as exc:  # reported by the job machinery
            raise SceneReadError(str(exc)) from exc
        job.tracker = _Share(job)
        return job

    def _finished(self, context, report):
        self.report({"INFO"}, f"Radiosity: sDA300/50% {100 * report['sda']:.0f} %, "
                              f"ASE1000,250h {100 * report['ase']:.0f} % of the work plane "
                              f"({report['hours']} h)")
        for note in report["notes"]:
            self.report({"WARNING"}, note)
        return {"FINISHED"}


def relight(scene, context=None):
    """Re-solve the current hour of the panel after a daylight bake; seconds, or None."""
    context = context or bpy.context
    r = daylight.relighter(scene)
    p = getattr(scene, PROPERTY)
    if r is None or running_job() is not None:
        return None
    try:
        date = _check(p)
        weather = weather_file(p) if r.ds.sky == "PEREZ" else None
        path, perez = hour_light(scene, date, {scene.frame_current: p.hour}, weather)
    except BakeError:
        return None
    r.ds.sun_path = path
    if perez:
        r.ds.perez_by_frame = perez
    out = r.relight(context)
    p.relit_lux = float(np.mean(out["lux"]))
    return out["seconds"]


SHOW_ITEMS = (
    ("RADIANCE", "Radiance", "The baked light, as a still bake shows it"),
    ("LUX", "Illuminance (lx)", "Illuminance in false colour, with a legend"),
    ("DF", "Daylight Factor (%)", "Daylight factor in false colour, with a legend"),
    ("DA", "Daylight Autonomy (%)", "The work plane's annual daylight autonomy (share of "
     "the LM-83 hours with at least 300 lx) in false colour"),
    ("SUN_HOURS", "Sun Hours (h)", "The work plane's hours with more than 1000 lx of "
     "direct sun in false colour"),
)
_SHOWN = {"RADIANCE": "", "LUX": "_lux_fc", "DF": "_df_fc", "DA": "_da_fc",
          "SUN_HOURS": "_sun_hours_fc"}
_ANNUAL_SCALES = {"DA": (0.0, 100.0, False, "Daylight autonomy (%)"),
                  "SUN_HOURS": (0.0, 500.0, False, "Sun hours (h)")}


def legend_scale(scene):
    """(lo, hi, log, title) of the false colour shown on ``scene``'s meshes, or None."""
    from . import annual

    p = getattr(scene, PROPERTY, None)
    if p is None or p.show == "RADIANCE":
        return None
    if p.show in _ANNUAL_SCALES:
        return _ANNUAL_SCALES[p.show] if annual.last_report(scene) else None
    path = handlers.results_path(scene)
    res = handlers.results(path) if path else None
    if res is None:
        return None
    if p.show == "LUX":
        return (*res.meta.get("lux_range", (10.0, 100000.0)), True, "Illuminance (lx)")
    return (*res.meta.get("df_range", (0.0, 10.0)), False, "Daylight factor (%)")


def _show(self, context):
    from . import annual

    scene = context.scene
    if self.show in _ANNUAL_SCALES:
        report = annual.last_report(scene)
        ob = scene.objects.get(report["work_plane"]) if report else None
        if ob is None:
            return
        obs, name = [ob], scene.radiosity.attribute_name + _SHOWN[self.show]
    else:
        path = handlers.results_path(scene)
        res = handlers.results(path) if path else None
        if res is None:
            return
        obs = [scene.objects[nm] for nm, _, _ in res.meta["objects"] if nm in scene.objects]
        name = res.meta["attribute"] + _SHOWN[self.show]
    display.show(obs, name, 1.0)
    for area in context.screen.areas if context.screen else ():
        if area.type == "VIEW_3D":
            area.tag_redraw()


def _draw_legend():
    """POST_PIXEL draw handler of the 3D view: the false colour's legend, lower left."""
    import blf
    import gpu
    from gpu_extras.batch import batch_for_shader

    scale = legend_scale(bpy.context.scene)
    if scale is None:
        return
    lo, hi, log, title = scale
    quads, labels = falsecolour.legend_layout(lo, hi, title=title, log=log)
    shader = gpu.shader.from_builtin("UNIFORM_COLOR")
    for (x0, y0, x1, y1), rgb in quads:
        batch = batch_for_shader(shader, "TRI_FAN",
                                 {"pos": [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]})
        shader.uniform_float("color", (*rgb, 1.0))
        batch.draw(shader)
    blf.size(0, 12)
    blf.color(0, 1.0, 1.0, 1.0, 1.0)
    for x, y, text in labels:
        blf.position(0, x, y - 4, 0)
        blf.draw(0, text)


_legend = {"handle": None}


def _relight(self, context):
    if self.live:
        relight(context.scene, context)


class DaylightPanelSettings(bpy.types.PropertyGroup):
    use_sun_position: bpy.props.BoolProperty(
        name="Use Sun Position", default=True,
        description="Take the site from the Sun Position extension when it is installed")
    latitude: bpy.props.FloatProperty(name="Latitude", default=48.0, min=-90, max=90,
                                      description="Degrees north")
    longitude: bpy.props.FloatProperty(name="Longitude", default=2.0, min=-180, max=180,
                                       description="Degrees east")
    utc_offset: bpy.props.FloatProperty(name="UTC Offset", default=1.0, min=-14, max=14,
                                        description="Hours of local clock time ahead of UTC")
    north_offset: bpy.props.FloatProperty(name="North Offset", default=0.0, min=-180,
                                          max=180, description="Degrees north is turned "
                                          "anticlockwise from +Y")
    year: bpy.props.IntProperty(name="Year", default=2024, min=1800, max=2100)
    month: bpy.props.IntProperty(name="Month", default=6, min=1, max=12, update=_relight)
    day: bpy.props.IntProperty(name="Day", default=21, min=1, max=31, update=_relight)
    hour_first: bpy.props.FloatProperty(name="From", default=8.0, min=0, max=24,
                                        description="Local clock hour of the first frame")
    hour_last: bpy.props.FloatProperty(name="To", default=18.0, min=0, max=24,
                                       description="Local clock hour of the last frame")
    frame_start: bpy.props.IntProperty(name="Start", default=1, min=0)
    frame_end: bpy.props.IntProperty(name="End", default=24, min=0)
    sky: bpy.props.EnumProperty(name="Sky", items=SKY_ITEMS, default="CIE_CLEAR")
    epw_path: bpy.props.StringProperty(name="Weather File", subtype="FILE_PATH",
                                       description="EnergyPlus weather file (.epw)")
    epw_site: bpy.props.BoolProperty(
        name="Site from File", default=True,
        description="Take latitude and longitude from the weather file; off: the panel's "
        "site (or Sun Position's), refused if more than 100 km from the file's")
    sky_lux: bpy.props.FloatProperty(name="Sky", default=0.0, min=0.0, soft_max=100000.0,
                                     description="Horizontal illuminance of the sky alone "
                                     "(lux); 0: 10 000 lx overcast, the clear-day value clear")
    ground_albedo: bpy.props.FloatProperty(name="Ground Albedo", default=0.2, min=0, max=1)
    transmittance: bpy.props.FloatProperty(
        name="Glazing Transmittance", default=1.0, min=0.01, max=1.0,
        description="One factor on all daylight of the annual metrics (1: an open "
        "opening; no angular dependence, no blinds)")
    work_plane: bpy.props.PointerProperty(name="Work Plane", type=bpy.types.Object,
                                          poll=lambda self, ob: ob.type == "MESH")
    live: bpy.props.BoolProperty(name="Live Relight", default=True,
                                 description="Re-solve when the hour or date changes "
                                 "(after a daylight bake)")
    hour: bpy.props.FloatProperty(name="Hour", default=12.0, min=0, max=24, update=_relight,
                                  description="Local clock hour shown by Live Relight")
    relit_lux: bpy.props.FloatProperty(name="Mean", default=0.0)
    show: bpy.props.EnumProperty(name="Show", items=SHOW_ITEMS, default="RADIANCE",
                                 update=_show, description="What the meshes show after "
                                 "a daylight bake")


class RADIOSITY_PT_daylight(_Sidebar, bpy.types.Panel):
    bl_label = "Daylight"
    bl_idname = "RADIOSITY_PT_daylight"
    bl_parent_id = "RADIOSITY_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        p = getattr(scene, PROPERTY)
        col = layout.column(align=True)
        col.label(text="Site")
        if _sun_position_settings(scene) is not None:
            col.prop(p, "use_sun_position")
        if p.sky == "EPW":
            col.prop(p, "epw_path", text="")
            col.prop(p, "epw_site")
            for line in weather_lines(scene):
                col.label(text=line)
        if p.sky == "EPW" and p.epw_site:
            col.prop(p, "north_offset", text="North Offset (°)")
        elif p.use_sun_position and _sun_position_settings(scene) is not None:
            lat, lon, utc, north = site(scene)
            col.label(text=f"{lat:.3f}° N, {lon:.3f}° E, UTC {utc:+g} h (Sun Position)")
        else:
            col.prop(p, "latitude", text="Latitude (°)")
            col.prop(p, "longitude", text="Longitude (°)")
            if p.sky != "EPW":  # a weather file keeps its own standard time
                col.prop(p, "utc_offset", text="UTC Offset (h)")
            col.prop(p, "north_offset", text="North Offset (°)")
        row = layout.row(align=True)
        row.prop(p, "year", text="")
        row.prop(p, "month", text="")
        row.prop(p, "day", text="")
        row = layout.row(align=True)
        row.prop(p, "hour_first", text="From (h)")
        row.prop(p, "hour_last", text="To (h)")
        row = layout.row(align=True)
        row.prop(p, "frame_start", text="Frames")
        row.prop(p, "frame_end", text="")
        layout.prop(p, "sky")
        if p.sky in ("CIE_OVERCAST", "CIE_CLEAR"):
            layout.prop(p, "sky_lux", text="Sky (lx)")
        if p.sky != "WORLD":
            layout.prop(p, "ground_albedo")
        layout.prop(p, "work_plane")
        col = layout.column()
        col.scale_y = 1.3
        col.operator("radiosity.bake_daylight", icon="LIGHT_SUN")
        if daylight.relighter(scene) is not None:
            box = layout.box()
            row = box.row(align=True)
            row.prop(p, "live")
            row.prop(p, "hour", text="Hour (h)")
            box.label(text=f"Mean illuminance: {p.relit_lux:.0f} lx")
        from . import annual

        box = layout.box()
        box.label(text="Annual (LM-83: 8:00-18:00, 3650 h)")
        if p.sky != "EPW":
            box.prop(p, "epw_path", text="")
        box.prop(p, "transmittance")
        box.operator("radiosity.annual_daylight", icon="TIME")
        for line in annual.result_lines(annual.last_report(scene)):
            box.label(text=line)
        if handlers.results_path(scene) or annual.last_report(scene):
            layout.prop(p, "show")
        for line in result_lines(_report(scene)):
            layout.label(text=line)


def weather_lines(scene):
    """What the panel shows of its weather file and the hour shown, each number with
    its unit; the reason in words when the file cannot be used."""
    p = getattr(scene, PROPERTY)
    try:
        weather = weather_file(p)
        lat, lon, utc, _ = weather_site(scene, weather)
    except BakeError as exc:
        import textwrap

        return textwrap.wrap(str(exc), 60)
    lines = [f"{weather.city or 'Weather file'}: {weather.latitude:.2f}° N, "
             f"{weather.longitude:.2f}° E, UTC {weather.time_zone:+g} h (standard time)"]
    try:
        date = _check(p)
        row = _weather_row(weather, date, p.hour)
    except BakeError:
        return lines
    d = weather.data
    lines.append(f"Hour {p.hour:.1f} h: direct normal {d['direct_normal_irradiance'][row]:.0f} "
                 f"W/m², diffuse horizontal {d['diffuse_horizontal_irradiance'][row]:.0f} W/m²")
    lux = d["diffuse_horizontal_illuminance"][row]
    if np.isfinite(lux):
        lines.append(f"Diffuse horizontal illuminance: {lux:.0f} lx (Perez sky)")
    return lines


def _report(scene):
    from .panel import last_report

    report = last_report(scene.radiosity)
    return report if report and report.get("mode") == "daylight" else None


def result_lines(report):
    """The daylight results the panel shows, each number with its unit."""
    if report is None:
        return []
    lines = [f"{len(report['solved_frames'])} frames, {report['patches']} patches, "
             f"{report['seconds']['total']:.1f} s"]
    frames = [e for e in report["per_frame"] if "work_plane_lux" in e]
    if frames:
        means = [e["work_plane_lux"]["mean"] for e in frames]
        lines.append(f"Work plane: {min(means):.0f} to {max(means):.0f} lx mean")
    df = report.get("daylight_factor", {})
    if "work_plane" in df:
        lines.append(f"Daylight factor: {df['work_plane']['mean']:.1f} % mean")
    elif "all" in df:
        lines.append(f"Daylight factor: {df['all']['mean']:.1f} % mean")
    return lines


classes = (DaylightPanelSettings, RADIOSITY_OT_bake_daylight, RADIOSITY_OT_annual_daylight,
           RADIOSITY_PT_daylight)


def register_properties():
    setattr(bpy.types.Scene, PROPERTY, bpy.props.PointerProperty(type=DaylightPanelSettings))
    if not bpy.app.background and _legend["handle"] is None:  # no GPU without a window
        _legend["handle"] = bpy.types.SpaceView3D.draw_handler_add(
            _draw_legend, (), "WINDOW", "POST_PIXEL")


def unregister_properties():
    if _legend["handle"] is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_legend["handle"], "WINDOW")
        _legend["handle"] = None
    if hasattr(bpy.types.Scene, PROPERTY):
        delattr(bpy.types.Scene, PROPERTY)
