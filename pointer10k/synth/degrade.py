"""Capture degradations: glass effects in the dial frame (glare, bezel shadow, dirt) and photometric camera effects."""

from __future__ import annotations

import albumentations as A
import cv2
import numpy as np

from .scene import noise

_LOW = 80  # resolution of the low-frequency glass effects (upsampled to the template)


def glass(rng, face: np.ndarray, plate_mask: np.ndarray, centre, radius: float) -> np.ndarray:
    """Lighting and glass on the dial plate: bezel shadow, vignetting, glare, dust and smears (template frame)."""
    T = face.shape[0]
    s = _LOW / T
    yy, xx = np.mgrid[0:_LOW, 0:_LOW].astype(np.float32) + 0.5
    cx, cy = centre[0] * s, centre[1] * s
    r = radius * s
    light = rng.uniform(-np.pi, np.pi)
    lx, ly = np.cos(light), np.sin(light)
    # Shadow cast by the bezel onto the dial, opposite the light, plus a soft light fall-off.
    depth = rng.uniform(0.04, 0.14) * r
    dist = np.sqrt((xx - cx - lx * depth) ** 2 + (yy - cy - ly * depth) ** 2)
    shadow = np.clip((dist - r * 0.93) / (r * 0.12), 0, 1) * rng.uniform(0.25, 0.7)
    falloff = 1.0 - rng.uniform(0, 0.35) * np.clip(((xx - cx) * lx + (yy - cy) * ly) / (r + 1e-6) * 0.5 + 0.5, 0, 1)
    gain = (1 - shadow) * falloff
    add = np.zeros((_LOW, _LOW), np.float32)
    if rng.random() < 0.7:  # specular glare on the glass: an elongated soft highlight
        gx, gy = cx + rng.uniform(-0.7, 0.7) * r, cy + rng.uniform(-0.7, 0.7) * r
        a, b = rng.uniform(0.1, 0.6) * r, rng.uniform(0.03, 0.25) * r
        th = rng.uniform(0, np.pi)
        u = (xx - gx) * np.cos(th) + (yy - gy) * np.sin(th)
        v = -(xx - gx) * np.sin(th) + (yy - gy) * np.cos(th)
        add += rng.uniform(60, 230) * np.exp(-(u / a) ** 2 - (v / b) ** 2)
    if rng.random() < 0.3:  # a window reflection: a bright band across the glass
        off = rng.uniform(-0.8, 0.8) * r
        th = rng.uniform(0, np.pi)
        band = (xx - cx) * np.cos(th) + (yy - cy) * np.sin(th) - off
        add += rng.uniform(30, 120) * np.exp(-(band / (rng.uniform(0.05, 0.25) * r)) ** 2)
    haze = np.zeros((_LOW, _LOW), np.float32)
    if rng.random() < 0.45:  # dirt, oil smears and condensation reduce contrast towards a murky colour
        haze = np.clip(noise(rng, _LOW, _LOW, int(rng.integers(8, 30)), 3) * rng.uniform(0.6, 1.6) - 0.3, 0, 0.85)
    up = lambda x: cv2.resize(x.astype(np.float32), (T, T), interpolation=cv2.INTER_LINEAR)  # noqa: E731
    gain, add, haze = up(gain), up(add), up(haze)
    out = face.astype(np.float32) * gain[..., None] + add[..., None]
    if haze.any():
        murk = np.array(rng.integers(60, 170, 3), np.float32)
        out = out * (1 - haze[..., None]) + murk * haze[..., None]
    if rng.random() < 0.5:  # dust specks
        n = int(rng.integers(20, 300))
        pts = rng.integers(0, T, (n, 2))
        vals = rng.uniform(-70, 90, n)
        specks = np.zeros((T, T), np.float32)
        specks[pts[:, 1], pts[:, 0]] = vals
        out += cv2.GaussianBlur(specks, (0, 0), 1.2)[..., None] * 4
    out = np.clip(out, 0, 255).astype(np.uint8)
    keep = plate_mask[..., None] > 0
    return np.where(keep, out, face)


def camera_pipeline() -> A.Compose:
    """Photometric camera effects (no geometry: labels come exactly from the homography)."""
    return A.Compose([
        A.OneOf([A.RandomBrightnessContrast(brightness_limit=(-0.45, 0.35), contrast_limit=(-0.4, 0.25)),
                 A.RandomGamma(gamma_limit=(50, 220))], p=0.8),
        A.OneOf([A.RGBShift(r_shift_limit=25, g_shift_limit=20, b_shift_limit=25),
                 A.HueSaturationValue(hue_shift_limit=8, sat_shift_limit=30, val_shift_limit=15)], p=0.6),
        A.OneOf([A.GaussianBlur(blur_limit=(3, 9)), A.MotionBlur(blur_limit=(3, 13)),
                 A.Defocus(radius=(2, 5), alias_blur=(0.1, 0.3))], p=0.45),
        A.Downscale(scale_range=(0.3, 0.7), p=0.15),
        A.OneOf([A.GaussNoise(std_range=(0.01, 0.06)), A.ISONoise(color_shift=(0.01, 0.05), intensity=(0.1, 0.5))],
                p=0.5),
    ])


def vignette(rng, image: np.ndarray) -> np.ndarray:
    """Lens vignetting and an uneven illumination gradient over the whole frame."""
    h, w = image.shape[:2]
    yy, xx = np.mgrid[0:32, 0:32].astype(np.float32) / 31 - 0.5
    g = 1 - rng.uniform(0, 0.6) * (xx ** 2 + yy ** 2) * 2
    g *= 1 + rng.uniform(-0.25, 0.25) * xx + rng.uniform(-0.25, 0.25) * yy
    g = cv2.resize(g, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(image.astype(np.float32) * g[..., None], 0, 255).astype(np.uint8)
