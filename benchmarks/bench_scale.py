"""Scale benchmark: one furnished room at about 10k, 50k, 200k (and 1M) patches, end to end.

Each size runs the bake's own stages (``radiosity_addon/core/pipeline.py``, Blender-free)
on the room of ``tools/lab/scale_scenes.py`` in a subprocess of its own, so that the
peak resident memory (``resource.getrusage``) of one size does not mix with another's:

- seconds per stage: form factors (with the covered-patch probes), emission (lamps),
  solve, vertex light (direct light and the gather at the corners, then the colours);
- peak resident memory after the bake, and the memory plan's estimate;
- rays/s of the form factors against raw embreex on the same scene in the same run:
  all the very rays ``shoot`` generates, once, pre-built in chunks and traced by the
  same worker threads (as ``bench_formfactors.throughput``), only the tracing timed; in
  the order they are generated (``ratio``) and in the order ``shoot`` traces them
  (``ratio_traced_order``);
- the emission's seconds against raw embreex tracing its shadow rays (a sample of its
  batches, pre-built, OCCLUDED on the same threads);
- the solve's seconds per iteration against one three-column product with F and one
  pass over its values (``data.sum()``), its float64 product (``matmul_precise``) and
  the first product of a CSR matrix, which builds the padded copy; other methods on
  the same system (``--methods``);
- with ``--links``, what cluster links would leave of the matrix (``cluster_links``);
- the fitted exponent of each stage's time against patches (log-log least squares), and
  of the total times the raw rate measured in the same process (``total_x_raw_rate``:
  the time in units of the machine's speed at that moment, which a shared machine's
  load changes between sizes).

The 1M size is refused by the memory plan at the default budget before anything large
is allocated; the run records the message and how long the refusal took.

Writes ``scale.json`` and ``scale.png`` (log-log seconds against patches) to ``--out``.
Run: ``make bench-scale`` or ``nice python benchmarks/bench_scale.py --out out/bench``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

# k x k patches a 0.5 m face: 11 520, 46 080, 208 080 and 985 680 patches.
SIZES = (4, 8, 17)
MILLION = 37
STAGES = ("form_factors", "emission", "solve", "vertex_light")
# Rays pre-built at a time for the raw traces (bounded memory).
RAW_RAYS = 1 << 23


def _peak_bytes():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux


def _best(run, repeats=3):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        run()
        times.append(time.perf_counter() - t)
    return min(times)


def raw_rate(patches, rays_per_patch, caster, chunk_rays=RAW_RAYS, traced_order=False):
    """Raw embreex: (rays, rays/s) tracing every ray ``shoot`` generates, once.

    The very rays of the pipeline's batches (same point set, shifts and batches), on the
    same scene and worker threads (``RayCaster.map``, ``trace_local``, INTERSECT), pre-built
    in chunks of at most ``chunk_rays`` (bounded memory); only the tracing is timed. In
    the order they are generated in, each batch a call, or with ``traced_order`` as
    ``shoot`` traces them in large scenes: a group of batches a call
    (``shooting._groups``), its rays in order of direction (``shooting._by_direction``).
    """
    from radiosity_addon.core.formfactors import shooting
    from radiosity_addon.core.sampling import Workspace

    def built(spans):
        rays = [shooter.sampler.rays(p0, p1, shooter.shifts[p0:p1], None, k0, k1)
                for p0, p1, k0, k1 in spans]
        if not together:
            return rays[0]
        # (3, M) rows, as the pipeline's arrays (Embree reads the transposed views).
        o, d = (np.concatenate([x.T for x in a], axis=1) for a in zip(*rays))
        order = shooting._by_direction(d.T, Workspace())
        return np.take(o, order, axis=1).T, np.take(d, order, axis=1).T

    shooter = shooting._Shooter(patches, rays_per_patch, 0, caster, "csr")
    batches = shooting._batches(shooter.sampler, rays_per_patch, caster.threads)
    together = (traced_order and shooter.by_direction
                and rays_per_patch <= shooting.BATCH_RAYS)
    groups = shooting._groups(batches, together, caster.threads)
    count, seconds, i = 0, 0.0, 0
    while i < len(groups):
        rays = []
        while i < len(groups) and sum(len(o) for o, _ in rays) < chunk_rays:
            rays.append(built(groups[i]))
            i += 1
        t = time.perf_counter()
        for _ in caster.map(lambda od: caster.trace_local(*od), rays):
            pass
        seconds += time.perf_counter() - t
        count += sum(len(o) for o, _ in rays)
    return count, count / seconds


def cluster_links(patches, rays_per_patch, caster, blocks=(16, 64, 256), beyond=(0.5, 1.0),
                  sample_batches=80):
    """What cluster links would leave of the matrix: entries per row, and the stored
    entries if each row's entries farther than ``beyond`` metres (centroid to centroid)
    went to blocks of ``blocks`` consecutive patches (along the Morton order: squares
    of an object's patches) instead, one entry per block, as a fraction of the entries.

    On ``sample_batches`` batches spread over the run (every k-th), traced again.
    """
    from radiosity_addon.core.formfactors import shooting

    shooter = shooting._Shooter(patches, rays_per_patch, 0, caster, "csr")
    batches = shooting._batches(shooter.sampler, rays_per_patch, caster.threads)
    batches = [b for b in batches if b[3] - b[2] == rays_per_patch]
    counts, entries, rows = {}, 0, 0
    for p0, p1, k0, k1 in batches[::max(1, len(batches) // sample_batches)]:
        o, d = shooter.sampler.rays(p0, p1, shooter.shifts[p0:p1], None, k0, k1)
        col = shooter.hit_table[caster.trace_local(o, d), 3].astype(np.int64)
        row = np.repeat(np.arange(p0, p1), rays_per_patch)
        hit = col < patches.n
        col, row = col[hit], row[hit]
        far = np.linalg.norm(patches.centroid[col] - patches.centroid[row], axis=1)
        entries += len(np.unique(row * patches.n + col))
        rows += p1 - p0
        for size in blocks:
            for metres in beyond:
                # A far entry's key is negative: its block's, apart from the near ones.
                key = np.where(far < metres, row * patches.n + col,
                               -1 - (row * patches.n + col // size))
                counts[f"{size} patches beyond {metres} m"] = (
                    counts.get(f"{size} patches beyond {metres} m", 0) + len(np.unique(key)))
    return {"entries_per_row": entries / max(1, rows),
            "nnz_fraction": {key: v / max(1, entries) for key, v in counts.items()}}


def raw_shadow_rate(patches, caster, lamps, samples, max_points=RAW_RAYS // 4):
    """Raw embreex on lamp shadow rays: (rays, rays/s) of every k-th batch of
    ``lamps.direct_irradiance``'s points, pre-built (OCCLUDED, the same threads), and
    the shadow rays of all the points estimated from that sample."""
    from radiosity_addon.core import lamps as lamps_mod
    from radiosity_addon.core.sampling import RaySampler

    n, N = patches.n, samples
    rng = np.random.default_rng(0)
    sampler = RaySampler(patches, N, caster.shift, caster.tri_offset)
    pos_shift = rng.random((n, 4))
    step = max(1, lamps_mod._BATCH_RAYS // N)
    spans = [(p0, min(n, p0 + step)) for p0 in range(0, n, step)]
    every = max(1, -(-n * N // max_points))
    rays, sampled = [], 0
    template = lamps_mod._light_points(N)
    for p0, p1 in spans[::every]:
        o, _ = sampler.rays(p0, p1, pos_shift[p0:p1])
        x = o.astype(np.float64) + caster.shift
        nrm = np.repeat(patches.normal[p0:p1], N, axis=0)
        sampled += len(o)
        for lamp in lamps:
            u = ((template[None] + rng.random((p1 - p0, 1, 2))) % 1.0).reshape(-1, 2)
            w, dist, weight = lamps_mod._light_sample(lamp, x.T, u.T)
            live = np.flatnonzero((weight > 0) & (np.einsum("ij,ij->i", w, nrm) > 0))
            rays.append((np.ascontiguousarray(o[live]), w[live].astype(np.float32),
                         dist[live].astype(np.float32)))
    count = sum(len(r[0]) for r in rays)
    t = time.perf_counter()
    for _ in caster.map(lambda r: caster.trace_local(r[0], r[1], "OCCLUDED", r[2]), rays):
        pass
    return count * n * N / max(1, sampled), count / (time.perf_counter() - t)


def child(k, rays_per_patch, order, method, methods, budget_mb, links=False):
    """One size, in this process: the bake's stages, then the measurements."""
    from radiosity_addon.core import pipeline
    from radiosity_addon.core.formfactors import estimate_bytes
    from radiosity_addon.core.settings import BakeSettings
    from radiosity_addon.core.solvers import solve as solve_system
    from tools.lab.scale_scenes import furnished_room, morton_ordered

    # The one-minute load average as this size starts (a shared machine's other work).
    out = {"k": k, "order": order, "rays_per_patch": rays_per_patch,
           "load_average": os.getloadavg()[0]}
    t = time.perf_counter()
    patches, objects, lamps = furnished_room(k)
    if order == "morton":
        patches, objects = morton_ordered(patches, objects)
    out.update(patches=patches.n, triangles=len(patches.triangles),
               corners=sum(len(o.corner_points) for o in objects),
               scene_seconds=time.perf_counter() - t, rss_scene=_peak_bytes())
    settings = BakeSettings(rays_per_patch=rays_per_patch, estimator="shooting",
                            method=method, memory_budget=budget_mb)
    out["estimated_bytes"] = estimate_bytes(patches.n, rays_per_patch, storage="csr")
    seconds = {}
    t = time.perf_counter()
    try:
        geometry = pipeline.form_factors(patches, settings)
    except pipeline.BakeError as exc:
        out.update(refused=str(exc), refusal_seconds=time.perf_counter() - t,
                   peak_rss=_peak_bytes())
        return out
    seconds["form_factors"] = time.perf_counter() - t
    ff, caster = geometry.form_factors, geometry.caster
    t = time.perf_counter()
    light = pipeline.Light(lamps)
    em = pipeline.emission(patches, ff, caster, light, samples=settings.lamp_samples())
    seconds["emission"] = time.perf_counter() - t
    t = time.perf_counter()
    system = pipeline.system(patches, ff, em)
    sol = pipeline.solve(system, patches.emission, settings)
    seconds["solve"] = time.perf_counter() - t
    t = time.perf_counter()
    vl = pipeline.vertex_direct(patches, objects, geometry, light, settings)
    vl = pipeline.vertex_gather(patches, vl, geometry, light, sol, settings)
    pipeline.colours(patches, objects, geometry, system, em, sol, vl, settings)
    seconds["vertex_light"] = time.perf_counter() - t
    seconds["total"] = sum(seconds.values())
    out["peak_rss"] = _peak_bytes()
    F, r = ff.matrix, sol.result
    out.update(seconds=seconds, storage=ff.stats["storage"], nnz=int(getattr(F, "nnz", 0)),
               matrix_bytes=F.nbytes, padded_bytes=getattr(F, "padded_nbytes", 0),
               ff_stats={key: ff.stats[key] for key in ("seconds", "rays", "stage_seconds",
                                                        "serial_seconds",
                                                        "threads", "density", "dropped",
                                                        "back_hits")},
               method=r.method, method_reason=sol.reason, iterations=r.iterations,
               matvecs=r.matvecs, solver_seconds=r.seconds, converged=r.converged,
               message=r.message)
    out["pipeline_rays_per_s"] = ff.stats["rays"] / ff.stats["seconds"]
    out["raw_rays"], out["raw_rays_per_s"] = raw_rate(patches, rays_per_patch, caster)
    out["ratio"] = out["pipeline_rays_per_s"] / out["raw_rays_per_s"]
    # The same rays in the order the pipeline traces them (its direction order makes
    # Embree's traversal more cache-friendly; the ratio above is against the rays as
    # generated).
    out["raw_traced_order_rays_per_s"] = raw_rate(patches, rays_per_patch, caster,
                                                  traced_order=True)[1]
    out["ratio_traced_order"] = out["pipeline_rays_per_s"] / out["raw_traced_order_rays_per_s"]
    out["shadow_rays"], out["raw_shadow_rays_per_s"] = raw_shadow_rate(
        patches, caster, lamps, settings.lamp_samples())
    # Emission seconds in units of its shadow rays' raw tracing time (1: it costs
    # what its rays cost).
    out["emission_per_raw"] = seconds["emission"] * out["raw_shadow_rays_per_s"] / max(
        1.0, out["shadow_rays"])
    X = np.asarray(system.E, dtype=np.float32)
    out["product_seconds"] = _best(lambda: F.matmul(X))
    data = getattr(F, "data", None)
    out["pass_seconds"] = _best(lambda: (data if data is not None else F.array).sum())
    # The solve's other costs: its float64 confirmation, and for CSR the first product,
    # which builds the padded copy (a fresh matrix on the same arrays, copy dropped after).
    out["precise_seconds"] = _best(lambda: F.matmul_precise(system.E))
    if data is not None:
        fresh = type(F)(F.indptr, F.indices, data, F.shape)
        t = time.perf_counter()
        fresh.matmul(X)
        out["first_product_seconds"] = time.perf_counter() - t
        del fresh
    if r.iterations:
        out["seconds_per_iteration"] = r.seconds / r.iterations
        out["iteration_per_product"] = out["seconds_per_iteration"] / out["product_seconds"]
    if links:
        out["links"] = cluster_links(patches, rays_per_patch, caster)
    out["methods"] = {}
    for m in methods:
        res = solve_system(system, m, tol=settings.tolerance, fallback=None)
        out["methods"][m] = {"seconds": res.seconds, "iterations": res.iterations,
                             "converged": res.converged, "matvecs": res.matvecs}
    return out


def fitted_exponent(patches, seconds):
    """Slope of log(seconds) against log(patches), least squares."""
    x, y = np.log(np.asarray(patches, float)), np.log(np.asarray(seconds, float))
    return float(np.polyfit(x, y, 1)[0]) if len(x) > 1 else float("nan")


def summarise(results, orders, load):
    """The contents of scale.json: the results and the fitted exponents per order."""
    summary = {"load_average": load, "cpus": os.cpu_count(), "results": results,
               "exponents": {}}
    for order in orders:
        done = [r for r in results if r["order"] == order and "seconds" in r]
        n = [r["patches"] for r in done]
        summary["exponents"][order] = {
            key: fitted_exponent(n, [r["seconds"][key] for r in done])
            for key in STAGES + ("total",)}
        # The same in units of the machine's speed at that moment: seconds times the
        # raw embreex rate measured in the same process (the load of a shared machine
        # changes between sizes; every stage is bound by the same two cores).
        summary["exponents"][order]["total_x_raw_rate"] = fitted_exponent(
            n, [r["seconds"]["total"] * r["raw_rays_per_s"] for r in done])
    return summary


def run_size(k, args, order, methods):
    cmd = [sys.executable, os.path.abspath(__file__), "--child", str(k), "--order", order,
           "--rays", str(args.rays), "--method", args.method, "--budget-mb", str(args.budget_mb),
           "--methods", methods] + (["--links"] if args.links else [])
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode:
        return {"k": k, "order": order, "error": done.stderr[-2000:]}
    res = json.loads(done.stdout.strip().splitlines()[-1])
    res["process_seconds"] = time.perf_counter() - t
    return res


def markdown(results):
    rows = ["| patches | order | form factors s | emission s | solve s | vertex light s | "
            "total s | solve share | peak RSS GB | estimate GB | pipeline / raw Mrays/s | "
            "method, iterations | s per iteration / product / pass | emission / raw shadow s |",
            "|" + "---|" * 14]
    for r in results:
        if "seconds" not in r:
            continue
        s = r["seconds"]
        rows.append(
            f"| {r['patches']} | {r['order']} | "
            + " | ".join(f"{s[k]:.2f}" for k in STAGES) + f" | {s['total']:.2f} | "
            f"{s['solve'] / s['total']:.0%} | {r['peak_rss'] / 2 ** 30:.2f} | "
            f"{r['estimated_bytes'] / 2 ** 30:.2f} | {r['pipeline_rays_per_s'] / 1e6:.2f} / "
            f"{r['raw_rays_per_s'] / 1e6:.2f} ({r['ratio']:.2f}) | {r['method']}, "
            f"{r['iterations']} | {r.get('seconds_per_iteration', 0):.3f} / "
            f"{r['product_seconds']:.3f} / {r['pass_seconds']:.4f} | "
            f"{r['emission_per_raw']:.2f} |")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)),
                    help="k of each size (k x k patches per 0.5 m face)")
    ap.add_argument("--orders", default="morton",
                    help="patch orders to run at each size: morton, face or both")
    ap.add_argument("--rays", type=int, default=256)
    ap.add_argument("--method", default="auto")
    ap.add_argument("--methods", default="",
                    help="other methods solved on each size's system (first order only)")
    ap.add_argument("--budget-mb", type=float, default=4096.0, help="the Memory Budget")
    ap.add_argument("--million", action="store_true",
                    help=f"also try k={MILLION} (about 1M patches; refused at 4096 MB)")
    ap.add_argument("--links", action="store_true",
                    help="also measure what cluster links would leave of the matrix "
                         "(bench_scale.cluster_links)")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--order", default="morton", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        methods = [m for m in args.methods.split(",") if m]
        print(json.dumps(child(args.child, args.rays, args.order, args.method, methods,
                               args.budget_mb, args.links)))
        return
    from radiosity_addon.core.plot import save_line_plot

    os.makedirs(args.out, exist_ok=True)
    sizes = [int(k) for k in args.sizes.split(",")] + ([MILLION] if args.million else [])
    orders = args.orders.split(",")
    load = [os.getloadavg()[0]]
    results = []
    for k in sizes:
        for i, order in enumerate(orders):
            # Other methods only on the first order's system (each is another solve).
            res = run_size(k, args, order, args.methods if i == 0 else "")
            results.append(res)
            print(json.dumps({key: v for key, v in res.items() if key not in
                              ("methods", "ff_stats", "message")}), flush=True)
            # Written after every size: a long run stopped halfway keeps what it did.
            summary = summarise(results, orders, load + [os.getloadavg()[0]])
            with open(os.path.join(args.out, "scale.json"), "w") as f:
                json.dump(summary, f, indent=1)
    series = []
    for order in orders:
        done = [r for r in results if r["order"] == order and "seconds" in r]
        for key in ("total",) + STAGES:
            series.append((f"{key} ({order})", [r["patches"] for r in done],
                           [r["seconds"][key] for r in done]))
    save_line_plot(os.path.join(args.out, "scale.png"), series, logx=True, logy=True,
                   xlabel="patches", ylabel="seconds", markers=True,
                   title=f"furnished room, {args.rays} rays per patch")
    print(markdown(results))
    print("exponents:", json.dumps(summary["exponents"]))
    print("load average before and after:", summary["load_average"])


if __name__ == "__main__":
    main()
