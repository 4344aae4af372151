"""Generator 9's foliage: a canopy of leaves behind outdoor meters instead of generator 6's green noise.

The trees and hedges behind a switchyard's meters show as layers of leaves: the far ones small, dark and
soft, the near ones larger and lit, each leaf lighter on one side of its midrib, with gaps of sky or of
the canopy's shade between them. Each layer is one of a few fixed tiles of overlapping leaves (drawn
once per process, the same in every worker) seen at its own scale, turn and offset, and tinted per
image; it is drawn into the background's half-resolution layer.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from .pixels import per_channel, per_pixel
from .scene import noise

_TILE = 256  # side of a leaf tile, px; it wraps around both ways
GREENS = ((45, 105, 55), (40, 130, 100), (35, 80, 40), (70, 115, 60), (50, 110, 120))  # BGR; the last autumnal
GAPS = ((235, 215, 195), (225, 225, 225), (20, 32, 24))  # BGR: blue sky, white sky, the canopy's own shade
# Per layer, far to near: brightness, leaf scale, blur σ (px of a 640 px layer), and how much of it the clumps
# leave out (the far layer is whole: the canopy's depth).
DEPTHS = ((0.45, 0.55, 1.6, 0.0), (0.7, 0.85, 0.7, 0.3), (1.0, 1.4, 0.0, 0.45))


@lru_cache(maxsize=1)
def leaf_tiles(n: int = 3) -> tuple[np.ndarray, ...]:
    """`n` tiles (256 × 256 × 2 uint8: leaf cover, leaf tone, 0…255) of overlapping leaves, each lit on one side of
    its midrib, made once per process from a fixed seed."""
    rng = np.random.default_rng([9, 1])
    tiles = []
    for _ in range(n):
        tile = np.zeros((_TILE, _TILE, 2), np.uint8)
        for _ in range(420):
            x, y = rng.uniform(0, _TILE, 2)
            length = rng.uniform(7, 15)
            axes = (int(round(length)), max(2, int(round(length * rng.uniform(0.28, 0.45)))))
            angle = rng.uniform(0, 360)
            tone = rng.uniform(115, 255)
            for dx in (-_TILE, 0, _TILE):  # drawn at its wrapped places too, so the tile has no seam
                for dy in (-_TILE, 0, _TILE):
                    centre = (int(round(x + dx)), int(round(y + dy)))
                    cv2.ellipse(tile, centre, axes, angle, 0, 360, (255, tone), -1, cv2.LINE_AA)
                    cv2.ellipse(tile, centre, axes, angle, 180, 360, (255, tone * 0.7), -1, cv2.LINE_AA)
        tiles.append(tile)
    return tuple(tiles)


def _layer(rng, w: int, h: int, scale: float, blur: float) -> tuple[np.ndarray, np.ndarray]:
    """One tile seen at `scale` (image px per tile px), a random turn and offset, over a `w` × `h` layer: its cover
    and tone (0…1 float32), blurred by `blur` px where it is far."""
    tiles = leaf_tiles()
    tile = tiles[int(rng.integers(len(tiles)))]
    turn = rng.uniform(-np.pi, np.pi)
    c, s = np.cos(turn) / scale, np.sin(turn) / scale
    ox, oy = rng.uniform(0, _TILE, 2)
    to_tile = np.float32([[c, -s, ox], [s, c, oy]])
    seen = cv2.warpAffine(tile, to_tile, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_WRAP)
    if blur > 0:
        seen = cv2.GaussianBlur(seen, (0, 0), blur)
    cover, tone = cv2.split(seen)
    return cover.astype(np.float32) * np.float32(1 / 255), tone.astype(np.float32) * np.float32(1 / 255)


def foliage(rng, w: int, h: int) -> np.ndarray:
    """A canopy of leaves filling a `w` × `h` layer (BGR float32, unlit): three layers of leaves, far to near, over
    a gap of sky (half of the canopies) or of shade, the nearer two in clumps, under a light falling across it."""
    gap = np.asarray(GAPS[int(rng.choice(len(GAPS), p=(0.3, 0.2, 0.5)))], np.float32)
    img = np.empty((h, w, 3), np.float32)
    img[...] = gap
    green = np.asarray(GREENS[int(rng.choice(len(GREENS), p=(0.3, 0.2, 0.2, 0.2, 0.1)))], np.float32)
    size = rng.uniform(0.8, 1.8) * max(w, h) / 640  # leaves 12–150 px long in a 1280 px frame, far to near
    for brightness, scale, blur, sparse in DEPTHS:
        cover, tone = _layer(rng, w, h, scale * size, blur * size)
        if sparse > 0:
            cover *= np.clip((noise(rng, h, w, max(8, w // 5)) - sparse) * 5 + 0.5, 0, 1)
        tint = green * np.float32(brightness) * rng.uniform(0.85, 1.15, 3).astype(np.float32)
        leaf = per_pixel(0.45 + 0.75 * tone) * per_channel(tint, w)
        img = cv2.blendLinear(img, leaf, 1 - cover, cover)
    a = rng.uniform(-np.pi, np.pi)
    ys = np.linspace(-1, 1, h, dtype=np.float32)[:, None]
    xs = np.linspace(-1, 1, w, dtype=np.float32)[None, :]
    light = 1 + np.float32(rng.uniform(0.1, 0.35)) * (np.float32(np.cos(a)) * xs + np.float32(np.sin(a)) * ys)
    return img * per_pixel(light)
