"""Reproduce the report's experiment: error against run time for every method, cases A-F.

    python blender_scripts/paper.py [--out DIR] [--cache DIR] [--cases ABCDEF] ...
    make paper

For each case of ``tools.lab.sphere_room`` (the report's sphere in a room): shoot
the form factors (cached on disk), analyse the spectrum of G, solve with every method
of ``core.solvers.METHODS`` from its own starting guess to max |r_i A_i| < 1e-6 with
the direct solve as reference, and write to DIR (default docs/results/paper/):

- ``case_X.json``: scene, form factors, spectrum, every method's history;
- ``case_X_<measure>_<seconds|steps>.png``: error against time / steps, one line per
  method, for the four measures;
- ``eigenvalues.png``, ``spectrum_density.png``, ``case_X_eigenvalues.png``;
- ``table.md`` and ``table.json``: time to tolerance, fastest first (the report's Table 2
  at 1e-3, and the same at other tolerances).

``--fit`` only fits each case's rho per surface to the report's extreme eigenvalues
(``tools.lab.spectrum.fit_reflectances``, rho_avg kept) and writes ``OUT/fit.json``;
``CASES`` in ``tools.lab.sphere_room`` records its output. ``--fit --per-patch`` fits
one rho per patch from there (``OUT/fit_per_patch.json``), and ``--rho-per-patch FILE``
runs the experiment with those values.

No bpy is needed, except for ``--blend FILE``, which writes one case's scene as a
.blend file (materials the add-on reads: Principled base colour and emission).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from radiosity_addon.core import formfactors, solvers  # noqa: E402
from radiosity_addon.core.matrix import DenseMatrix  # noqa: E402
from radiosity_addon.core.plot import save_line_plot  # noqa: E402
from radiosity_addon.core.raycast import RayCaster  # noqa: E402
from radiosity_addon.core.system import RadiositySystem  # noqa: E402
from tools.lab import spectrum  # noqa: E402
from tools.lab.sphere_room import CASES, RHO_BOUNDS, SURFACES, sphere_in_room  # noqa: E402

#: The report's stopping test, and the other tolerances the tables read off histories.
REPORT_TOL = 1e-3
TOLERANCES = (1e-1, 1e-2, REPORT_TOL, 1e-6)
MEASURES = {"max_rA": "max |r_i A_i|", "l2": "L2 residual",
            "rms": "RMS error", "gortler": "Gortler error"}
# Histories longer than this are thinned for the JSON and the plots (not for the tables).
MAX_RECORDS = 1500


# ---------------------------------------------------------------------------
# Scene, form factors, spectrum


def form_factors(patches, rays, seed, cache):
    """Shot form factors of ``patches``, from the cache when the same scene was shot before.

    Returns the (n, n) float32 matrix and the shooting stats (``cached`` says which).
    """
    key = hashlib.sha1()
    for a in (patches.vertices, patches.triangles, patches.tri_patch):
        key.update(np.ascontiguousarray(a).tobytes())
    key.update(f"{rays}/{seed}".encode())
    # A changed estimator must not be answered from the cache of the old one.
    key.update(Path(formfactors.shooting.__file__).read_bytes())
    path = Path(cache) / f"ff_{key.hexdigest()[:16]}.npz"
    if path.exists():
        with np.load(path) as z:
            return z["F"], dict(json.loads(str(z["stats"])), cached=True)
    ff = formfactors.shoot(patches, rays, seed=seed)
    F = ff.matrix.to_dense()
    stats = {k: ff.stats[k] for k in ("rays", "seconds", "density")}
    stats["rays_per_patch"] = rays
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, F=F, stats=json.dumps(stats))
    return F, dict(stats, cached=False)


def visible_pair_density(patches):
    """Fraction of (i, j) pairs, diagonal included, whose centroids face and see each other.

    About the density the shot matrix tends to as the rays per patch grow.
    """
    caster = RayCaster(patches.vertices, patches.triangles)
    c, nrm, n = patches.centroid, patches.normal, patches.n
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    d = c[j] - c[i]
    dist = np.linalg.norm(d, axis=1)
    d /= np.where(dist > 0, dist, 1.0)[:, None]
    facing = ((np.einsum("ij,ij->i", d, nrm[i]) > 1e-9)
              & (np.einsum("ij,ij->i", d, nrm[j]) < -1e-9))
    lift, k = caster.offsets(c), np.flatnonzero(facing)
    seen = caster.visible(c[i[k]] + lift[i[k], None] * nrm[i[k]], d[k],
                          dist[k] - lift[i[k]] - lift[j[k]])
    return (int(seen.sum()) + n) / n ** 2


# ---------------------------------------------------------------------------
# Solving and reading histories


def error_of(record):
    """max |r_i A_i| of a record, or of E - G B in float64 if that is lower.

    Methods that update r rather than recompute it record an estimate; the monitor
    accepts convergence on the float64 residual, which only the last record carries.
    """
    return min(record["max_rA"], record.get("max_rA_exact", np.inf))


def time_to(history, tol):
    """The first record with max |r_i A_i| < tol, or None."""
    return next((r for r in history if error_of(r) < tol), None)


def thin(history, tols=TOLERANCES, limit=MAX_RECORDS):
    """At most about ``limit`` records: every k-th, the last, and each tolerance's first."""
    if len(history) <= limit:
        return list(history)
    stride = -(-len(history) // limit)
    keep = set(range(0, len(history), stride)) | {len(history) - 1}
    keep |= {history.index(r) for r in (time_to(history, t) for t in tols) if r is not None}
    return [history[k] for k in sorted(keep)]


def reciprocity_floor(F, rho, E, area, reference):
    """How far the solution shooting converges to is from the solution of G B = E.

    A shot from i updates every j with rho_j F_ij (reciprocity standing in for
    A_i F_ji / A_j), so an updated residual belongs to the system with
    F'_ij = A_j F_ji / A_i. Returns max |r_i A_i| of that system's solution in
    G B = E, and its Gortler error.
    """
    Ft = (area[None, :] * F.T.astype(np.float64)) / area[:, None]
    B = np.linalg.solve(spectrum.system_matrix(Ft, rho), E)
    r = E - B + rho[:, None] * (F.astype(np.float64) @ B)
    return {"max_rA": float(np.max(np.abs(r) * area[:, None])),
            "gortler": float(np.linalg.norm(B - reference) / np.linalg.norm(reference - E))}


def per_patch_rho(path, case):
    """The case's ``rho_per_patch`` in a ``--fit --per-patch`` output, or None."""
    if path is None:
        return None
    fits = {f["case"]: f for f in json.loads(Path(path).read_text())}
    return fits[case]["rho_per_patch"] if case in fits else None


def prepare_case(case, args):
    """The case's scene, form factors, spectrum, system and reference solution."""
    patches, meta = sphere_in_room(
        case, args.grid, args.sphere_patches,
        rho_per_patch=per_patch_rho(getattr(args, "rho_per_patch", None), case))
    F, ff_stats = form_factors(patches, args.rays, args.seed, args.cache)
    rho, E, area = patches.rho[:, :1], patches.emission[:, :1], patches.area
    t0 = time.perf_counter()
    spec = spectrum.analyse(F, rho[:, 0], area)
    spec["seconds"] = time.perf_counter() - t0
    spec["visible_pair_density"] = visible_pair_density(patches)
    spec["report"] = CASES[case]["report"]
    spec["rho"] = meta["rho"]
    flat = sphere_in_room(case, args.grid, args.sphere_patches, uniform=True)[0].rho[:, 0]
    spec["uniform"] = {k: v for k, v in spectrum.analyse(F, flat, area).items()
                       if k in ("lambda_min", "lambda_max", "rho_avg")}
    # A darker sphere (one rho for the room, solved for the same rho_avg) shows how
    # Gerschgorin's bounds and the report's 1 -/+ rho_avg differ.
    dark = sphere_in_room(case, args.grid, args.sphere_patches,
                          sphere_rho=meta["rho_avg"] / 2)[0].rho[:, 0]
    spec["dark_sphere"] = {k: v for k, v in spectrum.analyse(F, dark, area).items()
                           if k != "eigenvalues"}
    spec["dark_sphere"]["sphere_rho"] = meta["rho_avg"] / 2
    scene = {k: v for k, v in meta.items() if k not in ("faces", "surface")}
    scene.update(n=patches.n, max_EA=float(np.max(E[:, 0] * area)),
                 total_area=float(area.sum()))
    # The reference: the exact solution of the stored (float32) system.
    reference = np.linalg.solve(spectrum.system_matrix(F, rho[:, 0]), E)
    return {"case": case, "scene": scene, "form_factors": ff_stats, "spectrum": spec,
            "reciprocity": reciprocity_floor(F, rho[:, 0], E, area, reference),
            "system": RadiositySystem(DenseMatrix(F), rho, E, area), "reference": reference}


def fit_case(case, args):
    """Fit one rho per surface of ``case`` to the report's extremes (see ``CASES``).

    ``args.mean`` is ``area`` (the report's rho_avg) or ``patches`` (a plain mean over
    patches, to test that reading of it). With ``args.per_patch`` every patch is a
    surface of its own, starting from the case's recorded rho per surface; the result
    then gives ``rho_per_patch`` (in patch order) and each surface's spread of it.
    """
    patches, meta = sphere_in_room(case, args.grid, args.sphere_patches)
    F, _ = form_factors(patches, args.rays, args.seed, args.cache)
    weight = None if args.mean == "area" else np.ones(patches.n)
    groups = np.arange(patches.n).astype(str) if args.per_patch else meta["surface"]
    t0 = time.perf_counter()
    fit = spectrum.fit_reflectances(F, patches.area, groups, meta["rho_avg"],
                                    CASES[case]["report"], mean_weight=weight,
                                    lo=RHO_BOUNDS[0], top=RHO_BOUNDS[1], seed=args.seed,
                                    start=patches.rho[:, 0] if args.per_patch else None)
    seconds = time.perf_counter() - t0
    rho = np.array([fit["rho"][g] for g in groups])
    if args.per_patch:
        surface = np.array(meta["surface"])
        fit["rho"] = {s: {"min": float(rho[surface == s].min()),
                          "median": float(np.median(rho[surface == s])),
                          "max": float(rho[surface == s].max())} for s in SURFACES}
        fit["rho_per_patch"] = np.round(rho, 4).tolist()
    return dict(fit, case=case, report=CASES[case]["report"], rho_avg=meta["rho_avg"],
                mean=args.mean, area_mean=float(patches.area @ rho / patches.area.sum()),
                patch_mean=float(rho.mean()), seconds=seconds)


def solve_once(system, reference, name, tol):
    """One solve by method ``name`` as a plain dict (``error`` if it refused the system)."""
    try:
        # No fallback: each method is measured on its own, failures included.
        res = solvers.METHODS[name](system, tol=tol, tol_mode="absolute",
                                    reference=reference, fallback=None)
    except solvers.SolveError as exc:
        return {"error": str(exc)}
    history = [dict(r) for r in res.history]
    if history:
        r = system.residual(res.B, precise=True)
        history[-1]["max_rA_exact"] = float(np.max(np.abs(r) * system.area[:, None]))
    return {"info": res.info, "converged": res.converged, "message": res.message,
            "seconds": res.seconds, "iterations": res.iterations, "steps": res.steps,
            "matvecs": res.matvecs, "history": history}


def summarise(runs):
    """The fastest run's history and, per tolerance, the fastest time to reach it.

    The machine is shared, so a run's time is its own cost plus what others took:
    the minimum over runs estimates the cost (all runs are kept in ``runs``).
    """
    ok = [r for r in runs if "error" not in r]
    if not ok:
        return {"error": runs[0]["error"]}
    best = min(ok, key=lambda r: r["seconds"])
    reached = {}
    for t in TOLERANCES:
        hits = [h for h in (time_to(r["history"], t) for r in ok) if h is not None]
        if hits:
            first = time_to(best["history"], t) or hits[0]
            reached[f"{t:g}"] = {"seconds": min(h["seconds"] for h in hits),
                                 "runs": [h["seconds"] for h in hits],
                                 "steps": first["steps"], "iterations": first["iteration"]}
    return dict(best, history=thin(best["history"]), records=len(best["history"]),
                us_per_step=1e6 * best["seconds"] / max(1, best["steps"]),
                # The first record comes before the first step: the method's set-up.
                setup_seconds=min(r["history"][0]["seconds"] for r in ok if r["history"]),
                to_tol=reached, repeats=len(ok))


def step_costs(system, reps=2000, rounds=5):
    """Microseconds for the pieces of a step of iteration, fastest of ``rounds``.

    ``matvec_per_row``: one row of a dense F @ B (a general method's step);
    ``shot_update``: P += rho F_i: S, the saxpy of one PR / Feda shot;
    ``shot_search``: the argmax over unshot power that picks the patch;
    ``ambient_sum``: the sum over unshot power Feda adds to every shot.
    """
    n = system.n
    B = system.E.copy() + 0.1
    P = system.E * system.area[:, None] + 1e-3
    S = P[0].copy()
    row, rho = system.F.row, system.rho

    def timed(fn, count):
        best = np.inf
        for _ in range(rounds):
            t0 = time.perf_counter()
            for _ in range(count):
                fn()
            best = min(best, (time.perf_counter() - t0) / count)
        return 1e6 * best

    def shot():
        P[:] += rho * (row(7)[:, None] * S)

    return {"n": n,
            "matvec_per_row": timed(lambda: system.F.matmul(B), max(1, reps // 20)) / n,
            "shot_update": timed(shot, reps),
            "shot_search": timed(lambda: int(np.abs(P).sum(axis=1).argmax()), reps),
            "ambient_sum": timed(lambda: float(P.sum()), reps)}


def run_all(cases, methods, tol, repeats):
    """Every method on every case, ``repeats`` rounds, so a burst of load elsewhere on the
    machine spreads over all cases and methods instead of spoiling one of them."""
    runs = {c["case"]: {m: [] for m in methods} for c in cases}
    for _ in range(repeats):
        for c in cases:
            for m in methods:
                runs[c["case"]][m].append(solve_once(c["system"], c["reference"], m, tol))
    for c in cases:
        c["methods"] = {m: summarise(rs) for m, rs in runs[c["case"]].items()}
        auto = solvers.choose_method(c["system"], REPORT_TOL)
        c.update(tol=tol, repeats=repeats, step_costs=step_costs(c["system"]),
                 auto={"method": auto[0], "reason": auto[1], "tol": REPORT_TOL})
    return cases


# ---------------------------------------------------------------------------
# Plots and tables


def plot_case(res, out):
    """Error against seconds (log-log) and against steps, per measure; the eigenvalues.

    Errors are drawn no lower than 1e-9 of the largest one: the direct solve's
    (rounding level, ~1e-16) would otherwise squash every other line.
    """
    case, written = res["case"], []
    methods = {m: r for m, r in res["methods"].items() if "history" in r}
    for key, label in MEASURES.items():
        value = error_of if key == "max_rA" else (lambda h: h.get(key, np.nan))
        ys = {m: np.array([value(h) for h in r["history"]]) for m, r in methods.items()}
        top = max((np.nanmax(y) for y in ys.values() if np.isfinite(y).any()), default=1.0)
        for axis in ("seconds", "steps"):
            series = [(m, [h[axis] for h in r["history"]], np.maximum(ys[m], 1e-9 * top))
                      for m, r in methods.items()]
            if key == "max_rA":
                xs = [x for _, xx, _ in series for x in xx if x > 0] or [1.0]
                series.append((f"tol {REPORT_TOL:g}", [min(xs), max(xs)], [REPORT_TOL] * 2))
            path = out / f"case_{case}_{key}_{axis}.png"
            save_line_plot(path, series, title=f"case {case}: {label} against {axis}",
                           xlabel=axis, ylabel=label, logy=True, logx=axis == "seconds")
            written.append(path.name)
    spec = res["spectrum"]
    eigs = spec["eigenvalues"]
    x = np.linspace(0, 1, len(eigs)).tolist()

    def bounds(label, lo_hi):
        # Two horizontal lines in one series: a NaN breaks the line between them.
        return label, [0, 1, np.nan, 0, 1], [lo_hi[0]] * 2 + [np.nan] + [lo_hi[1]] * 2

    series = [("eigenvalues of G", x, eigs),
              bounds("Gerschgorin (rows and columns)", spec["gerschgorin"]["both"]),
              bounds("1 -/+ rho_avg", spec["rho_avg_bounds"])]
    path = out / f"case_{case}_eigenvalues.png"
    save_line_plot(path, series, title=f"case {case}: spectrum of G and its bounds",
                   xlabel="rank / n", ylabel="eigenvalue", logy=False)
    return written + [path.name]


def plot_spectra(results, out):
    """All cases' sorted eigenvalues and spectral densities on one plot each."""
    sorted_ev, dens = [], []
    for res in results:
        eigs = np.asarray(res["spectrum"]["eigenvalues"])
        sorted_ev.append((res["case"], np.linspace(0, 1, len(eigs)), eigs))
        centres, d = spectrum.histogram(eigs, bins=40)
        dens.append((res["case"], centres, d))
    save_line_plot(out / "eigenvalues.png", sorted_ev, title="eigenvalues of G, ascending",
                   xlabel="rank / n", ylabel="eigenvalue", logy=False)
    save_line_plot(out / "spectrum_density.png", dens, title="spectral density of G",
                   xlabel="eigenvalue", ylabel="fraction per unit", logy=True)
    return ["eigenvalues.png", "spectrum_density.png"]


def rankings(results, tol):
    """Per case: [(method, seconds, steps, iterations, converged)], fastest first."""
    table = {}
    for res in results:
        rows = []
        for m, r in res["methods"].items():
            hit = r.get("to_tol", {}).get(f"{tol:g}")
            if hit is not None:
                rows.append({"method": m, "seconds": hit["seconds"], "steps": hit["steps"],
                             "iterations": hit["iterations"]})
            else:
                rows.append({"method": m, "seconds": None,
                             "status": r.get("error") or r["message"]})
        rows.sort(key=lambda row: np.inf if row["seconds"] is None else row["seconds"])
        table[res["case"]] = rows
    return table


def _cell(row, fastest):
    if row["seconds"] is None:
        return f"{row['method']} failed"
    ratio = row["seconds"] / fastest if fastest else 1.0
    return f"{row['method']} {row['seconds'] * 1e3:.3g} ms (x{ratio:.3g})"


def tables_markdown(results, tables, command):
    """The tables as markdown: Table 2 at every tolerance, then steps and iterations."""
    cases = [r["case"] for r in results]
    lines = [f"Generated by `{command}` on {time.strftime('%Y-%m-%d %H:%M')}; load average "
             f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (the machine is shared: "
             "compare ratios within one run). Each time is the fastest of the runs.", ""]
    for tol, table in tables.items():
        lines += [f"### Time to max |r_i A_i| < {tol}, fastest first", "",
                  "| " + " | ".join(cases) + " |", "|" + "---|" * len(cases)]
        depth = max(len(table[c]) for c in cases)
        for k in range(depth):
            cells = []
            for c in cases:
                rows = table[c]
                fastest = rows[0]["seconds"] if rows and rows[0]["seconds"] else None
                cells.append(_cell(rows[k], fastest) if k < len(rows) else "")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines += [f"### Steps and iterations to {REPORT_TOL:g}", "",
              "Set-up: time before the first step (block inverses, Lanczos, ambient start). "
              "Per step: the whole run's time over its steps.", "",
              "| case | method | ms | steps | iterations | set-up ms | us per step | status |",
              "|---|---|---|---|---|---|---|---|"]
    for res in results:
        c = res["case"]
        for row in tables[f"{REPORT_TOL:g}"][c]:
            m = res["methods"][row["method"]]
            cost = (f"{m['setup_seconds'] * 1e3:.3g} | {m['us_per_step']:.3g}"
                    if "us_per_step" in m else " | ")
            if row["seconds"] is None:
                lines.append(f"| {c} | {row['method']} | | | | {cost} | {row['status']} |")
            else:
                lines.append(f"| {c} | {row['method']} | {row['seconds'] * 1e3:.3g} | "
                             f"{row['steps']} | {row['iterations']} | {cost} | |")
    lines += ["", f"### What `method=\"auto\"` picks for tol = {REPORT_TOL:g}", "",
              "| case | auto | its rank at this tolerance | reason |", "|---|---|---|---|"]
    for res in results:
        ranked = [row["method"] for row in tables[f"{REPORT_TOL:g}"][res["case"]]]
        pick = res["auto"]["method"]
        rank = f"{ranked.index(pick) + 1} of {len(ranked)}" if pick in ranked else "not run"
        lines.append(f"| {res['case']} | {pick} | {rank} | {res['auto']['reason']} |")
    lines += ["", "### Cases", "",
              "Skew bound: ||K||_2 of the skew part of D^1/2 G D^-1/2 (reciprocity error "
              "of the shot factors; G's eigenvalues lie within it of the listed ones). "
              "Shooting's floor: max |r_i A_i| in G B = E of the solution that PR and Feda's "
              "updated residual converges to (see `reciprocity_floor`).", "",
              "| case | n | rho_avg | density of G | visible pairs | lambda_min | lambda_max "
              "| Gerschgorin | 1 -/+ rho_avg | skew bound | shooting's floor | form factors |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        s, f = r["spectrum"], r["form_factors"]
        g = s["gerschgorin"]["both"]
        lines.append(
            f"| {r['case']} | {s['n']} | {s['rho_avg']:.3f} | {s['density']:.1%} | "
            f"{s['visible_pair_density']:.1%} | {s['lambda_min']:.4f} | {s['lambda_max']:.4f} | "
            f"[{g[0]:.3f}, {g[1]:.3f}] | "
            f"[{s['rho_avg_bounds'][0]:.2f}, {s['rho_avg_bounds'][1]:.2f}]"
            f" | {s['skew']:.2g} | {r['reciprocity']['max_rA']:.2g} "
            f"| {f['rays_per_patch']} rays/patch, {f['seconds']:.2f} s |")
    lines += ["", "### Extreme eigenvalues: the report's and ours", "",
              "Ours with the case's rho per surface (" + " / ".join(SURFACES) + "), "
              "and with rho_avg on every patch. Difference: ours over the report's, minus 1.",
              "", "| case | rho per surface | lambda_min (report) | lambda_min | difference "
              "| lambda_max (report) | lambda_max | difference | uniform lambda_min "
              "| uniform lambda_max |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        s = r["spectrum"]
        rep = s["report"] or (None, None)
        cells = []
        for ref, ours in zip(rep, (s["lambda_min"], s["lambda_max"])):
            cells += ([f"{ref:.4g}", f"{ours:.4f}", f"{ours / ref - 1:+.1%}"] if ref else
                      ["-", f"{ours:.4f}", "-"])
        rho = " / ".join(f"{s['rho'][k]:.3f}" for k in SURFACES)
        lines.append(f"| {r['case']} | {rho} | " + " | ".join(cells) + f" | "
                     f"{s['uniform']['lambda_min']:.4f} | {s['uniform']['lambda_max']:.4f} |")
    lines += ["", "### Bounds when rho varies: sphere at rho_avg / 2, room solved for rho_avg",
              "", "| case | sphere rho | room rho | lambda_min | lambda_max | Gerschgorin "
              "| 1 -/+ rho_avg | 1 -/+ rho_max |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        d = r["spectrum"]["dark_sphere"]
        g, a, m = d["gerschgorin"]["both"], d["rho_avg_bounds"], d["rho_max_bounds"]
        lines.append(f"| {r['case']} | {d['sphere_rho']:.3f} | {d['rho_max']:.3f} | "
                     f"{d['lambda_min']:.4f} | {d['lambda_max']:.4f} | [{g[0]:.3f}, {g[1]:.3f}] | "
                     f"[{a[0]:.3f}, {a[1]:.3f}] | [{m[0]:.3f}, {m[1]:.3f}] |")
    lines += ["", "### Cost of the pieces of a step (microseconds, fastest of 5 rounds)", "",
              "| case | mat-vec, per row | shot update (saxpy) | shot search (argmax) "
              "| Feda's ambient sum |", "|---|---|---|---|---|"]
    for r in results:
        c = r["step_costs"]
        lines.append(f"| {r['case']} | {c['matvec_per_row']:.3g} | {c['shot_update']:.3g} | "
                     f"{c['shot_search']:.3g} | {c['ambient_sum']:.3g} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# Blender


def build_blender_scene(case, grid=12, sphere_patches=128):
    """Add the case's scene to the current bpy scene: one object per surface.

    Objects Floor, Ceiling, Wall_x-, Wall_x+, Wall_y-, Wall_y+, Light and Sphere (the
    ``SURFACES``), one polygon per patch, so the add-on
    reads back the same patches; materials are Principled BSDFs with the surface's grey
    rho as base colour and E as emission strength.
    """
    from tools.lab.blender_scenes import add_mesh, material

    patches, meta = sphere_in_room(case, grid, sphere_patches)
    objects = []
    group = np.array(meta["surface"])
    for surface in dict.fromkeys(group):
        mask = group == surface
        name = surface.capitalize()
        faces = [meta["faces"][k] for k in np.flatnonzero(mask)]
        used, inverse = np.unique(np.concatenate(faces), return_inverse=True)
        sizes = np.cumsum([0] + [len(f) for f in faces])
        local = [inverse[sizes[k]:sizes[k + 1]].tolist() for k in range(len(faces))]
        first = np.flatnonzero(mask)[0]
        rho, e = float(patches.rho[first, 0]), float(patches.emission[first, 0])
        objects.append(add_mesh(name, patches.vertices[used].tolist(), local,
                                material(name, (rho, rho, rho), (1.0, 1.0, 1.0), e)))
    return objects


def write_blend(case, path, grid=12, sphere_patches=128):
    """Write the case's scene, alone, as a .blend file."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    build_blender_scene(case, grid, sphere_patches)
    Path(path).resolve().parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(Path(path).resolve()))


# ---------------------------------------------------------------------------


def main(argv=None):
    parser = argparse.ArgumentParser(prog="paper.py", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "paper")
    parser.add_argument("--cache", type=Path, default=ROOT / "out" / "paper_cache",
                        help="form-factor cache (default out/paper_cache)")
    parser.add_argument("--cases", default="".join(CASES), help="cases to run, e.g. AD")
    parser.add_argument("--grid", type=int, default=12, help="patches per room-face edge")
    parser.add_argument("--sphere-patches", type=int, default=128)
    parser.add_argument("--rays", type=int, default=8000, help="rays shot per patch")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tol", type=float, default=1e-6,
                        help="absolute max |r_i A_i| every method runs to")
    parser.add_argument("--repeats", type=int, default=7,
                        help="runs per method (the fastest is kept)")
    parser.add_argument("--methods", nargs="*", help="subset of solvers.METHODS")
    parser.add_argument("--blend", type=Path, help="only write the first case as this .blend")
    parser.add_argument("--fit", action="store_true",
                        help="only fit each case's rho per surface to the report's extremes "
                             "and write OUT/fit.json (OUT/fit_patches.json for --mean patches)")
    parser.add_argument("--mean", choices=("area", "patches"), default="area",
                        help="with --fit: the mean kept at rho_avg, area-weighted (the "
                             "report's) or plain over patches")
    parser.add_argument("--per-patch", action="store_true",
                        help="with --fit: one rho per patch, from the recorded rho per "
                             "surface (writes OUT/fit_per_patch.json)")
    parser.add_argument("--rho-per-patch", type=Path,
                        help="run the experiment with the rho per patch of this "
                             "fit_per_patch.json (cases it lacks keep rho per surface)")
    args = parser.parse_args(argv)
    unknown = set(args.cases) - set(CASES)
    if unknown:
        parser.error(f"unknown case(s) {''.join(sorted(unknown))}")
    if (args.per_patch or args.mean != "area") and not args.fit:
        parser.error("--per-patch and --mean go with --fit")
    if args.rho_per_patch is not None and not args.rho_per_patch.is_file():
        parser.error(f"--rho-per-patch: no file {args.rho_per_patch}")
    if args.blend:
        write_blend(args.cases[0], args.blend, args.grid, args.sphere_patches)
        print(f"wrote {args.blend}")
        return None

    if args.fit:
        fits = [fit_case(c, args) for c in args.cases if CASES[c]["report"]]
        for f in fits:
            rho = (f"{f['rho'][k]['min']:.2f}-{f['rho'][k]['max']:.2f}" if args.per_patch
                   else f"{f['rho'][k]:.4f}" for k in SURFACES)
            print(f"case {f['case']}: lambda_min {f['lambda_min']:.4f} ({f['errors'][0]:+.1%}"
                  f" of {f['report'][0]}), lambda_max {f['lambda_max']:.4f} "
                  f"({f['errors'][1]:+.1%} of {f['report'][1]}), {f['seconds']:.1f} s; rho "
                  + ", ".join(f"{k} {v}" for k, v in zip(SURFACES, rho)), flush=True)
        args.out.mkdir(parents=True, exist_ok=True)
        name = ("fit" + ("_per_patch" if args.per_patch else "")
                + ("_patches" if args.mean == "patches" else "") + ".json")
        (args.out / name).write_text(json.dumps(fits, indent=1) + "\n")
        return fits

    command = "python blender_scripts/paper.py" + "".join(f" {a}" for a in (argv or sys.argv[1:]))
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cases = [prepare_case(c, args) for c in args.cases]
    print(f"scenes, form factors and spectra: {time.perf_counter() - t0:.1f} s", flush=True)
    methods = [m for m in solvers.METHODS if not args.methods or m in args.methods]
    t0 = time.perf_counter()
    results = run_all(cases, methods, args.tol, args.repeats)
    print(f"{len(methods)} methods x {len(cases)} cases x {args.repeats} runs: "
          f"{time.perf_counter() - t0:.1f} s", flush=True)
    for res in results:
        del res["system"], res["reference"]
        res["plots"] = plot_case(res, args.out)
        (args.out / f"case_{res['case']}.json").write_text(json.dumps(res, indent=1) + "\n")
        fastest = rankings([res], REPORT_TOL)[res["case"]][0]
        print(f"case {res['case']}: fastest to {REPORT_TOL:g}: {fastest['method']}", flush=True)
    plot_spectra(results, args.out)
    tables = {f"{t:g}": rankings(results, t) for t in TOLERANCES}
    env = {"command": command, "date": time.strftime("%Y-%m-%d %H:%M:%S"),
           "load_average": os.getloadavg(),
           "numpy": np.__version__, "python": platform.python_version(),
           "cpus": os.cpu_count(), "methods": list(solvers.METHODS)}
    (args.out / "table.json").write_text(json.dumps({"environment": env, "tables": tables},
                                                    indent=1) + "\n")
    (args.out / "table.md").write_text(tables_markdown(results, tables, command))
    return results


if __name__ == "__main__":
    main()
