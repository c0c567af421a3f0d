"""Choosing the estimator and the storage, and the memory check made before either runs."""

from __future__ import annotations

import os

from .. import skydirs
from ..sparse import padded_copy_bytes
from . import quadrature
from .reciprocity import RECIPROCITY_BLOCK
from .shooting import BATCH_RAYS, BYTES_PER_RAY, SAMPLER_BYTES_PER_RAY

# Below this many patches dense storage is always chosen (16 MB at float32).
_SMALL_N = 2048
# "auto" uses quadrature while its visibility rays, (Gauss points)^2 at most, stay
# below this (about a second here, see the docs).
_QUADRATURE_MAX_RAYS = 1 << 22
# Bytes per stored CSR entry while it is built (the rows' arrays, 8, and the batch
# parts still in flight; counted as 16),
# and while reciprocity transposes and adds (COO keys, sort order, two copies: the
# peak measured with tracemalloc on 18 432 patches x 256 rays was 154 bytes per entry).
_CSR_BUILD_BYTES, _CSR_RECIPROCITY_BYTES = 16, 160


class FormFactorMemoryError(MemoryError):
    """The form factors would not fit the memory budget (the message says what to change)."""


def choose_estimator(patches, estimator="auto"):
    """(estimator, reason): ``"auto"`` is quadrature while its visibility rays, at most
    (Gauss points per triangle)^2, stay under 2^22, shooting beyond."""
    if estimator == "auto":
        rays = (quadrature.DEFAULT_RULE * len(patches.triangles)) ** 2
        estimator = "quadrature" if rays <= _QUADRATURE_MAX_RAYS else "shooting"
        return estimator, (f"quadrature needs at most {rays} visibility rays "
                           f"({'<=' if estimator == 'quadrature' else '>'} "
                           f"{_QUADRATURE_MAX_RAYS})")
    if estimator in ("shooting", "quadrature"):
        return estimator, "requested"
    raise ValueError(f"estimator must be 'auto', 'shooting' or 'quadrature', not {estimator!r}")


def estimate_bytes(n, rays_per_patch, *, estimator="shooting", storage="dense",
                   reciprocity=False, threads=None):
    """Peak bytes a form-factor computation is expected to use (an upper bound for CSR).

    For CSR storage this includes the padded copy its first product builds
    (``sparse.padded_copy_bytes``), which the solve keeps beside the matrix.
    """
    threads = threads or os.cpu_count() or 1
    if estimator == "quadrature":
        return 12 * n * n + quadrature.working_bytes()
    # Batches in flight (at most BATCH_RAYS rays each, whatever the rays per patch), the
    # point set all patches share, and the per-column sums of a patch shot in parts.
    work = 2 * threads * BATCH_RAYS * BYTES_PER_RAY + SAMPLER_BYTES_PER_RAY * rays_per_patch
    if rays_per_patch > BATCH_RAYS:
        work += (2 * threads + 1) * 2 * 8 * (n + 3 + skydirs.NBINS)
    if storage == "dense":
        # Reciprocity works in place, block pair by block pair (float64 temporaries).
        extra = 4 * 8 * RECIPROCITY_BLOCK ** 2 if reciprocity else 0
        return 4 * n * n + 4 * n * skydirs.NBINS + work + extra
    # Shooting stores at most one entry per ray, and a row has at most n columns.
    nnz = n * min(rays_per_patch, n) + n * min(rays_per_patch, skydirs.NBINS)
    extra = _CSR_RECIPROCITY_BYTES * n * min(rays_per_patch, n) if reciprocity else 0
    build = _CSR_BUILD_BYTES * nnz + extra + work
    # Once built, the first product adds its padded copy (of F and of the sky bins),
    # kept while the system is solved: not in the matrix's nbytes, so counted here.
    solve = 8 * nnz + padded_copy_bytes(nnz)
    return max(build, solve) + 8 * n


def plan_storage(n, rays_per_patch, *, estimator="shooting", storage="auto",
                 reciprocity=False, memory_budget=2 ** 31):
    """Choose the storage and check the memory budget, before anything is computed.

    Returns
    -------
    (storage, reason, estimated_bytes)

    Raises
    ------
    FormFactorMemoryError
        When no allowed storage fits ``memory_budget``; the message says what to change.
    """
    if storage not in ("auto", "dense", "csr"):
        raise ValueError(f"storage must be 'auto', 'dense' or 'csr', not {storage!r}")
    if estimator == "quadrature" and storage == "csr":
        raise ValueError("quadrature computes every pair: it stores dense only")
    need = {s: estimate_bytes(n, rays_per_patch, estimator=estimator, storage=s,
                              reciprocity=reciprocity) for s in ("dense", "csr")}
    if storage != "auto":
        order, reason = [storage], "requested"
    elif estimator == "quadrature":
        order, reason = ["dense"], "quadrature is dense"
    elif n <= _SMALL_N:
        order, reason = ["dense", "csr"], f"n={n} <= {_SMALL_N}: dense is small"
    elif 8 * min(rays_per_patch, n) < 4 * n / 2:
        # The stored matrix decides (the solvers keep it); the peak is checked below.
        order, reason = ["csr", "dense"], (f"at most {rays_per_patch} entries per row of "
                                           f"{n}: CSR stores under half of dense")
    else:
        order, reason = ["dense", "csr"], "rows may be dense: dense is no larger"
    for s in order:
        if need[s] <= memory_budget:
            if s != order[0]:
                reason = f"{order[0]} would exceed the memory budget"
            return s, reason, need[s]
    raise FormFactorMemoryError(_memory_message(n, rays_per_patch, estimator, order, need,
                                                memory_budget))


def _memory_message(n, N, estimator, tried, need, budget):
    gb = lambda b: f"{b / 2 ** 30:.2f} GB"  # noqa: E731 - local formatting helper
    got = " or ".join(f"{gb(need[s])} with {s} storage" for s in tried)
    points = SAMPLER_BYTES_PER_RAY * N if estimator == "shooting" else 0
    many_rays = points > budget / 2  # the rays per patch alone are too many
    hints = [f"shoot fewer rays per patch (Rays per Patch, --rays: the point set of {N} "
             f"rays alone needs {gb(points)})"] if many_rays else []
    hints.append("use fewer patches (a larger Patch Size, --patch-size, or coarser meshes)")
    if estimator == "quadrature":
        hints.append("use the shooting estimator (it can store the matrix sparse)")
    elif "csr" not in tried:
        hints.append(f"use sparse storage (storage='csr' needs about {gb(need['csr'])})")
    elif not many_rays:
        hints.append("shoot fewer rays per patch (Rays per Patch, --rays: sparse rows hold at "
                     "most one entry per ray)")
    hints.append(f"raise the memory budget (the Memory Budget setting) above "
                 f"{gb(min(need[s] for s in tried))}")
    how = "quadrature" if estimator == "quadrature" else f"shooting, {N} rays per patch"
    return (f"form factors of {n} patches ({how}) need about {got}, more than the "
            f"memory budget of {gb(budget)}: " + "; or ".join(hints) + ".")
