"""Pointers in the template frame: outline polygons, true tip/tail, and the visible tail (the paper's tail rule)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dial import fill_circle, fill_poly, rounded_rect
from .types import DialSpec, MeterType, PointerSpec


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


def outline(spec: PointerSpec, tip: np.ndarray, pivot: np.ndarray, tail: np.ndarray) -> list[np.ndarray]:
    """Filled shapes (polygons) of the pointer; the tip is an exact vertex of the first one."""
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
        shapes.append(("disc", pivot - d * back * 0.8, max(w * 1.8, back * 0.18)))
    return shapes


def draw(img: np.ndarray, spec: PointerSpec, tip, pivot, tail, colour=None, scale: float = 1.0) -> None:
    """Draw the pointer into `img`, whose continuous coordinates are the template's times `scale`."""
    colour = spec.colour if colour is None else colour
    for shape in outline(spec, np.asarray(tip, float), np.asarray(pivot, float), np.asarray(tail, float)):
        if isinstance(shape, tuple):
            fill_circle(img, shape[1] * scale, shape[2] * scale, colour)
        else:
            fill_poly(img, shape * scale, colour)


def _inside_plate(m: MeterType, p: np.ndarray) -> bool:
    cx, cy = m.plate_centre
    if m.plate == "circle":
        return float(np.hypot(p[0] - cx, p[1] - cy)) <= m.plate_size[0]
    hw, hh = m.plate_size
    return abs(p[0] - cx) <= hw and abs(p[1] - cy) <= hh


def visible(m: MeterType, dial: DialSpec, p: np.ndarray) -> bool:
    """Is template point `p` on a pointer of `dial` visible (not under a cap, a disc over it, the housing)?"""
    if not _inside_plate(m, p):
        return False
    if m.window is not None:
        x0, y0, x1, y1 = m.window
        if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1):
            return False
    for r in (dial.cap_radius, dial.disc_radius if dial.disc_over else 0.0):
        if r > 0 and float(np.hypot(p[0] - dial.pivot[0], p[1] - dial.pivot[1])) < r:
            return False
    return True


def _boundary_params(m: MeterType, dial: DialSpec, a: np.ndarray, b: np.ndarray) -> list[float]:
    """Parameters t ∈ (0, 1) where segment a→b crosses an occluder or window boundary."""
    d = b - a
    ts = []
    for r in (dial.cap_radius, dial.disc_radius if dial.disc_over else 0.0, m.plate_size[0] if m.plate == "circle"
              else 0.0):
        if r <= 0:
            continue
        centre = np.asarray(dial.pivot if r != m.plate_size[0] or m.plate != "circle" else m.plate_centre, float)
        f = a - centre
        qa, qb, qc = d @ d, 2 * f @ d, f @ f - r * r
        disc = qb * qb - 4 * qa * qc
        if disc >= 0:
            s = np.sqrt(disc)
            ts += [(-qb - s) / (2 * qa), (-qb + s) / (2 * qa)]
    rects = []
    if m.window is not None:
        rects.append(m.window)
    if m.plate == "rect":
        cx, cy = m.plate_centre
        hw, hh = m.plate_size
        rects.append((cx - hw, cy - hh, cx + hw, cy + hh))
    for x0, y0, x1, y1 in rects:
        for k, (lo, hi) in enumerate(((x0, x1), (y0, y1))):
            if abs(d[k]) > 1e-12:
                ts += [(lo - a[k]) / d[k], (hi - a[k]) / d[k]]
    return sorted(t for t in ts if 0.0 < t < 1.0)


def visible_tail(m: MeterType, dial: DialSpec, tail: np.ndarray, tip: np.ndarray) -> np.ndarray | None:
    """The visible point of the axis tail → tip closest to the true tail (None if the axis is hidden)."""
    if visible(m, dial, tail):
        return tail.copy()
    eps = 1e-7
    for t in _boundary_params(m, dial, tail, tip):
        p = tail + (tip - tail) * (t + eps)
        if visible(m, dial, p):
            return tail + (tip - tail) * t
    return tip.copy() if visible(m, dial, tip) else None


def pointer_mask(shape, spec: PointerSpec, tip, pivot, tail) -> np.ndarray:
    """Binary mask of one pointer (used by tests and by the tip-on-pixels check)."""
    mask = np.zeros(shape, np.uint8)
    draw(mask, spec, tip, pivot, tail, colour=255)
    return mask


__all__ = ["PlacedPointer", "place", "outline", "draw", "visible", "visible_tail", "pointer_mask", "rounded_rect"]
