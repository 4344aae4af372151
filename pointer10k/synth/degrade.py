"""Capture degradations: glass effects in the dial frame (glare, bezel shadow, dirt) and photometric camera effects."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

import cv2
import numpy as np

from .pixels import box_strips, nonzero_box, per_channel, per_pixel
from .scene import noise

if TYPE_CHECKING:
    import albumentations as A

_LOW = 80  # resolution of the low-frequency glass effects (upsampled to the template)


def glass(rng, face: np.ndarray, plate_mask: np.ndarray, centre, radius: float) -> np.ndarray:
    """Lighting and glass on the dial plate: bezel shadow, fall-off, glare, dust, smears, streaks, drops, scratches."""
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
        haze = np.clip(noise(rng, _LOW, _LOW, int(rng.integers(8, 30)), 3) * rng.uniform(0.5, 1.3) - 0.3, 0, 0.6)
    if rng.random() < 0.25:  # dried rain: streaks running down the glass
        streaks = cv2.resize(rng.random((4, int(rng.integers(6, 20))), dtype=np.float32), (_LOW, _LOW),
                             interpolation=cv2.INTER_CUBIC)
        haze = np.maximum(haze, np.clip(streaks * rng.uniform(0.6, 1.2) - 0.35, 0, 0.55))
    if rng.random() < 0.3:  # grime collects along the bezel, where the glass is never wiped
        rim = np.sqrt((xx - cx) ** 2 + (yy - cy) ** 2) / max(r, 1e-6)
        haze = np.maximum(haze, np.clip((rim - rng.uniform(0.6, 0.85)) / 0.2, 0, 1) * rng.uniform(0.25, 0.6))
    size = (face.shape[1], face.shape[0])
    gain_full = cv2.resize(gain.astype(np.float32), size, interpolation=cv2.INTER_LINEAR)
    add_full = cv2.resize(add, size, interpolation=cv2.INTER_LINEAR)
    hz = murk = None
    if haze.any():
        hz = cv2.resize(haze.astype(np.float32), size, interpolation=cv2.INTER_LINEAR)
        grey = rng.uniform(70, 170)
        murk = np.array([grey * rng.uniform(0.8, 1.0), grey * rng.uniform(0.9, 1.05), grey], np.float32)
    # Only the plate's box is computed: the glass shows nowhere else (the dust below may land outside it).
    rows, cols = nonzero_box(plate_mask)
    murk_row = None if murk is None else per_channel(murk, cols.stop - cols.start)
    out = np.zeros(face.shape, np.float32)
    for r in box_strips(rows, cols):
        o = out[r, cols]
        o[...] = face[r, cols]
        o *= per_pixel(gain_full[r, cols])
        o += per_pixel(add_full[r, cols])
        if hz is not None:
            h = per_pixel(hz[r, cols])
            o *= 1 - h
            h *= murk_row
            o += h
    if rng.random() < 0.5:  # dust specks on the glass
        for _ in range(int(rng.integers(20, 200))):
            x, y = rng.uniform(0, T, 2)
            v = float(rng.uniform(-60, 90))
            cv2.circle(out, (int(x), int(y)), int(rng.integers(0, 2)), (v + 128, v + 128, v + 128), -1, cv2.LINE_AA)
    if rng.random() < 0.15:  # condensation or rain drops: small lenses with a dark rim and a bright fleck
        for _ in range(int(rng.integers(10, 80))):
            x, y = rng.uniform(0, T, 2)
            rd = max(1.0, float(rng.uniform(0.004, 0.02)) * T)
            cv2.circle(out, (int(x), int(y)), int(rd), (60.0, 60.0, 60.0), max(1, int(rd / 4)), cv2.LINE_AA)
            cv2.circle(out, (int(x - rd / 3), int(y - rd / 3)), max(1, int(rd / 4)), (250.0, 250.0, 250.0), -1,
                       cv2.LINE_AA)
    if rng.random() < 0.2:  # scratches on old glass
        for _ in range(int(rng.integers(2, 12))):
            a, b = rng.uniform(0, T, 2), rng.uniform(-0.3, 0.3, 2) * T
            v = float(rng.uniform(170, 240))
            cv2.line(out, (int(a[0]), int(a[1])), (int(a[0] + b[0]), int(a[1] + b[1])), (v, v, v), 1, cv2.LINE_AA)
    result = face.copy()
    for r in box_strips(rows, cols):
        o = np.clip(out[r, cols], 0, 255, out=out[r, cols])
        np.copyto(result[r, cols], o.astype(np.uint8), where=per_pixel(plate_mask[r, cols]) > 0)
    return result


def _albumentations():
    """albumentations, loaded without its PyTorch adapters where this process has not loaded torch.

    albumentations imports `albumentations.pytorch`, and with it torch (1.4 of its 2.5 s here),
    whenever torch is installed, and skips the adapters when `import torch` fails. The generator
    only transforms numpy arrays, so each worker keeps torch out while albumentations loads.
    """
    if "torch" in sys.modules or "albumentations" in sys.modules:
        import albumentations
        return albumentations
    sys.modules["torch"] = None  # `import torch` raises ImportError while this stands
    try:
        import albumentations
    finally:
        del sys.modules["torch"]
    return albumentations


def sensor_noise(image: np.ndarray, std: float, chroma: float, seed: int) -> np.ndarray:
    """Camera noise on a uint8 BGR image: luminance plus weaker colour noise of `std` × 255, 2 px grain.

    Drawn with OpenCV's generator at half resolution in int16 (seeded per call, so deterministic), since
    numpy's normal draws and float arithmetic over a full frame cost three times as much here.
    """
    h, w = image.shape[:2]
    half = ((h + 1) // 2, (w + 1) // 2)
    cv2.setRNGSeed(seed)
    lum = np.empty(half, np.int16)
    col = np.empty((*half, 3), np.int16)
    cv2.randn(lum, 0.0, std * 255 * (1 - chroma))
    cv2.randn(col, 0.0, std * 255 * chroma)
    col += cv2.merge([lum, lum, lum])
    # image + noise, saturated to 0–255: in int16 (|noise| stays far below its range at these σ), as OpenCV's
    # mixed-type add computes it, in a quarter of that add's time on its portable code.
    out = image.astype(np.int16)
    out += cv2.resize(col, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(out, 0, 255, out=out).astype(np.uint8)


def _sensor_noise_transform(A):
    """`SensorNoise`, an albumentations image-only transform around `sensor_noise` (seeded by the pipeline)."""

    class SensorNoise(A.ImageOnlyTransform):
        def __init__(self, std_range: tuple[float, float] = (0.01, 0.06), chroma_range=(0.2, 0.5), p: float = 0.5):
            super().__init__(p=p)
            self.std_range, self.chroma_range = std_range, chroma_range

        def get_params_dependent_on_data(self, params, data):
            return {"std": self.py_random.uniform(*self.std_range),
                    "chroma": self.py_random.uniform(*self.chroma_range),
                    "seed": int(self.random_generator.integers(2**31 - 1))}

        def apply(self, img, std: float, chroma: float, seed: int, **params):
            return sensor_noise(img, std, chroma, seed)

        def get_transform_init_args_names(self):
            return ("std_range", "chroma_range")

    return SensorNoise


def lens_fringes(image: np.ndarray, red: float, blue: float) -> np.ndarray:
    """Lateral chromatic aberration to first order: channels 0 and 2 of `image` scaled by 1 / (1 + k / 2) about the
    frame's centre (k = `red`, `blue`), which moves each by k / 4 of the frame at its corners, as albumentations'
    k r² distortion does there, and less towards the centre; channel 1, the luminance's bulk, stays."""
    h, w = image.shape[:2]
    cx, cy = (w - 1) / 2, (h - 1) / 2
    out = image.copy()
    for channel, k in ((0, red), (2, blue)):
        s = 1 + 0.5 * k  # a pixel shows its channel from s times as far from the centre
        to_source = np.float32([[s, 0, cx * (1 - s)], [0, s, cy * (1 - s)]])
        out[..., channel] = cv2.warpAffine(np.ascontiguousarray(image[..., channel]), to_source, (w, h),
                                           flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                           borderMode=cv2.BORDER_REPLICATE)
    return out


