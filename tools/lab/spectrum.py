"""Eigenvalues of G = I - diag(rho) F, and the bounds the iterative methods rely on.

By reciprocity (A_i F_ij = A_j F_ji) G is similar to the symmetric matrix

    S = D^{1/2} G D^{-1/2},   D = diag(A / rho),
    S_ij = delta_ij - sqrt(rho_i rho_j) A_i F_ij / sqrt(A_i A_j)

so its eigenvalues are real and ``numpy.linalg.eigvalsh`` finds them all (n ~ 1000 in
a fraction of a second). Estimated form factors are reciprocal only up to their noise:
S = S_sym + K with K skew, and by Bauer-Fike every eigenvalue of G lies within
||K||_2 of the spectrum of S_sym; ``analyse`` reports that distance.

Patches with rho = 0 have unit rows in G (B_i = E_i): they contribute eigenvalue 1
and are left out of S. Every function takes one colour channel: rho of shape (n,).
"""

from __future__ import annotations

import numpy as np


def _dense(F):
    """(n, n) float64 array of a ``core.matrix`` matrix, FormFactors or ndarray."""
    F = getattr(F, "matrix", F)
    return np.asarray(F.to_dense() if hasattr(F, "to_dense") else F, dtype=np.float64)


def system_matrix(F, rho):
    """G = I - diag(rho) F as a dense float64 array."""
    F = _dense(F)
    return np.eye(len(F)) - np.asarray(rho, dtype=np.float64)[:, None] * F


def symmetrized(F, rho, area):
    """The symmetric matrix similar to G on the patches with rho > 0.

    Parameters
    ----------
    F : (n, n) form factors (ndarray or ``core.matrix`` interface)
    rho : (n,) float
    area : (n,) float

    Returns
    -------
    S_sym : (m, m) float64
        Symmetric part of D^{1/2} G D^{-1/2}, m = number of patches with rho > 0.
    skew : float
        ||K||_2 of the skew part: how far reciprocity fails in the estimate, and the
        Bauer-Fike bound on the distance of G's eigenvalues from S_sym's.
    """
    rho = np.asarray(rho, dtype=np.float64)
    keep = rho > 0
    F = _dense(F)[np.ix_(keep, keep)]
    r, a = rho[keep], np.asarray(area, dtype=np.float64)[keep]
    s = np.sqrt(r / a)
    # D^{1/2} diag(rho) F D^{-1/2} = diag(sqrt(rho A)) F diag(sqrt(rho / A)).
    M = (np.sqrt(r * a)[:, None] * F) * s[None, :]
    K = 0.5 * (M - M.T)
    S = np.eye(len(M)) - 0.5 * (M + M.T)
    skew = float(np.linalg.norm(K, 2)) if len(K) else 0.0
    return S, skew


def eigenvalues(F, rho, area):
    """All n eigenvalues of G, ascending (those of S_sym, and 1 for each rho = 0 patch)."""
    return _spectrum(F, rho, area)[0]


def _spectrum(F, rho, area):
    S, skew = symmetrized(F, rho, area)
    ones = np.ones(int(np.count_nonzero(np.asarray(rho) <= 0)))
    return np.sort(np.concatenate([np.linalg.eigvalsh(S), ones])), skew


def gerschgorin(F, rho):
    """Gerschgorin intervals of G from its rows and from its columns.

    Disc i is centred at 1 - rho_i F_ii; its radius is rho_i sum_{j != i} |F_ij| (rows)
    or sum_{j != i} rho_j |F_ji| (columns). Eigenvalues lie in both unions.

    Returns
    -------
    dict
        ``rows`` and ``columns`` as [lo, hi], and ``both``: their intersection.
    """
    G = system_matrix(F, rho)
    centre = np.diagonal(G).copy()
    off = np.abs(G)
    np.fill_diagonal(off, 0.0)
    rows = [float(np.min(centre - off.sum(axis=1))), float(np.max(centre + off.sum(axis=1)))]
    cols = [float(np.min(centre - off.sum(axis=0))), float(np.max(centre + off.sum(axis=0)))]
    return {"rows": rows, "columns": cols,
            "both": [max(rows[0], cols[0]), min(rows[1], cols[1])]}


def density(F, rho):
    """Nonzeros of G over n^2 (zeros: occlusion, coplanar patches, rho = 0)."""
    G = system_matrix(F, rho)
    return float(np.count_nonzero(G)) / max(1, G.size)


def histogram(eigs, bins=40):
    """Spectral density: bin centres and the fraction of eigenvalues per unit length."""
    counts, edges = np.histogram(eigs, bins=bins)
    width = np.diff(edges)
    return 0.5 * (edges[:-1] + edges[1:]), counts / (len(eigs) * np.where(width > 0, width, 1.0))


