"""Pixel-wise arithmetic on H × W × 3 (and BGRA) images: row strips, boxes of non-zero pixels, operands expanded
to the image's shape so that NumPy needs no broadcast over the colour axis, and whole-pixel views.

NumPy broadcasts an H × W × 1 factor or a colour 3-vector over an H × W × 3 image in inner loops of
length 3: on its portable code paths (`pointer10k.portable`) such a pass costs 5–10 times a pass over
operands of one shape. `per_pixel` and `per_channel` expand the operand first; every element is then
computed by the same float operation as before, so the rendered bytes do not change.
"""

from __future__ import annotations

import cv2
import numpy as np

STRIP_BYTES = 256 * 1024  # a row strip of float32 pixels that stays in a core's L2 cache


def row_strips(height: int, width: int = 640, channels: int = 3) -> list[slice]:
    """Row slices for pixel-wise float arithmetic done strip by strip (same values as whole-frame passes).

    The two render workers share the memory bandwidth: a chain of whole-frame float passes is bound by
    it and a second worker then adds little, while strips that stay in cache keep both cores busy.
    """
    return box_strips(slice(0, height), slice(0, width), channels)


def box_strips(rows: slice, cols: slice, channels: int = 3) -> list[slice]:
    """`row_strips` of the box `rows` × `cols` of an image (absolute row slices, sized by the box's width)."""
    n = max(1, STRIP_BYTES // (4 * channels * max(cols.stop - cols.start, 1)))
    return [slice(r, min(r + n, rows.stop)) for r in range(rows.start, rows.stop, n)]


def nonzero_box(mask: np.ndarray) -> tuple[slice, slice]:
    """(rows, columns) of the smallest box that holds every non-zero pixel of `mask`; empty slices where none is.

    Pixel-wise passes that leave a pixel as it is where a mask is zero need only run inside this box.
    """
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return slice(0, 0), slice(0, 0)
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


def per_pixel(x: np.ndarray) -> np.ndarray:
    """An H × W (or H × W × 1) map as H × W × 3, its value repeated in each channel.

    uint8, uint16 or float32 only (what `cv2.cvtColor` takes); other dtypes raise.
    """
    return cv2.cvtColor(np.ascontiguousarray(x.reshape(x.shape[:2])), cv2.COLOR_GRAY2BGR)


def per_channel(colour, width: int) -> np.ndarray:
    """A colour 3-vector as a width × 3 array of its dtype, which broadcasts over an image's rows only."""
    return np.tile(np.asarray(colour), (width, 1))


def as_pixels(image: np.ndarray) -> np.ndarray:
    """A … × 4 uint8 array (BGRA) viewed as uint32, one element per pixel: a masked copy then moves 4 bytes at once
    instead of NumPy's slow per-channel masked copies."""
    return image.view(np.uint32)[..., 0]
