"""Generator 8's sky: a photographed sky behind outdoor meters instead of generator 6's gradient and blotches.

A camera exposed for a meter sees the sky pale near the horizon and deeper towards the zenith, often
burnt out around the sun, with clouds whose fractal edges are torn by the wind and whose sides facing
the sun are brighter than their bases; or an even grey overcast. Drawn into the background's layer (the
clouds at a third of its size, the glow at an eighth, both resized up), before generator 6 puts its steel
frames and towers against it.
"""

from __future__ import annotations

import cv2
import numpy as np

from .pixels import per_channel, per_pixel
from .scene import noise

ZENITH = ((205, 140, 75), (225, 170, 110), (190, 150, 120))  # BGR: clear blue, pale blue, hazy
HORIZON = ((240, 228, 215), (235, 232, 228), (215, 215, 212))


def _warped_fbm(rng, h: int, w: int, cell: int) -> np.ndarray:
    """Six octaves of value noise, its coordinates pushed around by two smooth fields: torn, wind-blown edges."""
    base = noise(rng, h, w, cell, 6)
    push = cell * 0.6
    dx = (noise(rng, h, w, cell, 3) - 0.5) * push
    dy = (noise(rng, h, w, cell, 3) - 0.5) * push
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    return cv2.remap(base, xs + dx, ys + dy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def sky(rng, w: int, h: int) -> np.ndarray:
    """A `w` × `h` sky (BGR float32): zenith-to-horizon gradient, sun glow, lit clouds or an overcast."""
    horizon = rng.uniform(0.7, 1.6)  # where the horizon lies, in frame heights from the top
    t = np.clip(np.arange(h, dtype=np.float32) / (h * horizon), 0, 1)[:, None] ** rng.uniform(0.6, 1.4)
    k = int(rng.integers(len(ZENITH)))
    zenith = np.asarray(ZENITH[k], np.float32) * rng.uniform(0.9, 1.08)
    low = np.asarray(HORIZON[k], np.float32) * rng.uniform(0.95, 1.05)
    overcast = rng.random() < 0.25
    if overcast:  # a grey cloud deck: lighter towards the horizon, barely structured
        zenith = np.full(3, rng.uniform(150, 215), np.float32)
        low = np.minimum(zenith * rng.uniform(1.0, 1.15), 245)
    img = np.repeat((zenith * (1 - t[..., None]) + low * t[..., None]).astype(np.float32), w, axis=1)
    sun = rng.uniform([-0.3, -0.4], [1.3, 0.6]) * (w, h)  # often outside the frame, still brightening one side
    # The smooth parts at an eighth of the size, the clouds at a third of it: both are resized up.
    qw, qh = max(2, w // 8), max(2, h // 8)
    if rng.random() < 0.6:
        ys, xs = np.mgrid[0:qh, 0:qw].astype(np.float32)
        d = np.hypot(xs * (w / qw) - sun[0], ys * (h / qh) - sun[1]) / max(w, h)
        glow = cv2.resize(np.exp(-d / rng.uniform(0.1, 0.35)).astype(np.float32), (w, h)) * rng.uniform(30, 90)
        img += per_pixel(glow) * per_channel(np.array([0.8, 0.95, 1.0], np.float32), w)
    hw, hh = max(2, w // 3), max(2, h // 3)
    cell = int(rng.integers(max(4, min(hw, hh) // 8), max(5, min(hw, hh) // 2)))
    density = _warped_fbm(rng, hh, hw, cell)
    cover = rng.uniform(0.45, 0.8) if not overcast else rng.uniform(0.0, 0.3)
    density = np.clip((density - cover) / rng.uniform(0.12, 0.4), 0, 1) ** 0.7
    if rng.random() < 0.5:  # thinning towards the horizon
        density *= np.clip(1.2 - cv2.resize(t, (1, hh)), 0, 1)
    # Sides facing the sun are lit; deep parts and bases grey: density seen a little towards the sun.
    away = np.asarray(sun, np.float32) * np.float32(hw / w) - (hw / 2, hh / 2)
    away *= np.float32(cell * 0.15 / (np.linalg.norm(away) + 1e-6))
    thick = cv2.GaussianBlur(density, (0, 0), max(0.5, cell * 0.08))
    toward = cv2.warpAffine(thick, np.float32([[1, 0, -away[0]], [0, 1, -away[1]]]), (hw, hh),
                            borderMode=cv2.BORDER_REFLECT)
    bright = rng.uniform(235, 255)
    base = bright * rng.uniform(0.75, 0.9)
    cloud = bright - (bright - base) * np.clip(toward, 0, 1) ** 2
    a = per_pixel(cv2.resize((density * rng.uniform(0.75, 1.0)).astype(np.float32), (w, h)))
    img *= 1 - a
    img += a * per_pixel(cv2.resize(cloud.astype(np.float32), (w, h))) * per_channel(
        np.array([1.0, 0.99, 0.97], np.float32), w)
    return np.clip(img, 0, 255)


class SkyPainter:
    """Generator 8's `sky` as `background` asks for it; remembers whether the scene got one, since a distant sky
    is a backdrop that no shadow of a roof or beam near the meter falls on."""

    def __init__(self, rng):
        self.rng = rng
        self.drawn = False

    def __call__(self, w: int, h: int) -> np.ndarray:
        self.drawn = True
        return sky(self.rng, w, h)


def near(image: np.ndarray, backdrop: np.ndarray, wall_alpha: np.ndarray | None = None) -> np.ndarray:
    """Where `image` (BGR uint8) no longer shows its distant `backdrop`: what was drawn over it, and the wall that
    covers it where `wall_alpha` (half resolution) says (H × W uint8, 0 or 255)."""
    diff = cv2.cvtColor(cv2.absdiff(image, backdrop), cv2.COLOR_BGR2GRAY)
    mask = cv2.compare(diff, 0, cv2.CMP_GT)
    if wall_alpha is not None:
        wall = cv2.resize(wall_alpha, (image.shape[1], image.shape[0]), interpolation=cv2.INTER_LINEAR)
        mask = cv2.max(mask, cv2.compare(wall, 0.5, cv2.CMP_GT))
    return mask
