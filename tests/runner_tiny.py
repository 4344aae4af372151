"""A tiny COCO pointer dataset (DESIGN §2) drawn with cv2 for the runner, exporter and curve tests."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from benchmark.method import ImageMethod, PatchMethod, PointerEstimate
from pointer10k.protocol import CATEGORY, IMAGE_NAME_FORMAT


def _cv(p):
    """Continuous coordinates → OpenCV integer pixel-centre coordinates (rounded)."""
    return (int(round(p[0] - 0.5)), int(round(p[1] - 0.5)))


def make_dataset(root: str | Path, n_images: int = 6, split: str = "test_pointer", seed: int = 0) -> Path:
    """Images of 1–2 white dials with dark needles (one dial in the last image has none)."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    (root / "images" / split).mkdir(parents=True)
    (root / "annotations").mkdir(exist_ok=True)
    coco = {"images": [], "annotations": [], "meters": [], "categories": [CATEGORY]}
    meter_id = ann_id = 1
    for image_id in range(1, n_images + 1):
        w_img, h_img = 320, 200
        image = np.full((h_img, w_img, 3), (70, 90, 110), np.uint8)
        n_meters = 1 + image_id % 2
        for m in range(n_meters):
            side = float(rng.uniform(110, 140))
            box = [float(10 + m * 160 + rng.uniform(0, 10)), float(rng.uniform(5, h_img - side - 5)), side, side]
            centre = np.array([box[0] + side / 2, box[1] + side / 2])
            cv2.circle(image, _cv(centre), int(side / 2), (245, 245, 245), -1, cv2.LINE_AA)
            for k in range(12):
                a = 2 * np.pi * k / 12
                u = np.array([np.cos(a), np.sin(a)])
                cv2.line(image, _cv(centre + 0.42 * side * u), _cv(centre + 0.48 * side * u), (40, 40, 40), 1)
            coco["meters"].append({"id": meter_id, "image_id": image_id, "bbox": box})
            n_pointers = 0 if (image_id == n_images and m == 0) else 1
            for _ in range(n_pointers):
                angle = rng.uniform(0, 2 * np.pi)
                u = np.array([np.cos(angle), np.sin(angle)])
                tip, tail = centre + 0.38 * side * u, centre - 0.1 * side * u
                cv2.line(image, _cv(tail), _cv(tip), (20, 20, 20), 4, cv2.LINE_AA)
                mid = (tip + tail) / 2
                coco["annotations"].append({
                    "id": ann_id, "image_id": image_id, "category_id": 1, "meter_id": meter_id,
                    "keypoints": [tip[0], tip[1], 2, mid[0], mid[1], 2, tail[0], tail[1], 2],
                    "num_keypoints": 3, "bbox": box, "area": side * side, "iscrowd": 0})
                ann_id += 1
            meter_id += 1
        name = IMAGE_NAME_FORMAT.format(image_id)
        cv2.imwrite(str(root / "images" / split / name), image, [cv2.IMWRITE_JPEG_QUALITY, 95])
        coco["images"].append({"id": image_id, "file_name": name, "width": w_img, "height": h_img,
                               "meter_type": "tiny", "hard": False, "source": "synthetic"})
    (root / "annotations" / f"ann_{split}.json").write_text(json.dumps(coco))
    (root / "meta.json").write_text(json.dumps({"content_hash": "tiny"}))
    return root


class DarkestPixelMethod(PatchMethod):
    """A tiny deterministic patch method for tests: tip at the darkest pixel, direction from the centre."""

    name = "darkest-pixel"

    def __init__(self, input_size: int = 96):
        self.input_size = input_size
        self.seen_shapes: list[tuple[int, ...]] = []

    def predict_patches(self, patches: np.ndarray) -> list[list[PointerEstimate]]:
        self.seen_shapes.append(patches.shape)
        out = []
        for p in patches:
            grey = p.astype(np.int32).sum(axis=2)
            grey[grey == 0] = 10**6  # zero padding and masks are not the needle
            y, x = np.unravel_index(np.argmin(grey), grey.shape)
            tip = (x + 0.5, y + 0.5)
            c = self.input_size / 2.0
            direction = (tip[0] - c, tip[1] - c) if (tip[0], tip[1]) != (c, c) else (1.0, 0.0)
            out.append([PointerEstimate(tip=tip, direction=direction, score=float(1.0 - grey.min() / 766.0))])
        return out


class DarkestPixelImageMethod(ImageMethod):
    """The same rule as a whole-image method: per meter box, the darkest non-zero pixel inside it."""

    name = "darkest-pixel-image"

    def predict(self, image_bgr, meters):
        grey = image_bgr.astype(np.int32).sum(axis=2)
        grey[grey == 0] = 10**6
        out = []
        for m in meters:
            x0, y0 = max(int(m.bbox[0]), 0), max(int(m.bbox[1]), 0)
            x1, y1 = int(np.ceil(m.bbox[0] + m.bbox[2])), int(np.ceil(m.bbox[1] + m.bbox[3]))
            crop = grey[y0:y1, x0:x1]
            y, x = np.unravel_index(np.argmin(crop), crop.shape)
            tip = (x0 + x + 0.5, y0 + y + 0.5)
            c = (m.bbox[0] + m.bbox[2] / 2, m.bbox[1] + m.bbox[3] / 2)
            out.append(PointerEstimate(tip=tip, direction=(tip[0] - c[0] + 1e-3, tip[1] - c[1]),
                                       score=float(1.0 - crop.min() / 766.0), meter_id=m.id))
        return out
