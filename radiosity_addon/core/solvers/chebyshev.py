"""Chebyshev iteration, with the report's spectrum bounds or bounds from Lanczos.

The eigenvalues of G are real (G is similar to a symmetric matrix by reciprocity).
For bounds [a, b] the iteration converges for every eigenvalue in (0, a + b) and
diverges if the largest one is underestimated beyond that; divergence is detected
(the residual is recomputed from B every iteration) and, by default, Gauss-Seidel
takes over from the best iterate.
"""

from __future__ import annotations

import numpy as np

from .base import Residual, solver

# Chebyshev residuals oscillate within a modest factor; 1e3 above the best is divergence.
_DIVERGE = 1e3
# Highest rho_avg used for the interreflection factor R = 1 / (1 - rho_avg).
_RHO_CAP = 1.0 - 1e-6


def ambient_start(system):
    """B0 = E + rho * Ambient0, Ambient0 = R / sum A * sum E_i A_i (PAPER.md §3)."""
    rho_avg = np.minimum(system.rho_avg(), _RHO_CAP)
    ambient = (system.area @ system.E) / (system.area.sum() * (1.0 - rho_avg))
    return system.E + system.rho * ambient


def iterate(system, mon, B, a, b):
    """Chebyshev iteration from B for per-column spectrum bounds a < b."""
    a, b = np.broadcast_to(a, (system.channels,)), np.broadcast_to(b, (system.channels,))
    gamma = 2.0 / (a + b)
    inv_mu2 = ((b - a) / (b + a)) ** 2  # 1 / mu^2, finite when a == b
    residual = Residual(system, B)
    r, D, w, steps = residual.r, None, 2.0, 0
    while not mon.done(B, r, steps, exact=False):
        if mon.restart is not None:
            residual.rebase(B, mon.restart)
            r = mon.restart
        if D is None:
            D = gamma * r
        else:
            w = 1.0 / (1.0 - w * inv_mu2 / 4.0)
            D = w * gamma * r + (w - 1.0) * D
        B = B + D
        r = residual(B)
        steps += system.n
    return mon.result(B)


@solver("chebyshev", fallback="gauss_seidel", diverge=_DIVERGE)
def solve_chebyshev(system, mon, x0, bounds=None):
    """Chebyshev with [1 - rho_avg, 1 + rho_avg] (or ``bounds=(a, b)``), ambient start."""
    if bounds is None:
        rho_avg = np.minimum(system.rho_avg(), _RHO_CAP)
        a, b = 1.0 - rho_avg, 1.0 + rho_avg
    else:
        a, b = (np.asarray(v, dtype=np.float64) for v in bounds)
        if not (0 < a).all() or not (a <= b).all():
            raise ValueError(f"Chebyshev bounds need 0 < a <= b, got {bounds}")
    B = ambient_start(system) if x0 is None else np.array(x0, dtype=np.float64)
    return iterate(system, mon, B, a, b)


def lanczos_bounds(system, steps=16, seed=0):
    """Per-column estimates (a, b) of the extreme eigenvalues of G.

    Lanczos on S = D^1/2 G D^-1/2 (D = A / rho), symmetric by reciprocity and with G's
    spectrum, run for every column at once; patches with rho = 0 (eigenvalue 1) are
    left out. Each end is widened by its Ritz residual |beta_k y_k|; b is capped by
    Gerschgorin's 1 + max rho_i s_i and a kept above 0.
    """
    n, c = system.n, system.channels
    active = system.rho > 0
    Dh = np.sqrt(np.where(active, system.area[:, None] / np.where(active, system.rho, 1.0),
                          0.0))
    Dh_inv = np.divide(1.0, Dh, out=np.zeros_like(Dh), where=Dh > 0)
    k = max(1, min(steps, n))
    V = np.zeros((k + 1, n, c))
    alpha, beta = np.zeros((k, c)), np.zeros((k, c))
    v = np.random.default_rng(seed).random((n, c)) * active
    V[0] = v / np.maximum(np.linalg.norm(v, axis=0), 1e-300)
    for j in range(k):
        w = Dh * system.apply(Dh_inv * V[j])
        alpha[j] = np.einsum("ij,ij->j", w, V[j])
        # Full reorthogonalisation: cheap for k ~ 16 and keeps the Ritz values clean.
        w -= np.einsum("kj,kij->ij", np.einsum("kij,ij->kj", V[:j + 1], w), V[:j + 1])
        beta[j] = np.linalg.norm(w, axis=0)
        V[j + 1] = w / np.maximum(beta[j], 1e-300)
    gersh = 1.0 + (system.rho * system.row_sums()[:, None]).max(axis=0)
    a, b = np.ones(c), np.ones(c)
    for col in np.flatnonzero(active.any(axis=0)):
        # Stop at an invariant subspace (beta ~ 0): its Ritz values are exact.
        small = np.flatnonzero(beta[:, col] <= 1e-10 * np.abs(alpha[:, col]).max())
        m = small[0] + 1 if len(small) else k
        T = (np.diag(alpha[:m, col]) + np.diag(beta[:m - 1, col], 1)
             + np.diag(beta[:m - 1, col], -1))
        theta, Y = np.linalg.eigh(T)
        err = 0 * theta if len(small) else np.abs(beta[m - 1, col] * Y[-1])
        a[col] = max(theta[0] - err[0], 0.5 * theta[0], 1e-12)
        b[col] = min(theta[-1] + err[-1], gersh[col])
    return a, np.maximum(a, b)


@solver("chebyshev_est", fallback="gauss_seidel", diverge=_DIVERGE)
def solve_chebyshev_est(system, mon, x0, lanczos_steps=16):
    """Chebyshev with bounds from ``lanczos_steps`` Lanczos steps, ambient start."""
    a, b = lanczos_bounds(system, lanczos_steps)
    B = ambient_start(system) if x0 is None else np.array(x0, dtype=np.float64)
    return iterate(system, mon, B, a, b)
