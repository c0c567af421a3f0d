"""Live relighting benchmark: a stored frame shown, and a re-solve for a new sun position.

The window room (``tools/lab/blender_scenes.build_window_room``) cut into about 10 000
patches under a clear day at 48 N, baked as a daylight animation
(``blender.daylight.bake_daylight``: every frame with the still bake's light at the
vertices). Then

- ``frame_display_seconds``: the median time the ``frame_change_post`` handler takes
  to write one stored frame's colours (``handlers.apply_frame``, every frame in turn),
  and ``frame_set_seconds`` the median of a whole ``scene.frame_set`` (Blender's own
  frame evaluation included);
- ``resolve_seconds``: the median time of ``Relighter.relight`` (the panel's preview)
  after the sun lamp was turned to a new hour (what the panel's hour, date or sun
  fields do): shadow rays, the sky, a solve (started from the interreflected light
  of the solved light that fits best), the corners' light by one product, the
  colours written; ``resolve_full_seconds`` the same with the bake's
  shadow rays and tolerance; ``resolve_iterations`` the solver's iterations of each
  (preview, full) pair, ``solve_iterations`` those of the bake's solves;
- ``frame_cost``: the bake's first frame against its later ones (``frame_seconds``);
  ``frame_emission_seconds`` each frame's direct light (the sun's shadow rays, the sky),
  ``later_frame_parts`` the medians of a later frame's terms (direct light, corners,
  block-solve share), ``load_average`` the machine's 1-minute load at start and end.

Writes ``relight.json`` to ``--out``. Run: ``make bench-relight`` or
``python benchmarks/bench_relight.py --out out/bench``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

LATITUDE, LONGITUDE, UTC_OFFSET = 48.0, 2.0, 2.0
DATE = dt.date(2024, 10, 15)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="out/bench")
    p.add_argument("--patch-size", type=float, default=0.1, help="0.1 m: about 10 000 patches")
    p.add_argument("--rays", type=int, default=512)
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--hours", type=int, default=5, help="re-solves timed")
    args = p.parse_args(argv)
    load = [os.getloadavg()[0]]

    import bpy

    import radiosity_addon
    from radiosity_addon.blender import daylight, handlers
    from radiosity_addon.blender.properties import bake_settings
    from tools.lab.blender_scenes import build_window_room

    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not hasattr(bpy.types.Scene, "radiosity"):
        radiosity_addon.register()
    scene = bpy.context.scene
    objects, sun = build_window_room(bpy.context, args.patch_size)
    scene.frame_start, scene.frame_end = 1, args.frames
    daylight.animate_sun(sun, LATITUDE, LONGITUDE, DATE, (9, 17), (1, args.frames),
                         utc_offset=UTC_OFFSET, clear_day=True)
    tmp = tempfile.mkdtemp(prefix="bench_relight_")
    s = replace(bake_settings(scene.radiosity), rays_per_patch=args.rays, method="cg",
                tolerance=1e-3)
    ds = daylight.DaylightSettings(sky="CIE_CLEAR", ground_albedo=0.2, work_plane="Floor",
                                   daylight_factor=False,
                                   results_path=os.path.join(tmp, "relight.npz"))
    t = time.perf_counter()
    report = daylight.bake_daylight(bpy.context, objects, s, ds)
    bake_seconds = time.perf_counter() - t

    frames = list(range(1, args.frames + 1))
    show, frame_set = [], []
    for f in frames + frames:  # twice: the second pass is what scrubbing costs
        t = time.perf_counter()
        handlers.apply_frame(scene, f)
        show.append(time.perf_counter() - t)
    for f in frames:
        t = time.perf_counter()
        scene.frame_set(f)
        frame_set.append(time.perf_counter() - t)

    relight = daylight.relighter(scene)
    sun.animation_data_clear()  # the panel turns the lamp itself
    resolve, full, iterations = [], [], []
    for hour in np.linspace(10.0, 16.0, args.hours):
        daylight.turn_sun(sun, LATITUDE, LONGITUDE, DATE, float(hour), utc_offset=UTC_OFFSET)
        done = [relight.relight(bpy.context), relight.relight(bpy.context, preview=False)]
        resolve.append(done[0]["seconds"])
        full.append(done[1]["seconds"])
        iterations.append([d["iterations"] for d in done])

    load.append(os.getloadavg()[0])
    seconds = report["seconds"]
    later = slice(1, None)
    out = {
        "patches": report["patches"],
        "corners": int(relight.corners.gather.m) if relight.corners.gather else 0,
        "gather_entries": int(len(relight.corners.gather.column)) if relight.corners.gather else 0,
        "rays_per_patch": args.rays,
        "frames": args.frames,
        "bake_seconds": bake_seconds,
        "frame_display_seconds": float(np.median(show[len(frames):])),
        "frame_display_max_seconds": float(np.max(show[len(frames):])),
        "frame_set_seconds": float(np.median(frame_set)),
        "resolve_seconds": float(np.median(resolve)),
        "resolve_max_seconds": float(np.max(resolve)),
        "resolve_full_seconds": float(np.median(full)),
        "resolve_iterations": iterations,
        "solve_iterations": [sv["iterations"] for sv in report["solves"]],
        "frame_cost": report["frame_seconds"],
        "frame_emission_seconds": [e["emission_seconds"] for e in report["per_frame"]],
        "later_frame_parts": {  # medians over the later frames (frame_seconds' terms)
            "direct_light": float(np.median([e["emission_seconds"]
                                             for e in report["per_frame"][later]])),
            "corners": float(np.median(seconds["corner_frames"][later])),
            "block_solve_share": ((seconds["block_solve"] or 0.0)
                                  / max(1, len(report["per_frame"]))),
        },
        "load_average": load,
        "seconds": seconds,
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
    }
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "relight.json")
    with open(path, "w") as fh:
        json.dump(out, fh, indent=2)
    print(json.dumps({k: v for k, v in out.items() if k not in ("seconds", "machine")},
                     indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
