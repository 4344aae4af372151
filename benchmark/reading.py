"""The meter-reading pipeline of the paper's Sec. III-A: templates, box assignment, homography, Eqs. 1–2.

A template is a frontal image of a meter type (or of a checkpoint) with meter boxes and, per dial, its
scale points and their values. Reading one meter: pair its box with a template box (Hungarian on
centre distance), find the template → image homography by keypoint matching inside the two patches,
project the scale points into the image (Eq. 1), cut each pointer's ray with the scale polyline of the
nearest dial and interpolate the value along the crossed segment (Eq. 2; optionally by angle on the
dial's circle, in the template frame). `read_split` runs this on a dataset whose true readings are
known (Pointer-Synth's extras.json) and `reading_metrics` scores it; `python -m benchmark.read` is the CLI.

Points are continuous image coordinates (pixel (i, j) covers [i, i+1) × [j, j+1)); homographies are
3 × 3 float64 matrices acting on such points.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import cv2
import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment
from tqdm import tqdm

from benchmark.geometry import apply_affine, patch_affine, warp_patch
from pointer10k.protocol import PATCH_SCALE
from pointer10k.groundtruth import (DatasetError, ImageRecord, first_images, json_kind, load_split, read_json,
                                   utf8_text)

log = logging.getLogger(__name__)

Point = tuple[float, float]
Box = tuple[float, float, float, float]

# Failure reasons, one per row of readings.csv where no value could be read.
OUT_OF_RANGE = "out_of_range"          # the ray misses the scale, on a full-circle dial or another dial than the truth's
NO_POINTER = "no_pointer"              # the method found fewer pointers than the meter has
NO_TEMPLATE = "no_template"            # no template for the meter's type, or no template box assigned
FEW_KEYPOINTS = "few_keypoints"        # template or image patch has too few keypoints to match
FEW_MATCHES = "few_matches"            # too few matches survive the ratio test
NO_HOMOGRAPHY = "no_homography"        # RANSAC found no model with enough inliers
DEGENERATE_HOMOGRAPHY = "degenerate_homography"  # the model folds, flips or collapses the meter box
FAILURES = (OUT_OF_RANGE, NO_POINTER, NO_TEMPLATE, FEW_KEYPOINTS, FEW_MATCHES, NO_HOMOGRAPHY, DEGENERATE_HOMOGRAPHY)

# The ray starts this fraction of the scale's extent (diagonal of its points' box) behind the tip when
# the tail is unknown: a tip drawn just beyond the scale still crosses it, while the far side of a
# wide (> 180°) scale stays out of reach.
RAY_BACKOFF = 0.25
# A scale whose ends lie closer than this fraction of its extent is a full circle.
CLOSED_TOLERANCE = 0.02
# Scale points within this RMS fraction of the fitted radius lie on a circle (arc interpolation).
CIRCLE_TOLERANCE = 0.01


# ---------------------------------------------------------------------------------------------------
# Scales, Eq. 1 and Eq. 2


def first_crossing(points: np.ndarray) -> tuple[int, int] | None:
    """The first pair (i, j) of segments of the polyline `points` that cross or run over each other, else None.

    A real scale never does; a polyline through points ordered by mislabelled values does. Segments that
    only touch at an end (neighbours, or the two ends of a full-circle scale) do not count.
    """
    p = np.asarray(points, dtype=np.float64)
    eps = 1e-9 * max(float(np.ptp(p, axis=0).max()), 1.0) ** 2

    def cross(o, a, b) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    for i in range(len(p) - 1):
        a, b = p[i], p[i + 1]
        for j in range(i + 1, len(p) - 1):
            c, d = p[j], p[j + 1]
            d1, d2, d3, d4 = cross(a, b, c), cross(a, b, d), cross(c, d, a), cross(c, d, b)
            if max(abs(d1), abs(d2)) <= eps:  # collinear: do they overlap over a length?
                u = (b - a) / max(float(np.hypot(*(b - a))), 1e-12)
                lo, hi = sorted((float(u @ (c - a)), float(u @ (d - a))))
                if min(hi, float(u @ (b - a))) - max(lo, 0.0) > 1e-9 * max(float(np.hypot(*(b - a))), 1.0):
                    return i, j
            elif j > i + 1 and d1 * d2 < -eps * eps and d3 * d4 < -eps * eps:
                return i, j
    return None


@dataclass(frozen=True)
class Scale:
    """One dial's scale: e ≥ 2 points in order along the scale and their strictly monotonic values."""

    points: np.ndarray
    values: np.ndarray
    name: str = ""

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=np.float64).reshape(-1, 2)
        vals = np.asarray(self.values, dtype=np.float64).reshape(-1)
        if len(pts) < 2 or len(pts) != len(vals):
            raise ValueError(f"scale {self.name!r}: needs ≥ 2 points with one value each, got "
                             f"{len(pts)} points and {len(vals)} values")
        if not (np.isfinite(pts).all() and np.isfinite(vals).all()):
            raise ValueError(f"scale {self.name!r}: points and values must be finite")
        steps = np.diff(vals)
        if not ((steps > 0).all() or (steps < 0).all()):
            raise ValueError(f"scale {self.name!r}: values must be strictly monotonic along the scale")
        crossing = first_crossing(pts)
        if crossing is not None:
            i, j = crossing
            raise ValueError(f"scale {self.name!r}: in value order the scale runs back over itself (segment "
                             f"{vals[i]:g}–{vals[i + 1]:g} meets {vals[j]:g}–{vals[j + 1]:g}): a point's value is "
                             "probably mislabelled")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "values", vals)

    @classmethod
    def from_unordered(cls, points, values, name: str = "") -> "Scale":
        """A scale from points labelled in any order: they are ordered by value (scales are monotonic)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        vals = np.asarray(values, dtype=np.float64).reshape(-1)
        order = np.argsort(vals, kind="stable")
        return cls(pts[order], vals[order], name)

    @property
    def span(self) -> float:
        """|last value − first value|: the unit of the reading error (% of span)."""
        return float(abs(self.values[-1] - self.values[0]))

    @property
    def closed(self) -> bool:
        """A full-circle scale (water meters): its last point is its first, and readings wrap around."""
        return bool(np.hypot(*(self.points[-1] - self.points[0])) <= CLOSED_TOLERANCE * self.extent)

    @property
    def extent(self) -> float:
        """Diagonal of the box around the scale points, in pixels."""
        return float(np.hypot(*(self.points.max(axis=0) - self.points.min(axis=0))))

    def project(self, homography: np.ndarray) -> "Scale":
        """The scale seen through `homography` (Eq. 1: s^I = M s^T)."""
        return Scale(project_points(homography, self.points), self.values, self.name)

    def distance(self, point) -> float:
        """Distance from `point` to the scale polyline."""
        p = np.asarray(point, dtype=np.float64)
        a, b = self.points[:-1], self.points[1:]
        ab = b - a
        length2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
        u = np.clip(((p - a) * ab).sum(axis=1) / length2, 0.0, 1.0)
        return float(np.hypot(*(a + u[:, None] * ab - p).T).min())


def project_points(homography: np.ndarray, points) -> np.ndarray:
    """Map N × 2 points through a 3 × 3 homography (Eq. 1)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    h = np.asarray(homography, dtype=np.float64)
    mapped = np.hstack([pts, np.ones((len(pts), 1))]) @ h.T
    return mapped[:, :2] / mapped[:, 2:3]


@dataclass(frozen=True)
class Crossing:
    """Where a pointer's ray cuts a scale: the point p, the segment (s_q, s_q+1) and the fraction along it."""

    point: Point
    segment: int
    fraction: float
    value: float


def eq2_value(scale: Scale, segment: int, point) -> float:
    """Eq. 2: r = |s_q p| / |s_q s_q+1| · (v_q+1 − v_q) + v_q."""
    s_q, s_next = scale.points[segment], scale.points[segment + 1]
    ratio = np.hypot(*(np.asarray(point, dtype=np.float64) - s_q)) / np.hypot(*(s_next - s_q))
    return float(ratio * (scale.values[segment + 1] - scale.values[segment]) + scale.values[segment])


