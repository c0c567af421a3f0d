"""On-disk cache of form factors keyed by geometry and estimator settings.

Form factors depend on the triangles (positions, connectivity, grouping into patches)
and on how they were estimated (estimator, rays, seed, storage, ...), never on
materials or lights: re-solving after a material or light change reuses them.

One entry is one ``.npz`` file named by the key, a SHA-256 of the vertices, triangles,
tri_patch and the settings dict; the key is stored inside too and checked on load, so
an entry is never reused for other geometry or settings. Entries are written to a
temporary file in the same directory and renamed into place (``os.replace`` is atomic
on POSIX and Windows), so processes sharing one cache directory (farm chunks) see
either no entry or a whole one (``atomic.write_npz``). An unreadable entry counts as
a miss and is rewritten.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import zipfile

import numpy as np

from .atomic import pack_json, unpack_json, write_npz
from .formfactors import FormFactors
from .matrix import DenseMatrix
from .sparse import CSRMatrix

# Bumped whenever the file layout or the meaning of a stored field changes.
FORMAT_VERSION = 2


def cache_key(patches, settings) -> str:
    """Hex SHA-256 of the geometry of ``patches`` and the ``settings`` dict."""
    h = hashlib.sha256(f"radiosity-ff-v{FORMAT_VERSION}".encode())
    for name, dtype in (("vertices", np.float64), ("triangles", np.int64),
                        ("tri_patch", np.int64)):
        a = np.ascontiguousarray(getattr(patches, name), dtype=dtype)
        h.update(f"{name}{a.shape}".encode())
        h.update(a.tobytes())
    h.update(json.dumps(settings, sort_keys=True, default=str).encode())
    return h.hexdigest()


def cache_path(cache_dir, patches, settings) -> str:
    """File that holds (or would hold) the entry of ``patches`` and ``settings``."""
    return os.path.join(os.fspath(cache_dir), f"ff-{cache_key(patches, settings)[:40]}.npz")


def cached_form_factors(patches, compute, *, cache_dir=None, settings=None):
    """Form factors of ``patches``: from ``cache_dir`` if a valid entry exists, else ``compute()``.

    Parameters
    ----------
    patches : PatchSet
    compute : callable() -> FormFactors
        Called on a miss; its result is stored before it is returned.
    cache_dir : str or os.PathLike, optional
        Shared cache directory (created if missing). Without it this always computes.
    settings : dict
        Everything the estimate depends on besides the geometry (estimator, rays per
        patch, seed, storage, ...); JSON-serialisable. Required with ``cache_dir``.

    Returns
    -------
    (FormFactors, hit : bool)
    """
    if cache_dir is None:
        return compute(), False
    if settings is None:
        raise ValueError("a form-factor cache needs the estimator settings: without them "
                         "an entry could be reused for another ray count or estimator")
    key = cache_key(patches, settings)
    path = cache_path(cache_dir, patches, settings)
    ff = load(path, key, patches.n)
    if ff is not None:
        return ff, True
    ff = compute()
    save(path, ff, key)
    return ff, False


def save(path, ff, key):
    """Write ``ff`` (a FormFactors) to ``path`` atomically, tagged with ``key``."""
    arrays, meta = {}, {"key": key, "version": FORMAT_VERSION, "fields": {}}
    for f in dataclasses.fields(ff):
        value = getattr(ff, f.name)
        if isinstance(value, DenseMatrix):
            arrays[f"{f.name}.dense"] = value.array
            meta["fields"][f.name] = "dense"
        elif isinstance(value, CSRMatrix):
            arrays[f"{f.name}.indptr"] = value.indptr
            arrays[f"{f.name}.indices"] = value.indices
            arrays[f"{f.name}.data"] = value.data
            arrays[f"{f.name}.shape"] = np.array(value.shape, dtype=np.int64)
            meta["fields"][f.name] = "csr"
        elif isinstance(value, np.ndarray):
            arrays[f"{f.name}.array"] = value
            meta["fields"][f.name] = "array"
        else:
            meta["fields"][f.name] = ["json", value]
    arrays["meta"] = pack_json(meta, default=_json_scalar)
    write_npz(path, arrays)


def load(path, key, n):
    """The FormFactors at ``path`` if it is a whole entry for ``key`` and ``n``, else None."""
    if not os.path.exists(path):
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = unpack_json(z["meta"])
            if meta.get("key") != key or meta.get("version") != FORMAT_VERSION:
                return None
            values = {name: _field(z, name, kind) for name, kind in meta["fields"].items()}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError):
        return None
    try:
        ff = FormFactors(**values)
    except TypeError:  # the FormFactors fields changed since the entry was written
        return None
    return ff if ff.n == n else None


def _field(z, name, kind):
    if kind == "dense":
        return DenseMatrix(z[f"{name}.dense"])
    if kind == "csr":
        return CSRMatrix(z[f"{name}.indptr"], z[f"{name}.indices"], z[f"{name}.data"],
                         tuple(z[f"{name}.shape"]))
    if kind == "array":
        return z[f"{name}.array"]
    return kind[1]


def _json_scalar(value):
    """NumPy scalars in ``stats`` as plain numbers."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot store {type(value).__name__} in the form-factor cache")