def analyse(F, rho, area):
    """Everything the report says about G's spectrum, for one channel.

    Returns
    -------
    dict
        ``n``, ``density``, ``rho_avg``, ``rho_max``, ``lambda_min``, ``lambda_max``,
        ``condition`` (lambda_max / lambda_min, G's condition in the D-norm),
        ``gerschgorin`` (see ``gerschgorin``), ``rho_avg_bounds`` (the report's working
        estimate [1 - rho_avg, 1 + rho_avg]), ``rho_max_bounds``, ``skew`` (see
        ``symmetrized``) and ``eigenvalues`` (ascending, as a list).
    """
    rho = np.asarray(rho, dtype=np.float64)
    area = np.asarray(area, dtype=np.float64)
    eigs, skew = _spectrum(F, rho, area)
    rho_avg = float(area @ rho / area.sum())
    rho_max = float(rho.max())
    return {"n": len(rho), "density": density(F, rho), "rho_avg": rho_avg, "rho_max": rho_max,
            "lambda_min": float(eigs[0]), "lambda_max": float(eigs[-1]),
            "condition": float(eigs[-1] / eigs[0]),
            "gerschgorin": gerschgorin(F, rho),
            "rho_avg_bounds": [1 - rho_avg, 1 + rho_avg],
            "rho_max_bounds": [1 - rho_max, 1 + rho_max],
            "skew": skew, "eigenvalues": eigs.tolist()}


def _reciprocal_part(F, area):
    """Symmetric part of A^{1/2} F A^{-1/2}: S = I - diag(sqrt rho) W diag(sqrt rho)."""
    s = np.sqrt(np.asarray(area, dtype=np.float64))
    W = s[:, None] * _dense(F) / s[None, :]
    return 0.5 * (W + W.T)


def _extreme_pairs(W, rho, steps=80):
    """The extreme eigenpairs of M = diag(sqrt rho) W diag(sqrt rho) by Lanczos.

    Lanczos finds the ends of a spectrum first; with full reorthogonalisation (twice)
    80 steps give them to about 1e-9 at n ~ 1000, for 80 mat-vecs instead of a full
    ``numpy.linalg.eigh``. The start is fixed, so the fit is deterministic.

    Returns
    -------
    (sigma_max, v_max), (sigma_min, v_min)
        Ritz values and unit Ritz vectors; lambda_min(G) = 1 - sigma_max and
        lambda_max(G) = 1 - sigma_min.
    """
    d = np.sqrt(rho)
    M = d[:, None] * W * d[None, :]
    n = len(M)
    k = min(n, steps)
    Q = np.zeros((n, k))
    q = np.random.default_rng(0).standard_normal(n)
    Q[:, 0] = q / np.linalg.norm(q)
    T = np.zeros((k, k))
    for j in range(k):
        v = M @ Q[:, j]
        T[j, j] = Q[:, j] @ v
        for _ in range(2):
            v -= Q[:, :j + 1] @ (Q[:, :j + 1].T @ v)
        if j + 1 < k:
            beta = np.linalg.norm(v)
            if beta < 1e-12:
                k = j + 1
                break
            T[j, j + 1] = T[j + 1, j] = beta
            Q[:, j + 1] = v / beta
    w, Y = np.linalg.eigh(T[:k, :k])
    return (w[-1], Q[:, :k] @ Y[:, -1]), (w[0], Q[:, :k] @ Y[:, 0])


def onto_mean(r, weight, mean, lo=0.0, top=0.99):
    """The nearest r' to r (in the ``weight`` norm) with lo <= r' <= top and
    weight . r' / sum(weight) = mean: r' = clip(r - tau, lo, top) for one shift tau.

    Raises ValueError if no values in [lo, top] have that mean.
    """
    r, weight = np.asarray(r, dtype=np.float64), np.asarray(weight, dtype=np.float64)
    total = mean * weight.sum()
    if not lo * weight.sum() <= total <= top * weight.sum():
        raise ValueError(f"no values in [{lo}, {top}] have the mean {mean}")
    a, b = float(np.min(r - top)), float(np.max(r - lo))       # mean(a) >= total >= mean(b)
    for _ in range(60):
        tau = 0.5 * (a + b)
        if np.clip(r - tau, lo, top) @ weight > total:
            a = tau
        else:
            b = tau
    # Bisection finds which values are clipped; the shift of the others is then exact.
    out = np.clip(r - 0.5 * (a + b), lo, top)
    free = (out > lo) & (out < top)
    if free.any():
        fixed = out[~free] @ weight[~free]
        out[free] = r[free] - (r[free] @ weight[free] + fixed - total) / weight[free].sum()
    return np.clip(out, lo, top)


