"""Adaptive refinement against uniform subdivision, at equal error (Blender-free).

Two scenes built here: the Cornell box at 0.14 m faces (its emissive light only) and a
3 x 3 m floor of 0.5 m faces with a 0.6 m box standing 1 cm above it under a soft point
lamp (``tools/lab/refine_scenes.py``). Each is scored per mesh corner (area-weighted
relative RMS, ``core.refine.corner_error``) against a reference on every patch split
three times (1024 rays), the mean of ``REFERENCE_SEEDS`` bakes: its own noise (the
spread of those bakes over the square root of their number) is printed, and each error
is also given with that noise taken out in quadrature. The uniform side splits every
patch 0, 1, 2 times; the adaptive side runs ``pipeline.adaptive`` at several error
targets. Then, at the last target, per scene: the adaptive bake with and without reuse
between levels (best of ``--ab-runs`` each, alternating), the noise half of the estimate
against the spread of the same last level baked with another seed, and the
discretisation half against the change to every final patch split once more; and the
uniform bakes' own one-level estimate (``pipeline.one_level_estimate``) against their
field error over the vertex means (the accuracy benchmark's measure). Writes
``refine.json`` to ``--out`` and prints the tables of docs/refinement.md.

Run: ``nice python benchmarks/bench_refine.py --out out/bench``; ``--memory`` instead
gives each bake's peak resident memory, every bake in a process of its own.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from radiosity_addon.core import pipeline, refine  # noqa: E402
from radiosity_addon.core.lamps import Lamp  # noqa: E402
from radiosity_addon.core.settings import BakeSettings  # noqa: E402
from tools.lab import cornell  # noqa: E402
from tools.lab.memory import status_bytes  # noqa: E402
from tools.lab.refine_scenes import (bake, floor_and_box, scene, uniform,  # noqa: E402
                                     vertex_field)

LAMP = Lamp("POINT", (1.0, 1.0, 1.0), 400.0, position=(1.2, 0.4, 1.4), radius=0.05)
SCENES = {"cornell": lambda: (cornell.cornell_box(0.14), pipeline.Light()),
          "floor_and_box": lambda: (floor_and_box(), pipeline.Light([LAMP]))}
SETTINGS = BakeSettings(rays_per_patch=256, estimator="shooting")


REFERENCE_SEEDS = (0, 5, 10, 15)


def reference(patches, meshes, light):
    """(corners, 3) mean of the reference bakes, their weights and the mean's noise (in
    ``refine.corner_error`` and in ``refine.field_error`` over the vertex means)."""
    p, m = uniform(patches, meshes, 3)
    bakes = [bake(p, m, light, replace(SETTINGS, rays_per_patch=1024, seed=s))
             for s in REFERENCE_SEEDS]
    R, w = np.mean([c for c, _ in bakes], axis=0), bakes[0][1]
    k = len(bakes)
    spread = np.sqrt(np.mean([refine.corner_error(c, R, w) ** 2 for c, _ in bakes]) * k / (k - 1))
    RV, W = vertex_field(R, w, patches, meshes)
    field = np.sqrt(np.mean([refine.field_error(vertex_field(c, w, patches, meshes)[0], RV, W)
                             ** 2 for c, _ in bakes]) * k / (k - 1))
    return R, w, float(spread / np.sqrt(k)), float(field / np.sqrt(k))


def scored(C, R, w, ref_noise):
    e = refine.corner_error(C, R, w)
    return {"error": e, "error_less_reference_noise": float(np.sqrt(max(e * e - ref_noise ** 2,
                                                                          0.0)))}


def run(name, targets, ab_runs):
    objects, light = SCENES[name]()
    patches, meshes = scene(objects)
    R, w, ref_noise, ref_field_noise = reference(patches, meshes, light)
    print(f"{name}: reference noise {100 * ref_noise:.1f}%", file=sys.stderr, flush=True)
    rows, one_level = [], []
    # The one-level estimate is a field error over the vertex means (the accuracy
    # benchmark's measure): the uniform bakes are scored so too.
    RV, W = vertex_field(R, w, patches, meshes)
    for levels in (0, 1, 2):
        p, m = uniform(patches, meshes, levels)
        t = time.perf_counter()
        C, _, est = bake(p, m, light, SETTINGS, estimate=True)
        seconds = time.perf_counter() - t
        rows.append({"bake": f"uniform, split {levels}x", "patches": p.n,
                     "seconds": seconds, **scored(C, R, w, ref_noise), "estimated": None})
        field = refine.field_error(vertex_field(C, w, patches, meshes)[0], RV, W)
        one_level.append({"bake": f"uniform, split {levels}x", "patches": p.n,
                          "seconds": seconds, "field_error": field,
                          "field_error_less_reference_noise": float(np.sqrt(max(
                              field ** 2 - ref_field_noise ** 2, 0.0))),
                          **{k: est[k] for k in ("total", "noise", "discretisation",
                                                 "estimate_seconds")}})
    for target in targets:
        settings = replace(SETTINGS, error_target=target)
        t = time.perf_counter()
        out = pipeline.adaptive(patches, meshes, light, settings)
        seconds = time.perf_counter() - t
        C, _ = pipeline.written_corners(out.colours)
        print(f"{name}: target {target:g}, {out.patches.n} patches, {seconds:.1f} s",
              file=sys.stderr, flush=True)
        rows.append({"bake": f"adaptive, target {target:g}", "patches": out.patches.n,
                     "seconds": seconds, **scored(C, R, w, ref_noise),
                     "estimated": out.estimate["total"], "levels": out.estimate["levels"],
                     "estimate_seconds": out.estimate["estimate_seconds"],
                     "stopped": out.estimate["stopped"], "history": out.estimate["history"]})
    # What reuse between levels saves: the same bake with and without, alternating.
    times = {True: [], False: []}
    for _ in range(ab_runs):
        for reuse in (False, True):
            t = time.perf_counter()
            pipeline.adaptive(patches, meshes, light, settings, reuse=reuse)
            times[reuse].append(time.perf_counter() - t)
    # The two halves of the estimate, checked at the last target's final patches.
    p, m = out.patches, out.objects
    other, _ = pipeline._level(p, m, light, replace(settings, seed=settings.seed + 7), None,
                               1, None)
    spread = refine.corner_error(C, pipeline.written_corners(other[5][0])[0], w, R) / np.sqrt(2)
    pf, mf = uniform(p, m, 1)
    finer, _ = bake(pf, mf, light, SETTINGS)
    checks = {"target": targets[-1], "reference_noise": ref_noise,
              "reuse_seconds": min(times[True]), "recompute_seconds": min(times[False]),
              "noise": out.estimate["noise"], "seed_spread": float(spread),
              "discretisation": out.estimate["discretisation"],
              "change_to_finer": refine.corner_error(C, finer, w, R), "finer_patches": pf.n}
    return {"rows": rows, "one_level": one_level, "checks": checks}


def one_bake(name, bake_kind, value):
    """In a process of its own (``--one``): one bake of scene ``name``, uniform split
    ``value`` times or adaptive to target ``value``; its patches, seconds, the resident
    memory after the scene's set-up and the process's peak (Linux)."""
    import resource

    objects, light = SCENES[name]()
    patches, meshes = scene(objects)
    if bake_kind == "uniform":
        patches, meshes = uniform(patches, meshes, int(value))
    before = status_bytes("VmRSS:")
    t = time.perf_counter()
    if bake_kind == "uniform":
        bake(patches, meshes, light, SETTINGS)
        n = patches.n
    else:
        n = pipeline.adaptive(patches, meshes, light,
                              replace(SETTINGS, error_target=float(value))).patches.n
    seconds = time.perf_counter() - t
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux
    return {"scene": name, "bake": f"{bake_kind} {value}", "patches": n, "seconds": seconds,
            "rss_after_setup": before, "peak_rss": peak}


def memory(names, targets):
    """``one_bake`` of every uniform split (0-2 times) and adaptive target, each in a
    fresh process, so that each peak is its own bake's."""
    import subprocess

    rows = []
    for name in names:
        for kind, values in (("uniform", (0, 1, 2)), ("adaptive", targets)):
            for v in values:
                out = subprocess.run([sys.executable, os.path.abspath(__file__), "--one",
                                      name, kind, str(v)], check=True, capture_output=True,
                                     text=True).stdout
                rows.append(json.loads(out.strip().splitlines()[-1]))
    return rows


