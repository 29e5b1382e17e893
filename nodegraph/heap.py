"""The C heap kept for reuse: freed memory stays with the process instead of going back
to the kernel, to be faulted in again a millisecond later.

A solve makes and frees the same few-hundred-kB numpy temporaries dozens of times (a
keyframe batch's normal equations: 18 keys x 59 x 59 doubles is 0.5 MB). glibc's malloc
serves blocks over its mmap threshold (128 kB, raised as such blocks are freed) with a
fresh mapping, and trims the heap's free top once it passes twice that: either way the
next temporary's pages are new to the process, and each costs a page fault (~4 us here;
~600 a short clip's fit, ~700 more through the graph: 3-4 ms of a 60 ms evaluation). With
fixed thresholds (32 MB each) blocks up to 32 MB come from the heap and up to 32 MB of
freed top is kept: the same allocations, served from pages the process already has.
Bigger blocks (a 10,000-key clip's arrays) are still their own mappings, given back when
freed. Nothing computed changes; only where the memory comes from."""

from __future__ import annotations

import ctypes
import os
import platform
from functools import cache

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)
KEEP_BYTES = 32 * 1024 * 1024  # glibc's ceiling for the mmap threshold on 64-bit


@cache
def keep_freed_memory() -> bool:
    """Set glibc's trim and mmap thresholds to KEEP_BYTES, once per process; whether they
    were set. Not on other C libraries, and not when the environment already tunes malloc
    (MALLOC_*_ variables: the user's choice stands)."""
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    if any(k.startswith("MALLOC_") for k in os.environ):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # pragma: no cover - a glibc without mallopt
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, KEEP_BYTES)) & bool(
        mallopt(M_TRIM_THRESHOLD, KEEP_BYTES))
