"""Time `pointer10k.build.build` on a generated VIA project (default: 5440 images like Pointer-10K).

    nice -n 10 python benchmarks/bench_build.py --images 5440 --wide-share 0.05

Images are 640×480 JPEGs (copied byte for byte) plus a share of 1920×1080 ones (resized and re-encoded);
200 meter types, 10% flagged hard. Prints images/s and the test split's hard share.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from pointer10k.build import build


def make_project(folder: Path, n_images: int, wide_share: float, n_types: int, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    images = folder / "images"
    images.mkdir()
    small = cv2.imencode(".jpg", rng.integers(0, 255, (480, 640, 3), dtype=np.uint8))[1].tobytes()
    wide = cv2.imencode(".jpg", rng.integers(0, 255, (1080, 1920, 3), dtype=np.uint8))[1].tobytes()
    metadata = {}
    for i in range(n_images):
        is_wide = rng.random() < wide_share
        name = f"img_{i:05d}.jpg"
        (images / name).write_bytes(wide if is_wide else small)
        w = 1920 if is_wide else 640
        t = int(rng.integers(n_types))
        regions = [{"shape_attributes": {"name": "rect", "x": 10, "y": 10, "width": w // 2, "height": 300},
                    "region_attributes": {}},
                   {"shape_attributes": {"name": "polyline", "all_points_x": [50, 150], "all_points_y": [60, 200]},
                    "region_attributes": {}}]
        metadata[f"{name}0"] = {"filename": name, "size": 0, "regions": regions,
                                "file_attributes": {"meter_type": f"type{t:03d}", "hard": str(t % 10 == 0).lower()}}
    via = folder / "via.json"
    via.write_text(json.dumps({"_via_img_metadata": metadata}))
    return via


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=5440)
    parser.add_argument("--wide-share", type=float, default=0.05)
    parser.add_argument("--types", type=int, default=200)
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        via = make_project(tmp, args.images, args.wide_share, args.types, seed=0)
        start = time.perf_counter()
        meta = build([via], tmp / "images", tmp / "out", seed=0, workers=args.workers, progress=False)
        elapsed = time.perf_counter() - start
    counts = ", ".join(f"{s} {c['images']}" for s, c in meta["counts"].items())
    print(f"build: {args.images} images ({meta['reencoded_images']} re-encoded) in {elapsed:.1f} s = "
          f"{args.images / elapsed:.0f} images/s; test hard share {100 * meta['hard_share_test']:.1f}%; "
          f"counts {counts}")


if __name__ == "__main__":
    main()