def seed_sweep(names, target, seeds):
    """The adaptive estimate at ``target`` over ``seeds``, each against the reference of
    ``tests/core/test_refine.py`` (4 bakes split 2 (Cornell) or 3 (floor) times, 1024
    rays), less that reference's noise: (scene, seed, patches, error, estimate) rows."""
    from tools.lab.refine_scenes import reference as fine

    rows = []
    for name in names:
        objects, light = SCENES[name]()
        patches, meshes = scene(objects)
        R, w, noise = fine(patches, meshes, light, replace(SETTINGS, rays_per_patch=1024),
                           2 if name == "cornell" else 3)
        for seed in seeds:
            out = pipeline.adaptive(patches, meshes, light,
                                    replace(SETTINGS, error_target=target, seed=seed))
            C, _ = pipeline.written_corners(out.colours)
            error = float(np.sqrt(max(refine.corner_error(C, R, w) ** 2 - noise ** 2, 0.0)))
            rows.append((name, seed, out.patches.n, error, out.estimate["total"]))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--targets", default="0.1,0.05,0.03")
    ap.add_argument("--ab-runs", type=int, default=3)
    ap.add_argument("--seeds", default="",
                    help="only the estimate's spread over these seeds (e.g. 0,1,2,3) at "
                         "the last target")
    ap.add_argument("--memory", action="store_true",
                    help="only each bake's peak resident memory, each in a process of its "
                         "own (uniform splits 0-2, the adaptive targets)")
    ap.add_argument("--one", nargs=3, metavar=("SCENE", "KIND", "VALUE"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    targets = [float(t) for t in args.targets.split(",")]
    if args.one:
        print(json.dumps(one_bake(*args.one)))
        return
    if args.memory:
        print("| scene | bake | patches | seconds | peak resident MB | above the set-up MB |\n"
              "|---|---|---|---|---|---|")
        for r in memory(SCENES, targets):
            print(f"| {r['scene']} | {r['bake']} | {r['patches']} | {r['seconds']:.2f} | "
                  f"{r['peak_rss'] / 1e6:.0f} | "
                  f"{(r['peak_rss'] - r['rss_after_setup']) / 1e6:.0f} |", flush=True)
        return
    if args.seeds:
        print("| scene | seed | patches | error less the reference's noise | estimated | "
              "ratio |\n|---|---|---|---|---|---|")
        for name, seed, n, error, est in seed_sweep(
                SCENES, targets[-1], [int(x) for x in args.seeds.split(",")]):
            print(f"| {name} | {seed} | {n} | {100 * error:.2f}% | {100 * est:.2f}% | "
                  f"{est / error:.2f} |")
        return
    result = {name: run(name, targets, args.ab_runs) for name in SCENES}
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "refine.json"), "w") as f:
        json.dump(result, f, indent=1)

    def pc(x):
        return "-" if x is None else f"{100 * x:.1f}%"

    print("| scene | bake | patches | seconds | error | error less the reference's noise | "
          "estimated | stopped | patch-mean check s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, res in result.items():
        for r in res["rows"]:
            check = r.get("estimate_seconds")
            print(f"| {name} | {r['bake']} | {r['patches']} | {r['seconds']:.2f} | "
                  f"{pc(r['error'])} | {pc(r['error_less_reference_noise'])} | "
                  f"{pc(r['estimated'])} | {r.get('stopped', '-')} | "
                  f"{'-' if check is None else f'{check:.2f}'} |")
    print("\n| scene | bake | patches | seconds | field error | less the reference's noise | "
          "estimated (noise, patches) | estimated / error less noise | estimate s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, res in result.items():
        for r in res["one_level"]:
            net = r["field_error_less_reference_noise"]
            print(f"| {name} | {r['bake']} | {r['patches']} | {r['seconds']:.2f} | "
                  f"{pc(r['field_error'])} | {pc(net)} | {pc(r['total'])} "
                  f"({pc(r['noise'])}, {pc(r['discretisation'])}) | "
                  f"{r['total'] / net if net else float('nan'):.2f} | "
                  f"{r['estimate_seconds']:.2f} |")
    print("\n| scene | target | level | patches | level seconds | predicted |")
    print("|---|---|---|---|---|---|")
    for name, res in result.items():
        for r in res["rows"]:
            for h in r.get("history", []):
                pred = "-" if h["predicted_seconds"] is None else f"{h['predicted_seconds']:.2f}"
                print(f"| {name} | {r['bake'].split()[-1]} | {h['level']} | {h['patches']} | "
                      f"{h['level_seconds']:.2f} | {pred} |")
    print("\n| scene | target | reference noise | reuse s | recompute s | noise half | "
          "seed spread | discretisation half | change to all split once more |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, res in result.items():
        c = res["checks"]
        print(f"| {name} | {c['target']:g} | {pc(c['reference_noise'])} | "
              f"{c['reuse_seconds']:.2f} | {c['recompute_seconds']:.2f} | {pc(c['noise'])} | "
              f"{pc(c['seed_spread'])} | {pc(c['discretisation'])} | "
              f"{pc(c['change_to_finer'])} ({c['finer_patches']} patches) |")


if __name__ == "__main__":
    main()
