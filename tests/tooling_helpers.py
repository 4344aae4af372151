"""Shared helpers of the dataset-tooling tests: the fixture VIA files and the images they label."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

FIXTURES = Path(__file__).parent / "fixtures"
VIA2_PROJECT = FIXTURES / "via2_project.json"
VIA2_EXPORT = FIXTURES / "via2_export.json"
VIA3_PROJECT = FIXTURES / "via3_project.json"
VIA2_NESTED = FIXTURES / "via2_nested.json"

IMAGE_SIZES = {"a.jpg": (640, 480), "b.png": (800, 600), "wide.jpg": (2560, 1440), "nested.jpg": (640, 480)}


def write_images(folder: Path) -> Path:
    """Write the fixture images (a dark ring on grey, distinct per image) into `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    for k, (name, (w, h)) in enumerate(sorted(IMAGE_SIZES.items())):
        image = np.full((h, w, 3), 180 + 10 * k, np.uint8)
        cv2.circle(image, (w // 2, h // 2), min(w, h) // 3, (20, 40, 60), 5)
        cv2.imwrite(str(folder / name), image)
    return folder


def via2_project() -> dict:
    return json.loads(VIA2_PROJECT.read_text())


def write_json(path: Path, obj) -> Path:
    path.write_text(json.dumps(obj))
    return path
