"""Blender side of the annual daylight metrics (``core.annual``): sDA, ASE, DA, sun hours.

The form factors come from the ordinary bake pipeline (``bake.BakeJob`` in
``form_factors`` mode, or its disk and memory caches); ``core.annual.annual`` then
computes the year on a worker thread, and the work plane's per-point results are
written as colour attributes, all or nothing (``A`` the bake's attribute name):

- ``A_da``: daylight autonomy in percent of the hours (in R, G and B), ``A_da_fc`` its
  false colour (0-100 %);
- ``A_sun_hours``: hours with more than 1000 lx of direct sun, ``A_sun_hours_fc`` its
  false colour (0-500 h, ASE's 250 h in the middle).

Nothing is written before the last step: a cancel or an error leaves the scene as it
was. The report (``report``) is a dict of plain numbers: ``sda`` and ``ase`` (area
fractions, 0..1), ``hours``, ``patches``, ``points``, ``seconds`` and the settings used.
"""

from __future__ import annotations

import json
import time

import numpy as np

from ..core import annual as core_annual
from ..core import falsecolour
from . import attributes
from .bake import BakeError, BakeJob
from .stepping import FINISHED, RUNNING, Stepped

SUFFIXES = ("_da", "_da_fc", "_sun_hours", "_sun_hours_fc")
DA_RANGE, SUN_HOURS_RANGE = (0.0, 100.0), (0.0, 500.0)
# The scene's ID property holding the last annual report (JSON).
PROPERTY = "radiosity_annual"


def check_work_plane(ob):
    """Refuse, in words, a work plane that is missing or not a mesh."""
    if ob is None:
        raise BakeError("choose a work plane: the mesh whose points get the annual metrics")
    if ob.type != "MESH":
        raise BakeError(f"the work plane '{ob.name}' is a {ob.type.lower()}, not a mesh")


class AnnualBake(Stepped):
    """The annual metrics of the mesh ``plane`` among ``objects`` in steps, as
    ``daylight.DaylightBake``: ``step`` returns ``stepping.RUNNING`` or ``stepping.FINISHED``
    (then ``report`` is set), ``cancel`` makes the next step raise ``Cancelled``.

    ``weather`` is an ``epw.Weather``; ``site`` (latitude, longitude) is checked against
    the file's (``core.annual.check_site``) before any work, None takes the file's.
    ``options`` go to ``core.annual.annual`` (transmittance, ground_albedo, ...).
    """

    STEPS = ("form_factors", "year", "write")

    def __init__(self, context, objects, settings, weather, plane, *, site=None,
                 progress=None, job=None, **options):
        check_work_plane(plane)
        if plane not in objects:
            raise BakeError(f"the work plane '{plane.name}' does not take part in the bake: "
                            "add it to the objects baked")
        if site is not None:
            try:
                core_annual.check_site(weather, *site)
            except ValueError as exc:
                raise BakeError(str(exc)) from exc
        self.weather, self.plane, self.site, self.options = weather, plane.name, site, options
        self._say = progress or (lambda phase, fraction: None)
        self.job = job or BakeJob(objects, settings, "form_factors", progress)
        for suffix in SUFFIXES:
            try:
                attributes.check_writable(plane, self.job.settings.attribute_name + suffix,
                                          self.job.settings.domain)
            except attributes.ColourAttributeError as exc:
                raise BakeError(str(exc)) from exc
        self.phase, self.fraction, self.report = "form factors", 0.0, None
        self._next = 0
        self._t0 = time.perf_counter()

    @property
    def done(self):
        if self._next == 0:
            return 0.5 * self.job.done
        return min(1.0, 0.5 + 0.5 * self.fraction)

    cancelled_text = "annual metrics cancelled"

    def cancel(self):
        super().cancel()
        self.job.cancel()

    def step(self, context, threaded=True):
        if self._busy():
            return RUNNING
        self._stop_if_cancelled()
        if self._next == 0:  # the form factors, stepped (threaded) by their own job
            if self.job.step(context, threaded) != FINISHED:
                self.phase, self.fraction = self.job.phase, self.job.fraction
                return RUNNING
            self._stop_if_cancelled()
            self._next = 1
            return RUNNING
        name = self.STEPS[self._next]
        self._next += 1
        if threaded and name == "year":
            self._start(lambda: self._year(None), "radiosity annual")
            return RUNNING
        getattr(self, "_" + name)(context)
        return FINISHED if self._next == len(self.STEPS) else RUNNING

    def _year(self, _):
        t = time.perf_counter()
        job = self.job
        part = next((p for p in job.scene.objects if p.name == self.plane), None)
        if part is None or part.patches == 0:
            raise BakeError(f"the work plane '{self.plane}' has no patches (no faces)")
        self.part = part
        wp = np.arange(part.first_patch, part.first_patch + part.patches)
        g = job.geometry
        try:
            self.result = core_annual.annual(
                job.patches, g.form_factors, g.caster, wp, self.weather, site=self.site,
                progress=self.progress, **self.options)
        except ValueError as exc:
            raise BakeError(str(exc)) from exc
        self.seconds = {"read_scene": job.seconds.get("read", 0.0),
                        "form_factors": job.seconds.get("form_factors", 0.0),
                        "year": time.perf_counter() - t}

    def _write(self, context):
        # Nothing before this step changed the scene: a cancel stops before it.
        self.progress("write", 0.0)
        t = time.perf_counter()
        res, s = self.result, self.job.settings
        ob = context.scene.objects[self.plane]
        da = 100.0 * res.da
        hours = res.sun_hours.astype(np.float64)
        values = {"_da": da, "_da_fc": falsecolour.colours(da, *DA_RANGE),
                  "_sun_hours": hours,
                  "_sun_hours_fc": falsecolour.colours(hours, *SUN_HOURS_RANGE)}
        names = [s.attribute_name + suffix for suffix in SUFFIXES]
        saved = {name: attributes.snapshot([ob], name) for name in names}
        try:
            for suffix, v in values.items():
                v = np.asarray(v, dtype=np.float64)
                rgb = np.repeat(v[:, None], 3, axis=1) if v.ndim == 1 else v
                attributes.write_colors(ob, s.attribute_name + suffix, rgb, s.domain,
                                        self.part.mapping)
        except Exception as exc:
            for name in names:
                attributes.restore([ob], name, saved[name])
            if isinstance(exc, attributes.ColourAttributeError):
                raise BakeError(str(exc)) from exc
            raise
        self.seconds["write"] = time.perf_counter() - t
        self.seconds["total"] = time.perf_counter() - self._t0
        self.report = report(self, res)
        context.scene[PROPERTY] = json.dumps(self.report, default=_plain)


