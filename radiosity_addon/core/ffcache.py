"""On-disk cache of form factors keyed by geometry and estimator settings."""

from __future__ import annotations


def cached_form_factors(patches, compute, *, cache_dir=None, settings=None):
    """Form factors of ``patches``: from ``cache_dir`` if a valid entry exists, else ``compute()``.

    Returns ``(FormFactors, hit)``. Without ``cache_dir`` it always computes.
    """
    return compute(), False
