"""NumPy and OpenCV on their portable code paths, so that the same inputs give the same pixels on every x86-64 CPU.

Both libraries pick SIMD kernels (SSE4, AVX2, AVX-512; OpenCV also Intel IPP) at run time by what
the CPU offers, and several of them round floating-point work differently: NumPy's float32 sine and
cosine, OpenCV's float Gaussian, HSV → RGB, separable and DFT filters (the DFT filters also split
their work by thread count). Pointer-Synth images rendered on two machines would then differ in a
few pixels, and the dataset's content hash with them. The generator therefore renders in worker
processes started with NumPy's dispatch limited to its baseline (`numpy_baseline_env`) that run
OpenCV's baseline code on one thread (`use_portable_opencv`); on the 2-core AMD EPYC of session 11
rendering 200 images took about 4 % longer (README, "Pointer-Synth").
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Iterator

import cv2

# NumPy's dispatchable x86 features under the names of NumPy 2.0–2.3 and of 2.4 on; a name the CPU or
# the NumPy build does not know is ignored, one in its baseline stays on (the same everywhere).
NUMPY_DISABLED_FEATURES = ("SSSE3 SSE41 POPCNT SSE42 AVX F16C FMA3 AVX2 AVX512F AVX512CD AVX512_KNL AVX512_KNM "
                           "AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR X86_V3 X86_V4")


def use_portable_opencv() -> None:
    """For the rest of this process: OpenCV without CPU-specific optimisations (SIMD dispatch, IPP), one thread."""
    cv2.setUseOptimized(False)
    cv2.setNumThreads(1)


@contextmanager
def portable_opencv() -> Iterator[None]:
    """`use_portable_opencv` inside the block only, then the previous settings.

    The settings are process-wide: enter it once around a pool of threads, never from the threads.
    """
    was_optimized, was_threads = cv2.useOptimized(), cv2.getNumThreads()
    use_portable_opencv()
    try:
        yield
    finally:
        cv2.setNumThreads(was_threads)
        cv2.setUseOptimized(was_optimized)


@contextmanager
def numpy_baseline_env() -> Iterator[None]:
    """Processes started inside the block import NumPy with its SIMD dispatch off (`NPY_DISABLE_CPU_FEATURES`).

    NumPy reads the variable once, at import, so this only affects new (spawned) processes.
    """
    key = "NPY_DISABLE_CPU_FEATURES"
    before = os.environ.get(key)
    os.environ[key] = NUMPY_DISABLED_FEATURES
    try:
        yield
    finally:
        if before is None:
            del os.environ[key]
        else:
            os.environ[key] = before