def report(bake, res):
    """The report of ``bake`` (an ``AnnualBake``) whose ``core.annual`` result is ``res``."""
    w = bake.weather
    area = bake.job.patches.area[bake.part.first_patch:bake.part.first_patch
                                 + bake.part.patches]
    share = area / area.sum()
    return {
        "mode": "annual",
        "sda": res.sda, "ase": res.ase,
        "hours": int(res.lux.shape[0]), "patches": int(bake.job.patches.n),
        "points": int(res.lux.shape[1]), "work_plane": bake.plane,
        "mean_da": float(share @ res.da), "mean_sun_hours": float(share @ res.sun_hours),
        "udi_useful": float(share @ res.udi["useful"]),
        "weather": {"path": w.path, "city": w.city, "latitude": w.latitude,
                    "longitude": w.longitude, "time_zone": w.time_zone},
        "attributes": [bake.job.settings.attribute_name + x for x in SUFFIXES],
        "settings": {k: (list(v) if isinstance(v, tuple) else v)
                     for k, v in res.settings.items() if k != "solve"},
        "seconds": {**bake.seconds, "annual": res.seconds},
        "notes": list(bake.job.notes) + list(res.notes),
    }


def _plain(value):
    """JSON for NumPy scalars and arrays."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def last_report(scene):
    """The last annual report stored on ``scene``, or None."""
    text = scene.get(PROPERTY)
    try:
        return json.loads(text) if text else None
    except (TypeError, ValueError):
        return None


def result_lines(report):
    """The annual results the panel shows, each number with its unit."""
    if report is None:
        return []
    return [f"sDA300/50%: {100 * report['sda']:.0f} % of the work plane",
            f"ASE1000,250h: {100 * report['ase']:.0f} % of the work plane",
            f"Mean daylight autonomy: {100 * report['mean_da']:.0f} % of "
            f"{report['hours']} h",
            f"{report['points']} points, {report['seconds']['total']:.1f} s"]
