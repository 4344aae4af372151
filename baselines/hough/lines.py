"""Steps 4–5: probabilistic Hough lines on the skeleton, refined and oriented from the rotation centre.

A Hough segment is directionless; it becomes a pointer when it passes within `centre_radius_frac`
of the rotation centre (or lies on a line that does and starts within `max_start_frac` of it, for
pivots hidden under a cap): its endpoint farther from the centre is the tip and the direction runs
from the nearer endpoint to the tip. Its score is length × alignment with the centre × skeleton support ×
contrast with the face on both sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .centre import RotationCentre
from .params import HoughParams

Point = tuple[float, float]


@dataclass(frozen=True)
class PointerLine:
    """A pointer read from one line, in continuous patch pixels; `direction` is a unit vector."""

    tip: Point
    tail: Point
    direction: Point
    score: float
    polarity: str


def hough_segments(skeleton: np.ndarray, params: HoughParams) -> np.ndarray:
    """K × 4 segments (x0, y0, x1, y1) of the skeleton in continuous patch pixels."""
    size = skeleton.shape[0]
    found = cv2.HoughLinesP(
        skeleton, rho=1, theta=np.pi / 360, threshold=max(2, int(round(params.hough_votes_frac * size))),
        minLineLength=params.min_line_frac * size, maxLineGap=params.max_gap_frac * size)
    if found is None:
        return np.zeros((0, 4))
    # OpenCV's integer coordinates are pixel centres; ours put the centre of pixel i at i + 0.5.
    return found.reshape(-1, 4).astype(np.float64) + 0.5


def _segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip(np.dot(point - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(point - (a + t * ab)))


def _segment_distances(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances of one point from K segments a[k]–b[k] (K × 2 arrays)."""
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(point - (a + t[:, None] * ab), axis=1)


