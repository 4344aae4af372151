"""Generator 8's weathered cases: dirt, rust and faded paint on the bezels and housings of meters outdoors.

A meter in a switchyard is years old: grime settles on its lower rim and in the bezel's groove, rust
blooms around screws and edges, and sun fades the housing's paint. Generator 7 ages the face and dirties
the glass; this is the rest of the meter. It touches only the case (outside the dial plate, inside the
meter's silhouette) and is a gain and a tint in place, so no label moves. Generator 9 also cracks the
glass of a few meters (`crack_glass`), over the plate, light and shade only.
"""

from __future__ import annotations

import cv2
import numpy as np

from .photo import RUST
from .pixels import box_strips, nonzero_box, per_channel, per_pixel
from .scene import noise

_LOW = 80  # resolution of the weathering maps (upsampled to the meter's working size)
GRIME = np.array([70.0, 85.0, 95.0], np.float32)  # BGR of settled dust and soot


def weather_case(rng, img: np.ndarray, silhouette: np.ndarray, plate: np.ndarray, p: float = 0.5,
                 groove: bool = False) -> np.ndarray:
    """Weather the case of a share `p` of the meters (BGR uint8, dial frame; `silhouette` and `plate` uint8 masks).

    `groove` (generator 9): dirt also packs the groove where the bezel meets the glass, thickest at the bottom,
    so that a thin bezel shows its age too.
    """
    if rng.random() >= p:
        return img
    side = img.shape[0]
    yy = (np.arange(_LOW, dtype=np.float32)[:, None] + 0.5) / _LOW
    # Grime: mottled, heavier towards the bottom, where rain runs off and dust settles.
    settle = rng.uniform(0.2, 0.8)
    grime = np.clip(noise(rng, _LOW, _LOW, int(rng.integers(6, 20)), 4) * 1.6 - 0.9 + settle * yy, 0, 1)
    grime *= rng.uniform(0.25, 0.7)
    rust = np.zeros((_LOW, _LOW), np.float32)
    if rng.random() < 0.35:  # rust blooms in a few spots, thinning at their edges
        rust = np.clip((noise(rng, _LOW, _LOW, int(rng.integers(6, 16)), 3) - rng.uniform(0.6, 0.7)) * 4, 0, 1)
        rust *= rng.uniform(0.4, 0.8)
    fade = rng.uniform(0.0, 0.3) if rng.random() < 0.4 else 0.0  # sun-faded paint, towards a chalky grey
    case = cv2.bitwise_and(silhouette, cv2.bitwise_not(plate))
    rows, cols = nonzero_box(case)
    width = cols.stop - cols.start
    grime_row, rust_row = per_channel(GRIME, width), per_channel(RUST * rng.uniform(0.7, 1.2), width)
    if groove:
        inner = cv2.resize(plate, (_LOW, _LOW), interpolation=cv2.INTER_AREA).astype(np.float32) * (1 / 255)
        ring = cv2.GaussianBlur(inner, (0, 0), rng.uniform(0.6, 1.4)) * (1 - inner)
        ring *= rng.uniform(0.5, 0.9) / (float(ring.max()) + 1e-6) * (0.35 + 0.65 * yy)
        np.maximum(grime, ring, out=grime)
    size = (side, side)
    grime_full = cv2.resize(grime, size, interpolation=cv2.INTER_LINEAR)
    rust_full = cv2.resize(rust, size, interpolation=cv2.INTER_LINEAR)
    out = img.copy()
    for r in box_strips(rows, cols):
        o = img[r, cols].astype(np.float32)
        o *= 1 - fade
        o += fade * 190
        g = per_pixel(grime_full[r, cols])
        o *= 1 - g
        o += g * grime_row
        a = per_pixel(rust_full[r, cols])
        o *= 1 - a
        o += a * rust_row
        np.copyto(out[r, cols], np.clip(o, 0, 255).astype(np.uint8), where=per_pixel(case[r, cols]) > 0)
    return out


def _crack(rng, start, heading: float, length: float, step: float) -> np.ndarray:
    """One crack: from `start` along `heading` in steps of `step` px, `length` px long, nearly straight between a
    few sharp kinks, as glass breaks."""
    n = max(2, int(length / step))
    kinks = rng.normal(0, 0.45, n) * (rng.random(n) < 0.12)
    turns = np.cumsum(rng.normal(0, 0.05, n) + kinks)
    angles = heading + turns
    steps = np.c_[np.cos(angles), np.sin(angles)] * step
    return np.vstack([start, start + np.cumsum(steps, axis=0)])


def crack_glass(rng, img: np.ndarray, plate: np.ndarray, centre, radius: float, p: float = 0.06) -> np.ndarray:
    """Crack the glass of a share `p` of the meters (BGR uint8, dial frame; `plate` uint8 mask): cracks run out from
    a point of impact and branch, each a bright edge where it catches the light beside a dark one, over the plate
    only. Pixels change, nothing moves."""
    if rng.random() >= p:
        return img
    side = img.shape[0]
    impact = np.asarray(centre, float) + rng.uniform(-0.7, 0.7, 2) * radius
    step = max(2.0, side / 120)
    cracks = []
    for heading in rng.uniform(0, 2 * np.pi) + np.sort(rng.uniform(0, 2 * np.pi, int(rng.integers(3, 8)))):
        main = _crack(rng, impact, heading, rng.uniform(0.3, 1.3) * radius, step)
        cracks.append(main)
        for _ in range(int(rng.integers(0, 3))):  # branches leave the crack at an angle
            k = int(rng.integers(1, len(main)))
            cracks.append(_crack(rng, main[k], heading + rng.choice([-1, 1]) * rng.uniform(0.4, 1.0),
                                 rng.uniform(0.1, 0.5) * radius, step))
    width = max(1, int(round(side / 500)))
    bright, dark = np.zeros(img.shape[:2], np.float32), np.zeros(img.shape[:2], np.float32)
    offset = np.array([1.0, 1.0]) * width
    for crack in cracks:
        cv2.polylines(bright, [np.round(crack * 16).astype(np.int32)], False, 1.0, width, cv2.LINE_AA, 4)
        cv2.polylines(dark, [np.round((crack + offset) * 16).astype(np.int32)], False, 1.0, width, cv2.LINE_AA, 4)
    glass = plate.astype(np.float32) * np.float32(1 / 255)
    bright *= glass * np.float32(rng.uniform(0.35, 0.8))
    dark *= glass * np.float32(rng.uniform(0.3, 0.6))
    o = img.astype(np.float32)
    o *= per_pixel(1 - dark)
    o += per_pixel(bright) * (255 - o)
    return np.clip(o, 0, 255).astype(np.uint8)
