"""Every solver on every case of the catalogue (tools/lab/solver_cases.py), and the contract
they share: finite results, "converged" only when the tolerance is met (on the float64
residual), agreement with the direct solution within what the tolerance allows, and a
reason whenever a method stops short."""

import functools

import numpy as np
import pytest

from radiosity_addon.core.solvers import (BREAKDOWN, CANCELLED, CONVERGED, DIVERGED, MAXITER,
                                          METHODS, Cancelled, SolveError, choose_method,
                                          register, solve)
from radiosity_addon.core.solvers.chebyshev import spectrum_bounds
from radiosity_addon.core.sparse import CSRMatrix
from radiosity_addon.core.system import RadiositySystem

from tools.lab.solver_cases import SOLVER_CASES, room

TOL = 1e-6
# Shots allowed to progressive refinement and Feda in the catalogue (time budget).
SHOT_BUDGET = 30000
# Progressive refinement needs ~ln(1/tol) / (1 - rho) sweeps of n shots: beyond the
# budget at rho >= 0.99; it must then say so.
OVER_BUDGET = {("rho 0.99", "progressive"), ("rho 0.999", "progressive"),
               ("row sums 1.02, normalised", "progressive")}


def run(system, method, **kw):
    if method in ("progressive", "feda"):
        kw.setdefault("maxiter", SHOT_BUDGET)
    return solve(system, method, **kw)


@functools.lru_cache(maxsize=None)
def reference(case):
    return METHODS["direct"](SOLVER_CASES[case][0]()).B


def threshold(system, tol=TOL):
    return tol * np.max(np.abs(system.E) * system.area[:, None])


def assert_meets(system, B, thr):
    """The float64 residual of B meets thr."""
    r = system.residual(B, precise=True)
    assert np.max(np.abs(r) * system.area[:, None]) <= thr * (1 + 1e-9)


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("case", list(SOLVER_CASES))
def test_catalogue(case, method):
    build, expect = SOLVER_CASES[case]
    system = build()
    if expect != "solve":
        with pytest.raises(SolveError, match=expect):
            run(system, method, tol=TOL)
        return
    res = run(system, method, tol=TOL)
    assert np.isfinite(res.B).all() and res.B.shape == system.E.shape
    assert res.message
    if (case, method) in OVER_BUDGET:
        assert res.info == MAXITER and "iteration limit" in res.message
        return
    assert res.converged and res.info == CONVERGED, res.message
    thr = threshold(system)
    assert_meets(system, res.B, thr)
    # e = G^-1 r, and the columns of diag(A) rho F diag(A)^-1 sum to at most rho s:
    # sum |e_i A_i| <= n max |r_i A_i| / (1 - max rho_i s_i).
    ref = reference(case)
    bound = system.n * thr / (1 - np.max(system.rho * system.row_sums()[:, None]))
    assert np.abs((res.B - ref) * system.area[:, None]).sum(axis=0).max() <= 1.01 * bound


@pytest.mark.parametrize("method", list(METHODS))
def test_absolute_tolerance(method):
    system = SOLVER_CASES["rho 0.9 (colour)"][0]()
    res = run(system, method, tol=1e-4, tol_mode="absolute")
    assert res.converged
    assert_meets(system, res.B, 1e-4)


@pytest.mark.parametrize("method", list(METHODS))
def test_cancel_through_callback(method):
    def cancel(record):
        raise Cancelled

    res = run(SOLVER_CASES["rho 0.9 (colour)"][0](), method, callback=cancel)
    assert res.info == CANCELLED and not res.converged
    assert np.isfinite(res.B).all() and "cancelled" in res.message


@pytest.mark.parametrize("method", list(METHODS))
def test_warm_start_from_solution(method):
    system = SOLVER_CASES["rho 0.9 (colour)"][0]()
    res = run(system, method, x0=reference("rho 0.9 (colour)"))
    assert res.converged and res.iterations <= 1


def test_chebyshev_underestimated_eigenvalue_falls_back():
    make = SOLVER_CASES["rho 0.9 (colour)"][0]
    res = solve(make(), "chebyshev", bounds=(0.1, 0.4))
    assert res.converged and res.fallback == "gauss_seidel"
    assert "diverged" in res.message and "fell back to gauss_seidel" in res.message
    assert [r.get("method") for r in res.history].count("gauss_seidel") > 0
    alone = solve(make(), "chebyshev", bounds=(0.1, 0.4), fallback=None)
    assert alone.info == DIVERGED and alone.fallback is None
    assert np.isfinite(alone.B).all()


def test_spectrum_bounds_enclose_spectrum():
    system = SOLVER_CASES["rho 0.99"][0]()
    a, b = spectrum_bounds(system)
    F = system.F.to_dense().astype(np.float64)
    for c in range(system.channels):
        ev = np.linalg.eigvals(np.eye(system.n) - system.rho[:, c, None] * F).real
        assert a[c] <= ev.min() * (1 + 1e-6) and b[c] >= ev.max() * (1 - 1e-3)