def fit_reflectances(F, area, surface, rho_avg, target, *, mean_weight=None, lo=0.01,
                     top=0.99, starts=8, iterations=150, seed=0, start=None):
    """One grey rho per surface that keeps rho_avg and comes closest to given extremes.

    Minimises (lambda_min / t_min - 1)^2 + (lambda_max / t_max - 1)^2 over one rho per
    surface name, with the mean (area-weighted unless ``mean_weight``) held at ``rho_avg``
    and every rho in [lo, top] (lo > 0 keeps every row of G, so the density of G is that
    of F). Projected gradient descent with backtracking, from each "one dark surface"
    start (every other surface at ``top``, that one solved for rho_avg: absorption in one
    place, which lowers lambda_min most) and from ``starts`` seeded random ones. The
    gradient is exact: for an eigenpair (sigma, v) of M = diag(sqrt rho) W diag(sqrt rho),
    d sigma / d rho_i = (W u)_i^2 / sigma with u = sqrt(rho) v.

    Parameters
    ----------
    F : (n, n) form factors
    area : (n,) float
    surface : (n,) str
        The surface each patch belongs to; one rho is fitted per distinct name.
    rho_avg : float
        Mean reflectance to keep.
    target : (float, float)
        The lambda_min and lambda_max to reach.
    mean_weight : (n,) float, optional
        The weights of that mean: ``area`` (the default) or, e.g., ones for a plain mean
        over patches.
    start : (n,) float, optional
        One rho per patch to descend from (put on the mean first) instead of the
        default starts, e.g. a fit over coarser surfaces when each patch is a surface.

    Returns
    -------
    dict
        ``rho`` (surface -> value), ``lambda_min``, ``lambda_max`` (of the fitted rho, by
        ``numpy.linalg.eigvalsh``), ``errors`` (relative, of each), ``error`` (the larger
        in magnitude), ``evaluations`` and ``starts`` (how many descents ran).
    """
    surface = np.asarray(surface)
    names = sorted(set(surface.tolist()))
    member = np.array([surface == s for s in names], dtype=np.float64)     # (k, n)
    area = np.asarray(area, dtype=np.float64)
    mean_weight = area if mean_weight is None else np.asarray(mean_weight, np.float64)
    if mean_weight.shape != area.shape or np.any(mean_weight <= 0):
        raise ValueError(f"mean_weight must be {len(area)} weights > 0, one per patch")
    weight = member @ mean_weight
    if not lo < rho_avg < top:
        raise ValueError(f"rho_avg must lie in ({lo}, {top}), not {rho_avg}")
    t = np.asarray(target, dtype=np.float64)
    if not (t[0] > 0 and t[1] > t[0]):
        raise ValueError(f"target must be (lambda_min, lambda_max) with 0 < min < max, "
                         f"not {tuple(target)}")
    W = _reciprocal_part(F, area)
    count = [0]

    def evaluate(r):
        count[0] += 1
        (s_hi, v_hi), (s_lo, v_lo) = _extreme_pairs(W, r @ member)
        lam = np.array([1.0 - s_hi, 1.0 - s_lo])
        res = lam / t - 1.0
        d = np.sqrt(r @ member)
        # d lambda / d rho_i = -(W u)_i^2 / sigma for each end of the spectrum.
        dlam = [-(W @ (d * v)) ** 2 / s for s, v in ((s_hi, v_hi), (s_lo, v_lo))]
        grad = member @ (2 * res[0] / t[0] * dlam[0] + 2 * res[1] / t[1] * dlam[1])
        return float(res @ res), grad

    def descend(r):
        f, g = evaluate(r)
        step = float(weight.sum())
        for _ in range(iterations):
            while True:
                trial = onto_mean(r - step * g / weight, weight, rho_avg, lo, top)
                if np.max(np.abs(trial - r)) < 1e-7:
                    return f, r
                ft, gt = evaluate(trial)
                if ft < f - 1e-4 * (g @ (r - trial)):
                    break
                step /= 4
            r, f, g = trial, ft, gt
            step *= 2
            if f < 1e-10:
                break
        return f, r

    if start is not None:
        start = np.asarray(start, dtype=np.float64)
        if start.shape != area.shape:
            raise ValueError(f"start must hold one rho per patch ({len(area)})")
        # Each surface starts at the (weighted) mean of its patches' values.
        first = [onto_mean(member @ (start * mean_weight) / weight, weight, rho_avg, lo, top)]
    else:
        first = []
        for k in range(len(names)):
            dark = np.full(len(names), top)
            dark[k] = (rho_avg * weight.sum() - top * (weight.sum() - weight[k])) / weight[k]
            if lo <= dark[k] <= top:
                first.append(dark)
        rng = np.random.default_rng(seed)
        first += [onto_mean(rng.uniform(lo, top, len(names)), weight, rho_avg, lo, top)
                  for _ in range(starts)]
    _, best = min((descend(r) for r in first), key=lambda fr: fr[0])
    eigs = eigenvalues(F, best @ member, area)
    lam = np.array([eigs[0], eigs[-1]])
    errors = lam / t - 1.0
    return {"rho": {s: float(v) for s, v in zip(names, best)},
            "lambda_min": float(lam[0]), "lambda_max": float(lam[1]),
            "errors": errors.tolist(), "error": float(errors[np.argmax(np.abs(errors))]),
            "evaluations": count[0], "starts": len(first)}
