"""The suite's metrics (DESIGN §6): OKS, VDS and the joint vector metric through COCO's machinery, plus errors.

`evaluate(images, predictions)` is the one scoring entry point; its result is the `metrics.json`
schema: {"oks", "vds", "vector": {AP … ARl}, "errors": {…}, "n_images", "n_pointers",
"n_predictions", "protocol"}. Undefined COCO stats are -1 (pycocotools' convention), undefined
errors None; nothing is rounded here.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from pointer10k.fileio import atomic_write_json
from pointer10k.groundtruth import ImageRecord
from pointer10k.protocol import PROTOCOL_VERSION

from ..predictions import Prediction, check_predictions
from .errors import ERROR_KEYS, error_summary
from .joint import METRICS, joint_evaluate
from .oks import (PointerEval, coco_ground_truth, coco_results, detection_boxes, load_results, scoring_order,
                  sorted_images)
from .vds import VDSeval
from .vector import VectorEval

__all__ = ["evaluate", "save_metrics", "METRICS", "ERROR_KEYS", "PointerEval", "VDSeval", "VectorEval"]

log = logging.getLogger(__name__)
ENGINES = ("joint", "cocoeval")


def evaluate(images: Sequence[ImageRecord], predictions: Sequence[Prediction], engine: str = "joint") -> dict[str, Any]:
    """Score `predictions` against the ground-truth `images` with OKS, VDS, Vector and the error summary.

    `engine="joint"` (default) runs the three metrics in one vectorised pass; `"cocoeval"` runs three
    pycocotools COCOeval objects (plain OKS, `VDSeval`, `VectorEval`). Both give the same numbers.
    Predictions are checked as a prediction file is (DESIGN §5): a bad one raises PredictionError.
    """
    images = sorted_images(images)
    check_predictions(predictions, {im.id for im in images})
    _warn_directionless(images)
    boxes = detection_boxes(images, predictions)

    if engine == "joint":
        result = joint_evaluate(images, predictions, boxes)
        stats, (dt_index, gt_index) = result.stats, result.oks50_pairs
    elif engine == "cocoeval":
        stats, (dt_index, gt_index) = _cocoeval(images, predictions, boxes)
    else:
        raise ValueError(f"unknown engine {engine!r}: expected one of {', '.join(ENGINES)}")

    truth = [pair for im in images for pair in scoring_order(im)]  # the order of COCO's gt ids
    gt_tip = np.array([p.tip for _, p in truth], dtype=float).reshape(-1, 2)
    gt_dir = np.array([p.direction for _, p in truth], dtype=float).reshape(-1, 2)
    gt_area = np.array([m.area for m, _ in truth], dtype=float)
    dt_tip = np.array([p.tip for p in predictions], dtype=float).reshape(-1, 2)
    dt_dir = np.array([p.direction for p in predictions], dtype=float).reshape(-1, 2)
    errors = error_summary(dt_tip[dt_index], dt_dir[dt_index], gt_tip[gt_index], gt_dir[gt_index],
                           gt_area[gt_index], len(truth))
    return {**{name: stats[name] for name in METRICS}, "errors": errors, "n_images": len(images),
            "n_pointers": len(truth), "n_predictions": len(predictions), "protocol": PROTOCOL_VERSION}


def save_metrics(path, metrics: dict[str, Any], force: bool = False, inputs: Sequence[str | Path] = ()):
    """Write `metrics` as metrics.json, atomically; an existing file is kept unless `force`, an input always."""
    return atomic_write_json(path, metrics, force=force, indent=2, inputs=inputs)


def _cocoeval(images: list[ImageRecord], predictions: Sequence[Prediction], boxes: np.ndarray):
    """The three metrics as three pycocotools evaluations; also the OKS ≥ 0.5 matches (all areas)."""
    coco_gt = coco_ground_truth(images)
    coco_dt = load_results(coco_gt, coco_results(images, predictions, boxes))
    stats, evaluators = {}, {}
    for name, cls in zip(METRICS, (PointerEval, VDSeval, VectorEval)):
        evaluators[name] = cls(coco_gt, coco_dt)
        stats[name] = evaluators[name].run()
    n_images = len(evaluators["oks"].params.imgIds)
    dt_index, gt_index = [], []
    for e in evaluators["oks"].evalImgs[:n_images]:  # area range 'all' comes first
        if e is None:
            continue
        for dt_id, gt_id in zip(e["dtIds"], e["dtMatches"][0]):
            if gt_id > 0:
                dt_index.append(dt_id - 1)
                gt_index.append(int(gt_id) - 1)
    return stats, (np.array(dt_index, dtype=int), np.array(gt_index, dtype=int))


def _warn_directionless(images: list[ImageRecord]) -> None:
    flat = [(im.id, p.id) for im in images for p in im.pointers if p.direction == (0.0, 0.0)]
    if flat:
        log.warning("%d ground-truth pointer(s) have tip = tail (e.g. image %d, pointer %d): their direction is "
                    "undefined and any predicted direction scores VDS 1 against them", len(flat), *flat[0])