def test_proportional_columns_solved_once():
    F, area, light, _ = room()
    E = np.zeros((len(area), 3))
    E[light] = [3.0, 2.0, 1.0]
    grey = RadiositySystem(F.astype(np.float32), 0.7, E, area)
    res = solve(grey, "cg")
    assert res.columns_solved == 1 and "3 columns solved as 1" in res.message
    direct = METHODS["direct"](RadiositySystem(F.astype(np.float32), 0.7, E, area)).B
    assert np.allclose(res.B, direct, rtol=1e-4, atol=1e-9)
    assert solve(grey, "cg", reduce=False).columns_solved == 3
    # A start in the proportions of E keeps the reduction; another does not.
    start = 0.5 * direct
    warm = solve(grey, "cg", x0=start)
    assert warm.columns_solved == 1 and "3 columns solved as 1" in warm.message
    assert np.allclose(warm.B, direct, rtol=1e-4, atol=1e-9)
    start[:, 1] *= 1.1
    assert solve(grey, "cg", x0=start).columns_solved == 3
    coloured = RadiositySystem(F.astype(np.float32),
                               np.broadcast_to([0.7, 0.6, 0.5], E.shape), E, area)
    assert solve(coloured, "cg").columns_solved == 3


def test_column_reduction_keeps_the_pairwise_test_with_its_gram_pre_test(monkeypatch):
    """The Gram matrix only skips pairs that cannot pass: the representatives and
    scales equal those of testing every pair row by row (the pre-test switched off)."""
    from radiosity_addon.core.solvers import columns

    rng = np.random.default_rng(4)
    n = 500
    base = rng.random((n, 3))
    E = np.column_stack([base[:, 0], 0.3 * base[:, 0], base[:, 1], -2.0 * base[:, 1],
                         base[:, 0] * (1 + 1e-9 * rng.random(n)), np.zeros(n),
                         base[:, 2], np.zeros(n), 1e-3 * base[:, 2]])
    system = RadiositySystem(np.zeros((n, n)), np.tile([0.5, 0.5, 0.5, 0.5, 0.5, 0.5,
                                                       0.4, 0.4, 0.4], (n, 1)), E, np.ones(n))

    reps, S = columns.reduce_columns(system)
    with monkeypatch.context() as m:
        m.setattr(columns, "_maybe_proportional", lambda E: np.ones((E.shape[1],) * 2, bool))
        want_reps, want_S = columns.reduce_columns(system)
    assert list(reps) == list(want_reps) and np.array_equal(S, want_S)
    # 3 (with 2), 0 (with 1), 4 (1e-9 off), 6 (with 8); the zero columns scale by 0
    assert sorted(reps) == [0, 3, 4, 6]
    np.testing.assert_allclose(E[:, reps] @ S, E, rtol=0, atol=1e-12)


def test_normalise_rows_reports_and_folds_into_rho():
    system = SOLVER_CASES["row sums 1.02, normalised"][0]()
    assert system.rows_normalised == system.n
    assert np.allclose(system.rho * system.row_sums()[:, None], system.rho_material)
    assert np.allclose(system.rho_material, 0.99)


