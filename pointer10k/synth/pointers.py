"""Pointers in the template frame: outline polygons, true tip/tail, and the visible tail (the paper's tail rule)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dial import DISC_RING_WIDTH, WINDOW_CORNER, WINDOW_RIM_WIDTH, fill_circle, fill_poly
from .types import DialSpec, MeterType, PointerSpec, rounded_rect


@dataclass(frozen=True)
class PlacedPointer:
    """A pointer at a reading: its true tip and tail, and the labelled tail (visible point closest to the true tail)."""

    spec: PointerSpec
    dial_index: int
    reading: float
    angle: float
    tip: np.ndarray
    tail_true: np.ndarray
    tail_visible: np.ndarray


def place(dial: DialSpec, dial_index: int, spec: PointerSpec, reading: float) -> tuple[float, np.ndarray, np.ndarray]:
    angle = dial.angle(reading)
    tip = dial.point(angle, spec.length * dial.radius)
    tail = dial.point(angle + 180.0, spec.counterweight * dial.radius) if spec.counterweight > 0 else \
        np.asarray(dial.pivot, float)
    return angle, tip, tail


def outline(spec: PointerSpec, tip: np.ndarray, pivot: np.ndarray, tail: np.ndarray) -> list:
    """Filled shapes of the pointer: polygons, and ("disc", centre, radius) for a counterweight disc.

    The tip is an exact vertex of the first polygon, and no shape reaches past the true tail along the axis.
    """
    d = tip - pivot
    length = float(np.linalg.norm(d))
    d = d / length
    n = np.array([-d[1], d[0]])
    w = spec.width
    back = float(np.linalg.norm(tail - pivot))
    shapes = []
    if spec.style == "needle":
        taper = min(length * 0.12, 6 * w)
        shapes.append(np.array([tip, tip - d * taper + n * w / 2, pivot - d * back + n * w / 2,
                                pivot - d * back - n * w / 2, tip - d * taper - n * w / 2]))
    elif spec.style == "blade":
        base = max(w, 3.0)
        shapes.append(np.array([tip, pivot + n * base / 2, pivot - d * back + n * base * 0.6,
                                pivot - d * back - n * base * 0.6, pivot - n * base / 2]))
    elif spec.style == "arrow":
        head = min(length * 0.22, max(6 * w, 14.0))
        shapes.append(np.array([tip, tip - d * head + n * head * 0.32, tip - d * head * 0.8 + n * w / 2,
                                pivot - d * back + n * w / 2, pivot - d * back - n * w / 2,
                                tip - d * head * 0.8 - n * w / 2, tip - d * head - n * head * 0.32]))
    else:  # fat lozenge: water meters and bold process gauges
        shoulder = pivot + d * length * 0.22
        shapes.append(np.array([tip, shoulder + n * w / 2, pivot + n * w * 0.3, pivot - d * back + n * w * 0.2,
                                pivot - d * back - n * w * 0.2, pivot - n * w * 0.3, shoulder - n * w / 2]))
    if back > 0 and spec.style != "fat":
        radius = min(max(w * 1.8, back * 0.18), back * 0.5)
        shapes.append(("disc", pivot - d * min(back * 0.8, back - radius), radius))
    return shapes


def draw(img: np.ndarray, spec: PointerSpec, tip, pivot, tail, colour=None, scale: float = 1.0) -> None:
    """Draw the pointer into `img`, whose continuous coordinates are the template's times `scale`."""
    colour = spec.colour if colour is None else colour
    for shape in outline(spec, np.asarray(tip, float), np.asarray(pivot, float), np.asarray(tail, float)):
        if isinstance(shape, tuple):
            fill_circle(img, shape[1] * scale, shape[2] * scale, colour)
        else:
            fill_poly(img, shape * scale, colour)


def _rect_of(centre, half) -> tuple[float, float, float, float]:
    return centre[0] - half[0], centre[1] - half[1], centre[0] + half[0], centre[1] + half[1]


def _rounded_boxes(m: MeterType) -> list[tuple[tuple[float, float, float, float], float, float]]:
    """(box, corner radius, inset) of every rounded rectangle a visible point must lie in: rect plate, window."""
    boxes = []
    if m.plate == "rect":
        boxes.append((_rect_of(m.plate_centre, m.plate_size), min(m.corner, *m.plate_size), 0.0))
    if m.window is not None:
        x0, y0, x1, y1 = m.window
        boxes.append(((x0, y0, x1, y1), min(WINDOW_CORNER, (x1 - x0) / 2, (y1 - y0) / 2), WINDOW_RIM_WIDTH / 2))
    return boxes


def _in_rounded_box(p: np.ndarray, box, corner: float, inset: float) -> bool:
    """Is `p` inside the rounded rectangle `box` shrunk by `inset` (a rim drawn on its edge)?"""
    x0, y0, x1, y1 = box
    q = np.clip(p, (x0 + corner, y0 + corner), (x1 - corner, y1 - corner))
    return float(np.hypot(*(p - q))) <= corner - inset


