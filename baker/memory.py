"""Resident memory of this process: now, and at its peak since a reset (Linux).

What a bake needs is measured as the peak resident memory it adds: freed
memory is handed back to the system first (``gc``, glibc's ``malloc_trim``),
or memory an earlier bake freed but the allocator kept would be reused
unseen; then the peak (``VmHWM``) is reset (``/proc/self/clear_refs``) and
read after the bake.  Where the system cannot say, the functions return None.
"""

from __future__ import annotations

import ctypes
import gc


def reset_peak() -> int | None:
    """Hand freed memory back, reset the peak to the resident memory now, and return
    that, in bytes."""
    gc.collect()
    try:
        ctypes.CDLL(None).malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass
    try:
        with open("/proc/self/clear_refs", "w") as refs:
            refs.write("5")
        return _status_bytes("VmRSS")
    except OSError:
        return None


def peak_since_reset() -> int | None:
    """Peak resident memory since :func:`reset_peak`, bytes."""
    try:
        return _status_bytes("VmHWM")
    except OSError:
        return None


def added_peak_mb(before: int | None) -> float | None:
    """MiB the peak since :func:`reset_peak` (which returned ``before``) lies above it."""
    peak = peak_since_reset()
    if before is None or peak is None:
        return None
    return max(0.0, (peak - before) / 2**20)


def _status_bytes(field: str) -> int | None:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    return None