def pointer_ray(tip, direction, tail=None, backoff: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """(origin, unit direction, distance origin → tip) of a pointer's ray (tail → tip).

    The ray starts at the tail where it is known, else `backoff` pixels behind the tip.
    """
    tip = np.asarray(tip, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    norm = float(np.hypot(*d))
    if not (norm > 0 and np.isfinite(norm) and np.isfinite(tip).all()):
        raise ValueError(f"pointer at {tuple(tip)} has no usable direction {tuple(d)}")
    d = d / norm
    if tail is not None:
        origin = np.asarray(tail, dtype=np.float64)
        reach = float(np.dot(tip - origin, d))
        if reach > 0:
            return origin, d, reach
    origin = tip - backoff * d
    return origin, d, float(backoff)


def scale_crossing(scale: Scale, tip, direction, tail=None, backoff: float | None = None) -> Crossing | None:
    """The crossing of a pointer's ray (tail → tip) with the scale polyline nearest the tip; None if it misses.

    `backoff` (px) is how far behind the tip the ray starts when `tail` is None; default RAY_BACKOFF ×
    the scale's extent. A ray parallel to a segment does not cross it; a ray through a scale point
    reads that point's value.
    """
    if backoff is None:
        backoff = RAY_BACKOFF * scale.extent
    origin, d, reach = pointer_ray(tip, direction, tail, backoff)
    a, b = scale.points[:-1], scale.points[1:]
    ab = b - a
    ao = a - origin
    denom = d[0] * ab[:, 1] - d[1] * ab[:, 0]
    seg_len = np.hypot(ab[:, 0], ab[:, 1])
    usable = (np.abs(denom) > 1e-12 * np.maximum(seg_len, 1e-300)) & (seg_len > 0)
    safe = np.where(usable, denom, 1.0)
    t = (ao[:, 0] * ab[:, 1] - ao[:, 1] * ab[:, 0]) / safe   # distance along the ray
    u = (ao[:, 0] * d[1] - ao[:, 1] * d[0]) / safe            # fraction along the segment
    eps = 1e-9
    hit = usable & (t >= -eps * max(reach, 1.0)) & (u >= -eps) & (u <= 1 + eps)
    if not hit.any():
        return None
    candidates = np.flatnonzero(hit)
    q = int(candidates[np.argmin(np.abs(t[candidates] - reach))])
    fraction = float(np.clip(u[q], 0.0, 1.0))
    point = a[q] + fraction * ab[q]
    return Crossing(point=(float(point[0]), float(point[1])), segment=q, fraction=fraction,
                    value=eq2_value(scale, q, point))


def reading_error(scale: Scale, predicted: float, true: float) -> float:
    """Signed reading error as % of the scale's span; on a full-circle scale it wraps (9.9 vs 0.1 of 10 is 2 %)."""
    error = predicted - true
    if scale.closed:
        error = (error + scale.span / 2.0) % scale.span - scale.span / 2.0
    return 100.0 * error / scale.span


def beyond_error(scale: Scale, side: str, true: float) -> float:
    """Signed error, as % of span, of the answer "at or beyond the `side` end" ("below" or "above").

    The answer is an interval: 0 where the true value lies in it (a pinned pointer), else the
    `reading_error` of the end value, as if the pipeline had read it.
    """
    lo, hi = float(scale.values.min()), float(scale.values.max())
    end = hi if side == "above" else lo
    inside = true < hi if side == "above" else true > lo
    return reading_error(scale, end, true) if inside else 0.0


@dataclass(frozen=True)
class PointerReading:
    """One pointer read on one dial: the value (None where the ray misses the scale) and, then, the side."""

    dial: int
    value: float | None
    beyond: str = ""  # "below" or "above" the scale's range where the ray misses it


def fit_circle(points) -> tuple[np.ndarray, float, float]:
    """(centre, radius, RMS residual) of the least-squares circle through ≥ 3 points (Kåsa's algebraic fit)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a = np.hstack([2.0 * pts, np.ones((len(pts), 1))])
    b = (pts ** 2).sum(axis=1)
    (cx, cy, k), *_ = np.linalg.lstsq(a, b, rcond=None)
    radius = float(np.sqrt(max(k + cx * cx + cy * cy, 0.0)))
    residual = float(np.sqrt(np.mean((np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - radius) ** 2)))
    return np.array([cx, cy]), radius, residual


def arc_value(scale: Scale, crossing: Crossing, tip, direction, tail=None) -> float | None:
    """The reading interpolated by angle along the scale's circle instead of along the chord (Eq. 2).

    Frontal round scales put their points on a circle about the pivot; between two sparse points Eq. 2's
    chord errs by up to ~0.9 % of span (4 segments over 270°), the arc does not. None where the points are
    not concyclic (RMS residual > CIRCLE_TOLERANCE × radius) or the angle falls off the scale.
    """
    if len(scale.points) < 3:
        return None
    centre, radius, residual = fit_circle(scale.points)
    if not radius > 0 or residual > CIRCLE_TOLERANCE * radius:
        return None
    origin, d, _ = pointer_ray(tip, direction, tail)
    # Where the pointer's line meets the circle, nearest the chord crossing.
    oc = origin - centre
    b, c = float(np.dot(d, oc)), float(np.dot(oc, oc) - radius * radius)
    disc = b * b - c
    if disc < 0:
        return None
    p = np.asarray(crossing.point)
    roots = [-b - np.sqrt(disc), -b + np.sqrt(disc)]
    hit = min((origin + t * d for t in roots), key=lambda q: float(np.hypot(*(q - p))))
    angles = np.unwrap(np.arctan2(scale.points[:, 1] - centre[1], scale.points[:, 0] - centre[0]))
    q = crossing.segment
    theta = np.arctan2(hit[1] - centre[1], hit[0] - centre[0])
    theta = angles[q] + (theta - angles[q] + np.pi) % (2 * np.pi) - np.pi
    rising = angles[-1] > angles[0]
    if (theta < angles[0] or theta > angles[-1]) if rising else (theta > angles[0] or theta < angles[-1]):
        return None
    j = int(np.clip(np.searchsorted(angles if rising else -angles, theta if rising else -theta) - 1,
                    0, len(angles) - 2))
    f = (theta - angles[j]) / (angles[j + 1] - angles[j])
    return float(scale.values[j] + f * (scale.values[j + 1] - scale.values[j]))


def read_pointer(dials: Sequence[Scale], tip, direction, tail=None, arc: bool = False) -> PointerReading:
    """Read a pointer on the nearest dial's scale (Eq. 2, or by angle on a circular scale where `arc`).

    A miss says on which end of the scale the pointer lies.
    """
    k = nearest_dial(dials, tip)
    scale = dials[k]
    crossing = scale_crossing(scale, tip, direction, tail)
    if crossing is not None:
        value = arc_value(scale, crossing, tip, direction, tail) if arc else None
        return PointerReading(k, crossing.value if value is None else value)
    tip = np.asarray(tip, dtype=np.float64)
    first_nearer = np.hypot(*(tip - scale.points[0])) <= np.hypot(*(tip - scale.points[-1]))
    end_value = scale.values[0] if first_nearer else scale.values[-1]
    return PointerReading(k, None, "below" if end_value == scale.values.min() else "above")


def nearest_dial(scales: Sequence[Scale], tip) -> int:
    """Index of the dial whose scale polyline is nearest the pointer's tip (k-NN with k = 1, Sec. III-A)."""
    if not scales:
        raise ValueError("a meter needs at least one dial scale")
    return int(np.argmin([s.distance(tip) for s in scales]))


# ---------------------------------------------------------------------------------------------------
# Box assignment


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


# ---------------------------------------------------------------------------------------------------
# Template → image homography by keypoint matching


# Which stage produced a homography (the `homography_stage` column of readings.csv).
STAGE_TRUE = "oracle"  # the true homography (--oracle-homography)
STAGE_ECC = "ecc"      # dense intensity alignment (EccAligner), where keypoints failed
STAGE_POLISHED = "+ecc"  # suffix: a keypoint homography polished by ECC
STAGE_AFFINE = "-affine"  # suffix: an affine model fitted to a detector's matches (no homography was sure)


@dataclass(frozen=True)
class HomographyResult:
    """A template → image homography in full-image coordinates, or the reason there is none.

    `stage` says what produced it: a keypoint detector ("sift", "orb"), "ecc", a keypoint detector
    polished by ECC ("sift+ecc"), or "oracle" (the true one); empty on a failure. `correlation` is the
    final ECC coefficient where ECC ran to the accepted homography.
    """

    homography: np.ndarray | None
    reason: str = ""
    n_matches: int = 0
    n_inliers: int = 0
    stage: str = ""
    correlation: float | None = None

    @property
    def ok(self) -> bool:
        return self.homography is not None


DETECTORS = ("sift", "orb")
ROBUST_ESTIMATORS = {"ransac": cv2.RANSAC, "magsac": cv2.USAC_MAGSAC}


def _box_to_box(t_affine, template_box: Box, i_affine, image_box: Box, points: np.ndarray) -> np.ndarray:
    """Template patch points where the axis-aligned map of the template box onto the image box puts them."""
    def corners(affine, box):
        x, y, w, h = box
        return apply_affine(affine, [(x, y), (x + w, y + h)])

    (t0, t1), (i0, i1) = corners(t_affine, template_box), corners(i_affine, image_box)
    return i0 + (points - t0) * (i1 - i0) / (t1 - t0)


def _descriptor_distances(a: np.ndarray, b: np.ndarray, norm: int) -> np.ndarray:
    """All pairwise descriptor distances: L2 for SIFT, Hamming for ORB's binary strings."""
    if norm == cv2.NORM_HAMMING:
        bits_a, bits_b = np.unpackbits(a, axis=1).astype(np.float32), np.unpackbits(b, axis=1).astype(np.float32)
        return bits_a @ (1 - bits_b).T + (1 - bits_a) @ bits_b.T
    a, b = a.astype(np.float32), b.astype(np.float32)
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return np.sqrt(np.maximum(d2, 0.0))


def _as_3x3(affine: np.ndarray) -> np.ndarray:
    return np.vstack([np.asarray(affine, dtype=np.float64), [0.0, 0.0, 1.0]])


def _box_mask(size: int, affine: np.ndarray, bbox: Box, grow: float) -> np.ndarray:
    """uint8 mask of the meter box (grown by `grow` × its size on each side) in patch pixels."""
    x, y, w, h = bbox
    (x0, y0), (x1, y1) = apply_affine(affine, [(x - grow * w, y - grow * h),
                                               (x + (1 + grow) * w, y + (1 + grow) * h)])
    mask = np.zeros((size, size), np.uint8)
    mask[max(int(np.floor(y0)), 0):max(int(np.ceil(y1)), 0), max(int(np.floor(x0)), 0):max(int(np.ceil(x1)), 0)] = 255
    return mask


def _box_to_box_homography(template_box: Box, image_box: Box) -> np.ndarray:
    """The axis-aligned map of the template box onto the image box (3 × 3): the start of the dense search."""
    tx, ty, tw, th = template_box
    ix, iy, iw, ih = image_box
    sx, sy = iw / tw, ih / th
    return np.array([[sx, 0.0, ix - sx * tx], [0.0, sy, iy - sy * ty], [0.0, 0.0, 1.0]])


def _rotation_about(centre, degrees: float) -> np.ndarray:
    """3 × 3 rotation by `degrees` (clockwise on screen, y down) about `centre`."""
    a = np.deg2rad(degrees)
    c, s = np.cos(a), np.sin(a)
    cx, cy = centre
    return np.array([[c, -s, cx - c * cx + s * cy], [s, c, cy - s * cx - c * cy], [0.0, 0.0, 1.0]])


# Continuous coordinates (pixel centres at i + 0.5) → OpenCV's (pixel centres at integers).
_TO_OPENCV = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])
_FROM_OPENCV = np.linalg.inv(_TO_OPENCV)


def _native_cut(image: np.ndarray, bbox: Box, at_least: int) -> np.ndarray:
    """A meter cut with the patch protocol at its native resolution (1.25 × its larger side), ≥ `at_least` px:
    the start for rendering a large template down to the resolution a camera saw, by area averaging."""
    native = max(int(np.ceil(PATCH_SCALE * max(bbox[2], bbox[3]))), at_least)
    return warp_patch(image, patch_affine(bbox, native), native)


