"""Time `HoughMethod.predict_patches` (patches/s, one CPU thread of OpenCV) on rendered dials or dataset patches.

    python benchmarks/bench_hough.py --patches 200 --size 256
    python benchmarks/bench_hough.py --dataset ~/.cache/pointer10k/pointer-synth-v1 --split val --patches 300
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from baselines.hough import HoughMethod
from benchmark.patches import image_patches
from pointer10k.groundtruth import load_split


def rendered_patches(count: int, size: int, seed: int) -> np.ndarray:
    """`count` patches of simple dials (light or dark face, ticks, one or two needles), as the protocol frames them."""
    rng = np.random.default_rng(seed)
    patches = np.empty((count, size, size, 3), np.uint8)
    c = (size // 2, size // 2)
    r = int(0.4 * size)
    for i in range(count):
        light = bool(rng.integers(2))
        face, ink = ((240, 240, 235), (20, 20, 20)) if light else ((35, 30, 30), (230, 230, 230))
        patch = np.full((size, size, 3), rng.integers(40, 160), np.uint8)
        cv2.circle(patch, c, r, face, -1, cv2.LINE_AA)
        for k in range(11):
            a = math.radians(135 + 27 * k)
            p0 = (int(c[0] + 0.8 * r * math.cos(a)), int(c[1] + 0.8 * r * math.sin(a)))
            p1 = (int(c[0] + 0.92 * r * math.cos(a)), int(c[1] + 0.92 * r * math.sin(a)))
            cv2.line(patch, p0, p1, ink, 2, cv2.LINE_AA)
        for _ in range(int(rng.integers(1, 3))):
            a, length = rng.uniform(0, 2 * math.pi), rng.uniform(0.55, 0.85) * r
            tip = (int(c[0] + length * math.cos(a)), int(c[1] + length * math.sin(a)))
            cv2.line(patch, c, tip, ink, max(2, size // 90), cv2.LINE_AA)
        patches[i] = patch
    return patches


def dataset_patches(root: Path, split: str, count: int, size: int) -> np.ndarray:
    """The first `count` meter patches of a COCO pointer dataset, made with the suite's patch protocol."""
    records, image_dir = load_split(root, split)
    out = []
    for record in records:
        out += [p.pixels for p in image_patches(image_dir, record, size)]
        if len(out) >= count:
            break
    if not out:
        raise SystemExit(f"no meters in {root} split {split}")
    return np.stack(out[:count])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--patches", type=int, default=200, help="number of patches (default 200)")
    parser.add_argument("--size", type=int, default=256, help="patch side in pixels (default 256)")
    parser.add_argument("--batch", type=int, default=32, help="patches per predict_patches call (default 32)")
    parser.add_argument("--repeats", type=int, default=3, help="timed passes; the median is reported (default 3)")
    parser.add_argument("--dataset", type=Path, help="time on this dataset's meter patches instead of rendered dials")
    parser.add_argument("--split", default="val", help="dataset split (default val)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the rendered dials (default 0)")
    args = parser.parse_args(argv)

    cv2.setNumThreads(1)
    patches = (dataset_patches(args.dataset.expanduser(), args.split, args.patches, args.size) if args.dataset
               else rendered_patches(args.patches, args.size, args.seed))
    method = HoughMethod(input_size=args.size)
    method.predict_patches(patches[:2])  # warm-up: OpenCV and scikit-image initialise lazily
    rates = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        found = 0
        for i in range(0, len(patches), args.batch):
            found += sum(len(p) for p in method.predict_patches(patches[i:i + args.batch]))
        rates.append(len(patches) / (time.perf_counter() - start))
    source = args.dataset or "rendered dials"
    print(f"hough @ {args.size}px on {len(patches)} patches of {source}: "
          f"{statistics.median(rates):.1f} patches/s (median of {args.repeats}; {found} pointers per pass)")


if __name__ == "__main__":
    main()
