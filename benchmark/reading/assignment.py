"""Box assignment: image meter boxes paired with template meter boxes (Hungarian method on centre distance)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from benchmark.reading.coordinates import Box


def box_centres(boxes: Sequence[Box]) -> np.ndarray:
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return b[:, :2] + b[:, 2:] / 2.0


def assign_boxes(image_boxes: Sequence[Box], template_boxes: Sequence[Box],
                 max_distance: float | None = None) -> list[tuple[int, int]]:
    """Pairs (image box index, template box index) minimising the summed centre distance (Hungarian).

    Where the counts differ, the surplus boxes stay unpaired; a pair farther apart than `max_distance`
    is dropped. Sorted by image box index.
    """
    if len(image_boxes) == 0 or len(template_boxes) == 0:
        return []
    ci, ct = box_centres(image_boxes), box_centres(template_boxes)
    cost = np.hypot(ci[:, None, 0] - ct[None, :, 0], ci[:, None, 1] - ct[None, :, 1])
    rows, cols = linear_sum_assignment(cost)
    pairs = [(int(r), int(c)) for r, c in zip(rows, cols)
             if max_distance is None or cost[r, c] <= max_distance]
    return sorted(pairs)
