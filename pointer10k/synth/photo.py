"""Generator 7's photographic layer: solid clutter, worn surfaces, aged faces, reflections, cast shadows, exposure.

None of these moves a pixel under the labels (they come from the geometry alone): each is a gain, a tint
or light added in place, a symmetric kernel, or background drawn before the meters. They draw from a
random stream of their own, so generator 6's images stay what they were.
"""

from __future__ import annotations

import cv2
import numpy as np

from .pixels import box_strips, nonzero_box, per_channel, per_pixel, row_strips
from .scene import noise

_LOW = 80  # resolution of the low-frequency dial-frame effects (upsampled to the dial's working size)
RUST = np.array([40.0, 70.0, 120.0], np.float32)  # BGR of rust and dried dirt on steel and paint


def photo_stream(seed: int, index: int) -> np.random.Generator:
    """The random stream of image `index`'s photographic effects, apart from the stream of its scene."""
    return np.random.default_rng([seed, index, 7])


NATURAL = ("sky", "foliage")  # background kinds with no man-made surface to wear


def wear(rng, img: np.ndarray, kind: str) -> np.ndarray:
    """Weathering on a float32 BGR background of `kind`: mottled paint and dust, rust and dirt stains, scratches."""
    h, w = img.shape[:2]
    if kind in NATURAL:
        return img
    if rng.random() < 0.7:  # uneven paint, dust and fading at two scales
        mottle = 0.6 * noise(rng, h, w, int(rng.integers(24, 96)), 4) + 0.4 * noise(rng, h, w, 6, 2)
        img *= per_pixel(1 + rng.uniform(0.1, 0.3) * (mottle - 0.5))
    if rng.random() < 0.2:  # rust and dirt gather in a few stains, thinning out at their edges
        blot = np.clip((noise(rng, h, w, int(rng.integers(32, 96)), 4) - rng.uniform(0.62, 0.72)) * 3, 0, 1)
        blot *= rng.uniform(0.25, 0.6)
        a = per_pixel(blot)
        img *= 1 - a
        img += a * per_channel(RUST * rng.uniform(0.7, 1.2), w)
    if rng.random() < 0.3:  # scratches and scuffs, lighter or darker than the paint
        marks = np.zeros((h, w), np.float32)
        for _ in range(int(rng.integers(3, 20))):
            p = rng.uniform(0, 1, 2) * (w, h)
            d = rng.normal(0, 1, 2) * rng.uniform(5, 0.15 * max(w, h))
            v = float(rng.choice([-1, 1]) * rng.uniform(15, 45))
            cv2.line(marks, tuple(int(c) for c in p), tuple(int(c) for c in p + d), v, 1, cv2.LINE_AA)
        img += per_pixel(marks)
    return img


class Surfaces:
    """Generator 7's man-made surfaces: clutter drawn as solid objects under one light, each with a soft drop
    shadow, and worn paint (`wear`), before depth of field blurs the background."""

    def __init__(self, rng):
        self.rng = rng
        a = rng.uniform(-np.pi, np.pi)
        self.light = (float(np.cos(a)), float(np.sin(a)))  # where the light comes from, in the image plane
        self.drop = rng.uniform(1.5, 6.0)  # shadow offset, px of the half-resolution background
        self.softness = rng.uniform(1.0, 3.0)
        self.shadow_depth = rng.uniform(0.2, 0.5)

    def solid(self, layer: np.ndarray, draw, colour, roundness: float) -> None:
        """Paint `draw(image, colour)`'s shape on the float32 `layer` as a solid object: its shadow falls away from
        the light, and its edges (or, `roundness` px wide, its whole body) turn lighter towards the light."""
        h, w = layer.shape[:2]
        mask = np.zeros((h, w), np.uint8)
        draw(mask, 255)
        rows, cols = nonzero_box(mask)
        if rows.start == rows.stop:
            return
        pad = int(np.ceil(self.drop + 3 * self.softness + 2 * roundness)) + 2
        r0, r1 = max(0, rows.start - pad), min(h, rows.stop + pad)
        c0, c1 = max(0, cols.start - pad), min(w, cols.stop + pad)
        inside = mask[r0:r1, c0:c1].astype(np.float32) * (1 / 255.0)
        lx, ly = self.light
        away = np.float32([[1, 0, -lx * self.drop], [0, 1, -ly * self.drop]])
        shadow = cv2.GaussianBlur(cv2.warpAffine(inside, away, (c1 - c0, r1 - r0)), (0, 0), self.softness)
        patch = layer[r0:r1, c0:c1]
        patch *= per_pixel(1 - self.shadow_depth * shadow * (1 - inside))
        bump = cv2.GaussianBlur(inside, (0, 0), max(0.8, roundness))
        lit = -(cv2.Sobel(bump, cv2.CV_32F, 1, 0) * lx + cv2.Sobel(bump, cv2.CV_32F, 0, 1) * ly)
        lit *= 1 / (float(np.abs(lit).max()) + 1e-6)
        body = per_channel(np.asarray(colour, np.float32), c1 - c0) * per_pixel(1 + 0.35 * lit)
        a = per_pixel(inside)
        patch *= 1 - a
        patch += body * a

    def wear(self, img: np.ndarray, kind: str) -> np.ndarray:
        return wear(self.rng, img, kind)


