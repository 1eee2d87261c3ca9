"""Keep freed memory in the process, so that a training step does not fault its pages in again.

A DMMGAN training step makes and frees tensors of a few megabytes hundreds of times (the
multimodal pseudo futures, ``(B, 2K, T, P)``, and their differences, squares and gradients).
glibc's ``malloc`` serves blocks that large with ``mmap`` and gives them back to the system
when they are freed, so the next step's tensor of the same size is new memory and every one of
its pages faults on first touch. Raising glibc's ``mmap`` threshold to its maximum and its trim
threshold far above a step's use keeps those blocks in the heap for reuse: a step of the row's
config took 0.38 s instead of 0.43 s (one thread, batch 32, ``benchmarks/step_profile.py``).

:func:`keep_freed_memory` does that through ``mallopt``; it is a no-op where the C library is
not glibc (macOS, musl, Windows). It changes nothing that is computed.
"""

from __future__ import annotations

import ctypes
import ctypes.util

# glibc's mallopt parameters (malloc.h) and the largest mmap threshold it accepts on 64-bit.
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD_MAX = 32 * 1024 * 1024
TRIM_THRESHOLD = 1024 * 1024 * 1024


def keep_freed_memory() -> bool:
    """Ask glibc to keep freed blocks of up to 32 MB for reuse and to give the heap back to the
    system only above 1 GB free. True if the C library took both settings."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_MAX)) and bool(
        mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
