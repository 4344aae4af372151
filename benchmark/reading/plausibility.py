"""Checks on a template → image homography: a physical view of the flat meter that fills the image box.

The keypoint and the dense stage of the matcher both accept a model only where `plausible_homography`
holds and `box_agreement` is high enough; the plate outlines that `box_agreement` compares also give
the dense stage (`benchmark.reading.ecc`) its starts.
"""

from __future__ import annotations

import numpy as np

from benchmark.reading.coordinates import Box
from benchmark.reading.scale import project_points
from pointer10k.synth.types import rounded_rect


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two boxes given as (x0, y0, x1, y1)."""
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


def _plate_outlines(box: Box) -> tuple[np.ndarray, np.ndarray]:
    """The two plate shapes a meter box can frame: the inscribed ellipse (round meters) and the box's corners."""
    x, y, w, h = box
    t = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    ellipse = np.stack([x + w / 2 * (1 + np.cos(t)), y + h / 2 * (1 + np.sin(t))], axis=1)
    corners = np.array([(x, y), (x + w, y), (x + w, y + h), (x, y + h)], dtype=np.float64)
    return ellipse, corners


ROUNDED_CORNERS = (0.1, 0.2, 0.35)  # corner radii tried for rectangular plates, × half the box's shorter side


def _rounded_outlines(box: Box) -> list[np.ndarray]:
    """Rounded rectangles inscribed in the box: rectangular plates mostly have rounded corners, and under
    perspective their box is tighter than that of the sharp corners."""
    x, y, w, h = box
    return [rounded_rect((x + w / 2, y + h / 2), (w / 2, h / 2), fraction * min(w, h) / 2, n=16)
            for fraction in ROUNDED_CORNERS]


def box_agreement(homography: np.ndarray, template_box: Box, image_box: Box) -> float:
    """How well the template meter, seen through `homography`, fills the image meter box (IoU, 0…1).

    The plate is the template box (square and window meters), a rounded rectangle in it, or the ellipse
    inscribed in it (round meters); the best of the projected outlines' boxes is compared with the image box.
    """
    target = np.array([image_box[0], image_box[1], image_box[0] + image_box[2], image_box[1] + image_box[3]])
    best = 0.0
    for outline in (*_plate_outlines(template_box), *_rounded_outlines(template_box)):
        q = project_points(homography, outline)
        best = max(best, _iou(np.r_[q.min(axis=0), q.max(axis=0)], target))
    return best


def plausible_homography(homography: np.ndarray, template_box: Box, image_box: Box,
                         max_area_ratio: float = 8.0) -> bool:
    """The template box maps to a convex, unmirrored quadrilateral whose area is within `max_area_ratio`
    of the image box's (a physical view of a flat dial never folds or mirrors it)."""
    x, y, w, h = template_box
    corners = np.array([(x, y), (x + w, y), (x + w, y + h), (x, y + h)], dtype=np.float64)
    mapped = np.hstack([corners, np.ones((4, 1))]) @ np.asarray(homography, dtype=np.float64).T
    if not (mapped[:, 2] > 0).all():
        return False  # a corner crosses the horizon line
    quad = mapped[:, :2] / mapped[:, 2:3]
    edges = np.roll(quad, -1, axis=0) - quad
    nxt = np.roll(edges, -1, axis=0)
    if not ((edges[:, 0] * nxt[:, 1] - edges[:, 1] * nxt[:, 0]) > 0).all():
        return False  # the corners keep their (y-down clockwise) order only if nothing folds or mirrors
    area = 0.5 * abs(np.dot(quad[:, 0], np.roll(quad[:, 1], -1)) - np.dot(quad[:, 1], np.roll(quad[:, 0], -1)))
    target = float(image_box[2] * image_box[3])
    return target > 0 and 1.0 / max_area_ratio <= area / target <= max_area_ratio
