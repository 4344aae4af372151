"""The error summary for people (DESIGN §6): how far off the tips and directions of matched detections are.

A detection counts here when COCO's greedy matching pairs it with a ground-truth pointer at
OKS ≥ 0.5 (the all-area, maxDets 20 matching behind AP50). Medians of an empty set are None.
"""

from __future__ import annotations

import numpy as np

from .vds import included_angle

ERROR_KEYS = ("tip_px_median", "tip_rel_median", "angle_deg_median", "angle_within_5deg",
              "angle_within_10deg", "recall_oks50", "tip_px_mean", "tip_rel_mean")


def error_summary(dt_tip: np.ndarray, dt_direction: np.ndarray, gt_tip: np.ndarray, gt_direction: np.ndarray,
                  gt_area: np.ndarray, n_pointers: int) -> dict[str, float | None]:
    """Errors over matched pairs (row k of each array is one detection/pointer pair) out of `n_pointers`.

    Tip error in pixels and as a fraction of √(meter area) (pairs with a positive area); angle error in
    degrees; shares in [0, 1].
    """
    tip_px = np.hypot(*(np.asarray(dt_tip, float) - np.asarray(gt_tip, float)).reshape(-1, 2).T)
    area = np.asarray(gt_area, float).reshape(-1)
    tip_rel = tip_px[area > 0] / np.sqrt(area[area > 0])  # a zero-area meter box has no scale
    angle = np.degrees(included_angle(np.asarray(dt_direction, float).reshape(-1, 2),
                                      np.asarray(gt_direction, float).reshape(-1, 2)))
    matched = len(tip_px)

    def median(values: np.ndarray) -> float | None:
        return float(np.median(values)) if len(values) else None

    def mean(values: np.ndarray) -> float | None:
        return float(np.mean(values)) if len(values) else None

    def share(mask: np.ndarray) -> float | None:
        return float(np.mean(mask)) if matched else None

    return {
        "tip_px_median": median(tip_px),
        "tip_rel_median": median(tip_rel),
        "angle_deg_median": median(angle),
        "angle_within_5deg": share(angle <= 5),
        "angle_within_10deg": share(angle <= 10),
        "recall_oks50": matched / n_pointers if n_pointers else None,
        "tip_px_mean": mean(tip_px),  # DESIGN §6 asks for the mean beside the median
        "tip_rel_mean": mean(tip_rel),
    }
