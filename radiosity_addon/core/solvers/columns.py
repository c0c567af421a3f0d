"""Solve fewer columns: those proportional to another with the same reflectivity.

Within a group of columns sharing one rho vector, B is linear in E, so a column
E_j = s E_k has B_j = s B_k. Grey albedos with one light colour (or frames that only
scale a light) thus cost one column, from a start in the same proportions too.
Representatives are taken in decreasing max |E A|, so |s| <= 1 and the scaled columns
meet any tolerance their representative meets, in both tolerance modes.
"""

from __future__ import annotations

import numpy as np

# Relative tolerance of the proportionality test (float64 round-off of E_j = s E_k).
_PROPORTIONAL = 1e-12
# Relative rounding allowed in the Gram pre-test (far above n eps for any n solved).
_GRAM_SLACK = 1e-8


def reduce_columns(system):
    """Representative columns and the (m, c) matrix S with B = B_rep @ S."""
    c = system.channels
    power = np.abs(system.E * system.area[:, None]).max(axis=0)
    reps, S = [], np.zeros((c, c))
    for cols, _ in system.rho_groups():
        E = system.E[:, cols]
        maybe = _maybe_proportional(E)
        where = {j: i for i, j in enumerate(cols)}
        mine = []
        for j in sorted(cols, key=lambda j: -power[j]):
            e = system.E[:, j]
            for k in mine:
                if not maybe[where[j], where[k]]:
                    continue
                ek = system.E[:, k]
                s = (e @ ek) / (ek @ ek) if ek.any() else 0.0
                if np.abs(e - s * ek).max() <= _PROPORTIONAL * np.abs(e).max():
                    S[len(reps) - len(mine) + mine.index(k), j] = s
                    break
            else:
                mine.append(j)
                reps.append(j)
                S[len(reps) - 1, j] = 1.0
    return np.array(reps), S[:len(reps)]


def follows(x, reps, S):
    """Whether the columns of ``x`` (n, c) are those of ``x[:, reps]`` scaled by ``S``,
    as ``reduce_columns`` found the columns of E to be (a start for the reduced solve)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, S.shape[1])
    return bool(np.abs(x[:, reps] @ S - x).max() <= _PROPORTIONAL * np.abs(x).max())


def _maybe_proportional(E):
    """(g, g) bool: False where column j of E (n, g) cannot pass the test against
    column k, from one Gram matrix instead of a pass over the rows per pair.

    Passing needs |e_j - s e_k| <= _PROPORTIONAL max |e_j| in every row, so the
    least-squares residual e_j.e_j - (e_j.e_k)^2 / e_k.e_k is at most n times its
    square; the slack covers the rounding of the Gram entries (about n eps of
    e_j.e_j at worst) and the cancellation.
    """
    n = len(E)
    gram = E.T @ E
    own = np.diag(gram)
    with np.errstate(divide="ignore", invalid="ignore"):
        residual = own[:, None] - gram ** 2 / own[None, :]
    bound = (n * (_PROPORTIONAL * np.abs(E).max(axis=0)) ** 2)[:, None] \
        + _GRAM_SLACK * own[:, None]
    return ~(residual > bound) | (own[None, :] == 0)
