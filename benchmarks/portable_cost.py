"""What Pointer-Synth's portable OpenCV code paths cost: render in one process with them or without, per call.

The generator's workers run OpenCV with `cv2.setUseOptimized(False)` (`pointer10k.portable`) so that the
bytes are the same on every x86-64 CPU. This script renders the same images of a seed in this process
under a chosen setting and prints the milliseconds per image, the ten OpenCV calls that took longest and
a hash of the JPEG bytes (equal hashes: the setting changed no byte). NumPy's SIMD dispatch is switched
off as in the workers (the script runs itself again with `NPY_DISABLE_CPU_FEATURES` set), unless
`--numpy-simd`:

    python benchmarks/portable_cost.py --images 60                 # as the generator renders
    python benchmarks/portable_cost.py --images 60 --optimized     # OpenCV's CPU-specific paths on
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import os
import pstats
import subprocess
import sys
import time


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--images", type=int, default=60)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--optimized", action="store_true", help="cv2.setUseOptimized(True) instead of False")
    parser.add_argument("--numpy-simd", action="store_true", help="leave NumPy's SIMD dispatch on")
    args = parser.parse_args()
    if not args.numpy_simd and "NPY_DISABLE_CPU_FEATURES" not in os.environ:
        from pointer10k.portable import numpy_baseline_env  # NumPy reads the variable at import: run again

        with numpy_baseline_env():
            return subprocess.call([sys.executable, __file__, *sys.argv[1:]])
    import cv2

    from pointer10k.synth.generate import _jobs, select_types
    from pointer10k.synth.render import render_image

    cv2.setUseOptimized(args.optimized)
    cv2.setNumThreads(1)
    types = select_types(None)
    indices = [i for job in _jobs(args.seed, max(args.images, 1), types, False) for i in job[1]][:args.images]
    render_image(args.seed, indices[0], types)  # the camera pipeline and the caches, outside the timing
    digest, profile = hashlib.sha256(), cProfile.Profile()
    start = time.perf_counter()
    profile.enable()
    for i in indices:
        image, label = render_image(args.seed, i, types)
        ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, label.jpeg_quality])
        digest.update(data.tobytes())
    profile.disable()
    per_image = 1000 * (time.perf_counter() - start) / len(indices)
    stats = pstats.Stats(profile).stats
    calls = sorted(((v[2], k[2]) for k, v in stats.items() if k[0] == "~" and k[2].startswith("<") and
                    k[2][1:-1] in dir(cv2)), reverse=True)[:10]
    print(f"OpenCV optimized={args.optimized}, NumPy SIMD={'on' if args.numpy_simd else 'off'}: "
          f"{per_image:.1f} ms per image (profiled) over {len(indices)} images, JPEG bytes sha256 "
          f"{digest.hexdigest()[:16]}")
    for seconds, name in calls:
        print(f"  cv2.{name[1:-1]:20s} {1000 * seconds / len(indices):6.2f} ms per image")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
