"""The pixel operations behind session 29's faster Pointer-Synth, timed as the render workers run them.

Each line times an old way and the way `pointer10k/synth/pixels.py` and the renderer use now, on
random images of the generator's sizes, and says whether both give the same array (they must: the
generator's output is byte-identical). NumPy runs on its portable code paths and OpenCV on its
baseline code, on one thread, as in the workers (the script runs itself again with
`NPY_DISABLE_CPU_FEATURES` set):

    python benchmarks/pixel_ops.py
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import timeit


def _best_ms(fn, number: int) -> float:
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1000


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--number", type=int, default=20, help="calls per timing (best of 5 timings)")
    args = parser.parse_args()
    if "NPY_DISABLE_CPU_FEATURES" not in os.environ:
        from pointer10k.portable import numpy_baseline_env  # NumPy reads the variable at import: run again

        with numpy_baseline_env():
            return subprocess.call([sys.executable, __file__, *sys.argv[1:]])
    import cv2
    import numpy as np

    from pointer10k.portable import use_portable_opencv
    from pointer10k.synth.pixels import as_pixels, per_channel, per_pixel

    use_portable_opencv()
    rng = np.random.default_rng(0)
    h, w = 480, 640
    image = rng.random((h, w, 3), dtype=np.float32) * 255
    factor = rng.random((h, w), dtype=np.float32)
    colour = np.array([40, 90, 50], np.float32)
    side = 640
    over = rng.integers(0, 256, (side, side, 4), dtype=np.uint8)
    face = rng.integers(0, 256, (side, side, 3), dtype=np.uint8)
    keep = rng.random((side, side)) > 0.4
    rgb, alpha = face, over[..., 3].copy()
    warp = cv2.getPerspectiveTransform(np.float32([[0, 0], [side, 0], [side, side], [0, side]]),
                                       np.float32([[20, 30], [500, 10], [560, 480], [10, 430]]))
    frame = rng.integers(0, 256, (768, 1024, 3), dtype=np.uint8)
    noise = rng.normal(0, 15, (768, 1024, 3)).astype(np.int16)

    def housing_by_channel():
        out = over.copy()
        out[..., :3][keep] = face[keep]
        return out

    def housing_by_pixel():
        out = over.copy()
        np.copyto(as_pixels(out), as_pixels(np.dstack([face, out[..., 3]])), where=keep)
        return out

    def warps_apart():
        return (cv2.warpPerspective(rgb, warp, (side, side), flags=cv2.INTER_LINEAR),
                cv2.warpPerspective(alpha, warp, (side, side), flags=cv2.INTER_LINEAR))

    def noise_numpy():
        out = frame.astype(np.int16)
        out += noise
        return np.clip(out, 0, 255, out=out).astype(np.uint8)

    rows = [
        (f"{w}×{h}×3 float × {w}×{h}×1 map", lambda: image * factor[..., None],
         lambda: image * per_pixel(factor)),
        (f"{w}×{h}×3 float × colour 3-vector", lambda: image * colour, lambda: image * per_channel(colour, w)),
        (f"masked copy into a {side} px BGRA layer", housing_by_channel, housing_by_pixel),
        (f"warp a {side} px BGR and its alpha", warps_apart,
         lambda: cv2.warpPerspective(cv2.merge([rgb, alpha]), warp, (side, side), flags=cv2.INTER_LINEAR)),
        ("add int16 noise to a 1024×768 frame", lambda: cv2.add(frame, noise, dtype=cv2.CV_8U), noise_numpy),
    ]
    print(f"{'operation':42s} {'before ms':>10s} {'now ms':>8s}  same result")
    for name, before, now in rows:
        old, new = before(), now()
        same = np.array_equal(np.dstack(old) if isinstance(old, tuple) else old, new)
        print(f"{name:42s} {_best_ms(before, args.number):10.2f} {_best_ms(now, args.number):8.2f}  {same}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
