"""Accuracy benchmark: the add-on against converged Cycles on scenes nobody tuned for.

For each scene of ``tools/lab/accuracy_scenes.py`` (objects 1 cm above the floor, boxes
2 cm above others, a sun patch through a window with a table in it, a sphere, a
cylinder, area and point lamps, coloured walls):

- the converged Cycles reference (DIFFUSE bake, Direct + Indirect + Color, the mean of
  two seeds; its noise from their spread) comes from the saved comparison
  ``--refs``/<scene> (made by ``compare_cycles.py``, the command is recorded there);
  Cycles' runs at ``--cycles-samples`` (default 16, 64, 256, 1024) are baked and timed
  in this run, beside the add-on's (``--saved-cycles`` takes the saved ones instead);
- the add-on bakes each variant: its default settings, other rays per patch, faces
  subdivided into smaller patches, and ``error_target`` 0.05 / 0.03 / 0.02 when the
  add-on has that setting.

Every run is scored as ``compare_cycles.evaluate`` does; the headline error is the
field error sqrt(sum w |ours - ref|^2 / sum w |ref|^2) (RGB vectors, w the vertex's
share of the faces' area) over every vertex off the concave seams
(``tools.lab.scoring``), the emitting faces on their reflected part. For each add-on run: the seconds Cycles needs for the same
error (log-log along its runs; below its last run, extrapolated as error ~ 1 /
sqrt(seconds) and marked so) and the ratio. Targets checked: the default bake within
5% at least 10x sooner than Cycles; some run within 3% in at most 1/10 of Cycles' time.

Each add-on run also records its peak resident memory above what the process held
before it (``peak_mb``; Linux's ``clear_refs`` resets the peak between bakes), so the
refined bakes' memory can be set against the uniform subdivisions'.

Writes ``accuracy.json`` and ``accuracy_<scene>.png`` (headline error against seconds,
Cycles and the add-on) to ``--out``.

Run: ``make bench-accuracy`` or
``python benchmarks/bench_accuracy.py --out out/bench [--scenes a,b] [--cycles-samples 16,64]
[--saved-cycles]``.

``--estimate-seeds N`` also takes each scene's default bake's own error estimate again
with N other seeds of its check (``estimate_spread``): how far one bake's estimate falls
from the mean of its kind.

``--ab COMMIT`` times instead the default bake of each scene (any ``compare_cycles``
scene, no reference needed) with the add-on of ``COMMIT`` (``git archive``, imported
under another name) and with this tree's, alternating ``--ab-runs`` times in one
process, and prints the medians, their ratio and the largest difference of the colours.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "blender_scripts"))

import compare_cycles as cc  # noqa: E402
from tools.lab import memory  # noqa: E402
from tools.lab.accuracy_scenes import SCENES  # noqa: E402

DEFAULT_REFS = os.path.join(ROOT, "docs", "results", "accuracy")
# (name, rays per patch or None for the default, settings)
VARIANTS = [("default", None, {}),
            ("128 rays", 128, {}),
            ("patches 0.2 m", None, {"patching": "SUBDIVIDE", "patch_size": 0.2}),
            ("patches 0.1 m", None, {"patching": "SUBDIVIDE", "patch_size": 0.1})]
ERROR_TARGETS = (0.05, 0.03, 0.02)


def variants(error_targets=ERROR_TARGETS):
    """``VARIANTS``, plus the error targets when the add-on has that setting."""
    from radiosity_addon.core.settings import BakeSettings

    out = list(VARIANTS)
    if "error_target" in BakeSettings.__dataclass_fields__:
        out += [(f"error_target={t:g}", None, {"error_target": t}) for t in error_targets]
    return out


def cycles_time_for(cycles_runs, error):
    """Seconds Cycles needs for ``error`` and whether that was extrapolated past its last
    run (error ~ 1 / sqrt(seconds), Monte Carlo noise)."""
    t = cc.time_to_reach(cycles_runs, error, cc.HEADLINE)
    if t is not None:
        return t, False
    last = min(cycles_runs, key=lambda r: r[cc.HEADLINE])
    return last["seconds"] * (last[cc.HEADLINE] / error) ** 2, True


def bench_scene(context, scene, refs, cycles_samples=None, progress=print, only=None,
                error_targets=ERROR_TARGETS):
    """One scene: the saved Cycles side, the add-on's variants (those named in ``only``
    if given; ``error_targets`` the targets baked), all scored."""
    from radiosity_addon.core.settings import BakeSettings

    objects = cc.build_scene(context, scene)
    saved_meta, saved_arrays, settings = cc.saved_cycles_side(refs, scene, objects, scene,
                                                              None)
    materials = {s.material for ob in objects for s in ob.material_slots if s.material}
    if not settings["keep_specular"]:
        cc.lambertian_principled(materials)
    weight, emits, boundary, owner = cc.vertex_weights(objects)
    emitted = cc.vertex_emission(objects)
    seam, enclosed = cc.seam_vertices(objects)
    runs, values = [], []
    default_rays = BakeSettings().rays_per_patch
    for name, rays, overrides in variants(error_targets):
        if only and name not in only:
            continue
        base = memory.reset_peak()
        v, seconds, report = cc.addon_bake(context, objects, rays or default_rays,
                                           overrides=overrides)
        peak = memory.peak_bytes()
        values.append(v)
        est = report.get("estimated_error") or {}
        runs.append({"variant": name, "rays": rays or default_rays, "seconds": seconds,
                     "patches": report["patches"], "settings": overrides,
                     "peak_mb": None if None in (peak, base) else (peak - base) / 2 ** 20,
                     "phases": report["seconds"],
                     "estimated_error": {k: est.get(k) for k in
                                         ("total", "noise", "discretisation",
                                          "standard_error", "estimate_seconds", "levels",
                                          "stopped", "history")}})
        progress(f"{scene}: add-on {name}: {seconds:.2f} s, {report['patches']} patches")
    if cycles_samples:
        cc.one_sided_emitters(materials)
        ladder = [cc.cycles_bake(context, objects, n, bounces=settings["bounces"])
                  for n in cycles_samples]
        saved_meta["cycles"] = [{"samples": n, "seconds": t}
                                for n, (_, t) in zip(cycles_samples, ladder)]
        saved_arrays["cycles_values"] = np.array([v for v, _ in ladder])
        saved_meta["cycles_timed_here"] = True
    meta = {"objects": [ob.name for ob in objects], **saved_meta, "addon": runs,
            "settings": settings}
    arrays = {"weight": weight, "emits": emits, "emitted": emitted, "boundary": boundary,
              "owner": owner, "seam": seam, "enclosed": enclosed, **saved_arrays,
              "addon_values": np.array(values)}
    result = cc.evaluate(meta, arrays)
    result.pop("arrays")
    for run in result["addon"]:
        t, extrapolated = cycles_time_for(result["cycles"], run[cc.HEADLINE])
        run.update(cycles_seconds_same_error=t, cycles_extrapolated=extrapolated,
                   speedup=t / run["seconds"])
        total = (run.get("estimated_error") or {}).get("total")
        run["estimate_over_measured"] = (total / run[cc.HEADLINE] if total is not None
                                         and run[cc.HEADLINE] > 0 else None)
        # The measured error holds the reference's own noise, which no bake can see:
        # against the error net of it too.
        net = run.get(cc.HEADLINE.replace("err_", "err_net_", 1))
        run["estimate_over_net"] = (total / net if total is not None and net else None)
    result["targets"] = targets(result["addon"])
    return result


def estimate_spread(context, scene, refs, seeds):
    """The default bake's own error estimate taken again with ``seeds`` other seeds of
    its check (the same bake; the checked corners' rays and samples drawn anew), against
    the bake's measured error and that error net of the reference's noise: how far one
    bake's estimate can fall from its mean. The bake is the benchmark's default one,
    scored as ``bench_scene`` scores it; its stages are caught at
    ``pipeline.gather_with_estimate``, which the bake calls."""
    from dataclasses import replace

    from radiosity_addon.core import pipeline

    caught = {}
    original = pipeline.gather_with_estimate

    def catch(*args, **kwargs):
        out = original(*args, **kwargs)
        caught.update(args=args, gathered=out[0])
        return out

    pipeline.gather_with_estimate = catch
    try:
        result = bench_scene(context, scene, refs, None, progress=lambda _: None,
                             only=["default"], error_targets=())
    finally:
        pipeline.gather_with_estimate = original
    run = result["addon"][0]
    patches, _, geometry, light, solution, settings, emission_, objects = caught["args"][:8]
    totals = [pipeline.one_level_estimate(
        patches, caught["gathered"], geometry, light, solution,
        replace(settings, seed=settings.seed + 997 * (k + 1)), emission_, objects)["total"]
        for k in range(seeds)]
    error, net = run[cc.HEADLINE], run.get(cc.HEADLINE.replace("err_", "err_net_", 1))
    # The bake's own standard error, beside the spread it stands for.
    out = {"seeds": seeds, "error": error, "net": net, "estimates": totals,
           "std": float(np.std(totals, ddof=1)) if seeds > 1 else None,
           "standard_error": run["estimated_error"].get("standard_error")}
    for key, value in (("over_error", error), ("over_net", net)):
        ratio = np.array(totals) / value
        out[key] = {"min": float(ratio.min()), "mean": float(ratio.mean()),
                    "max": float(ratio.max()),
                    "outside_1_5x": int(np.sum((ratio < 1 / 1.5) | (ratio > 1.5)))}
    return out


def targets(addon_runs):
    """The issue's targets, met or missed, with the figures."""
    default = next((r for r in addon_runs if r["variant"] == "default"), None)
    if default is None:
        return {}
    best3 = [r for r in addon_runs if r[cc.HEADLINE] <= 0.03]
    fastest3 = max(best3, key=lambda r: r["speedup"]) if best3 else None
    return {"default_within_5pct_10x": {
                "met": bool(default[cc.HEADLINE] <= 0.05 and default["speedup"] >= 10),
                "error": default[cc.HEADLINE], "speedup": default["speedup"]},
            "within_3pct_at_10x": {
                "met": bool(fastest3 is not None and fastest3["speedup"] >= 10),
                "run": fastest3 and fastest3["variant"],
                "speedup": fastest3 and fastest3["speedup"],
                "best_error": min(r[cc.HEADLINE] for r in addon_runs)}}


def plot(result, path):
    from radiosity_addon.core.plot import save_line_plot

    series = [("Cycles (samples)", [r["seconds"] for r in result["cycles"]],
               [r[cc.HEADLINE] for r in result["cycles"]])]
    by_rays = sorted((r for r in result["addon"] if not r["settings"]),
                     key=lambda r: r["seconds"])
    series.append(("add-on, faces (rays/patch)", [r["seconds"] for r in by_rays],
                   [r[cc.HEADLINE] for r in by_rays]))
    for r in result["addon"]:
        if r["settings"]:
            series.append((f"add-on, {r['variant']}", [r["seconds"]], [r[cc.HEADLINE]]))
    save_line_plot(path, series, title=f"{result['scene']} vs converged Cycles",
                   xlabel="seconds", ylabel="field error (off concave seams)",
                   logx=True, logy=True)


def summary(result):
    ref = result["reference"]
    spread = result.get("estimate_spread")
    rows = [f"## {result['scene']}",
            f"reference {ref['runs']} x {ref['samples']} samples, noise (off seams) "
            f"{ref['noise'].get('off_seam', 0):.4f}",
            "| run | seconds | patches | peak MB | error | every | seams | interior | per-vertex "
            "relative (earlier headline) | Cycles same error | ratio | estimated (noise, "
            "patches) | estimated / error | estimated / net error |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def cells(r):
        return " | ".join("-" if r.get(k) is None else f"{r[k]:.4f}" for k in (
            cc.HEADLINE, "err_every", "err_seam", "err_interior", cc.EARLIER_HEADLINE))

    def estimate(r):
        e = r.get("estimated_error") or {}
        if e.get("total") is None:
            return "- | - | -"
        parts = ", ".join("-" if e.get(k) is None else f"{e[k]:.4f}"
                          for k in ("noise", "discretisation"))
        cost = ("" if e.get("estimate_seconds") is None else
                f", {e['estimate_seconds']:.2f} s")
        net = r.get("estimate_over_net")
        pm = "" if e.get("standard_error") is None else f" +/- {e['standard_error']:.4f}"
        return (f"{e['total']:.4f}{pm} ({parts}{cost}) | {r['estimate_over_measured']:.2f} | "
                + ("-" if net is None else f"{net:.2f}"))

    for r in result["cycles"]:
        rows.append(f"| Cycles {r['samples']} | {r['seconds']:.2f} | - | - | {cells(r)} | - | - "
                    "| - | - | - |")
    for r in result["addon"]:
        mark = " (extrapolated)" if r["cycles_extrapolated"] else ""
        peak = "-" if r.get("peak_mb") is None else f"{r['peak_mb']:.0f}"
        rows.append(f"| add-on {r['variant']} | {r['seconds']:.2f} | {r['patches']} | "
                    f"{peak} | {cells(r)} | {r['cycles_seconds_same_error']:.1f}{mark} | "
                    f"{r['speedup']:.1f}x | {estimate(r)} |")
    if spread:
        rows.append(f"default bake's estimate over {spread['seeds']} seeds of its check: "
                    f"std {spread['std'] or 0:.4f} (its own standard error "
                    f"{spread['standard_error'] or 0:.4f}); "
                    + "; ".join(f"{name} {d['min']:.2f}-{d['max']:.2f} (mean {d['mean']:.2f}, "
                                f"{d['outside_1_5x']} outside 1.5x)"
                                for name, d in (("/ error", spread["over_error"]),
                                                ("/ net error", spread["over_net"]))))
    return "\n".join(rows)


def ab(context, scenes, commit, runs, progress=print):
    """``--ab``: {scene: {"old", "new" (median seconds), "ratio", "colour_change"}}."""
    import importlib
    import subprocess
    import tempfile
    import time

    from radiosity_addon.core.settings import BakeSettings

    tmp = tempfile.mkdtemp(prefix="bench_ab_")
    tar = subprocess.run(["git", "-C", ROOT, "archive", commit, "radiosity_addon"],
                         capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", tmp], input=tar, check=True)
    os.rename(os.path.join(tmp, "radiosity_addon"), os.path.join(tmp, "radiosity_addon_ab"))
    sys.path.insert(0, tmp)
    sides = {"old": importlib.import_module("radiosity_addon_ab.blender.bake"),
             "new": importlib.import_module("radiosity_addon.blender.bake")}
    out = {}
    for scene in scenes:
        objects = cc.build_scene(context, scene)
        settings = cc.configure_addon(context.scene.radiosity, BakeSettings().rays_per_patch)
        seconds, cpu, colours = {"old": [], "new": []}, {"old": [], "new": []}, {}
        for k in range(runs + 1):  # the first round warms up
            for name in ("old", "new") if k % 2 == 0 else ("new", "old"):
                sides[name].clear_stored_form_factors()
                t, c = time.perf_counter(), time.process_time()
                sides[name].bake(context, objects, settings)
                if k:
                    seconds[name].append(time.perf_counter() - t)
                    cpu[name].append(time.process_time() - c)
                colours[name] = cc.read_colours(objects, cc.ADDON_ATTR)
        med = {name: float(np.median(v)) for name, v in seconds.items()}
        used = {name: float(np.median(v)) for name, v in cpu.items()}
        change = float(np.abs(colours["new"] - colours["old"]).max()
                       / max(np.abs(colours["old"]).max(), 1e-30))
        out[scene] = {**med, "ratio": med["new"] / med["old"], "cpu_old": used["old"],
                      "cpu_new": used["new"], "colour_change": change}
        progress(f"{scene}: default bake at {commit} {med['old']:.3f} s, this tree "
                 f"{med['new']:.3f} s: new / old {med['new'] / med['old']:.3f}; CPU "
                 f"{used['old']:.3f} / {used['new']:.3f} s: {used['new'] / used['old']:.3f} "
                 f"(medians of {runs}); colours' largest change {change:.1e} of their "
                 "largest value")
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--refs", default=DEFAULT_REFS,
                        help="directory of the saved Cycles sides (<scene>.json + .npz)")
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--cycles-samples", type=cc._ints, default=[16, 64, 256, 1024],
                        help="Cycles' runs, baked and timed in this run (default "
                             "16,64,256,1024)")
    parser.add_argument("--saved-cycles", action="store_true",
                        help="take Cycles' runs from the saved comparisons instead")
    parser.add_argument("--variants", default="",
                        help="only these add-on runs, comma-separated (e.g. default)")
    parser.add_argument("--error-targets", type=lambda v: [float(x) for x in v.split(",")],
                        default=list(ERROR_TARGETS),
                        help="the Error Target bakes (default 0.05,0.03,0.02)")
    parser.add_argument("--calibration", action="store_true",
                        help="allow compare_cycles.py's other scenes with a saved side "
                             "(cornell, sun_room, contact_sun): the estimate's calibration")
    parser.add_argument("--ab", default="", metavar="COMMIT",
                        help="time the default bake of --scenes with the add-on of COMMIT "
                             "against this tree's, alternating, in one process")
    parser.add_argument("--ab-runs", type=int, default=5)
    parser.add_argument("--estimate-seeds", type=int, default=0, metavar="N",
                        help="also take each scene's default bake's own estimate again "
                             "with N other seeds of its check (its spread)")
    args = parser.parse_args(argv)
    if args.ab:
        import bpy

        ab(bpy.context, [s for s in args.scenes.split(",") if s], args.ab, args.ab_runs)
        return 0
    if args.saved_cycles:
        args.cycles_samples = None
    scenes = [s for s in args.scenes.split(",") if s]
    unknown = [s for s in scenes if s not in SCENES and not args.calibration]
    if unknown:
        parser.error(f"unknown scenes {unknown}; choose from {sorted(SCENES)}")
    missing = [s for s in scenes if not os.path.exists(os.path.join(args.refs, s + ".npz"))]
    if missing:
        parser.error(f"no saved Cycles side for {missing} in {args.refs}: make it with "
                     f"compare_cycles.py (docs/accuracy.md, 'Commands')")
    import bpy

    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "accuracy.json")
    results = {}
    if os.path.exists(path):  # a run of some scenes updates theirs, keeps the others
        with open(path) as fh:
            results = json.load(fh)
    for scene in scenes:
        result = bench_scene(bpy.context, scene, args.refs, args.cycles_samples,
                             only=[v for v in args.variants.split(",") if v],
                             error_targets=args.error_targets)
        result.update(scene=scene, code=cc.code_version())
        if args.estimate_seeds > 0:
            result["estimate_spread"] = estimate_spread(bpy.context, scene, args.refs,
                                                        args.estimate_seeds)
        results[scene] = result
        plot(result, os.path.join(args.out, f"accuracy_{scene}.png"))
        print(summary(result), flush=True)
        with open(path, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