def _occluding_circles(m: MeterType, dial: DialSpec) -> list[float]:
    """Radii about the pivot inside which a pointer is hidden: the cap, a disc over the pointers with its ring."""
    radii = [dial.cap_radius]
    if dial.disc_over and dial.disc_radius > 0:
        radii.append(dial.disc_radius + DISC_RING_WIDTH / 2)
    return [r for r in radii if r > 0]


def _in_polygon(p: np.ndarray, poly: np.ndarray) -> bool:
    """Even-odd point-in-polygon test in float64 (OpenCV's `pointPolygonTest` works in float32, too coarse for
    `visible_tail`'s steps of 1e-7 of the axis past a boundary)."""
    x, y = p
    inside = False
    for (xa, ya), (xb, yb) in zip(poly, np.roll(poly, -1, axis=0)):
        if (ya > y) != (yb > y) and x < xa + (y - ya) * (xb - xa) / (yb - ya):
            inside = not inside
    return inside


def _under(p: np.ndarray, covers) -> bool:
    """Is `p` under one of the shapes (pointer outlines drawn later) in `covers`?"""
    for shape in covers:
        if isinstance(shape, tuple):
            if float(np.hypot(*(p - shape[1]))) < shape[2]:
                return True
        elif _in_polygon(p, shape):
            return True
    return False


def visible(m: MeterType, dial: DialSpec, p: np.ndarray, covers=()) -> bool:
    """Is template point `p` on a pointer of `dial` visible (on the plate, in the window, outside caps, discs
    over it with their rims, and the shapes of pointers drawn on top of it, `covers`)?"""
    if m.plate == "circle" and float(np.hypot(p[0] - m.plate_centre[0], p[1] - m.plate_centre[1])) > m.plate_size[0]:
        return False
    if not all(_in_rounded_box(p, *b) for b in _rounded_boxes(m)):
        return False
    if any(float(np.hypot(p[0] - dial.pivot[0], p[1] - dial.pivot[1])) < r for r in _occluding_circles(m, dial)):
        return False
    return not _under(p, covers)


def _circle_params(a: np.ndarray, d: np.ndarray, centre, r: float) -> list[float]:
    f = a - np.asarray(centre, float)
    qa, qb, qc = d @ d, 2 * f @ d, f @ f - r * r
    disc = qb * qb - 4 * qa * qc
    if disc < 0 or r <= 0:
        return []
    s = np.sqrt(disc)
    return [(-qb - s) / (2 * qa), (-qb + s) / (2 * qa)]


def _boundary_params(m: MeterType, dial: DialSpec, a: np.ndarray, b: np.ndarray, covers=()) -> list[float]:
    """Parameters t ∈ (0, 1) where segment a→b may cross the boundary of a visible region (a superset is fine:
    `visible_tail` tests just past each one)."""
    d = b - a
    ts = []
    for r in _occluding_circles(m, dial):
        ts += _circle_params(a, d, dial.pivot, r)
    if m.plate == "circle":
        ts += _circle_params(a, d, m.plate_centre, m.plate_size[0])
    for (x0, y0, x1, y1), corner, inset in _rounded_boxes(m):
        for k, (lo, hi) in enumerate(((x0 + inset, x1 - inset), (y0 + inset, y1 - inset))):
            if abs(d[k]) > 1e-12:
                ts += [(lo - a[k]) / d[k], (hi - a[k]) / d[k]]
        for cx in (x0 + corner, x1 - corner):
            for cy in (y0 + corner, y1 - corner):
                ts += _circle_params(a, d, (cx, cy), corner - inset)
    for shape in covers:
        if isinstance(shape, tuple):
            ts += _circle_params(a, d, shape[1], shape[2])
            continue
        for pa, pb in zip(shape, np.roll(shape, -1, axis=0)):
            e = pb - pa
            den = d[0] * e[1] - d[1] * e[0]
            if abs(den) > 1e-12:
                ts.append(((pa[0] - a[0]) * e[1] - (pa[1] - a[1]) * e[0]) / den)
    return sorted(t for t in ts if 0.0 < t < 1.0)


def visible_tail(m: MeterType, dial: DialSpec, tail: np.ndarray, tip: np.ndarray, covers=()) -> np.ndarray | None:
    """The visible point of the axis tail → tip closest to the true tail (None if the axis is hidden).

    `covers` are the shapes of pointers drawn on top of this one (a drag pointer under the main pointer).
    """
    if visible(m, dial, tail, covers):
        return tail.copy()
    eps = 1e-7
    for t in _boundary_params(m, dial, tail, tip, covers):
        if visible(m, dial, tail + (tip - tail) * (t + eps), covers):
            return tail + (tip - tail) * t
    return tip.copy() if visible(m, dial, tip, covers) else None


def pointer_mask(shape, spec: PointerSpec, tip, pivot, tail) -> np.ndarray:
    """Binary mask of one pointer (used by tests and by the tip-on-pixels check)."""
    mask = np.zeros(shape, np.uint8)
    draw(mask, spec, tip, pivot, tail, colour=255)
    return mask


__all__ = ["PlacedPointer", "place", "outline", "draw", "visible", "visible_tail", "pointer_mask", "rounded_rect"]
