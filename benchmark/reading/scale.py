"""Scales, Eq. 1 and Eq. 2 (Sec. III-A): one dial's scale, a pointer's ray and the value where it crosses the scale.

A `Scale` is the polyline of a dial's scale points with their strictly monotonic values. Eq. 1 projects it
through a homography (`Scale.project`); Eq. 2 interpolates the value along the segment the pointer's ray
crosses (`scale_crossing`), or `arc_value` by angle on the scale's circle. `read_pointer` reads a pointer on
the nearest dial; `reading_error` and `beyond_error` score a reading in % of the span.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from benchmark.reading.coordinates import Point


# The ray starts this fraction of the scale's extent (diagonal of its points' box) behind the tip when
# the tail is unknown: a tip drawn just beyond the scale still crosses it, while the far side of a
# wide (> 180°) scale stays out of reach.
RAY_BACKOFF = 0.25
# A scale whose ends lie closer than this fraction of its extent is a full circle.
CLOSED_TOLERANCE = 0.02
# Scale points within this RMS fraction of the fitted radius lie on a circle (arc interpolation).
CIRCLE_TOLERANCE = 0.01


def _extent(points: np.ndarray) -> float:
    """Diagonal of the box around `points`, in pixels."""
    return float(np.hypot(*(points.max(axis=0) - points.min(axis=0))))


def _closes(points: np.ndarray) -> bool:
    """Whether a scale's last point lies on its first, within CLOSED_TOLERANCE of its extent (a full circle)."""
    return bool(np.hypot(*(points[-1] - points[0])) <= CLOSED_TOLERANCE * _extent(points))


def first_reversal(points: np.ndarray, max_turn_deg: float = 150.0) -> int | None:
    """The first point i at which the polyline `points` turns back by more than `max_turn_deg` (from segment
    i−1 → i to segment i → i+1), else None.

    Along a round scale the chords turn by half the arc the two of them span, so a scale labelled at least
    every 150° never turns back this far; one whose two end values were swapped (…, B, D, C) does, by nearly
    180°, without any of its segments crossing another. Zero-length segments are skipped.
    """
    p = np.asarray(points, dtype=np.float64)
    steps = np.diff(p, axis=0)
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    kept = lengths > 0
    steps, lengths, index = steps[kept], lengths[kept], np.flatnonzero(kept)
    if len(steps) < 2:
        return None
    cosine = (steps[:-1] * steps[1:]).sum(axis=1) / (lengths[:-1] * lengths[1:])
    back = np.flatnonzero(cosine < np.cos(np.deg2rad(max_turn_deg)))
    return int(index[back[0] + 1]) if len(back) else None


def first_crossing(points: np.ndarray) -> tuple[int, int] | None:
    """The first pair (i, j) of segments of the polyline `points` that cross or run over each other, else None.

    A real scale never does; a polyline through points ordered by mislabelled values does. Segments that
    only touch at an end (neighbours, or the two ends of a full-circle scale) do not count. The cross
    products of all pairs are computed at once (every projection of a scale is checked, and a scale with a
    point per tick has thousands of pairs); only the rare collinear pairs are then looked at one by one.
    """
    p = np.asarray(points, dtype=np.float64)
    eps = 1e-9 * max(float(np.ptp(p, axis=0).max()), 1.0) ** 2
    i, j = np.triu_indices(len(p) - 1, k=1)
    a, b, c, d = p[i], p[i + 1], p[j], p[j + 1]

    def cross(o, u, v) -> np.ndarray:
        return (u[:, 0] - o[:, 0]) * (v[:, 1] - o[:, 1]) - (u[:, 1] - o[:, 1]) * (v[:, 0] - o[:, 0])

    d1, d2, d3, d4 = cross(a, b, c), cross(a, b, d), cross(c, d, a), cross(c, d, b)
    collinear = np.maximum(np.abs(d1), np.abs(d2)) <= eps
    crossing = ~collinear & (j > i + 1) & (d1 * d2 < -eps * eps) & (d3 * d4 < -eps * eps)
    for k in np.flatnonzero(collinear | crossing):  # in the order (i, then j) of the pairs
        if crossing[k] or _overlap(a[k], b[k], c[k], d[k]):
            return int(i[k]), int(j[k])
    return None


def _overlap(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    """Whether the collinear segments a–b and c–d share a length (not just an end point)."""
    length = float(np.hypot(*(b - a)))
    u = (b - a) / max(length, 1e-12)
    lo, hi = sorted((float(u @ (c - a)), float(u @ (d - a))))
    return min(hi, float(u @ (b - a))) - max(lo, 0.0) > 1e-9 * max(length, 1.0)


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
        if crossing == (0, len(pts) - 2) and _closes(pts):
            crossing = None  # a full circle's closing click a pixel past its start: the two ends' segments touch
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
        return _closes(self.points)

    @property
    def extent(self) -> float:
        """Diagonal of the box around the scale points, in pixels."""
        return _extent(self.points)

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

    A miss says on which end of the scale the pointer lies; a full-circle scale has no end, so a miss
    there says nothing (`beyond` empty).
    """
    k = nearest_dial(dials, tip)
    scale = dials[k]
    crossing = scale_crossing(scale, tip, direction, tail)
    if crossing is not None:
        value = arc_value(scale, crossing, tip, direction, tail) if arc else None
        return PointerReading(k, crossing.value if value is None else value)
    if scale.closed:
        return PointerReading(k, None)
    tip = np.asarray(tip, dtype=np.float64)
    first_nearer = np.hypot(*(tip - scale.points[0])) <= np.hypot(*(tip - scale.points[-1]))
    end_value = scale.values[0] if first_nearer else scale.values[-1]
    return PointerReading(k, None, "below" if end_value == scale.values.min() else "above")


def nearest_dial(scales: Sequence[Scale], tip) -> int:
    """Index of the dial whose scale polyline is nearest the pointer's tip (k-NN with k = 1, Sec. III-A)."""
    if not scales:
        raise ValueError("a meter needs at least one dial scale")
    return int(np.argmin([s.distance(tip) for s in scales]))
