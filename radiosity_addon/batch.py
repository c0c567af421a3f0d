"""Batch bake: radiosity of a .blend, or its daylight animation, without the UI.

    blender -b scene.blend --python blender_scripts/bake.py -- [options]
    python blender_scripts/bake.py scene.blend [options]        (with the bpy module)
    blender -b scene.blend --python-expr "import bl_ext.user_default.radiosity.cli as c; c.main()" -- [options]

The input is never overwritten unless --in-place is given: by default the result is
saved as <input>_baked.blend (or --output). Progress lines and the bake's notes
("bake.py: note: ...") go to stderr; the exit code is 0 on success, 1 with one line
"bake.py: error: ..." on failure (2 for bad options: values outside a setting's range,
checked before anything is read). The saved .blend keeps a still bake's report, which the
panel's Results show.
With --daylight the frames (--frames A-B, default the scene's range) are baked into one
results file that the add-on's frame handler plays back; farm chunks of one animation
share --cache (form factors) and --results (frames); --attach then points the saved
scene at the results; --sky PEREZ --weather FILE.epw shows the weather file's hours. With --annual FILE.epw the work plane's (--work-plane) annual
sDA and ASE go to a JSON file and its points' daylight autonomy and sun hours to colour
attributes. See docs/batch.md, docs/daylight.md and docs/annual.md.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import sys
import time

SKIES = ("WORLD", "CIE_OVERCAST", "CIE_CLEAR", "PEREZ", "NONE")


class Failure(Exception):
    """A failure to report in one line."""


def _frames(text):
    try:
        a, _, b = text.partition("-")
        first, last = int(a), int(b or a)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected A-B or A, got {text!r}") from None
    if last < first:
        raise argparse.ArgumentTypeError(f"frame range {text} is empty")
    return first, last


def _on_off(text):
    if text not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"expected on or off, got {text!r}")
    return text == "on"


def _date(text):
    try:
        return dt.date.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected YYYY-MM-DD, got {text!r}") from None


def parser():
    p = argparse.ArgumentParser(prog="bake.py", description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n".join(__doc__.splitlines()[2:]))
    p.add_argument("blend", nargs="?", help="the .blend to bake (omit when Blender opened it)")
    g = p.add_argument_group("solve")
    g.add_argument("--method", help="solver: auto or one of the add-on's methods")
    g.add_argument("--tol", type=float, help="relative tolerance of max |r A|")
    g.add_argument("--max-iter", type=int, help="iteration limit")
    g = p.add_argument_group("form factors")
    g.add_argument("--rays", type=int, help="rays per patch")
    g.add_argument("--estimator", help="auto, shooting or quadrature")
    g.add_argument("--seed", type=int)
    g.add_argument("--patch-size", type=float,
                   help="subdivide faces into patches of this size (metres) for the solve")
    g.add_argument("--cache", metavar="DIR", help="form-factor cache folder (shared by chunks)")
    g.add_argument("--error-target", type=float, help="refine until the estimated error is "
                   "below this fraction (0.03: 3%%); 0: off")
    g.add_argument("--time-budget", type=float, help="seconds an adaptive bake may take")
    g = p.add_argument_group("objects and output")
    pick = g.add_mutually_exclusive_group()
    pick.add_argument("--objects", help="comma-separated mesh object names")
    pick.add_argument("--collection", help="bake the visible meshes of this collection")
    g.add_argument("--attribute", help="colour attribute name")
    g.add_argument("--domain", choices=("POINT", "CORNER"))
    g.add_argument("--vertex-direct", type=_on_off, metavar="on|off",
                   help="POINT: direct light of lamps and emitters at the vertices")
    g.add_argument("--vertex-gather", type=_on_off, metavar="on|off",
                   help="POINT: gather the light of the surfaces and the world at the vertices")
    out = g.add_mutually_exclusive_group()
    out.add_argument("--output", metavar="OUT.blend", help="save the result here")
    out.add_argument("--in-place", action="store_true", help="overwrite the input .blend")
    out.add_argument("--no-save", action="store_true", help="save no .blend")
    g.add_argument("--report", metavar="REPORT.json", help="write the JSON report here")
    g.add_argument("--gltf", metavar="FILE.glb",
                   help="also export the baked objects to glTF (.glb or .gltf): unlit, "
                        "COLOR_0 the colours x the scene's exposure (2 ** stops)")
    g = p.add_argument_group("daylight animation")
    g.add_argument("--daylight", action="store_true", help="bake the frames of the animation")
    g.add_argument("--frames", type=_frames, metavar="A-B", help="frames to bake (a chunk)")
    g.add_argument("--sky", choices=SKIES, default="WORLD")
    g.add_argument("--weather", metavar="FILE.epw",
                   help="with --sky PEREZ: the EnergyPlus weather file whose hours the "
                        "frames show (--date, --hours over the scene's frame range; the "
                        "file's site and standard time; --location, if given, must lie "
                        "within 100 km)")
    g.add_argument("--sky-lux", type=float, default=0.0,
                   help="horizontal illuminance of a CIE sky (0: typical value)")
    g.add_argument("--ground-albedo", type=float, default=None,
                   help="a diffuse ground below the horizon (default 0; 0.2 with --annual)")
    g.add_argument("--work-plane", default="", help="object whose lux statistics are reported")
    g.add_argument("--solve-mode", choices=("block", "sequential"), default="block")
    g.add_argument("--shadow-samples", type=int, default=None,
                   help="sun shadow rays per patch (default: the still bake's count)")
    g.add_argument("--results", metavar="FILE.npz",
                   help="results file of the frames (shared by chunks)")
    g.add_argument("--no-daylight-factor", action="store_true")
    g.add_argument("--location", type=float, nargs=2, metavar=("LAT", "LON"),
                   help="key the scene's sun lamp from the solar position here (degrees, "
                        "north and east positive) over the frames baked")
    g.add_argument("--date", type=_date, help="with --location: the day, YYYY-MM-DD")
    g.add_argument("--hours", type=float, nargs=2, metavar=("FIRST", "LAST"),
                   default=(8.0, 18.0), help="with --location: local clock hours of the "
                                             "first and last frame of the scene")
    g.add_argument("--utc-offset", type=float, default=0.0, help="with --location: hours")
    g.add_argument("--north-offset", type=float, default=0.0,
                   help="with --location: degrees north is turned from +Y, anticlockwise")
    g.add_argument("--clear-day", action="store_true",
                   help="with --location: key the sun's strength to clear-day values too")
    g.add_argument("--attach", action="store_true",
                   help="bake nothing: point the scene at --results (the frames baked by the "
                        "chunks) and save it, for playback and rendering")
    g = p.add_argument_group("annual daylight metrics")
    g.add_argument("--annual", metavar="FILE.epw",
                   help="sDA300/50%% and ASE1000,250h of --work-plane over the LM-83 hours "
                        "of this EnergyPlus weather file; writes the JSON to --report "
                        "(default <input>_annual.json) and each point's daylight autonomy "
                        "and sun hours as colour attributes; --location, if given, must lie "
                        "within 100 km of the file's site")
    g.add_argument("--transmittance", type=float, default=1.0,
                   help="with --annual: one glazing factor on all daylight, in (0, 1]")
    return p


# Command-line option -> BakeSettings field.
_SETTINGS = {"method": "method", "tol": "tolerance", "max_iter": "max_iterations",
             "rays": "rays_per_patch", "estimator": "estimator", "seed": "seed",
             "attribute": "attribute_name", "domain": "domain", "patch_size": "patch_size",
             "vertex_direct": "direct_at_vertices", "vertex_gather": "indirect_at_vertices",
             "error_target": "error_target", "time_budget": "time_budget"}


class BadOption(Exception):
    """An option's value is refused before any work (exit 2, as argparse's)."""


def _option(field):
    opt = next((o for o, f in _SETTINGS.items() if f == field), field)
    return "--" + opt.replace("_", "-")


def bake_settings(scene_settings, args):
    """``scene_settings`` (the scene's, or a ``BakeSettings``) with the options
    applied, as a ``BakeSettings``.

    A value outside a setting's range is a ``BadOption`` quoting the value typed; a
    name the add-on does not know (a method, an estimator) is a ``Failure``.
    """
    from dataclasses import replace

    from .blender.properties import bake_settings as from_scene
    from .core.settings import BakeSettings, SettingsError

    changes = {field: getattr(args, opt) for opt, field in _SETTINGS.items()
               if getattr(args, opt) is not None}
    if args.patch_size is not None:
        changes["patching"] = "SUBDIVIDE"
    if args.cache:
        changes["cache_dir"] = os.path.abspath(args.cache)
    try:
        return replace(from_scene(scene_settings), **changes)
    except SettingsError as exc:
        if exc.name not in changes:  # the .blend holds it, no option
            raise Failure(f"the scene's setting {exc}") from None
        value = changes[exc.name]
        opt = f"{_option(exc.name)} {repr(value) if value == '' else value}"
        if BakeSettings.__dataclass_fields__[exc.name].metadata["choices"]:
            raise Failure(f"{opt}: {exc.allowed}") from None
        raise BadOption(f"{opt}: {exc.allowed}") from None


def store_settings(scene_settings, settings):
    """Keep ``settings`` in the scene (the saved .blend shows what was baked)."""
    from dataclasses import fields

    for f in fields(settings):
        value = getattr(settings, f.name)
        setattr(scene_settings, f.name, set(value) if isinstance(value, tuple) else value)


def check_options(args):
    """Refuse option values that need no scene to judge (exit 2)."""
    if args.location is not None:
        lat, lon = args.location
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):  # NaN fails too
            raise BadOption(f"--location {lat} {lon}: latitude must lie in [-90, 90] and "
                            "longitude in [-180, 180] degrees")
    if args.hours is not None and not all(0.0 <= h <= 48.0 for h in args.hours):
        raise BadOption(f"--hours {args.hours[0]} {args.hours[1]}: clock hours must lie in "
                        "[0, 48]")
    if not -14.0 <= args.utc_offset <= 14.0:
        raise BadOption(f"--utc-offset {args.utc_offset}: must lie in [-14, 14] hours")
    if args.annual is not None:
        if args.daylight or args.attach or args.gltf:
            raise BadOption("--annual computes annual metrics; it does not go with "
                            "--daylight, --attach or --gltf")
        if not args.work_plane:
            raise BadOption("--annual needs --work-plane NAME: the mesh whose points get "
                            "the metrics")
        if not 0.0 < args.transmittance <= 1.0:  # NaN fails too
            raise BadOption(f"--transmittance {args.transmittance}: must lie in (0, 1]")
    if (args.sky == "PEREZ") != (args.weather is not None):
        raise BadOption("--sky PEREZ and --weather FILE.epw go together: the Perez sky "
                        "of each frame's hour comes from the weather file")
    if args.weather is not None:
        if not args.daylight:
            raise BadOption("--sky PEREZ --weather bakes daylight frames: add --daylight")
        if args.date is None:
            raise BadOption("--sky PEREZ needs --date YYYY-MM-DD: the day of the weather "
                            "file the frames show")
        if args.sky_lux:
            raise BadOption("--sky-lux sets a CIE sky's level; the Perez sky's comes "
                            "from the weather file")
    if args.ground_albedo is not None and not 0.0 <= args.ground_albedo <= 1.0:
        raise BadOption(f"--ground-albedo {args.ground_albedo}: must lie in [0, 1]")
    if args.gltf is not None:
        if args.daylight:
            raise BadOption("--gltf exports a still bake; it does not go with --daylight")
        if os.path.splitext(args.gltf)[1].lower() not in (".glb", ".gltf"):
            raise BadOption(f"--gltf {args.gltf}: a glTF file ends in .glb or .gltf")


def check_targets(args, out):
    """Refuse, before any work, an output the bake could not write at the end."""
    targets = [(out, "--output" if not args.in_place else "--in-place", False),
               (args.report and os.path.abspath(args.report), "--report", False),
               (args.gltf and os.path.abspath(args.gltf), "--gltf", False),
               (args.cache and os.path.abspath(args.cache), "--cache", True)]
    if args.daylight:
        targets.append((args.results and os.path.abspath(args.results), "--results", False))
    if args.annual:
        targets.append((_annual_json(args, out), "--report", False))
    for path, opt, folder in targets:
        if path:
            problem = _unwritable(path, folder)
            if problem:
                raise Failure(f"{opt} {path}: {problem}; nothing was baked")


def _unwritable(path, folder):
    """Why ``path`` (a file, or a ``folder``) cannot be written, or None."""
    if os.path.isdir(path) and not folder:
        return "is a folder, not a file"
    if os.path.exists(path) and folder and not os.path.isdir(path):
        return "is a file, not a folder"
    if os.path.exists(path):
        return None if os.access(path, os.W_OK) else "cannot be written (no permission)"
    parent = os.path.dirname(path)
    while parent and not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if parent and not os.path.isdir(parent):
        return f"{parent} is a file, not a folder"
    if not os.access(parent or ".", os.W_OK | os.X_OK):
        return f"its folder {parent} cannot be written (no permission)"
    return None


def _objects(context, args):
    import bpy
    from .blender.scene_read import taking_part

    if args.objects:
        names = [n.strip() for n in args.objects.split(",") if n.strip()]
        missing = [n for n in names if n not in bpy.data.objects]
        if missing:
            raise Failure(f"no object named {', '.join(missing)} in {bpy.data.filepath}")
        obs = [bpy.data.objects[n] for n in names]
        return [ob for ob in obs if ob.type == "MESH"]
    if args.collection:
        coll = bpy.data.collections.get(args.collection)
        if coll is None:
            raise Failure(f"no collection named {args.collection}")
        return taking_part(context, "COLLECTION", coll)
    return taking_part(context, "VISIBLE")


def _output_path(args, blend):
    if args.no_save:
        return None
    if args.in_place:
        return blend
    path = args.output or os.path.splitext(blend)[0] + "_baked.blend"
    if os.path.abspath(path) == os.path.abspath(blend):
        raise Failure("--output is the input .blend: pass --in-place to overwrite it")
    return os.path.abspath(path)


class Progress:
    """Progress lines on stderr: each phase, then every 10 %."""

    def __init__(self):
        self.last = (None, -1)

    def __call__(self, phase, fraction):
        step = int(fraction * 10)
        if (phase, step) != self.last:
            self.last = (phase, step)
            print(f"bake.py: {phase} {100 * fraction:3.0f}%", file=sys.stderr, flush=True)


def _daylight_settings(args, daylight, scene=None, weather=None):
    first, last = args.frames or (None, None)
    hours = {}
    if weather is not None:
        hours = _weather_frames(args, scene, weather)
    try:
        return daylight.DaylightSettings(
            frame_start=first, frame_end=last, sky=args.sky, sky_lux=args.sky_lux,
            ground_albedo=args.ground_albedo or 0.0, work_plane=args.work_plane,
            solve_mode=args.solve_mode, shadow_samples=args.shadow_samples,
            results_path=os.path.abspath(args.results) if args.results else "",
            daylight_factor=not args.no_daylight_factor, **hours)
    except ValueError as exc:
        raise BadOption(str(exc)) from None


def _weather_frames(args, scene, weather):
    """``sun_path`` and ``perez_by_frame`` of the ``--weather`` hours: ``--hours`` spread
    over the scene's frame range on ``--date``, at the file's site and standard time,
    as the panel's Weather File sky (``daylight_panel.site_light``)."""
    from .blender import daylight_panel
    from .core.pipeline import BakeError

    f0, f1 = scene.frame_start, scene.frame_end
    h0, h1 = args.hours
    hours = {f: h0 + (h1 - h0) * (f - f0) / max(1, f1 - f0) for f in range(f0, f1 + 1)}
    place = (weather.latitude, weather.longitude, weather.time_zone, args.north_offset)
    try:
        path, perez = daylight_panel.site_light(place, args.date, hours, weather)
    except BakeError as exc:
        raise Failure(f"--weather {args.weather}: {exc}") from None
    first, last = args.frames or (f0, f1)
    if not any(path[f][3] > 0 or perez[f][6] > 0 for f in path if first <= f <= last):
        raise Failure(f"--weather {args.weather}: the file gives no daylight (no sun, no "
                      f"diffuse light) on {args.date} at any frame's hour: choose other "
                      "--hours or another --date")
    return {"sun_path": path, "perez_by_frame": perez}


def _annual_json(args, out):
    """Where ``--annual`` writes its JSON: ``--report``, else next to the input."""
    if args.report:
        return os.path.abspath(args.report)
    return os.path.splitext(os.path.abspath(args.blend or out or "scene"))[0] + "_annual.json"


def _weather(args, option="--annual"):
    """The weather file of ``--annual`` (or ``--weather``), read before any work
    (``Failure`` in words)."""
    from .core import epw

    path = args.annual if option == "--annual" else args.weather
    try:
        weather = epw.read_epw(path)
    except epw.EPWError as exc:
        raise Failure(f"{option} {path}: {exc}") from None
    if args.location is not None:
        from .core.annual import check_site

        try:
            check_site(weather, *args.location)
        except ValueError as exc:
            raise Failure(f"{option} {path} with --location: {exc}") from None
    return weather


def _annual(args, context, objects, settings, weather, out):
    """Annual metrics of ``--work-plane``: colour attributes written, JSON saved."""
    import bpy

    from .blender import annual
    from .blender.bake import BakeError

    plane = bpy.data.objects.get(args.work_plane)
    if plane is None:
        raise Failure(f"--work-plane {args.work_plane}: no object of that name")
    progress = Progress()
    t = time.perf_counter()
    try:
        job = annual.AnnualBake(context, objects, settings, weather, plane,
                                site=tuple(args.location) if args.location else None,
                                progress=progress,
                                transmittance=args.transmittance,
                                ground_albedo=0.2 if args.ground_albedo is None
                                else args.ground_albedo,
                                north_offset=args.north_offset)
        report = job.run(context)
    except BakeError as exc:
        raise Failure(str(exc)) from None
    report["seconds"]["batch_total"] = time.perf_counter() - t
    for note in report.get("notes", ()):
        print(f"bake.py: note: {' '.join(str(note).split())}", file=sys.stderr)
    if out:
        bpy.ops.wm.save_as_mainfile(filepath=out, copy=out != bpy.data.filepath)
    path = _annual_json(args, out)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as fh:
        json.dump(report, fh, indent=1, default=str)
    print(f"bake.py: {report['patches']} patches, {report['points']} points on "
          f"{args.work_plane}, {report['hours']} h: sDA300/50% {100 * report['sda']:.1f} %, "
          f"ASE1000,250h {100 * report['ase']:.1f} %, "
          f"{report['seconds']['batch_total']:.2f} s; wrote {path}"
          + (f"; saved {out}" if out else ""), file=sys.stderr)


def _enable():
    """Enable this add-on unless Blender already has it.

    ``addon_utils.enable`` rather than a bare ``register()``, which Blender's add-on
    machinery does not know of and which crashes Blender 4.2's bpy module at exit. The
    package is the checkout's ``radiosity_addon`` under ``blender_scripts/bake.py``, or
    the installed extension's ``bl_ext.<repository>.radiosity`` under ``cli.py``.
    """
    import addon_utils
    import bpy

    if hasattr(bpy.types.Scene, "radiosity"):
        return
    # Imported by this script, not by addon_utils, the package lacks the load time that
    # addon_utils compares with the file's: without it, it reloads it ("module changed
    # on disk").
    package = sys.modules[__package__]
    if not hasattr(package, "__time__"):
        package.__time__ = os.path.getmtime(package.__file__)
    errors = []
    addon_utils.enable(__package__, default_set=True, handle_error=errors.append)
    if not hasattr(bpy.types.Scene, "radiosity"):
        why = f": {type(errors[0]).__name__}: {errors[0]}" if errors else ""
        raise Failure(f"the add-on {__package__} could not be enabled{why}")


def run(args):
    import bpy

    check_options(args)
    from .core.settings import BakeSettings

    bake_settings(BakeSettings(), args)  # the options alone, before anything is read
    if args.blend and not os.path.exists(args.blend):
        raise Failure(f"{args.blend}: no such file")
    blend = os.path.abspath(args.blend) if args.blend else bpy.data.filepath
    if not blend:
        raise Failure("no .blend given: pass one, or run as blender -b scene.blend --python ...")
    out = _output_path(args, blend)
    check_targets(args, out)
    weather = _weather(args) if args.annual else None
    sky_weather = _weather(args, "--weather") if args.weather else None
    if args.blend:
        bpy.ops.wm.open_mainfile(filepath=blend)
    _enable()
    from .blender import bake as bake_module
    from .blender import daylight, estimate

    context = bpy.context
    settings = bake_settings(context.scene.radiosity, args)
    ds = (_daylight_settings(args, daylight, context.scene, sky_weather) if args.daylight
          else None)
    store_settings(context.scene.radiosity, settings)
    objects = _objects(context, args)
    if args.attach:
        return _attach(args, context.scene, out)
    if weather is not None:
        return _annual(args, context, objects, settings, weather, out)
    if args.location and sky_weather is None:  # the weather file's hours place the sun
        _key_sun(args, context.scene, daylight)
    print(f"bake.py: estimate: {estimate.estimate(objects, settings).text()}", file=sys.stderr,
          flush=True)
    progress = Progress()
    t = time.perf_counter()
    try:
        if ds is not None:
            report = daylight.bake_daylight(context, objects, settings, ds, progress,
                                            blend_path=out or blend)
        else:
            report = bake_module.bake(context, objects, settings, progress)
    except bake_module.BakeError as exc:
        raise Failure(str(exc)) from None
    report["input"], report["output"] = blend, out
    report["seconds"]["batch_total"] = time.perf_counter() - t
    for note in report.get("notes", ()):
        print(f"bake.py: note: {' '.join(str(note).split())}", file=sys.stderr)
    if ds is None:  # the panel's Results read it from the saved .blend
        from .blender.operators.running import store_report

        store_report(context, report)
    if args.gltf:  # before saving: a failed export saves nothing
        from .blender import display
        from .blender.gltf import GltfExportError, export_gltf

        os.makedirs(os.path.dirname(os.path.abspath(args.gltf)), exist_ok=True)
        try:
            baked = [ob for ob in objects if ob.type == "MESH"
                     and settings.attribute_name in ob.data.color_attributes]
            export_gltf(context, args.gltf, baked, settings.attribute_name,
                        display.gain(settings.exposure))
        except (GltfExportError, RuntimeError) as exc:
            raise Failure(f"--gltf {args.gltf}: {exc}") from None
    if out:
        bpy.ops.wm.save_as_mainfile(filepath=out, copy=out != blend)
    if args.report:
        os.makedirs(os.path.dirname(os.path.abspath(args.report)), exist_ok=True)
        with open(args.report, "w") as fh:
            json.dump(report, fh, indent=1, default=str)
    failed = report.get("failed_frames")
    if failed:
        raise Failure(f"{len(failed)} frame(s) failed ({', '.join(failed)}): "
                      f"{next(iter(failed.values()))}; the others are stored")
    if args.daylight and not report["converged"]:
        print("bake.py: warning: a solve did not converge: "
              + next(sv["message"] for sv in report["solves"] if not sv["converged"]),
              file=sys.stderr)
    done = report.get("solved_frames")
    what = (f"{len(done)} frame(s) {done[0]}-{done[-1]}" if done else
            f"{report.get('method')}, {report.get('message', '')}")
    print(f"bake.py: {report['patches']} patches, {what}, "
          f"{report['seconds']['batch_total']:.2f} s" + (f"; saved {out}" if out else "")
          + (f"; exported {os.path.abspath(args.gltf)}" if args.gltf else ""),
          file=sys.stderr)


def _key_sun(args, scene, daylight):
    """Key the scene's sun lamp from ``--location``, ``--date`` and ``--hours``."""
    if args.date is None:
        raise Failure("--location needs --date YYYY-MM-DD")
    suns = [ob for ob in scene.objects if ob.type == "LIGHT" and ob.data.type == "SUN"]
    if len(suns) != 1:
        raise Failure(f"--location keys the scene's sun lamp, but it has {len(suns)}")
    daylight.animate_sun(suns[0], *args.location, args.date, args.hours,
                         (scene.frame_start, scene.frame_end), utc_offset=args.utc_offset,
                         north_offset=args.north_offset, clear_day=args.clear_day)


def _attach(args, scene, out):
    import bpy
    from .blender import daylight, handlers

    if not args.results or not os.path.exists(args.results):
        raise Failure("--attach needs --results FILE.npz, an existing results file")
    if not out:
        raise Failure("--attach saves the scene: give --output or --in-place")
    res = daylight.attach(scene, os.path.abspath(args.results), out)
    if res is None:
        raise Failure(f"{args.results}: not a readable results file")
    handlers.show_frame(scene, res, scene.frame_current)
    bpy.ops.wm.save_as_mainfile(filepath=out, copy=out != bpy.data.filepath)
    print(f"bake.py: {out} plays back frames {res.frames.min()}-{res.frames.max()} of "
          f"{args.results}", file=sys.stderr)


def main(argv=None):
    p = parser()
    args = p.parse_args(script_args(argv))
    try:
        run(args)
    except BadOption as exc:
        p.error(str(exc))  # exits 2
    except Failure as exc:
        print(f"bake.py: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - one clear line, not a traceback
        print(f"bake.py: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0



def script_args(argv=None):
    """Arguments meant for the script: after `--` under Blender, else after the script."""
    argv = sys.argv if argv is None else argv
    return argv[argv.index("--") + 1:] if "--" in argv else argv[1:]