def age_face(rng, face: np.ndarray, plate_mask: np.ndarray, p: float = 0.45) -> np.ndarray:
    """An old dial face in a share `p` of the meters (BGR uint8, dial frame): yellowed paper and print, water
    stains, faded contrast."""
    if rng.random() >= p:
        return face
    side = face.shape[0]
    gain = np.ones((_LOW, _LOW, 3), np.float32)
    yellow = rng.uniform(0.03, 0.22)  # UV and heat yellow a white face: blue goes first, then green
    gain *= np.array([1 - yellow, 1 - 0.35 * yellow, 1.0], np.float32)
    if rng.random() < 0.45:  # stains where water got behind the glass
        stain = np.clip((noise(rng, _LOW, _LOW, int(rng.integers(10, 30)), 3) - rng.uniform(0.55, 0.68)) * 5, 0, 1)
        gain *= 1 - per_pixel(stain * rng.uniform(0.1, 0.35)) * np.array([0.9, 0.6, 0.3], np.float32)
    fade = rng.uniform(0.0, 0.25)  # print and paint fade towards a light grey
    full = cv2.resize(gain, (side, side), interpolation=cv2.INTER_LINEAR)
    rows, cols = nonzero_box(plate_mask)
    out = face.copy()
    for r in box_strips(rows, cols):
        o = face[r, cols].astype(np.float32)
        o *= 1 - fade
        o += fade * 200
        o *= full[r, cols]
        np.copyto(out[r, cols], np.clip(o, 0, 255).astype(np.uint8), where=per_pixel(plate_mask[r, cols]) > 0)
    return out


def reflect(rng, img: np.ndarray, plate_mask: np.ndarray, centre, radius: float, p: float = 0.4) -> np.ndarray:
    """The surroundings mirrored in the glass of a share `p` of the meters (BGR uint8, dial frame), the camera's
    own dark silhouette left out.

    Glass adds light and never takes it away, so a reflection is screen-blended: the face shows through
    where the reflected scene is dark, as where the camera (or the robot carrying it) stands.
    """
    if rng.random() >= p:
        return img
    side = img.shape[0]
    s = _LOW / side
    yy, xx = np.mgrid[0:_LOW, 0:_LOW].astype(np.float32) + 0.5
    cx, cy, r = float(centre[0]) * s, float(centre[1]) * s, max(float(radius) * s, 1.0)
    # A sky above and ground below, broken up by structures: bright towards the top of the glass.
    up = rng.uniform(-0.5, 0.5)
    t = np.clip(0.5 - ((yy - cy) * np.cos(up) - (xx - cx) * np.sin(up)) / (2 * r), 0, 1)
    scene = 0.55 * t + 0.45 * noise(rng, _LOW, _LOW, int(rng.integers(6, 20)), 3)
    scene = np.clip((scene - rng.uniform(0.2, 0.45)) * 1.8, 0, 1)
    if rng.random() < 0.5:  # the camera: a dark, soft-edged silhouette with its lens ring
        bx, by = cx + rng.uniform(-0.5, 0.5) * r, cy + rng.uniform(-0.5, 0.5) * r
        br = rng.uniform(0.15, 0.4) * r
        d = np.sqrt((xx - bx) ** 2 + ((yy - by) / rng.uniform(0.7, 1.3)) ** 2) / br
        scene *= np.clip((d - 0.6) / 0.4, 0, 1)
        scene += 0.6 * np.exp(-((d - 0.3) / 0.06) ** 2) * (d < 0.45)
    strength = rng.uniform(0.08, 0.35)
    tint = np.array([rng.uniform(0.9, 1.1), 1.0, rng.uniform(0.85, 1.05)], np.float32)
    light = cv2.resize(np.clip(scene, 0, 1).astype(np.float32) * strength, (side, side), interpolation=cv2.INTER_LINEAR)
    rows, cols = nonzero_box(plate_mask)
    out = img.copy()
    tint_row = per_channel(tint, cols.stop - cols.start)
    for rr in box_strips(rows, cols):
        keep = 1 - per_pixel(light[rr, cols]) * tint_row
        o = 255 - (255 - img[rr, cols].astype(np.float32)) * keep
        np.copyto(out[rr, cols], np.clip(o, 0, 255).astype(np.uint8), where=per_pixel(plate_mask[rr, cols]) > 0)
    return out