def _gray_patch(image: np.ndarray, bbox: Box, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(affine, float32 gray patch) of a meter cut with the patch protocol at `size` px.

    Larger meters are cut at their native resolution and area-averaged down, so a 640 px template seen
    at 120 px is blurred the way a camera would see it rather than aliased by point sampling.
    """
    patch = _native_cut(image, bbox, size)
    gray = cv2.cvtColor(patch, cv2.COLOR_BGR2GRAY) if patch.ndim == 3 else patch
    if patch.shape[0] > size:
        gray = cv2.resize(gray, (size, size), interpolation=cv2.INTER_AREA)
    return patch_affine(bbox, size), gray.astype(np.float32)


def _plate_mask(size: int, affine: np.ndarray, bbox: Box, inset: float) -> np.ndarray:
    """uint8 mask of the ellipse inscribed in the meter box (shrunk by `inset`) in patch pixels.

    It lies on the plate of round and square meters alike, so the template's own background never counts.
    """
    x, y, w, h = bbox
    (cx, cy), = apply_affine(affine, [(x + w / 2.0, y + h / 2.0)])
    k = float(affine[0][0])
    yy, xx = np.mgrid[0:size, 0:size] + 0.5
    inside = ((xx - cx) / (inset * k * w / 2.0)) ** 2 + ((yy - cy) / (inset * k * h / 2.0)) ** 2 <= 1.0
    return inside.astype(np.uint8) * 255


MOTIONS = {"translation": cv2.MOTION_TRANSLATION, "euclidean": cv2.MOTION_EUCLIDEAN, "affine": cv2.MOTION_AFFINE,
           "homography": cv2.MOTION_HOMOGRAPHY}


def _affine_approximation(homography: np.ndarray, width: int, height: int) -> np.ndarray:
    """The affine map (3 × 3) closest to `homography` in least squares over a grid on the width × height patch.

    ECC's affine motion keeps only the first two rows of its start; a tilted view's perspective row must
    be folded into them first, or the start (and the fit put back under that row) is off the true view.
    """
    homography = np.asarray(homography, dtype=np.float64)
    if np.allclose(homography[2], [0.0, 0.0, 1.0]):
        return homography
    u, v = np.meshgrid(np.linspace(0.0, width, 5), np.linspace(0.0, height, 5))
    source = np.stack([u.ravel(), v.ravel()], axis=1)
    target = project_points(homography, source)
    design = np.hstack([source, np.ones((len(source), 1))])
    affine, *_ = np.linalg.lstsq(design, target, rcond=None)
    return np.vstack([affine.T, [0.0, 0.0, 1.0]])


def _ecc(template: np.ndarray, image: np.ndarray, template_mask: np.ndarray, image_mask: np.ndarray,
         warp: np.ndarray, motion: str, criteria: tuple, gauss_filt_size: int) -> tuple[float, np.ndarray]:
    """One ECC fit of `image` to `template` → (correlation, 3 × 3 warp template → image, OpenCV pixels).

    Only the template's masked pixels count (OpenCV ≥ 4.13 has the template mask; older versions
    count the whole template patch), and only image pixels inside the image.
    """
    kind = MOTIONS[motion]
    if kind != cv2.MOTION_HOMOGRAPHY:
        warp = _affine_approximation(warp, template.shape[1], template.shape[0])
    start = np.ascontiguousarray(warp if kind == cv2.MOTION_HOMOGRAPHY else warp[:2], dtype=np.float32)
    if hasattr(cv2, "findTransformECCWithMask"):
        correlation, fitted = cv2.findTransformECCWithMask(template, image, template_mask, image_mask, start, kind,
                                                           criteria, gauss_filt_size)
    else:
        correlation, fitted = cv2.findTransformECC(template, image, start, kind, criteria, image_mask,
                                                   gauss_filt_size)
    if kind != cv2.MOTION_HOMOGRAPHY:
        fitted = np.vstack([fitted, warp[2:]])
    return float(correlation), fitted


REFINEMENTS = ("none", "ecc", "ecc+polish")


@dataclass
class EccAligner:
    """Template → image homography by dense intensity alignment (OpenCV's ECC, Evangelidis & Psarakis 2008).

    It works where keypoints cannot (small, blurred or glared meters): both meters are cut with the patch
    protocol at the image meter's own resolution (between `min_size` and `max_size` px), so the template
    is rendered down to the scale at which the camera saw the meter, and ECC maximises the correlation of
    the template's plate (the ellipse inscribed in its box, inset by `plate_inset`) with the image, coarse
    to fine over one pyramid level per entry of `motions` (halving each; affine on the coarse levels,
    where 8 homography parameters on a 40 px image diverge), from every start homography given.
    `starts` gives the box-to-box map, turned by each of `rotations` (degrees). `align` returns the
    converged candidates; the matcher accepts the best one with a correlation ≥ `min_correlation` that
    passes its plausibility check and a box IoU ≥ `min_box_iou` (ECC can slide the template inside the
    box to a wrong optimum, so this is stricter than the keypoint stage's).
    """

    max_size: int = 160
    min_size: int = 32
    motions: tuple[str, ...] = ("affine", "affine", "homography")
    iterations: int = 40
    epsilon: float = 1e-4
    gauss_filt_size: int = 5
    min_correlation: float = 0.6
    min_box_iou: float = 0.8
    rotations: tuple[float, ...] = (0.0, -15.0, 15.0)
    plate_inset: float = 0.95

    def starts(self, template_box: Box, image_box: Box) -> list[np.ndarray]:
        """Box-to-box starts: per in-plane rotation of the template about its box centre, the rotated plate
        (round: its inscribed ellipse; square: its corners) is fitted into the image box."""
        x, y, w, h = template_box
        out = []
        for r in self.rotations:
            rotation = _rotation_about((x + w / 2.0, y + h / 2.0), r)
            for outline in (_plate_outlines(template_box) if r else _plate_outlines(template_box)[:1]):
                q = project_points(rotation, outline)
                fitted = (*q.min(axis=0), *(q.max(axis=0) - q.min(axis=0)))
                out.append(_box_to_box_homography(fitted, image_box) @ rotation)
        return out

    def align(self, template_image: np.ndarray, template_box: Box, image: np.ndarray, image_box: Box,
              starts: Sequence[np.ndarray]) -> list[tuple[float, np.ndarray]]:
        """(correlation, template → image homography in full-image coordinates) per start that converged,
        best first."""
        size = int(np.clip(round(PATCH_SCALE * max(image_box[2], image_box[3])), self.min_size, self.max_size))
        i_affine, i_gray = _gray_patch(image, image_box, size)
        t_affine, t_gray = _gray_patch(template_image, template_box, size)
        t_mask = _plate_mask(size, t_affine, template_box, self.plate_inset)
        # Pixels of the image patch that lie outside the image (a meter at the border) never count.
        i_valid = warp_patch(np.full(image.shape[:2], 255, np.uint8), i_affine, size)
        pyramid = []
        levels = len(self.motions)
        for level in range(levels - 1, -1, -1):
            n = max(int(round(size / 2 ** level)), 8)
            shrink = np.diag([n / size, n / size, 1.0])

            def resize(a, interpolation, n=n):
                return a if n == size else cv2.resize(a, (n, n), interpolation=interpolation)

            pyramid.append((self.motions[levels - 1 - level], shrink,
                            resize(t_gray, cv2.INTER_AREA), resize(i_gray, cv2.INTER_AREA),
                            resize(t_mask, cv2.INTER_NEAREST), resize(i_valid, cv2.INTER_NEAREST)))
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, self.iterations, self.epsilon)
        to_i, to_t = _as_3x3(i_affine), _as_3x3(t_affine)
        out = []
        for start in starts:
            warp = to_i @ np.asarray(start, dtype=np.float64) @ np.linalg.inv(to_t)  # template patch → image patch
            correlation = None
            for motion, shrink, t_level, i_level, t_mask_level, i_valid_level in pyramid:
                level_warp = _TO_OPENCV @ shrink @ warp @ np.linalg.inv(shrink) @ _FROM_OPENCV
                level_warp = (level_warp / level_warp[2, 2]).astype(np.float32)
                try:
                    correlation, level_warp = _ecc(t_level, i_level, t_mask_level, i_valid_level, level_warp,
                                                   motion, criteria, self.gauss_filt_size)
                except cv2.error:
                    correlation = None  # ECC diverged, or the image has no contrast to align on
                    break
                warp = np.linalg.inv(shrink) @ _FROM_OPENCV @ level_warp.astype(np.float64) @ _TO_OPENCV @ shrink
            if correlation is None or not np.isfinite(correlation) or abs(np.linalg.det(warp)) < 1e-12:
                continue
            full = np.linalg.inv(to_i) @ warp @ to_t
            out.append((float(correlation), full / full[2, 2]))
        return sorted(out, key=lambda c: -c[0])


@dataclass
class KeypointFit:
    """What one detector's sequential fit found: a sure model, or the weaker ones and why none is sure.

    `weak`: physical models whose box IoU lies between the matcher's `min_box_iou` and `sure_box_iou`,
    in the order found; `affine`: the affine fallback where it passed its checks; `rejected`: physical
    models off the box (starts for the dense stage); `failure`: the reason to report if nothing is used.
    """

    failure: HomographyResult
    sure: HomographyResult | None = None
    weak: list[HomographyResult] = field(default_factory=list)
    affine: HomographyResult | None = None
    rejected: list[np.ndarray] = field(default_factory=list)


@dataclass
class HomographyMatcher:
    """Template patch → image patch homography: SIFT (then ORB) keypoints, Lowe's ratio test, MAGSAC++.

    Both meters are cut with the suite's patch protocol (`benchmark.geometry.patch_affine`) at
    `patch_size` pixels and matched only inside their boxes (grown by `box_margin`), so the
    background never votes (Sec. III-A). Matching is guided: a template keypoint may only pair with
    image keypoints within `guide_radius` × patch size of where the box-to-box map puts it (None:
    unguided); the ratio test then runs among those. The robust fit (`ransac`: "magsac" for
    cv2.USAC_MAGSAC, or "ransac") is sequential: a model is set aside with its inliers and the rest
    tried again, `ransac_rounds` times, until one is *sure*: a physical view (it does not fold, mirror
    or blow up the template box) whose view of the template meter fills the image box with an IoU of
    at least `sure_box_iou` (`box_agreement`; the true view scores ≈ 1). Where no detector gives a sure
    model, an affine model fitted to a detector's matches (`affine`; small and distant meters show
    little perspective, and 3 points pin an affine map where 4 are needed for a homography) is taken
    if it holds `affine_min_inliers` inliers and an IoU of `affine_box_iou`; else the first physical
    model with an IoU of at least `min_box_iou`, unless the dense stage, started from it and from the
    box, passes its checks; if none holds, the meter is reported as degenerate rather than read.
    `refine` adds the dense stage
    (`ecc`, an EccAligner): "ecc" runs it where every keypoint detector failed, from the box-to-box map
    and from each model the keypoint fit set aside, and in place of a weak model where it passes; "ecc+polish" also polishes keypoint homographies
    with it; "none" is keypoints only. A dense result passes the same checks plus ECC's correlation
    threshold; where every stage fails, the first detector's reason is reported. Defaults were tuned on
    Pointer-Synth train and val meters (docs/sections/reading.md).
    """

    detector: str = "sift+orb"
    patch_size: int = 384
    max_features: int = 4000
    ratio: float = 0.9
    ransac: str = "magsac"
    ransac_threshold: float = 3.0
    ransac_rounds: int = 5
    guide_radius: float | None = 0.15
    contrast_threshold: float = 0.02
    min_box_iou: float = 0.6
    sure_box_iou: float = 0.93
    affine: bool = True
    affine_box_iou: float = 0.9
    affine_min_inliers: int = 8
    min_matches: int = 12
    min_inliers: int = 10
    box_margin: float = 0.05
    max_area_ratio: float = 8.0
    refine: str = "ecc"
    match_resolution: bool = True
    resolution_step: int = 16
    ecc: EccAligner = field(default_factory=EccAligner)
    _extractors: list = field(default_factory=list, init=False, repr=False)
    _cache: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self):
        if self.ransac not in ROBUST_ESTIMATORS:
            raise ValueError(f"robust estimator {self.ransac!r}: expected one of {', '.join(ROBUST_ESTIMATORS)}")
        if self.refine not in REFINEMENTS:
            raise ValueError(f"refinement {self.refine!r}: expected one of {', '.join(REFINEMENTS)}")
        names = self.detector.split("+")
        if not names or any(n not in DETECTORS for n in names):
            raise ValueError(f"keypoint detector {self.detector!r}: expected one of {', '.join(DETECTORS)} "
                             "or a fallback chain such as 'sift+orb'")
        for name in names:
            if name == "sift":
                features = cv2.SIFT_create(nfeatures=self.max_features, contrastThreshold=self.contrast_threshold)
                self._extractors.append((name, features, cv2.NORM_L2))
            else:
                self._extractors.append((name, cv2.ORB_create(nfeatures=self.max_features), cv2.NORM_HAMMING))

    def parameters(self) -> dict:
        """The matcher's settings as plain values (for reading_metrics.json)."""
        out = {k: v for k, v in vars(self).items() if not k.startswith("_") and k != "ecc"}
        if self.refine != "none":
            out["ecc"] = {k: list(v) if isinstance(v, tuple) else v for k, v in vars(self.ecc).items()}
        return out

    def seen_at(self, image_box: Box) -> int | None:
        """The patch size at which the camera saw this meter, where that is below `patch_size` (else None),
        rounded to `resolution_step` px so that template keypoints can be cached per resolution."""
        if not self.match_resolution:
            return None
        native = int(round(PATCH_SCALE * max(image_box[2], image_box[3]) / self.resolution_step)) * self.resolution_step
        return max(native, self.resolution_step) if native < self.patch_size else None

    def _describe(self, features, image: np.ndarray, bbox: Box, seen_at: int | None = None):
        affine = patch_affine(bbox, self.patch_size)
        if seen_at is None:
            patch = warp_patch(image, affine, self.patch_size)
        else:
            # A small meter is upsampled into the patch, so the template is first cut at the image meter's
            # resolution and upsampled the same way: both then carry the same blur, and SIFT sees alike.
            patch = cv2.resize(_native_cut(image, bbox, self.patch_size), (seen_at, seen_at),
                               interpolation=cv2.INTER_AREA)
            patch = cv2.resize(patch, (self.patch_size, self.patch_size), interpolation=cv2.INTER_LINEAR)
        gray = cv2.cvtColor(patch, cv2.COLOR_BGR2GRAY) if patch.ndim == 3 else patch
        mask = _box_mask(self.patch_size, affine, bbox, self.box_margin)
        keypoints, descriptors = features.detectAndCompute(gray, mask)
        # OpenCV keypoints sit on pixel centres at integers; the suite's points at i + 0.5.
        points = np.array([k.pt for k in keypoints], dtype=np.float64).reshape(-1, 2) + 0.5
        return affine, points, descriptors

    def match(self, template_image: np.ndarray, template_box: Box, image: np.ndarray, image_box: Box,
              template_key: object = None) -> HomographyResult:
        """The homography mapping template pixels to image pixels of one meter, or a failure reason.

        With a fallback chain ('sift+orb') the next detector is tried when one fails, then the dense
        stage (`refine`); the reason reported is the first detector's. A hashable `template_key` lets
        the template's keypoints be computed once and reused.
        """
        first, set_aside, affines, weaks = None, [], [], []
        seen_at = self.seen_at(image_box)
        for name, features, norm in self._extractors:
            if template_key is None:
                described = self._describe(features, template_image, template_box, seen_at)
            else:
                key = (name, template_key, tuple(template_box), seen_at)
                if key not in self._cache:
                    self._cache[key] = self._describe(features, template_image, template_box, seen_at)
                described = self._cache[key]
            fit = self._match(described, self._describe(features, image, image_box), norm, template_box, image_box)
            if fit.sure is not None:
                return self._polished(replace(fit.sure, stage=name), template_image, template_box, image, image_box)
            first = first or fit.failure
            set_aside += fit.rejected
            if fit.affine is not None:
                affines.append(replace(fit.affine, stage=name + STAGE_AFFINE))
            weaks += [replace(weak, stage=name) for weak in fit.weak]
        # No detector was sure: an affine model that fills the box, else the first weaker homography,
        # which the dense stage (started from it and from the box) replaces where it passes its checks.
        if affines:
            return self._polished(affines[0], template_image, template_box, image, image_box)
        if weaks:
            weak = weaks[0]
            if self.refine != "none":
                starts = [weak.homography] + self.ecc.starts(template_box, image_box)
                dense = self._dense(template_image, template_box, image, image_box, starts)
                if dense is not None:
                    return replace(dense, n_matches=weak.n_matches, n_inliers=weak.n_inliers)
            return weak
        if self.refine == "none":
            return first
        starts = self.ecc.starts(template_box, image_box) + set_aside
        dense = self._dense(template_image, template_box, image, image_box, starts)
        return first if dense is None else replace(dense, n_matches=first.n_matches, n_inliers=first.n_inliers)

    def _polished(self, result: HomographyResult, template_image: np.ndarray, template_box: Box,
                  image: np.ndarray, image_box: Box) -> HomographyResult:
        """A keypoint result, polished by ECC where `refine` is "ecc+polish" and the polish passes the checks."""
        if self.refine != "ecc+polish":
            return result
        polished = self._dense(template_image, template_box, image, image_box, [result.homography])
        if polished is None:
            return result
        return replace(result, homography=polished.homography, stage=result.stage + STAGE_POLISHED,
                       correlation=polished.correlation)

    def _dense(self, template_image: np.ndarray, template_box: Box, image: np.ndarray, image_box: Box,
               starts: Sequence[np.ndarray]) -> HomographyResult | None:
        """The best ECC alignment from `starts` that passes the checks and the correlation threshold, or None."""
        for correlation, homography in self.ecc.align(template_image, template_box, image, image_box, starts):
            if correlation < self.ecc.min_correlation:
                break
            if plausible_homography(homography, template_box, image_box, self.max_area_ratio) and \
                    box_agreement(homography, template_box, image_box) >= max(self.min_box_iou, self.ecc.min_box_iou):
                return HomographyResult(homography, "", stage=STAGE_ECC, correlation=correlation)
        return None

    def _match(self, template, image, norm: int, template_box: Box, image_box: Box) -> KeypointFit:
        """Guided matching, the ratio test and the sequential robust fit of one detector's keypoints."""
        (t_affine, t_pts, t_desc), (i_affine, i_pts, i_desc) = template, image
        if t_desc is None or i_desc is None or len(t_pts) < 2 or len(i_pts) < 2:
            return KeypointFit(HomographyResult(None, FEW_KEYPOINTS))
        distance = _descriptor_distances(t_desc, i_desc, norm)
        if self.guide_radius is not None:
            # The two boxes frame the same dial: a template keypoint may only match image keypoints near
            # where the box-to-box map puts it, which keeps repeated ticks and numerals apart.
            guess = _box_to_box(t_affine, template_box, i_affine, image_box, t_pts)
            far = np.hypot(guess[:, None, 0] - i_pts[None, :, 0], guess[:, None, 1] - i_pts[None, :, 1])
            distance = np.where(far <= self.guide_radius * self.patch_size, distance, np.inf)
        order = np.argsort(distance, axis=1)[:, :2]
        rows = np.arange(len(t_pts))
        best = distance[rows, order[:, 0]]
        second = distance[rows, order[:, 1]] if distance.shape[1] > 1 else np.full(len(t_pts), np.inf)
        keep = np.isfinite(best) & (best < self.ratio * second)
        n_good = int(keep.sum())
        if n_good < self.min_matches:
            return KeypointFit(HomographyResult(None, FEW_MATCHES, n_matches=n_good))
        matched = t_pts[keep], i_pts[order[keep, 0]]
        src, dst = matched
        to_image = np.linalg.inv(_as_3x3(i_affine))

        def in_image(h_patch: np.ndarray) -> np.ndarray:
            full = to_image @ h_patch @ _as_3x3(t_affine)
            return full / full[2, 2]

        fit = KeypointFit(HomographyResult(None, NO_HOMOGRAPHY, n_matches=n_good))
        for _ in range(self.ransac_rounds):
            # Sequential RANSAC: a model that is not sure has its inliers set aside and the rest tried again,
            # since a dial's symmetric ticks can outvote the true view.
            h_patch, inliers = cv2.findHomography(src, dst, ROBUST_ESTIMATORS[self.ransac], self.ransac_threshold)
            n_inliers = int(inliers.sum()) if inliers is not None else 0
            if h_patch is None or n_inliers < self.min_inliers:
                if fit.failure.reason == NO_HOMOGRAPHY:
                    fit.failure = HomographyResult(None, NO_HOMOGRAPHY, n_matches=n_good, n_inliers=n_inliers)
                break
            inlier = inliers.ravel() > 0
            refit, _ = cv2.findHomography(src[inlier], dst[inlier], 0)  # least squares on the inliers
            full = in_image(h_patch if refit is None else refit)
            found = HomographyResult(full, "", n_matches=n_good, n_inliers=n_inliers)
            agreement = box_agreement(full, template_box, image_box)
            if plausible_homography(full, template_box, image_box, self.max_area_ratio):
                if agreement >= self.sure_box_iou:
                    fit.sure = found
                    return fit
                if agreement >= self.min_box_iou:
                    fit.weak.append(found)
                else:
                    fit.rejected.append(full)  # a physical view off the box: a start for the dense stage
            fit.failure = HomographyResult(None, DEGENERATE_HOMOGRAPHY, n_matches=n_good, n_inliers=n_inliers)
            src, dst = src[~inlier], dst[~inlier]
            if len(src) < self.min_matches:
                break
        if self.affine:
            fit.affine = self._affine(*matched, in_image, template_box, image_box)
        return fit

    def _affine(self, src: np.ndarray, dst: np.ndarray, in_image, template_box: Box,
                image_box: Box) -> HomographyResult | None:
        """An affine model of the matches (RANSAC, then refined on its inliers) if it passes the affine checks."""
        model, inliers = cv2.estimateAffine2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=self.ransac_threshold,
                                              maxIters=5000, confidence=0.999)
        if model is None or int(inliers.sum()) < self.affine_min_inliers:
            return None
        full = in_image(_as_3x3(model))
        if not plausible_homography(full, template_box, image_box, self.max_area_ratio) or \
                box_agreement(full, template_box, image_box) < self.affine_box_iou:
            return None
        return HomographyResult(full, "", n_matches=len(src), n_inliers=int(inliers.sum()))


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


