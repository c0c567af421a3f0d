"""The report's experiment: its scene, the spectrum of G, and a reduced run of the pipeline."""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from radiosity_addon.core import solvers
from tools.lab import spectrum
from tools.lab.sphere_room import CASES, RHO_BOUNDS, SURFACES, sphere_in_room

SCRIPT = Path(__file__).resolve().parents[2] / "blender_scripts" / "paper.py"


def _paper():
    spec = importlib.util.spec_from_file_location("paper_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rho_avg(p):
    return p.area @ p.rho[:, 0] / p.area.sum()


@pytest.mark.parametrize("case", list(CASES))
def test_scene_matches_the_report(case):
    p, meta = sphere_in_room(case)
    assert p.n == 6 * 144 + 128
    assert len(meta["light"]) == 16
    assert np.allclose(p.emission[meta["light"]], 1.0) and p.emission.sum() == 16 * 3
    assert np.allclose(p.centroid[meta["light"], 2], 3.0)
    assert _rho_avg(p) == pytest.approx(CASES[case]["rho_avg"], abs=1e-12)
    room, sph = slice(0, 864), slice(864, None)
    assert (np.einsum("ij,ij->i", p.normal[room], -p.centroid[room]) > 0).all()
    assert (np.einsum("ij,ij->i", p.normal[sph], p.centroid[sph]) > 0).all()
    assert np.linalg.norm(p.vertices[p.triangles[p.tri_patch >= 864]], axis=-1) == \
        pytest.approx(CASES[case]["radius"])
    assert p.area[room].sum() == pytest.approx(6 * 36)


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("grid, sphere", [(12, 128), (4, 32)])
def test_rho_per_surface_keeps_rho_avg(case, grid, sphere):
    """The fitted rho hold at any resolution: one common shift absorbs the change in areas."""
    p, meta = sphere_in_room(case, grid, sphere)
    assert _rho_avg(p) == pytest.approx(CASES[case]["rho_avg"], abs=1e-12)
    group = np.array(meta["surface"])
    assert set(group) == set(SURFACES)
    fitted = CASES[case]["rho"] or dict.fromkeys(SURFACES, CASES[case]["rho_avg"])
    for s in SURFACES:
        assert np.all(p.rho[group == s, 0] == meta["rho"][s])
        # The recorded values are rounded to 4 decimals; the shift puts them back.
        if grid == 12:
            assert meta["rho"][s] == pytest.approx(fitted[s], abs=1e-4)
    assert RHO_BOUNDS[0] <= p.rho.min() and p.rho.max() <= RHO_BOUNDS[1]
    flat = sphere_in_room(case, grid, sphere, uniform=True)[0]
    assert np.all(flat.rho == CASES[case]["rho_avg"])


def test_cases_record_the_report():
    for case, spec in CASES.items():
        if case == "F":
            assert spec["report"] is None and spec["rho"] is None
            continue
        lo, hi = spec["report"]
        assert 0 < lo < 1 - spec["rho_avg"] < 1 < hi
        assert set(spec["rho"]) == set(SURFACES)


def test_sphere_rho_solves_the_room_for_rho_avg():
    p, meta = sphere_in_room("C", sphere_rho=0.3)
    assert _rho_avg(p) == pytest.approx(0.77)
    assert np.all(p.rho[864:] == 0.3) and meta["rho"]["wall_x-"] > 0.77
    assert p.rho[meta["light"][0], 0] == meta["rho"]["wall_y+"] == meta["rho"]["floor"]
    with pytest.raises(ValueError):
        sphere_in_room("D", sphere_rho=0.0)   # the room would need rho > 1
    with pytest.raises(ValueError):
        sphere_in_room("A", uniform=True, sphere_rho=0.2)
    with pytest.raises(ValueError, match="at most one"):
        sphere_in_room("A", sphere_rho=0.2, rho_per_patch=np.full(992, 0.3))
    with pytest.raises(ValueError, match="rho_per_patch"):
        sphere_in_room("A", rho_per_patch=np.full(991, 0.3))
    with pytest.raises(ValueError, match="rho_per_patch"):
        sphere_in_room("A", rho_per_patch=np.full(992, 1.0))
    with pytest.raises(ValueError):
        sphere_in_room("A", sphere_patches=100)
    with pytest.raises(ValueError):
        sphere_in_room("Z")


def _reciprocal(n, seed=0):
    """Random F with A_i F_ij symmetric, zero diagonal, rows summing to less than 1."""
    rng = np.random.default_rng(seed)
    area = rng.uniform(0.5, 2.0, n)
    K = rng.random((n, n)) * (rng.random((n, n)) < 0.6)
    K = K + K.T
    np.fill_diagonal(K, 0)
    F = K / area[:, None]
    F /= 1.1 * F.sum(axis=1).max()
    return F, area


def test_spectrum_matches_the_nonsymmetric_eigenvalues():
    F, area = _reciprocal(60)
    rho = np.random.default_rng(1).uniform(0.0, 0.9, 60)
    rho[:5] = 0.0                                   # unit rows: eigenvalue 1
    G = spectrum.system_matrix(F, rho)
    full = np.linalg.eigvals(G)
    assert np.abs(full.imag).max() < 1e-10
    assert np.allclose(spectrum.eigenvalues(F, rho, area), np.sort(full.real), atol=1e-10)
    a = spectrum.analyse(F, rho, area)
    assert a["skew"] < 1e-12
    for lo, hi in a["gerschgorin"].values():
        assert lo <= a["lambda_min"] and a["lambda_max"] <= hi
    assert a["density"] == pytest.approx(np.count_nonzero(G) / 60 ** 2)
    centres, dens = spectrum.histogram(np.asarray(a["eigenvalues"]), bins=10)
    assert np.sum(dens * np.diff(centres).mean()) == pytest.approx(1.0)


def test_reduced_pipeline(tmp_path):
    """The whole command on a coarse scene: every method, every output, tables consistent."""
    paper = _paper()
    out = tmp_path / "paper"
    results = paper.main(["--out", str(out), "--cache", str(tmp_path / "cache"), "--cases", "AF",
                          "--grid", "4", "--sphere-patches", "32", "--rays", "300",
                          "--repeats", "1"])
    assert [r["case"] for r in results] == ["A", "F"]
    for case in "AF":
        data = json.loads((out / f"case_{case}.json").read_text())
        assert set(data["methods"]) == set(solvers.METHODS)
        assert data["scene"]["n"] == 6 * 16 + 32
        spec = data["spectrum"]
        # One rho everywhere in a closed room: G 1 = (1 - rho) 1, up to the shot rows' noise.
        assert spec["uniform"]["lambda_min"] == pytest.approx(1 - CASES[case]["rho_avg"],
                                                              abs=0.02)
        assert spec["rho_avg"] == pytest.approx(CASES[case]["rho_avg"])
        assert spec["report"] == (list(CASES[case]["report"]) if CASES[case]["report"]
                                  else None)
        for name, m in data["methods"].items():
            assert "error" in m or m["history"], name
        for png in data["plots"]:
            assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert len(data["plots"]) == 4 * 2 + 1
    table = json.loads((out / "table.json").read_text())["tables"]
    for case in "AF":
        rows = table["0.001"][case]
        times = [r["seconds"] for r in rows if r["seconds"] is not None]
        assert times == sorted(times) and times, case
    text = (out / "table.md").read_text()
    assert "Time to max |r_i A_i| < 0.001" in text and "--grid 4" in text
    assert "### Extreme eigenvalues: the report's and ours" in text
    assert (out / "eigenvalues.png").exists() and (out / "spectrum_density.png").exists()
    # A second run reads the form factors from the cache.
    again = paper.prepare_case("A", argparse.Namespace(
        grid=4, sphere_patches=32, rays=300, seed=0, cache=tmp_path / "cache"))
    assert again["form_factors"]["cached"] is True


#: Cases whose recorded rho reach both of the report's extremes within 5%. In D and E no
#: rho per surface does (docs/paper.md): lambda_min stays above the report's.
REACHED = "ABC"


@pytest.fixture(scope="module")
def shot_factors(tmp_path_factory):
    """The report's scene's form factors as ``paper.py`` shoots them: radius -> F."""
    paper = _paper()
    cache = tmp_path_factory.mktemp("ff")
    return {CASES[case]["radius"]:
            paper.form_factors(sphere_in_room(case, uniform=True)[0], 8000, 0, cache)[0]
            for case in "AE"}


@pytest.mark.parametrize("case", [c for c in CASES if CASES[c]["report"]])
def test_recorded_rho_reproduce_the_report(case, shot_factors):
    """Part 4 of the validation: the recorded rho per surface, rho_avg kept, give the
    report's extreme eigenvalues within 5% (lambda_max in every case, lambda_min in A-C)."""
    p, meta = sphere_in_room(case)
    assert _rho_avg(p) == pytest.approx(CASES[case]["rho_avg"], abs=1e-12)
    F = shot_factors[CASES[case]["radius"]]
    eigs = spectrum.eigenvalues(F, p.rho[:, 0], p.area)
    lo, hi = CASES[case]["report"]
    assert eigs[-1] == pytest.approx(hi, rel=0.05)
    if case in REACHED:
        assert eigs[0] == pytest.approx(lo, rel=0.05)
    else:
        # As close as the search got (docs/paper.md: +33% in D, +17% in E).
        assert lo < eigs[0] < 1.35 * lo
    # Every row of G is kept, so its density is that of F (the report's is the same in A-D).
    assert spectrum.density(F, p.rho[:, 0]) == spectrum.density(F, np.full(p.n, 0.5))


@pytest.mark.parametrize("case", [c for c in CASES if CASES[c]["report"]])
def test_stored_rho_per_patch_reproduce_the_report(case, shot_factors):
    """``paper.py --fit --per-patch`` (docs/results/paper/fit_per_patch.json): with rho
    varying within surfaces, every case's extremes are met within 5%, D and E too."""
    stored = json.loads((SCRIPT.parents[1] / "docs" / "results" / "paper"
                         / "fit_per_patch.json").read_text())
    fit = next(f for f in stored if f["case"] == case)
    p = sphere_in_room(case)[0]
    rho = np.array(fit["rho_per_patch"])
    assert len(rho) == p.n
    assert RHO_BOUNDS[0] <= rho.min() and rho.max() <= RHO_BOUNDS[1]
    # Stored to 4 decimals: the mean holds to their rounding.
    assert p.area @ rho / p.area.sum() == pytest.approx(CASES[case]["rho_avg"], abs=1e-4)
    eigs = spectrum.eigenvalues(shot_factors[CASES[case]["radius"]], rho, p.area)
    lo, hi = CASES[case]["report"]
    assert eigs[0] == pytest.approx(lo, rel=0.05) and eigs[-1] == pytest.approx(hi, rel=0.05)


def test_fit_reflectances_recovers_reachable_extremes():
    """Extremes made by known rho per group are met again, with rho_avg kept."""
    F, area = _reciprocal(60, seed=4)
    surface = np.array(["a"] * 20 + ["b"] * 25 + ["c"] * 15)
    truth = {"a": 0.2, "b": 0.9, "c": 0.5}
    rho = np.array([truth[s] for s in surface])
    a = spectrum.analyse(F, rho, area)
    rho_avg = a["rho_avg"]
    fit = spectrum.fit_reflectances(F, area, surface, rho_avg,
                                    (a["lambda_min"], a["lambda_max"]), starts=4)
    assert abs(fit["error"]) < 0.005
    assert fit["lambda_min"] == pytest.approx(a["lambda_min"], rel=0.005)
    assert fit["lambda_max"] == pytest.approx(a["lambda_max"], rel=0.005)
    got = np.array([fit["rho"][s] for s in surface])
    assert area @ got / area.sum() == pytest.approx(rho_avg, abs=1e-12)
    assert 0.01 <= got.min() and got.max() <= 0.99
    # A plain mean over patches instead of the area-weighted one.
    plain = spectrum.fit_reflectances(F, area, surface, 0.5, (a["lambda_min"], a["lambda_max"]),
                                      mean_weight=np.ones(60), starts=2)
    assert np.mean([plain["rho"][s] for s in surface]) == pytest.approx(0.5, abs=1e-12)
    with pytest.raises(ValueError, match="rho_avg"):
        spectrum.fit_reflectances(F, area, surface, 1.2, (0.1, 1.5))
    with pytest.raises(ValueError, match="target"):
        spectrum.fit_reflectances(F, area, surface, 0.5, (1.5, 0.1))
    # One rho per patch, from the group fit: closer still, the mean kept.
    each = spectrum.fit_reflectances(F, area, np.arange(60).astype(str), rho_avg,
                                     (a["lambda_min"], a["lambda_max"]), start=got)
    assert each["starts"] == 1 and abs(each["error"]) <= abs(fit["error"]) + 1e-9
    per = np.array([each["rho"][str(i)] for i in range(60)])
    assert area @ per / area.sum() == pytest.approx(rho_avg, abs=1e-12)
    with pytest.raises(ValueError, match="start"):
        spectrum.fit_reflectances(F, area, surface, 0.5, (0.5, 1.5), start=np.ones(3))
    with pytest.raises(ValueError, match="mean_weight"):
        spectrum.fit_reflectances(F, area, surface, 0.5, (0.5, 1.5), mean_weight=np.ones(3))


def test_onto_mean_is_the_nearest_point_with_that_mean():
    w = np.array([1.0, 2.0, 3.0, 4.0])
    r = np.array([0.0, 0.5, 0.95, 0.2])
    out = spectrum.onto_mean(r, w, 0.6, 0.01, 0.99)
    assert out @ w / w.sum() == pytest.approx(0.6, abs=1e-14)
    assert 0.01 <= out.min() and out.max() <= 0.99
    free = (out > 0.01) & (out < 0.99)
    assert np.ptp((out - r)[free]) < 1e-14            # one common shift of the free values
    assert np.array_equal(spectrum.onto_mean(out, w, 0.6, 0.01, 0.99), out)
    with pytest.raises(ValueError, match="mean"):
        spectrum.onto_mean(r, w, 0.995, 0.01, 0.99)


def test_fit_command(tmp_path):
    """``paper.py --fit`` on a coarse scene writes each case's fit."""
    paper = _paper()
    fits = paper.main(["--fit", "--out", str(tmp_path), "--cache", str(tmp_path / "cache"),
                       "--cases", "CF", "--grid", "4", "--sphere-patches", "32",
                       "--rays", "300"])
    assert [f["case"] for f in fits] == ["C"]                  # F has no target
    saved = json.loads((tmp_path / "fit.json").read_text())
    assert saved[0]["rho"] == fits[0]["rho"] and set(saved[0]["rho"]) == set(SURFACES)
    assert saved[0]["area_mean"] == pytest.approx(0.77, abs=1e-12)
    each = paper.main(["--fit", "--per-patch", "--out", str(tmp_path), "--cache",
                       str(tmp_path / "cache"), "--cases", "C", "--grid", "4",
                       "--sphere-patches", "32", "--rays", "300"])
    assert len(each[0]["rho_per_patch"]) == 6 * 16 + 32
    assert set(each[0]["rho"]) == set(SURFACES) and (tmp_path / "fit_per_patch.json").exists()
    # The experiment with those values: the scene takes them, rho_avg kept.
    p, meta = sphere_in_room("C", 4, 32, rho_per_patch=each[0]["rho_per_patch"])
    assert _rho_avg(p) == pytest.approx(0.77, abs=1e-12)
    assert np.allclose(p.rho[:, 0], each[0]["rho_per_patch"], atol=1e-4)
    assert meta["rho"]["floor"] == pytest.approx(p.rho[:16, 0].mean())
    runs = paper.main(["--out", str(tmp_path / "run"), "--cache", str(tmp_path / "cache"),
                       "--cases", "C", "--grid", "4", "--sphere-patches", "32", "--rays",
                       "300", "--repeats", "1", "--methods", "cg",
                       "--rho-per-patch", str(tmp_path / "fit_per_patch.json")])
    assert runs[0]["spectrum"]["lambda_min"] == pytest.approx(each[0]["lambda_min"], rel=1e-3)
    with pytest.raises(SystemExit):
        paper.main(["--rho-per-patch", str(tmp_path / "missing.json")])
    with pytest.raises(SystemExit):
        paper.main(["--per-patch"])


def test_time_to_and_thin():
    paper = _paper()
    hist = [{"max_rA": 10.0 ** -k, "seconds": float(k), "steps": k, "iteration": k}
            for k in range(5000)]
    assert paper.time_to(hist, 1e-3)["iteration"] == 4
    thin = paper.thin(hist, tols=(0.5e-2,), limit=100)
    assert len(thin) <= 102 and thin[-1] is hist[-1] and hist[3] in thin
    assert paper.time_to(hist, 1e-9999) is None


@pytest.mark.blender
def test_scene_loads_into_blender():
    bpy = pytest.importorskip("bpy")
    from radiosity_addon.blender.scene_read import read_scene

    paper = _paper()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    objects = paper.build_blender_scene("B", grid=4, sphere_patches=32)
    data = read_scene(bpy.context, objects)
    p, meta = sphere_in_room("B", grid=4, sphere_patches=32)
    assert data.patches.n == p.n
    assert data.patches.area.sum() == pytest.approx(p.area.sum())
    assert _rho_avg(data.patches) == pytest.approx(0.46, abs=1e-6)
    assert data.patches.emission[:, 0].sum() == pytest.approx(len(meta["light"]))


def test_reciprocity_floor_vanishes_for_reciprocal_factors():
    paper = _paper()
    F, area = _reciprocal(40, seed=2)
    rho = np.full(40, 0.7)
    E = np.zeros((40, 1))
    E[:3] = 1.0
    reference = np.linalg.solve(spectrum.system_matrix(F, rho), E)
    assert paper.reciprocity_floor(F, rho, E, area, reference)["max_rA"] < 1e-12
    noisy = F * np.random.default_rng(3).uniform(0.9, 1.1, F.shape)
    ref = np.linalg.solve(spectrum.system_matrix(noisy, rho), E)
    assert paper.reciprocity_floor(noisy, rho, E, area, ref)["max_rA"] > 1e-6