def test_history_records_and_counting():
    system = SOLVER_CASES["rho 0.9 (colour)"][0]()
    ref = reference("rho 0.9 (colour)")
    n = system.n
    for method in ("jacobi", "gauss_seidel", "cg", "chebyshev"):
        h = run(system, method, reference=ref).history
        assert {"seconds", "steps", "max_rA", "l2", "rms", "gortler"} <= set(h[0])
        assert all(r["steps"] % n == 0 for r in h)
        assert np.all(np.diff([r["seconds"] for r in h]) >= 0)
    h = run(system, "progressive", reference=ref).history
    assert [r["steps"] for r in h[:3]] == [0, n // 10, 2 * (n // 10)]
    assert h[-1]["max_rA_exact"] <= threshold(system)
    h = run(system, "progressive", record_every=5).history
    assert h[1]["steps"] == 5


def test_choose_method_reasons():
    system = SOLVER_CASES["rho 0.9 (colour)"][0]()
    name, reason = choose_method(system, 1e-6)
    assert name in METHODS and reason.startswith(name + ":")
    res = solve(system, "auto")
    assert res.converged and res.message.startswith("auto chose " + name)


def test_csr_storage_matches_dense():
    sparse = pytest.importorskip("radiosity_addon.core.sparse")
    system = SOLVER_CASES["black patches"][0]()
    F = sparse.CSRMatrix.from_dense(system.F.to_dense())
    ref = reference("black patches")
    for method in METHODS:
        csr = RadiositySystem(F, system.rho, system.E, system.area)
        res = run(csr, method)
        assert res.converged, (method, res.message)
        assert np.allclose(res.B, ref, rtol=1e-4, atol=1e-6)


def test_invalid_input_is_refused():
    F, area, light, _ = room()
    E = light.astype(float)
    with pytest.raises(ValueError):
        RadiositySystem(F, 1.2, E, area)
    with pytest.raises(ValueError):
        RadiositySystem(F, 0.5, np.where(light, np.nan, 0.0), area)
    system = RadiositySystem(F, 0.5, E, area)
    with pytest.raises(ValueError):
        solve(system, "sor", w=2.0)
    with pytest.raises(ValueError):
        solve(system, "no such method")
    with pytest.raises(SolveError, match="direct solve refused"):
        solve(system, "direct", max_n=10)


# Each method's bit in the Compare choices saved in .blend files: never renumbered.
SAVED_NUMBERS = {"jacobi": 0, "gauss_seidel": 1, "sor": 2, "progressive": 3, "feda": 4,
                 "cg": 5, "chebyshev": 6, "chebyshev_est": 7, "direct": 8}


def test_registry_numbers_are_fixed_and_unique():
    assert {name: m.number for name, m in METHODS.items()} == SAVED_NUMBERS
    assert list(METHODS) == sorted(METHODS, key=SAVED_NUMBERS.get)
    for name, m in METHODS.items():
        ident, label, description, flag = m.enum_item()
        assert ident == name and flag == 1 << SAVED_NUMBERS[name] and label in description
    with pytest.raises(ValueError, match="already registered"):
        register("another", SAVED_NUMBERS["cg"], label="Another")(lambda s, mon, x0: None)
    assert "another" not in METHODS


def test_base_does_not_import_the_registry():
    import ast
    import inspect

    from radiosity_addon.core.solvers import base
    tree = ast.parse(inspect.getsource(base))
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                 for alias in node.names}
    assert not {"registry", "METHODS", None} & imported


def test_calling_a_method_is_solve():
    F, area, light, _ = room()
    E = np.zeros((len(area), 3))
    E[light] = [3.0, 2.0, 1.0]
    grey = RadiositySystem(F.astype(np.float32), 0.7, E, area)
    res = METHODS["cg"](grey)
    assert res.columns_solved == 1 and "3 columns solved as 1" in res.message
    with pytest.raises(ValueError, match="unknown method"):
        solve(grey, "cg", fallback="no such method")


def test_chebyshev_est_reports_a_nan_matrix():
    F, area, light, _ = room()
    F = F.astype(np.float32)
    F[3, 5] = np.nan
    for fallback in (None, "default"):
        res = solve(RadiositySystem(F, 0.5, light.astype(float), area), "chebyshev_est",
                    fallback=fallback)
        assert res.info == BREAKDOWN and not res.converged
        assert "not finite" in res.message and np.isfinite(res.B).all()


class _NoDenseRows(CSRMatrix):
    """CSR storage that refuses to hand out dense rows (an O(n) row per call)."""

    def rows(self, s, e):
        raise AssertionError(f"dense rows {s}..{e} of a sparse matrix")


def _sparse_system(n=3000, per_row=12, seed=0):
    """A reciprocal sparse system (unit areas, symmetric F, row sums <= 0.95)."""
    rng = np.random.default_rng(seed)
    r = np.repeat(np.arange(n), per_row)
    c = rng.integers(0, n, n * per_row)
    K = CSRMatrix.from_coo(r, c, rng.random(n * per_row), (n, n), np.float64)
    S = K.add(K.transpose())
    F = _NoDenseRows(S.indptr, S.indices,
                     (S.data / (S.row_sums().max() / 0.95)).astype(np.float32), (n, n))
    E = np.zeros((n, 3))
    E[:10] = [1.0, 2.0, 3.0]
    return RadiositySystem(F, np.broadcast_to([0.9, 0.8, 0.7], (n, 3)), E, np.ones(n))


@pytest.mark.parametrize("method", ["jacobi", "gauss_seidel", "sor", "cg", "chebyshev",
                                    "chebyshev_est"])
def test_matrix_methods_keep_sparse_storage_sparse(method):
    system = _sparse_system()
    res = solve(system, method, fallback=None)
    assert res.converged, res.message
    assert_meets(system, res.B, threshold(system))


def test_a_short_cg_solve_is_confirmed_once_at_the_end():
    """Within its first iterations the updated residual is not refreshed in float64 at
    1000-fold less (a restart of CG's directions just before it ends): the one float64
    product is the final confirmation. Longer solves are still refreshed."""
    system = SOLVER_CASES["rho 0.9 (colour)"][0]()
    res = solve(system, "cg", tol=1e-4)
    assert res.converged
    assert [h["iteration"] for h in res.history if "max_rA_exact" in h] == [res.iterations]
    res = solve(system, "cg", tol=1e-6)
    checks = [h["iteration"] for h in res.history if "max_rA_exact" in h]
    assert res.converged and len(checks) == 2 and checks[-1] == res.iterations