def box_agreement(homography: np.ndarray, template_box: Box, image_box: Box) -> float:
    """How well the template meter, seen through `homography`, fills the image meter box (IoU, 0…1).

    The plate is either the template box (square and window meters) or the ellipse inscribed in it
    (round meters); the better of the two projected outlines' boxes is compared with the image box.
    """
    target = np.array([image_box[0], image_box[1], image_box[0] + image_box[2], image_box[1] + image_box[3]])
    best = 0.0
    for outline in _plate_outlines(template_box):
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


# ---------------------------------------------------------------------------------------------------
# Templates (VIA projects of frontal images with scale points)

VALUE_ATTRIBUTE = "value"      # region attribute of a scale point: its scale value
DIAL_ATTRIBUTE = "dial"        # optional region attribute grouping the scale points of one dial
TYPE_ATTRIBUTE = "meter_type"  # file attribute naming the template (else the image's file stem)
_VIA2_COORDS = {"rect": ("x", "y", "width", "height"), "point": ("cx", "cy")}
_VIA3_SHAPES = {1: "point", 2: "rect", 3: "circle", 4: "ellipse", 5: "line", 6: "polyline", 7: "polygon",
                8: "extreme_rect", 9: "extreme_circle"}  # via3 `_VIA_RSHAPE`
