"""A grid like the paper's Fig. 7: patches as the method saw them, ground truth and detections drawn,
failures outlined in red.

Ground truth is drawn by `pointer10k.show.draw_ground_truth` (green meter box, orange tail → tip
arrow, red tip dot); detections are magenta rays ending in a dot at the detected tip.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from pointer10k import fileio
from pointer10k.groundtruth import ImageRecord, Meter
from pointer10k.protocol import MATCH_OKS

from .geometry import apply_affine, apply_linear, compose_affine
from .metrics.oks import oks
from .metrics.vds import vds
from .patches import MeterPatch, transform_meter
from .predictions import Prediction

TILE = 224
DETECTION_BGR = (255, 0, 255)  # magenta: pointer10k.show already uses green, orange and red for the truth
FAILURE_BGR = (0, 0, 255)


def meter_predictions(meter: Meter, patch: MeterPatch, predictions: Sequence[Prediction]) -> list[Prediction]:
    """The predictions of `meter`: those naming it, else (no meter id) those whose tip lies in its patch."""
    size = patch.pixels.shape[0]
    out = []
    for p in predictions:
        if p.meter_id is not None:
            if p.meter_id == meter.id:
                out.append(p)
            continue
        x, y = apply_affine(patch.affine, p.tip)
        if 0 <= x < size and 0 <= y < size:
            out.append(p)
    return out


def is_failure(meter: Meter, predictions: Sequence[Prediction]) -> bool:
    """A meter is failed when a pointer has no detection, or a detection no pointer, at OKS × VDS ≥ 0.5.

    Greedy matching by score, like COCO's at the 0.5 threshold, on the joint (vector) similarity.
    """
    pointers = list(meter.pointers)
    if not pointers or not predictions:
        return bool(pointers) != bool(predictions)
    dt = sorted(predictions, key=lambda p: -p.score)
    gt_tip = np.array([p.tip for p in pointers])
    gt_dir = np.array([p.direction for p in pointers])
    free = np.ones(len(pointers), bool)
    for d in dt:
        sim = (oks(np.array(d.tip)[None], gt_tip, np.full(len(pointers), meter.area))
               * vds(np.array(d.direction)[None], gt_dir))
        sim[~free] = -1.0
        best = int(np.argmax(sim))
        if sim[best] < MATCH_OKS:
            return True
        free[best] = False
    return bool(free.any())


def draw_tile(patch: MeterPatch, meter: Meter, predictions: Sequence[Prediction], failed: bool,
              caption: str) -> np.ndarray:
    """One tile: the patch scaled to TILE px, ground truth (pointer10k.show), detections as magenta rays."""
    from pointer10k.show import draw_ground_truth

    size = patch.pixels.shape[0]
    k = TILE / size
    tile = cv2.resize(patch.pixels, (TILE, TILE), interpolation=cv2.INTER_LINEAR if k > 1 else cv2.INTER_AREA)
    to_tile = compose_affine(np.array([[k, 0.0, 0.0], [0.0, k, 0.0]]), patch.affine)
    tile = draw_ground_truth(tile, [transform_meter(meter, to_tile)])
    for p in predictions:
        tip = apply_affine(to_tile, p.tip)
        d = apply_linear(to_tile, p.direction)
        d = d / (np.linalg.norm(d) or 1.0)
        tail = tip - 0.3 * TILE * d
        cv2.line(tile, _cv(tail), _cv(tip), DETECTION_BGR, 2, cv2.LINE_AA)
        cv2.circle(tile, _cv(tip), 3, DETECTION_BGR, -1, cv2.LINE_AA)
    if failed:
        cv2.rectangle(tile, (0, 0), (TILE - 1, TILE - 1), FAILURE_BGR, 4)
    cv2.putText(tile, caption, (6, TILE - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def draw_grid(records: Sequence[ImageRecord], inference, path: str | Path) -> int:
    """Write the grid of the patches kept by `predict_split`; return how many tiles are failures."""
    meters = {(r.id, m.id): m for r in records for m in r.meters}
    by_image: dict[int, list[Prediction]] = {}
    for p in inference.predictions:
        by_image.setdefault(p.image_id, []).append(p)
    tiles, failures = [], 0
    for key in sorted(inference.kept):
        patch, meter = inference.kept[key], meters[key]
        preds = meter_predictions(meter, patch, by_image.get(key[0], []))
        failed = is_failure(meter, preds)
        failures += failed
        tiles.append(draw_tile(patch, meter, preds, failed, f"image {key[0]} meter {key[1]}"))
    if not tiles:
        raise ValueError("nothing to draw: no patches were kept")
    cols = math.ceil(math.sqrt(len(tiles)))
    rows = math.ceil(len(tiles) / cols)
    grid = np.full((rows * (TILE + 4) + 4, cols * (TILE + 4) + 4, 3), 255, np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        grid[4 + r * (TILE + 4):4 + r * (TILE + 4) + TILE, 4 + c * (TILE + 4):4 + c * (TILE + 4) + TILE] = tile
    ok, data = cv2.imencode(".png", grid)
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    fileio.atomic_write_bytes(path, data.tobytes())
    return failures


def _cv(p) -> tuple[int, int]:
    """Continuous coordinates → OpenCV's integer pixel-centre coordinates."""
    return (int(round(float(p[0]) - 0.5)), int(round(float(p[1]) - 0.5)))