def cast_shadow(rng, image: np.ndarray, p: float = 0.3, receives: np.ndarray | None = None) -> np.ndarray:
    """A shadow across a share `p` of the scenes (BGR uint8): of a roof edge, or of a beam or a pole, with a soft
    penumbra; only where `receives` (H × W, 0…1; generator 8: not on a distant sky), or everywhere.

    Shade is lit by the sky only, so it is darker and bluer than the sunlit part it meets (albumentations'
    `RandomShadow` draws hard-edged grey polygons, with neither the penumbra nor the blue).
    """
    if rng.random() >= p:
        return image
    h, w = image.shape[:2]
    th = rng.uniform(0, np.pi)
    nx, ny = np.float32(np.cos(th)), np.float32(np.sin(th))
    penumbra = np.float32(rng.uniform(1.0, 0.03 * max(w, h)))
    x = np.arange(w, dtype=np.float32)[None, :] * nx
    y = np.arange(h, dtype=np.float32)[:, None] * ny
    offset = np.float32(rng.uniform(0.25, 0.75) * (abs(nx) * w + abs(ny) * h) + min(0.0, nx * w) + min(0.0, ny * h))
    d = x + y - offset  # signed distance to the shadow's edge, in px
    shade = np.clip(0.5 + d / penumbra, 0, 1)
    if rng.random() < 0.4:  # a beam or a pole: shadow on one side of the edge, out to its width
        width = np.float32(rng.uniform(0.05, 0.3) * max(w, h))
        shade = np.minimum(shade, np.clip(0.5 - (d - width) / penumbra, 0, 1))
    if receives is not None:
        shade = shade * receives
    depth = rng.uniform(0.3, 0.65)
    sky = np.array([1.0 + 0.1 * depth, 1.0, 1.0 - 0.12 * depth], np.float32)  # BGR: the shade's blue cast
    loss = per_channel(1 - (1 - depth) * sky, w)  # what the full shadow takes from each channel
    out = np.empty_like(image)
    for r in row_strips(h, w):
        o = image[r].astype(np.float32)
        o *= 1 - per_pixel(shade[r]) * loss
        out[r] = np.clip(o, 0, 255).astype(np.uint8)
    return out


def expose(rng, image: np.ndarray, p: float = 0.12) -> np.ndarray:
    """Over-exposure in a share `p` of the captures (BGR uint8): bright parts clip and bloom into their surroundings."""
    if rng.random() >= p:
        return image
    h, w = image.shape[:2]
    f = image.astype(np.float32) * rng.uniform(1.15, 1.6)
    excess = np.clip(f - 235, 0, None)
    small = cv2.resize(excess, (max(2, w // 8), max(2, h // 8)), interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), rng.uniform(1.0, 4.0))
    f += rng.uniform(0.3, 0.9) * cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(f, 0, 255).astype(np.uint8)


def sharpen(rng, image: np.ndarray, p: float = 0.35) -> np.ndarray:
    """The image processor's sharpening in a share `p` of the captures (BGR uint8): an unsharp mask, with its halos.

    OpenCV's saturating uint8 arithmetic (albumentations' `UnsharpMask` costs 70 ms a frame here).
    """
    if rng.random() >= p:
        return image
    amount = rng.uniform(0.3, 0.9)
    soft = cv2.GaussianBlur(image, (5, 5), rng.uniform(0.6, 1.2))  # a processor's small kernel
    return cv2.addWeighted(image, 1 + amount, soft, -amount, 0)