# A number written as text: decimal digits only (Python's float() also takes "1_0", "١" and "nan").
_DECIMAL = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")
# A scale point may sit a little outside its meter's box (a scale running past the plate's edge, a
# click beside the border): up to this fraction of the box's larger side it still belongs to it.
POINT_BOX_TOLERANCE = 0.1


@dataclass(frozen=True)
class TemplateMeter:
    """One labelled meter of a template: its box and the scale of each of its dials."""

    bbox: Box
    dials: tuple[Scale, ...]


@dataclass(frozen=True)
class Template:
    """A frontal template image (of a meter type or a checkpoint) with its labelled meters."""

    name: str
    image_path: Path
    meters: tuple[TemplateMeter, ...]

    def image(self) -> np.ndarray:
        image = cv2.imread(str(self.image_path), cv2.IMREAD_COLOR)
        if image is None:
            raise DatasetError(f"{self.image_path}: template '{self.name}': image missing or unreadable")
        return image


def load_templates(source: str | Path) -> dict[str, Template]:
    """Templates by name from a VIA project (or a folder of them) labelled with the convention below.

    Per image: `rect` regions are meters; `point` regions carrying a numeric `value` region attribute
    are scale points, each belonging to the smallest box that contains it (else the box it lies just
    outside of, within POINT_BOX_TOLERANCE of the box size) and grouped into dials by
    an optional `dial` region attribute; the file attribute `meter_type` names the template (else the
    image's file stem). Image paths are relative to the project file's folder, and the image must exist.
    A field of the wrong JSON type, a number that is not finite, a lone surrogate in a name, two scale
    points of one dial with one value or a `value`/`dial` on another shape is a DatasetError naming the
    file, the image, the region and the field.
    """
    source = Path(source)
    files = sorted(source.glob("*.json")) if source.is_dir() else [source]
    if not files:
        raise DatasetError(f"{source}: no VIA project (*.json) found")
    templates: dict[str, Template] = {}
    for path in files:
        for template in _templates_of(path):
            if template.name in templates:
                raise DatasetError(f"{path}: template '{template.name}' is defined twice "
                                   f"(also by {templates[template.name].image_path})")
            templates[template.name] = template
    return templates


def _templates_of(path: Path) -> list[Template]:
    """Templates of one VIA 2 project / VIA 2 export / VIA 3 project file."""
    data = read_json(path)
    if isinstance(data, dict) and "_via_img_metadata" in data:
        _check_version(path, data.get("_via_data_format_version"), 2)
        entries = list(_via2_entries(path, data["_via_img_metadata"]))
    elif isinstance(data, dict) and {"file", "view", "metadata"} <= data.keys():
        project = _typed(data.get("project", {}), dict, str(path), "project")
        _check_version(path, project.get("data_format_version"), 3)
        entries = list(_via3_entries(path, data))
    elif isinstance(data, dict) and data and all(isinstance(v, dict) and "filename" in v for v in data.values()):
        entries = list(_via2_entries(path, data))
    else:
        raise DatasetError(f"{path}: not a VIA 2 or VIA 3 project")
    if not entries:
        raise DatasetError(f"{path}: the VIA project holds no images")
    return [_template(path, *entry) for entry in entries]


def _check_version(path: Path, version: Any, major: int) -> None:
    """A DatasetError unless the project's data format `version` (where given) is `major`.x."""
    if version is not None and str(version).split(".")[0].strip() != str(major):
        raise DatasetError(f"{path}: unknown VIA version {version!r}: templates are VIA 2.x or VIA 3.x projects")


def _via2_entries(path: Path, metadata: Any) -> Iterable[tuple[str, dict, list]]:
    """(image, file attributes, regions) per image of a VIA 2 `_via_img_metadata` (or export) object."""
    if not isinstance(metadata, dict):
        raise DatasetError(f"{path}: '_via_img_metadata' must be an object keyed by filename+size")
    for key, entry in metadata.items():
        if not isinstance(entry, dict) or not isinstance(entry.get("filename"), str):
            raise DatasetError(f"{path}: entry {key!r}: field 'filename' is missing")
        image = _text(entry["filename"], f"{path}: entry {key!r}", "filename")
        ctx = f"{path}: image '{image}'"
        regions = []
        for k, r in enumerate(_typed(entry.get("regions", []), list, ctx, "regions")):
            here = f"{ctx}: region #{k}"
            r = _typed(r, dict, here)
            if "shape_attributes" not in r:
                raise DatasetError(f"{here}: field 'shape_attributes' is missing")
            shape = _typed(r["shape_attributes"], dict, here, "shape_attributes")
            attributes = _typed(r.get("region_attributes", {}), dict, here, "region_attributes")
            name = _text(shape.get("name"), here, "name")
            coords = [shape.get(f) for f in _VIA2_COORDS.get(name, ())]
            regions.append((f"region #{k} ({name})", name, coords, attributes))
        yield image, _typed(entry.get("file_attributes", {}), dict, ctx, "file_attributes"), regions


def _via3_entries(path: Path, data: dict) -> Iterable[tuple[str, dict, list]]:
    """(image, file attributes, regions) per view of a VIA 3 project."""
    names = {}
    for aid, a in _typed(data.get("attribute", {}), dict, str(path), "attribute").items():
        names[str(aid)] = _text(_typed(a, dict, f"{path}: attribute {aid!r}").get("aname", str(aid)),
                                f"{path}: attribute {aid!r}", "aname")
    files = _typed(data["file"], dict, str(path), "file")
    view_image: dict[str, str] = {}
    for vid, view in _typed(data["view"], dict, str(path), "view").items():
        ctx = f"{path}: view {vid!r}"
        fids = _typed(_typed(view, dict, ctx).get("fid_list"), list, ctx, "fid_list")
        if len(fids) != 1:
            raise DatasetError(f"{ctx} shows {len(fids)} files; a template view shows one image")
        file = files.get(str(fids[0]))
        if not isinstance(file, dict):
            raise DatasetError(f"{ctx}: file {str(fids[0])!r} is not in 'file'")
        view_image[str(vid)] = _text(file.get("fname"), f"{path}: file {str(fids[0])!r}", "fname")
    entries: dict[str, tuple[dict, list]] = {v: ({}, []) for v in view_image}
    for mid, m in _typed(data["metadata"], dict, str(path), "metadata").items():
        ctx = f"{path}: metadata {mid!r}"
        m = _typed(m, dict, ctx)
        vid = str(m.get("vid"))
        if vid not in entries:
            raise DatasetError(f"{ctx}: view {vid!r} is not in 'view'")
        ctx = f"{path}: image '{view_image[vid]}': metadata {mid!r}"
        if m.get("z"):
            raise DatasetError(f"{ctx}: temporal (video/audio) annotations are not supported")
        attributes = {names.get(str(k), str(k)): v for k, v in _typed(m.get("av", {}), dict, ctx, "av").items()}
        xy = _typed(m.get("xy", []), list, ctx, "xy")
        if not xy:
            entries[vid][0].update(attributes)
            continue
        code = _number(xy[0], ctx, "xy[0]")
        if not code.is_integer():
            raise DatasetError(f"{ctx}: field 'xy[0]' (the shape code) must be an integer, got {xy[0]!r}")
        shape = _VIA3_SHAPES.get(int(code), f"shape code {int(code)}")
        entries[vid][1].append((f"metadata {mid!r} ({shape})", shape, xy[1:], attributes))
    for vid, image in view_image.items():
        yield image, *entries[vid]


def _typed(value: Any, kind: type, ctx: str, field: str | None = None) -> Any:
    """`value` if it is a `kind` (dict or list), else a DatasetError naming `ctx` and the field (or the record)."""
    if not isinstance(value, kind):
        expected = "an object" if kind is dict else "a list"
        subject = f"field '{field}' must" if field else "must"
        raise DatasetError(f"{ctx}: {subject} be {expected}, got {json_kind(value)}")
    return value