def _lens_fringes_transform(A):
    """`LensFringes` (generator 9): albumentations' `ChromaticAberration`, drawn as it draws, applied by
    `lens_fringes`: one affine warp per channel instead of a distortion map per pixel, a third of the cost on
    OpenCV's portable code (the map alone cost 16 ms at 1280 × 960 here)."""

    class LensFringes(A.ChromaticAberration):
        def apply(self, img, primary_distortion_red: float, secondary_distortion_red: float,
                  primary_distortion_blue: float, secondary_distortion_blue: float, **params):
            return lens_fringes(img, primary_distortion_red, primary_distortion_blue)

    return LensFringes


# albumentations' defaults move image content while the labels stay: a MotionBlur kernel may be shifted
# off centre or weighted towards one end (median 1.1 px, up to 4.6 px), and Downscale's nearest/nearest
# round trip shifts the image by about +1.6 px. Centred kernels and area-down/linear-up keep labels exact.
CENTRED_MOTION_BLUR = {"allow_shifted": False, "direction_range": (0.0, 0.0)}
CENTRED_DOWNSCALE = {"downscale": cv2.INTER_AREA, "upscale": cv2.INTER_LINEAR}


def camera_pipeline(version: int = 6) -> A.Compose:
    """Photometric camera effects of generator `version` (no geometry: labels come exactly from the homography).

    Version 7 adds the colour fringes a lens leaves towards the corners (lateral chromatic aberration: red
    and blue move apart, each by at most about 1 px at a 1280 px frame's corner, so the luminance stays in
    place; the image processor's sharpening follows in `photo.sharpen`); version 9 draws the same fringes and
    moves the channels by a magnification instead (`lens_fringes`). albumentations is loaded here
    (`_albumentations`), not at module level, so the parent process of a parallel run, which only
    schedules and writes, never pays for it.
    """
    A = _albumentations()
    SensorNoise = _sensor_noise_transform(A)
    fringes = _lens_fringes_transform(A) if version >= 9 else A.ChromaticAberration
    lens = [fringes(primary_distortion_limit=(-0.004, 0.004), secondary_distortion_limit=(0.0, 0.0),
                    mode="red_blue", p=0.25)] if version >= 7 else []

    return A.Compose([
        A.OneOf([A.RandomBrightnessContrast(brightness_limit=(-0.25, 0.25), contrast_limit=(-0.3, 0.25)),
                 A.RandomGamma(gamma_limit=(70, 150))], p=0.8),
        A.OneOf([A.RGBShift(r_shift_limit=14, g_shift_limit=10, b_shift_limit=14),
                 A.HueSaturationValue(hue_shift_limit=6, sat_shift_limit=20, val_shift_limit=15)], p=0.6),
        A.OneOf([A.GaussianBlur(blur_limit=(3, 9)), A.MotionBlur(blur_limit=(3, 13), **CENTRED_MOTION_BLUR),
                 A.Defocus(radius=(2, 5), alias_blur=(0.1, 0.3))], p=0.45),
        A.Downscale(scale_range=(0.3, 0.7), interpolation_pair=CENTRED_DOWNSCALE, p=0.15),
        SensorNoise(std_range=(0.01, 0.06), p=0.6),
        *lens,
    ])


def illumination(rng, w: int, h: int) -> np.ndarray:
    """Per-pixel gain (h × w × 1, float32): lens vignetting and an uneven illumination gradient over the frame."""
    yy, xx = np.mgrid[0:24, 0:24].astype(np.float32) / 23 - 0.5
    g = 1 - rng.uniform(0, 0.45) * (xx ** 2 + yy ** 2) * 2
    g *= 1 + rng.uniform(-0.3, 0.3) * xx + rng.uniform(-0.3, 0.3) * yy
    return cv2.resize(g.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)[..., None]
