"""Resident memory of this process, for the benchmarks (Linux's ``/proc``; None
elsewhere)."""

from __future__ import annotations

import ctypes
import gc


def status_bytes(key):
    """A ``/proc/self/status`` figure (``"VmRSS:"``, ``"VmHWM:"``) in bytes, or None."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) * 1024 for line in f if line.startswith(key))
    except (OSError, StopIteration):
        return None


def reset_peak():
    """Reset the process's peak resident memory to what it holds now (Linux's
    ``clear_refs``), so that each bake's own peak can be read in one process; returns
    the resident bytes now (None where that cannot be done). The C allocator first
    gives back the memory it keeps free (glibc's ``malloc_trim``): else a bake could
    reuse pages an earlier one left resident, and its peak would not show them."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        return None
    return status_bytes("VmRSS:")


def peak_bytes():
    """The peak resident bytes since ``reset_peak`` (or since the process began)."""
    return status_bytes("VmHWM:")