def _text(value: Any, ctx: str, field: str) -> str:
    """`value` if it is a string that UTF-8 can write (no lone surrogate like "\\udcff"), else a DatasetError."""
    if not isinstance(value, str):
        raise DatasetError(f"{ctx}: field '{field}' must be text, got {json_kind(value)}")
    return utf8_text(value, f"{ctx}: field '{field}'")


def _label(value: Any, ctx: str, field: str) -> str:
    """An attribute's text, stripped; an integer reads as its digits, another JSON type is a DatasetError."""
    if isinstance(value, int) and not isinstance(value, bool):
        value = str(value)
    return _text(value, ctx, field).strip()


def _box_gap(box: Box, point: Point) -> float:
    """Distance from `point` to `box` (0 inside)."""
    x, y, w, h = box
    return float(np.hypot(max(x - point[0], 0.0, point[0] - x - w), max(y - point[1], 0.0, point[1] - y - h)))


def _number(value: Any, ctx: str, field: str) -> float:
    """A finite float from a JSON number or decimal text, else a DatasetError naming `ctx` and the field."""
    if isinstance(value, str) and _DECIMAL.fullmatch(value.strip()):
        number = float(value)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the float range, e.g. 10**400
            raise DatasetError(f"{ctx}: field '{field}' must be a finite number, got an integer of "
                               f"{len(str(value))} digits") from None
    else:
        number = float("nan")
    if not np.isfinite(number):
        raise DatasetError(f"{ctx}: field '{field}' must be a finite number, got {value!r}")
    return number


def _dial_order(name: str) -> tuple:
    """Dials named 0, 1, 2 … in numeric order (Pointer-Synth's dial indices), other names after, by name."""
    return (0, int(name), "") if name.isdecimal() else (1, 0, name)


def _template(path: Path, image: str, file_attributes: Mapping, regions: list) -> Template:
    """Assemble one template: give each scale point to the smallest box containing it, group by dial."""
    boxes: list[Box] = []
    points: list[tuple[str, Point, float, str]] = []
    for where, shape, coords, attributes in regions:
        ctx = f"{path}: image '{image}': {where}"
        for attribute in (VALUE_ATTRIBUTE, DIAL_ATTRIBUTE):  # on a box or a pointer: a mislabelled scale point
            if shape != "point" and _label(attributes.get(attribute, ""), ctx, attribute):
                raise DatasetError(f"{ctx}: region attribute '{attribute}' belongs to a scale point (a point region)")
        if shape == "rect":
            if len(coords) != 4:
                raise DatasetError(f"{ctx}: a meter box needs x, y, width, height")
            x, y, w, h = (_number(c, ctx, f) for c, f in zip(coords, ("x", "y", "width", "height")))
            if w <= 0 or h <= 0:
                raise DatasetError(f"{ctx}: meter box has zero or negative size ({w} x {h})")
            boxes.append((x, y, w, h))
        elif shape == "point":
            if len(coords) != 2:
                raise DatasetError(f"{ctx}: a scale point needs cx, cy")
            if VALUE_ATTRIBUTE not in attributes:
                raise DatasetError(f"{ctx}: a scale point needs region attribute '{VALUE_ATTRIBUTE}'")
            xy = (_number(coords[0], ctx, "cx"), _number(coords[1], ctx, "cy"))
            points.append((where, xy, _number(attributes[VALUE_ATTRIBUTE], ctx, VALUE_ATTRIBUTE),
                           _label(attributes.get(DIAL_ATTRIBUTE, ""), ctx, DIAL_ATTRIBUTE)))
        # Pointers and other shapes are not part of the template.
    ctx = f"{path}: image '{image}'"
    name = _label(file_attributes.get(TYPE_ATTRIBUTE, ""), ctx, TYPE_ATTRIBUTE) or Path(image).stem
    if not boxes:
        raise DatasetError(f"{ctx}: template '{name}' has no meter box (rect region)")
    dials: list[dict[str, list[tuple[str, Point, float]]]] = [{} for _ in boxes]
    for where, xy, value, dial in points:
        inside = [i for i, b in enumerate(boxes) if _box_gap(b, xy) <= POINT_BOX_TOLERANCE * max(b[2], b[3])]
        if not inside:
            raise DatasetError(f"{ctx}: {where}: scale point ({xy[0]:g}, {xy[1]:g}) lies in no meter box")
        owner = min(inside, key=lambda i: (_box_gap(boxes[i], xy) > 0, boxes[i][2] * boxes[i][3]))
        dials[owner].setdefault(dial, []).append((where, xy, value))
    meters = []
    for k, (box, by_dial) in enumerate(zip(boxes, dials)):
        if not by_dial:
            raise DatasetError(f"{ctx}: meter box #{k} of template '{name}' has no scale points")
        scales = []
        for dial, labelled in sorted(by_dial.items(), key=lambda kv: _dial_order(kv[0])):
            here = f"{ctx}: meter box #{k}, dial {dial!r}"
            _distinct_values(labelled, here)
            try:
                scales.append(Scale.from_unordered([p for _, p, _ in labelled], [v for _, _, v in labelled], dial))
            except ValueError as e:
                raise DatasetError(f"{here}: {e}") from None
        meters.append(TemplateMeter(box, tuple(scales)))
    image_path = (path.parent / image).resolve()
    if path.parent.resolve() not in image_path.parents:
        raise DatasetError(f"{ctx} escapes the template folder")
    if not image_path.is_file():
        raise DatasetError(f"{ctx}: template image {image_path} not found")
    return Template(name=name, image_path=image_path, meters=tuple(meters))


def _distinct_values(labelled: Sequence[tuple[str, Point, float]], ctx: str) -> None:
    """A DatasetError naming both regions where two scale points of one dial carry the same value."""
    first: dict[float, str] = {}
    for where, _, value in labelled:
        if value in first:
            raise DatasetError(f"{ctx}: {first[value]} and {where} both have value {value:g}")
        first[value] = where


# ---------------------------------------------------------------------------------------------------
# Ground-truth readings (Pointer-Synth's extras.json joined with the built COCO split)

EXTRAS_FILE = "extras.json"
TEMPLATES_DIR = "templates"
# Extras and COCO describe the same point; they may differ by the 4-decimal rounding of both files.
_JOIN_TOLERANCE = 0.05


@dataclass(frozen=True)
class TruePointer:
    """A labelled pointer with its true reading: tip and labelled tail (image px), dial index, value."""

    pointer_id: int
    dial: int
    value: float
    tip: Point
    tail: Point


@dataclass(frozen=True)
class TrueMeter:
    """A meter's template name, true template → image homography and its labelled pointers' readings."""

    image_id: int
    meter_id: int
    bbox: Box
    template: str
    homography: np.ndarray
    pointers: tuple[TruePointer, ...]


def load_truth(root: str | Path, records: Sequence[ImageRecord]) -> dict[tuple[int, int], TrueMeter]:
    """True readings of the meters of `records` from `ROOT/extras.json`, keyed by (image id, meter id).

    The join goes by the entry's `image_id` (written by `make_synthetic`), else through the source
    file names of `meta.json`; the meters of an image are in the same order in both files, and each
    labelled pointer is found in the extras by its tip. Coordinates are scaled to the annotated image
    size where they differ.
    """
    root = Path(root)
    extras_path, meta_path = root / EXTRAS_FILE, root / "meta.json"
    if not extras_path.is_file():
        raise DatasetError(f"{extras_path}: file not found; the reading benchmark needs the true readings "
                           "that `python -m pointer10k make-synthetic` writes there")
    extras = read_json(extras_path)
    entries = extras.get("images") if isinstance(extras, dict) else extras
    if not isinstance(entries, list):
        raise DatasetError(f"{extras_path}: expected a list of image entries (or an object with 'images')")
    by_id: dict[int, Mapping[str, Any]] = {}
    first: dict[int, int] = {}
    for k, e in enumerate(entries):
        ctx = f"{extras_path}: image entry #{k}"
        if "image_id" in _typed(e, dict, ctx):
            image_id = _integer(e["image_id"], ctx, "image_id")
            if image_id in by_id:
                raise DatasetError(f"{extras_path}: image entries #{first[image_id]} and #{k} both have "
                                   f"image_id {image_id}")
            by_id[image_id], first[image_id] = e, k
    if not by_id:  # extras written before the build: join through meta.json's source file names
        by_id = _by_source_file(meta_path, {str(e.get("file_name")): e for e in entries})
    truth: dict[tuple[int, int], TrueMeter] = {}
    for record in records:
        if record.id not in by_id:
            raise DatasetError(f"{extras_path}: image {record.id} ({record.file_name}) has no extras entry")
        entry = by_id[record.id]
        name = entry.get("file_name", record.file_name)
        ctx = f"{extras_path}: image '{name}' (id {record.id})"
        meters = _typed(entry.get("meters", []), list, ctx, "meters")
        if len(meters) != len(record.meters):
            raise DatasetError(f"{ctx}: {len(meters)} meters in the extras, {len(record.meters)} in the annotations")
        width, height = (_number(entry.get(f, getattr(record, f)), ctx, f) for f in ("width", "height"))
        if width <= 0 or height <= 0:
            raise DatasetError(f"{ctx}: fields 'width' and 'height' must be positive, got {width:g} × {height:g}")
        sx, sy = record.width / width, record.height / height
        for k, (meter, extra) in enumerate(zip(record.meters, meters)):
            where = f"{ctx}: meter #{k}"
            truth[(record.id, meter.id)] = _true_meter(record.id, meter, _typed(extra, dict, where), sx, sy, where)
    return truth


def _by_source_file(meta_path: Path, by_name: Mapping[str, Mapping[str, Any]]) -> dict[int, Mapping[str, Any]]:
    """Extras entries by image id through meta.json's `source_files` (image id → source file name)."""
    meta = read_json(meta_path)
    sources = _typed(meta.get("source_files", {}) if isinstance(meta, dict) else {}, dict, str(meta_path),
                     "source_files")
    by_id = {}
    for i, name in sources.items():
        image_id = _integer(i, f"{meta_path}: source_files", "image id")
        name = _text(name, f"{meta_path}: source_files: image {image_id}", "file name")
        if name in by_name:
            by_id[image_id] = by_name[name]
    return by_id


def _integer(value: Any, ctx: str, field: str) -> int:
    """An integer from a JSON number or decimal text, else a DatasetError naming `ctx` and the field."""
    number = _number(value, ctx, field)
    if not number.is_integer():
        raise DatasetError(f"{ctx}: field '{field}' must be an integer, got {value!r}")
    return int(number)


