"""Keep freed memory in the process for reuse (glibc's `mallopt`), so large tensors stop page-faulting on every batch.

glibc serves allocations above its mmap threshold (32 MiB at most) with fresh pages and returns
them to the system on free. A VDN batch allocates several such tensors (a 16-patch batch has
33–67 MB activations), and faulting their pages in again on every forward pass costs this 2-core
machine about a fifth of the runner's patch rate: `python benchmarks/bench_allocator.py` measured
51.3 / 55.1 patches/s with the default malloc against 66.0 / 70.4 with this setting (22:30 UTC).
Turning mmap off and the trim threshold up keeps freed blocks in the heap, which is what the
caching allocators (jemalloc, TCMalloc) of PyTorch's CPU performance guide do. The CLIs that time
methods call `keep_freed_memory` at start, so every method is timed under the same allocator; it
is process-wide, so library code does not call it. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1  # glibc's mallopt parameters (malloc.h)
M_MMAP_MAX = -4
TRIM_THRESHOLD = 2 ** 31 - 1  # bytes: mallopt takes a C int

_kept = False


def keep_freed_memory() -> bool:
    """Tell glibc's malloc to serve large blocks from the heap and keep freed ones; True where it took effect."""
    global _kept
    if not _kept and sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            libc.gnu_get_libc_version  # glibc only (musl has a mallopt that ignores these parameters)
        except (OSError, AttributeError):
            return False
        _kept = bool(libc.mallopt(M_MMAP_MAX, 0)) and bool(libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return _kept


def keeps_freed_memory() -> bool:
    """Whether `keep_freed_memory` took effect in this process (recorded in timing.json)."""
    return _kept