def _line_distances(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distances (P × K) of points from the infinite lines through segments (x0, y0, x1, y1)."""
    a, ab = segments[:, :2], segments[:, 2:] - segments[:, :2]
    cross = ab[None, :, 0] * (points[:, None, 1] - a[None, :, 1]) - ab[None, :, 1] * (points[:, None, 0] - a[None, :, 0])
    return np.abs(cross) / np.maximum(np.linalg.norm(ab, axis=1), 1e-12)[None]


def _line_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float(_line_distances(point[None], np.r_[a, b][None])[0, 0])


def refine_segment(a: np.ndarray, b: np.ndarray, points: np.ndarray, tol: float, gap: float,
                   iterations: int = 2) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Least-squares fit of the skeleton pixels along segment a–b, grown along the line across gaps ≤ `gap`.

    Returns the refined endpoints and the share of the refined length covered by skeleton pixels.
    """
    support = 0.0
    for _ in range(iterations):
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            return None
        u = (b - a) / length
        n = np.array([-u[1], u[0]])
        rel = points - a
        along = rel @ u
        near = np.abs(rel @ n) <= tol
        t = np.sort(along[near])
        if t.size < 2:
            return None
        # Runs of pixels without gaps longer than `gap`; keep those overlapping the segment.
        breaks = np.flatnonzero(np.diff(t) > gap)
        starts = np.concatenate([[0], breaks + 1])
        ends = np.concatenate([breaks, [t.size - 1]])
        overlapping = (t[ends] >= -gap) & (t[starts] <= length + gap)
        if not overlapping.any():
            return None
        lo, hi = t[starts[overlapping][0]], t[ends[overlapping][-1]]
        chosen = points[near & (along >= lo) & (along <= hi)]
        if chosen.shape[0] < 2:
            return None
        mean = chosen.mean(axis=0)
        d = chosen - mean
        # Principal axis of the pixels (closed form for 2 × 2 scatter), oriented like a → b.
        theta = 0.5 * np.arctan2(2.0 * (d[:, 0] @ d[:, 1]), d[:, 0] @ d[:, 0] - d[:, 1] @ d[:, 1])
        axis = np.array([np.cos(theta), np.sin(theta)])
        axis = axis if axis @ u >= 0 else -axis
        s = d @ axis
        a, b = mean + s.min() * axis, mean + s.max() * axis
        covered = np.unique(np.floor(s - s.min()).astype(int)).size
        support = min(1.0, covered / max(s.max() - s.min(), 1.0))
    return a, b, support


def _extend_tip(tip: np.ndarray, direction: np.ndarray, binary: np.ndarray, limit: float) -> np.ndarray:
    """Walk from the skeleton's end along `direction` while the binarised pointer continues (≤ `limit`)."""
    size = binary.shape[0]
    best = tip
    for step in np.arange(0.5, limit + 1e-9, 0.5):
        p = tip + step * direction
        col, row = int(np.floor(p[0])), int(np.floor(p[1]))
        if not (0 <= col < size and 0 <= row < size) or binary[row, col] == 0:
            break
        best = p
    return best


def line_contrast(grey: np.ndarray, near: np.ndarray, tip: np.ndarray, polarity: str, offset: float) -> float:
    """Median grey-level step from the line to the brighter (dark pointer) or darker (light pointer) side.

    Positive only where the line stands out from the face on both sides, as a pointer does; the
    one-sided edge next to a pointer of the other polarity scores about zero.
    """
    length = float(np.linalg.norm(tip - near))
    u = (tip - near) / length
    n = np.array([-u[1], u[0]])
    t = np.linspace(0.1 * length, 0.9 * length, max(2, int(0.8 * length)))
    on = near + t[:, None] * u
    # cv2.remap samples at OpenCV pixel-centre coordinates: continuous − 0.5.
    samples = [cv2.remap(grey, (p[:, 0] - 0.5).astype(np.float32)[None], (p[:, 1] - 0.5).astype(np.float32)[None],
                         cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0].astype(np.float64)
               for p in (on, on + offset * n, on - offset * n)]
    line, left, right = samples
    step = np.minimum(left, right) - line if polarity == "dark" else line - np.maximum(left, right)
    return float(np.median(step))


@dataclass(frozen=True)
class LineSegment:
    """A refined skeleton line of one polarity (continuous patch pixels), before it is oriented."""

    a: tuple[float, float]
    b: tuple[float, float]
    support: float
    contrast: float
    polarity: str


def line_segments(skeleton: np.ndarray, grey: np.ndarray, params: HoughParams, polarity: str,
                  centres: list[RotationCentre], segments: np.ndarray | None = None) -> list[LineSegment]:
    """The Hough segments of a skeleton that may be pointers, grown and fitted to its pixels.

    Only segments on a line through some centre hypothesis (a pointer's fragment is) are refined,
    and only lines that stand out from the face on both sides are kept; a fragment of a line
    fitted already is skipped.
    """
    size = skeleton.shape[0]
    segments = hough_segments(skeleton, params) if segments is None else segments
    if len(segments) and centres:
        near = _line_distances(np.array([[c.x, c.y] for c in centres]), segments).min(axis=0)
        segments = segments[near <= 1.5 * params.centre_radius_frac * size]
    rows, cols = np.nonzero(skeleton)
    points = np.column_stack([cols, rows]).astype(np.float64) + 0.5
    tol = max(1.0, params.inlier_frac * size)
    gap = params.max_gap_frac * size
    out: list[LineSegment] = []
    fitted: list[tuple[np.ndarray, np.ndarray]] = []
    ends = (np.empty((0, 2)), np.empty((0, 2)))  # the fitted lines' end points, as K × 2 arrays
    for x0, y0, x1, y1 in segments:
        p0, p1 = np.array([x0, y0]), np.array([x1, y1])
        # A fragment lying on a line fitted already would refine to that line again.
        if fitted and np.any((_segment_distances(p0, *ends) <= tol) & (_segment_distances(p1, *ends) <= tol)):
            continue
        refined = refine_segment(p0, p1, points, tol, gap)
        if refined is None:
            continue
        a, b, support = refined
        fitted.append((a, b))
        ends = (np.array([f[0] for f in fitted]), np.array([f[1] for f in fitted]))
        contrast = line_contrast(grey, a, b, polarity, params.contrast_offset_frac * size)
        if contrast <= 0:
            continue
        out.append(LineSegment((float(a[0]), float(a[1])), (float(b[0]), float(b[1])), support, contrast, polarity))
    return out


def orient(lines: list[LineSegment], centre: RotationCentre, binaries: dict[str, np.ndarray],
           params: HoughParams) -> list[PointerLine]:
    """The lines that pass near the rotation centre, oriented away from it and scored, as pointers."""
    size = next(iter(binaries.values())).shape[0]
    c = np.array([centre.x, centre.y])
    radius = params.centre_radius_frac * size
    out = []
    for line in lines:
        a, b = np.array(line.a), np.array(line.b)
        near, far = (a, b) if np.linalg.norm(a - c) <= np.linalg.norm(b - c) else (b, a)
        # On a line through the centre, starting near it (a cap may hide the pivot), reaching out.
        if (_segment_distance(c, a, b) > radius and (_line_distance(c, a, b) > radius
                                                    or np.linalg.norm(near - c) > params.max_start_frac * size)):
            continue
        if np.linalg.norm(far - c) < params.min_reach_frac * size:
            continue
        length = float(np.linalg.norm(far - near))
        direction = (far - near) / length
        tip = _extend_tip(far, direction, binaries[line.polarity], params.tip_extension_frac * size)
        offset = abs(float((c - near) @ np.array([-direction[1], direction[0]])))
        alignment = max(0.0, 1.0 - offset / radius)
        length_term = min(1.0, length / (params.full_length_frac * size))
        contrast_term = min(1.0, line.contrast / params.full_contrast)
        score = length_term * alignment * line.support * contrast_term
        out.append(PointerLine((float(tip[0]), float(tip[1])), (float(near[0]), float(near[1])),
                               (float(direction[0]), float(direction[1])), score, line.polarity))
    return out


def select_pointers(candidates: list[PointerLine], params: HoughParams) -> list[PointerLine]:
    """The strongest non-duplicate candidates: one per direction (a collinear tail joins its tip)."""
    cos_dup = np.cos(np.radians(params.duplicate_angle_deg))
    chosen: list[PointerLine] = []
    for cand in sorted(candidates, key=lambda p: -p.score):
        if cand.score < params.min_score or len(chosen) >= params.max_pointers:
            break
        d = np.array(cand.direction)
        if any(abs(float(d @ np.array(p.direction))) >= cos_dup for p in chosen):
            continue
        chosen.append(cand)
    return chosen