def _field(record: Mapping[str, Any], key: str, ctx: str) -> Any:
    """`record[key]`, else a DatasetError saying that the field is missing."""
    if key not in record:
        raise DatasetError(f"{ctx}: field '{key}' is missing")
    return record[key]


def _numbers(value: Any, n: int, ctx: str, field: str) -> np.ndarray:
    """A list of `n` finite numbers as a float64 array, else a DatasetError naming the field (and the entry)."""
    if not isinstance(value, list) or len(value) != n:
        got = f"a list of {len(value)}" if isinstance(value, list) else json_kind(value)
        raise DatasetError(f"{ctx}: field '{field}' must be a list of {n} numbers, got {got}")
    return np.array([_number(v, ctx, f"{field}[{i}]") for i, v in enumerate(value)])


def _homography(value: Any, ctx: str) -> np.ndarray:
    """A 3 × 3 invertible matrix with h33 ≠ 0 from 3 lists of 3 numbers, else a DatasetError."""
    if not (isinstance(value, list) and len(value) == 3 and all(isinstance(r, list) and len(r) == 3 for r in value)):
        raise DatasetError(f"{ctx}: field 'homography' must be a 3 × 3 matrix (3 lists of 3 numbers)")
    h = np.array([_numbers(row, 3, ctx, f"homography[{i}]") for i, row in enumerate(value)])
    if h[2, 2] == 0 or np.linalg.matrix_rank(h) < 3:
        raise DatasetError(f"{ctx}: field 'homography' must be invertible with h33 ≠ 0")
    return h


def _true_meter(image_id: int, meter, extra: Mapping[str, Any], sx: float, sy: float, where: str) -> TrueMeter:
    """One meter's truth from its extras entry, in the annotated image's pixels."""
    bbox = _numbers(_field(extra, "bbox", where), 4, where, "bbox") * [sx, sy, sx, sy]
    if np.abs(bbox - meter.bbox).max() > _JOIN_TOLERANCE * max(1.0, sx, sy):
        raise DatasetError(f"{where}: box {bbox.round(2).tolist()} does not match annotation box {meter.bbox}")
    labelled = []
    for d, dial in enumerate(_typed(extra.get("dials", []), list, where, "dials")):
        ctx = f"{where}: dial {d}"
        for j, q in enumerate(_typed(_typed(dial, dict, ctx).get("pointers", []), list, ctx, "pointers")):
            here = f"{ctx}: pointer #{j}"
            visible = _typed(q, dict, here).get("visible", q.get("tail") is not None)
            if not isinstance(visible, bool):
                raise DatasetError(f"{here}: field 'visible' must be true or false, got {visible!r}")
            if visible:
                labelled.append((d, _number(_field(q, "reading", here), here, "reading"),
                                 _numbers(_field(q, "tip", here), 2, here, "tip") * [sx, sy]))
    pointers = []
    for p in meter.pointers:
        dist = [np.hypot(*(tip - p.tip)) for _, _, tip in labelled]
        if not dist or min(dist) > _JOIN_TOLERANCE * max(1.0, sx, sy):
            raise DatasetError(f"{where}: pointer {p.id} (tip {p.tip}) has no true reading in the extras")
        d, value, _ = labelled[int(np.argmin(dist))]
        pointers.append(TruePointer(p.id, d, value, p.tip, p.tail))
    h = np.diag([sx, sy, 1.0]) @ _homography(_field(extra, "homography", where), where)
    template = _text(_field(extra, "meter_type", where), where, "meter_type")
    return TrueMeter(image_id, meter.id, meter.bbox, template, h / h[2, 2], tuple(pointers))


# ---------------------------------------------------------------------------------------------------
# The reading benchmark

INTERPOLATIONS = ("chord", "arc")
READING_THRESHOLDS = (0.5, 1.0, 3.0, 5.0)  # % of span: the acceptance check, and the paper's field figures
COLUMNS = ("image_id", "meter_id", "pointer_id", "meter_type", "dial", "predicted_dial", "true_value",
           "predicted_value", "beyond", "span", "error_pct", "failure", "homography_stage")


@dataclass(frozen=True)
class Candidate:
    """A pointer to read: tip, tail → tip direction, the tail where known, and the method's score."""

    tip: Point
    direction: Point
    tail: Point | None = None
    score: float = 1.0


def template_meters_of(boxes: Sequence[Box], template: Template) -> list[int | None]:
    """For each image meter box, the index of its template meter (None where none is assigned).

    A template with one meter is a model of a meter type and pairs with every meter of that type; a
    template with several (one capture of a checkpoint) is paired box to box by the Hungarian method.
    """
    if len(template.meters) == 1:
        return [0] * len(boxes)
    paired = dict(assign_boxes(boxes, [t.bbox for t in template.meters]))
    return [paired.get(i) for i in range(len(boxes))]


def match_meters(image: np.ndarray, boxes: Sequence[Box], template: Template, matcher: HomographyMatcher,
                 template_image: np.ndarray | None = None) -> list[tuple[TemplateMeter | None, HomographyResult]]:
    """Per meter box of `image`: its template meter and the template → image homography, or why there is none."""
    template_image = template.image() if template_image is None else template_image
    out = []
    for box, k in zip(boxes, template_meters_of(boxes, template)):
        if k is None:
            out.append((None, HomographyResult(None, NO_TEMPLATE)))
        else:
            t_meter = template.meters[k]
            out.append((t_meter, matcher.match(template_image, t_meter.bbox, image, box,
                                               template_key=(template.name, k))))
    return out


def read_candidate(t_meter: TemplateMeter, homography: np.ndarray, candidate: Candidate,
                   interpolation: str = "chord") -> PointerReading:
    """Read one pointer of an image meter with its template meter and template → image homography.

    "chord": Eq. 1 projects the scale points into the image, Eq. 2 reads there (the paper). "arc": the
    pointer goes back through M⁻¹ into the frontal template, where round scales are circles.
    """
    if interpolation == "arc":
        return read_pointer(t_meter.dials, *_to_template(homography, candidate), arc=True)
    dials = [d.project(homography) for d in t_meter.dials]
    return read_pointer(dials, candidate.tip, candidate.direction, candidate.tail)


def read_meters(image: np.ndarray, boxes: Sequence[Box], template: Template,
                candidates: Sequence[Sequence[Candidate]], matcher: HomographyMatcher | None = None,
                interpolation: str = "chord") -> list[tuple[HomographyResult, list[PointerReading]]]:
    """Read the meters of one capture (no ground truth): per box, the homography and one reading per candidate.

    This is the deployment path of Sec. III-A: boxes from a meter detector, `candidates` from a pointer
    detector (in image pixels), `template` labelled once per meter type or checkpoint. Where there is
    no homography the readings list is empty and the result says why.
    """
    matcher = HomographyMatcher() if matcher is None else matcher
    out = []
    for (t_meter, homography), found in zip(match_meters(image, boxes, template, matcher), candidates):
        readings = [read_candidate(t_meter, homography.homography, c, interpolation) for c in found] \
            if homography.ok else []
        out.append((homography, readings))
    return out


def _homographies(record: ImageRecord, image: np.ndarray | None, truth: Mapping[tuple[int, int], TrueMeter],
                  templates: Mapping[str, Template], matcher: HomographyMatcher | None,
                  template_images: dict[str, np.ndarray]) -> dict[int, tuple[TemplateMeter | None, HomographyResult]]:
    """Per meter of `record`: template meter and homography, matched, or the true one where `matcher` is None."""
    out: dict[int, tuple[TemplateMeter | None, HomographyResult]] = {}
    by_template: dict[str, list] = {}
    for meter in record.meters:
        name = truth[(record.id, meter.id)].template
        if name not in templates:
            out[meter.id] = (None, HomographyResult(None, NO_TEMPLATE))
        else:
            by_template.setdefault(name, []).append(meter)
    for name, meters in by_template.items():
        template, boxes = templates[name], [m.bbox for m in meters]
        if matcher is None:
            views = [(None, HomographyResult(None, NO_TEMPLATE)) if k is None else
                     (template.meters[k], HomographyResult(truth[(record.id, m.id)].homography, stage=STAGE_TRUE))
                     for m, k in zip(meters, template_meters_of(boxes, template))]
        else:
            if name not in template_images:
                template_images[name] = template.image()
            views = match_meters(image, boxes, template, matcher, template_images[name])
        out.update({m.id: view for m, view in zip(meters, views)})
    return out


def _pair(truths: Sequence[TruePointer], candidates: Sequence[Candidate]) -> dict[int, Candidate]:
    """The k best-scored candidates (k = number of labelled pointers) paired to them by tip distance."""
    best = sorted(candidates, key=lambda c: -c.score)[:len(truths)]
    if not best or not truths:
        return {}
    cost = np.array([[np.hypot(c.tip[0] - t.tip[0], c.tip[1] - t.tip[1]) for c in best] for t in truths])
    rows, cols = linear_sum_assignment(cost)
    return {int(r): best[c] for r, c in zip(rows, cols)}


def _to_template(homography: np.ndarray, candidate: Candidate) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(tip, direction, tail) of an image pointer mapped into the template frame (lines stay lines)."""
    inverse = np.linalg.inv(homography)
    tip = np.asarray(candidate.tip, dtype=np.float64)
    d = np.asarray(candidate.direction, dtype=np.float64)
    behind = tip - d / np.hypot(*d)  # one pixel back along the pointer
    tip_t, behind_t = project_points(inverse, [tip, behind])
    tail_t = None if candidate.tail is None else project_points(inverse, [candidate.tail])[0]
    return tip_t, tip_t - behind_t, tail_t


def _row(meter: TrueMeter, truth: TruePointer, t_meter: TemplateMeter | None, homography: HomographyResult,
         candidate: Candidate | None, interpolation: str = "chord") -> dict:
    """One readings.csv row: the true reading, the pipeline's reading and its error (or failure)."""
    row = {"image_id": meter.image_id, "meter_id": meter.meter_id, "pointer_id": truth.pointer_id,
           "meter_type": meter.template, "dial": truth.dial, "predicted_dial": None, "true_value": truth.value,
           "predicted_value": None, "beyond": "", "span": None, "error_pct": None, "failure": "",
           "homography_stage": homography.stage}
    if t_meter is None or not homography.ok:
        row["failure"] = homography.reason or NO_TEMPLATE
        return row
    if truth.dial >= len(t_meter.dials):
        raise DatasetError(f"template '{meter.template}': pointer {truth.pointer_id} belongs to dial {truth.dial}, "
                           f"the template has {len(t_meter.dials)}")
    true_scale = t_meter.dials[truth.dial]
    row["span"] = true_scale.span
    if candidate is None:
        row["failure"] = NO_POINTER
        return row
    reading = read_candidate(t_meter, homography.homography, candidate, interpolation)
    row["predicted_dial"] = reading.dial
    if reading.value is None:
        row["beyond"] = reading.beyond
        if reading.dial == truth.dial and not true_scale.closed:
            row["error_pct"] = beyond_error(true_scale, reading.beyond, truth.value)
        else:
            row["failure"] = OUT_OF_RANGE
        return row
    row["predicted_value"] = reading.value
    row["error_pct"] = reading_error(true_scale, reading.value, truth.value)
    return row


