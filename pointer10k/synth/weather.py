"""Generator 8's weathered cases: dirt, rust and faded paint on the bezels and housings of meters outdoors.

A meter in a switchyard is years old: grime settles on its lower rim and in the bezel's groove, rust
blooms around screws and edges, and sun fades the housing's paint. Generator 7 ages the face and dirties
the glass; this is the rest of the meter. It touches only the case (outside the dial plate, inside the
meter's silhouette) and is a gain and a tint in place, so no label moves.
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
