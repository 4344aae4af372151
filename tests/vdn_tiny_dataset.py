"""A tiny COCO pointer dataset (DESIGN §2) drawn with cv2, for the VDN tests; no dependency on pointer10k.synth."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from pointer10k.protocol import CATEGORY, IMAGE_NAME_FORMAT, SPLITS


def draw_meter(image: np.ndarray, box, tips_tails) -> None:
    """A white dial in `box` with black line pointers from tail to tip (OpenCV centres: subtract 0.5)."""
    x, y, w, h = box
    cv2.ellipse(image, (round(x + w / 2 - 0.5), round(y + h / 2 - 0.5)), (round(w / 2), round(h / 2)), 0, 0, 360,
                (235, 235, 235), -1)
    for tip, tail in tips_tails:
        cv2.line(image, (round(tail[0] - 0.5), round(tail[1] - 0.5)), (round(tip[0] - 0.5), round(tip[1] - 0.5)),
                 (20, 20, 20), 3)


def make_tiny_dataset(root: str | Path, images_per_split=(6, 2, 2), size: int = 160, seed: int = 0) -> Path:
    """Write ROOT/annotations and ROOT/images for three splits; image k holds 1 or 2 meters with 1–2 pointers."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    image_id, ann_id, meter_id = 1, 1, 1
    for split, count in zip(SPLITS, images_per_split):
        (root / "images" / split).mkdir(parents=True, exist_ok=True)
        coco = {"images": [], "annotations": [], "categories": [CATEGORY], "meters": []}
        for _ in range(count):
            image = np.full((size, size + 40, 3), 90, np.uint8)
            n_meters = 1 + int(rng.integers(2))
            for m in range(n_meters):
                w = float(rng.uniform(0.4, 0.5) * size)
                box = [float(m * (size + 40) / 2 + 5), float(rng.uniform(5, size - w - 5)), w, w]
                centre = np.array([box[0] + w / 2, box[1] + w / 2])
                pointers = []
                for _ in range(1 + int(rng.integers(2))):
                    angle = rng.uniform(0, 2 * np.pi)
                    tip = centre + 0.4 * w * np.array([np.cos(angle), np.sin(angle)])
                    tail = centre - 0.08 * w * np.array([np.cos(angle), np.sin(angle)])
                    pointers.append((tuple(tip), tuple(tail)))
                draw_meter(image, box, pointers)
                coco["meters"].append({"id": meter_id, "image_id": image_id, "bbox": box})
                for tip, tail in pointers:
                    mid = ((tip[0] + tail[0]) / 2, (tip[1] + tail[1]) / 2)
                    coco["annotations"].append({
                        "id": ann_id, "image_id": image_id, "category_id": 1, "meter_id": meter_id,
                        "keypoints": [tip[0], tip[1], 2, mid[0], mid[1], 2, tail[0], tail[1], 2],
                        "num_keypoints": 3, "bbox": box, "area": box[2] * box[3], "iscrowd": 0})
                    ann_id += 1
                meter_id += 1
            name = IMAGE_NAME_FORMAT.format(image_id)
            cv2.imwrite(str(root / "images" / split / name), image)
            coco["images"].append({"id": image_id, "file_name": name, "width": size + 40, "height": size,
                                   "meter_type": "tiny", "hard": False, "source": "synthetic"})
            image_id += 1
        (root / "annotations").mkdir(exist_ok=True)
        (root / "annotations" / f"ann_{split}.json").write_text(json.dumps(coco))
    return root