def read_split(root: str | Path, split: str = "test", method=None, *, oracle_pointers: bool = False,
               oracle_homography: bool = False, matcher: HomographyMatcher | None = None,
               templates: Mapping[str, Template] | None = None, limit: int | None = None,
               batch_size: int = 16, interpolation: str = "chord", progress: bool = True) -> pd.DataFrame:
    """Read every labelled pointer of `split` end to end and compare with its true reading (readings.csv rows).

    `method` (an ImageMethod or PatchMethod) detects the pointers unless `oracle_pointers` hands the
    labelled tip and tail over; homographies come from keypoint matching unless `oracle_homography`
    takes the true ones. The two switches separate pointer errors from matching errors.
    `interpolation` is "chord" (the paper's Eq. 2 in the image) or "arc" (by angle on circular scales,
    in the template frame).
    """
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation {interpolation!r}: expected one of {', '.join(INTERPOLATIONS)}")
    root = Path(root)
    records, image_dir = load_split(root, split)
    records = first_images(records, limit)
    truth = load_truth(root, records)
    templates = load_templates(root / TEMPLATES_DIR) if templates is None else templates
    if not oracle_homography and matcher is None:
        matcher = HomographyMatcher()
    candidates = _truth_candidates(truth) if oracle_pointers else _method_candidates(
        method, records, image_dir, batch_size, progress)
    from benchmark.patches import read_image

    rows, template_images = [], {}
    for record in tqdm(records, desc="reading", unit="image", disable=not progress):
        image = None if oracle_homography else read_image(image_dir, record)
        views = _homographies(record, image, truth, templates, None if oracle_homography else matcher,
                              template_images)
        for meter in record.meters:
            true_meter = truth[(record.id, meter.id)]
            t_meter, homography = views[meter.id]
            paired = _pair(true_meter.pointers, candidates.get((record.id, meter.id), []))
            for k, p in enumerate(true_meter.pointers):
                rows.append(_row(true_meter, p, t_meter, homography, paired.get(k), interpolation))
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _truth_candidates(truth: Mapping[tuple[int, int], TrueMeter]) -> dict[tuple[int, int], list[Candidate]]:
    """The oracle: every labelled pointer as a candidate, tail included."""
    return {key: [Candidate(p.tip, (p.tip[0] - p.tail[0], p.tip[1] - p.tail[1]), p.tail) for p in m.pointers]
            for key, m in truth.items()}


def _method_candidates(method, records: Sequence[ImageRecord], image_dir: Path, batch_size: int,
                       progress: bool) -> dict[tuple[int, int], list[Candidate]]:
    """The method's pointers per (image id, meter id), in original pixels, via the runner's patch protocol."""
    if method is None:
        raise ValueError("a method is needed to detect pointers (or use the pointer oracle)")
    from benchmark.runner import predict_split

    inference = predict_split(method, records, image_dir, batch_size=batch_size, progress=progress)
    boxes = {r.id: r.meters for r in records}
    out: dict[tuple[int, int], list[Candidate]] = {}
    for p in inference.predictions:
        if not (np.isfinite([*p.tip, *p.direction]).all() and np.hypot(*p.direction) > 0):
            log.warning("image %d: a pointer without a usable tip or direction is ignored", p.image_id)
            continue
        meter_id = p.meter_id
        if meter_id is None:  # a whole-image method that did not say: the smallest box holding the tip
            inside = [m for m in boxes[p.image_id] if m.bbox[0] <= p.tip[0] <= m.bbox[0] + m.bbox[2]
                      and m.bbox[1] <= p.tip[1] <= m.bbox[1] + m.bbox[3]]
            if not inside:
                continue
            meter_id = min(inside, key=lambda m: m.area).id
        out.setdefault((p.image_id, meter_id), []).append(Candidate(p.tip, p.direction, None, p.score))
    return out


def reading_metrics(rows: pd.DataFrame) -> dict:
    """reading_metrics.json: median |error| (% of span), shares within ±0.5/1/3/5 %, failure rate and reasons.

    Shares count every labelled pointer (a failure is never within); a meter is within when all its
    pointers are. The median is over the pointers that were read.
    """
    error = pd.to_numeric(rows["error_pct"], errors="coerce").abs()
    failed = rows["failure"].fillna("") != ""
    stage = rows["homography_stage"].fillna("") if "homography_stage" in rows else pd.Series("", index=rows.index)
    meters = rows.assign(abs_error=error.fillna(np.inf)).groupby(["image_id", "meter_id"])["abs_error"].max()
    share = lambda mask: float(mask.mean()) if len(mask) else None  # noqa: E731
    return {
        "n_pointers": int(len(rows)),
        "n_meters": int(len(meters)),
        "median_abs_error_pct": float(error.median()) if error.notna().any() else None,
        "mean_abs_error_pct": float(error.mean()) if error.notna().any() else None,
        "within_pct": {f"{t:g}": share(error.fillna(np.inf) <= t) for t in READING_THRESHOLDS},
        "meters_within_pct": {f"{t:g}": share(meters <= t) for t in READING_THRESHOLDS},
        "failure_rate": share(failed),
        "failures": {str(k): int(v) for k, v in rows.loc[failed, "failure"].value_counts().sort_index().items()},
        "wrong_dial": int(((rows["predicted_dial"].notna()) & (rows["predicted_dial"] != rows["dial"])).sum()),
        "homography_stages": {str(k): int(v) for k, v in
                              rows.loc[stage != "", "homography_stage"].value_counts().sort_index().items()},
    }


def metrics_frame(metrics: Mapping[str, Any], label: str) -> pd.DataFrame:
    """One table row for people: pointers, median |error|, shares within ±0.5/1/3/5 % of span, failure rate."""
    def pct(v):
        return None if v is None else 100.0 * v

    row = {"pointers": metrics["n_pointers"], "median |err| %": metrics["median_abs_error_pct"],
           **{f"±{k}%": pct(v) for k, v in metrics["within_pct"].items()},
           "meters ±0.5%": pct(metrics["meters_within_pct"]["0.5"]), "failed %": pct(metrics["failure_rate"])}
    return pd.DataFrame([row], index=pd.Index([label], name="reading"))


def default_reading_dir(label: str, split: str, oracle_homography: bool, interpolation: str,
                        detector: str = "sift+orb", refine: str = "ecc") -> Path:
    """`results/reading-<method>-<split>[-oracle-h][-<detector>][-refine-<refine>][-arc]`: every setting that
    changes the numbers names the folder, so that runs with other settings never overwrite each other."""
    name = f"reading-{label.replace(':', '-').replace('.', '-')}-{split}"
    if oracle_homography:
        name += "-oracle-h"
    else:
        name += ("" if detector == "sift+orb" else "-" + detector.replace("+", "-")) + \
            ("" if refine == "ecc" else "-refine-" + refine.replace("+", "-"))
    return Path("results") / (name + ("-arc" if interpolation == "arc" else ""))


def run_reading(method: str | None = None, data: str | Path | None = None, split: str = "test", *,
                oracle_pointers: bool = False, oracle_homography: bool = False, out: str | Path | None = None,
                checkpoint: str | Path | None = None, device: str | None = None, batch_size: int = 16,
                detector: str = "sift+orb", refine: str = "ecc", interpolation: str = "chord",
                limit: int | None = None, force: bool = False, progress: bool = True,
                method_options: dict | None = None) -> tuple[pd.DataFrame, dict, Path]:
    """The reading benchmark of one configuration: rows and metrics, written to `out` atomically."""
    from benchmark.method import load_method
    from benchmark.runner import resolve_data, run_inputs
    from pointer10k import fileio
    from pointer10k.protocol import canonical_split

    split = canonical_split(split)
    if not oracle_pointers and not method:
        raise ValueError("--method is required unless --oracle-pointers is given")
    label = "oracle" if oracle_pointers else str(method)
    short = split.replace("_pointer", "")
    out_dir = Path(out) if out is not None else default_reading_dir(label, short, oracle_homography, interpolation,
                                                                  detector, refine)
    root = resolve_data(data)
    model = None if oracle_pointers else load_method(method, method_options, checkpoint=checkpoint, device=device,
                                                     batch_size=batch_size)
    inputs = run_inputs(root, model)
    fileio.check_output_path(out_dir, force, inputs=inputs)  # before the readings, not after them
    matcher = None if oracle_homography else HomographyMatcher(detector=detector, refine=refine)
    rows = read_split(root, split, model, oracle_pointers=oracle_pointers, oracle_homography=oracle_homography,
                      matcher=matcher, limit=limit, batch_size=batch_size, interpolation=interpolation,
                      progress=progress)
    metrics = {
        **reading_metrics(rows),
        "method": label, "split": split, "data": str(root),
        "method_options": method_options or {},
        "oracle_pointers": oracle_pointers, "oracle_homography": oracle_homography,
        "matcher": None if matcher is None else matcher.parameters(),
        "interpolation": interpolation,
        "reading": ("Eq. 2 on the chord between consecutive scale points, in image pixels (Sec. III-A)"
                    if interpolation == "chord" else
                    "by angle between consecutive scale points on the fitted scale circle, in the template frame "
                    "(Eq. 2 on the chord where the points are not concyclic)"),
    }
    with fileio.atomic_output_dir(out_dir, force=force, inputs=inputs) as tmp:
        rows.to_csv(Path(tmp) / "readings.csv", index=False, float_format="%.6g")
        fileio.atomic_write_json(Path(tmp) / "reading_metrics.json", metrics, indent=2)
    log.info("wrote %s", out_dir)
    return rows, metrics, out_dir
