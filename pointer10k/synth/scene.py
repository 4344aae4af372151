"""Scenes: procedural industrial backgrounds and clutter, camera poses (template → image homographies), compositing."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..pixel_centres import to_opencv_homography
from .pixels import per_channel, per_pixel, row_strips
from .types import SCENE_PAINTS, TEMPLATE_SIZE, MeterType

IMAGE_SIZES = ((640, 480), (800, 600), (1024, 768), (1280, 720), (1280, 960), (720, 960), (1600, 1200))
IMAGE_SIZE_WEIGHTS = (0.22, 0.16, 0.18, 0.2, 0.1, 0.08, 0.06)
BACKGROUNDS = ("gradient", "concrete", "painted", "cabinet", "pipes", "sky", "foliage", "substation", "tank")


def noise(rng, h: int, w: int, cell: int, octaves: int = 3) -> np.ndarray:
    """Smooth value noise in [0, 1]: random grids upsampled bicubically, summed over octaves."""
    out = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    for _ in range(octaves):
        g = rng.random((max(2, h // cell + 2), max(2, w // cell + 2)), dtype=np.float32)
        out += amp * cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.5
        cell = max(2, cell // 2)
    return np.clip(out / total, 0, 1)


def _colour(rng, lo=45, hi=220) -> np.ndarray:
    """A muted colour, as industrial paint, concrete and cabinets are: a grey level with a small tint, or a paint."""
    if rng.random() < 0.35:
        paint = np.asarray(SCENE_PAINTS[int(rng.integers(len(SCENE_PAINTS)))], np.float32)
        return np.clip(paint * rng.uniform(0.75, 1.1), 0, 255).astype(np.float32)
    grey = rng.uniform(lo, hi)
    tint = rng.normal(0, 0.07, 3) * grey
    return np.clip(grey + tint, 0, 255).astype(np.float32)


def background(rng, w: int, h: int, gain: np.ndarray, surfaces=None) -> np.ndarray:
    """A procedural background of `w`×`h` (BGR uint8) under illumination `gain`, rendered at half resolution.

    `surfaces` (generator 7 on, a `photo.Surfaces`): draws the clutter as solid objects and wears the
    surfaces before depth of field blurs them; without it, generator 6's flat shapes.
    """
    return finish_background(background_layer(rng, w, h, surfaces)[0], w, h, gain)


def finish_background(layer: np.ndarray, w: int, h: int, gain: np.ndarray) -> np.ndarray:
    """A `background_layer` under illumination `gain`, brought to `w`×`h` (BGR uint8)."""
    hh, hw = layer.shape[:2]
    layer *= per_pixel(cv2.resize(gain, (hw, hh), interpolation=cv2.INTER_AREA))
    return cv2.resize(np.clip(layer, 0, 255, out=layer).astype(np.uint8), (w, h), interpolation=cv2.INTER_LINEAR)


def background_layer(rng, w: int, h: int, surfaces=None, sky=None, leaves=None) -> tuple[np.ndarray, str]:
    """`background`'s scene at half resolution, unlit (BGR float32), and its kind (one of BACKGROUNDS): generator 8
    draws its wall into it before `finish_background` lights it. `sky` (generator 8, `sky(w, h)` → BGR float32)
    replaces generator 6's skies once their draws are made, and leaves the clutter out of them; `leaves`
    (generator 9, the same way) replaces its foliage and leaves the clutter out of that too."""
    hw, hh = (w + 1) // 2, (h + 1) // 2
    kind = BACKGROUNDS[int(rng.integers(len(BACKGROUNDS)))]
    yy = np.linspace(0, 1, hh, dtype=np.float32)[:, None, None]
    xx = np.linspace(0, 1, hw, dtype=np.float32)[None, :, None]
    if kind == "gradient":
        a, b = _colour(rng), _colour(rng)
        t = np.clip(xx * rng.uniform(-1, 1) + yy * rng.uniform(-1, 1) + 0.5, 0, 1)
        t = per_pixel(t)
        img = per_channel(a, hw) * (1 - t) + per_channel(b, hw) * t + 25 * (per_pixel(noise(rng, hh, hw, 64)) - 0.5)
    elif kind == "concrete":
        base = rng.uniform(90, 190)
        n = noise(rng, hh, hw, 48, 5)[..., None]
        grain = rng.random((hh, hw, 1), dtype=np.float32)
        img = per_pixel(base * (0.75 + 0.5 * n) + 18 * (grain - 0.5)) + per_channel(
            np.array([0, 3, 6], np.float32) * rng.uniform(-2, 2), hw)
    elif kind == "painted":
        c = _colour(rng)
        streak = cv2.blur(rng.random((hh, hw), dtype=np.float32), (1, 41))
        img = per_channel(c, hw) * per_pixel(0.85 + 0.3 * noise(rng, hh, hw, 96)) + per_pixel(30 * (streak - 0.5))
    elif kind == "cabinet":
        c = _colour(rng, 60, 220)
        img = np.repeat(per_channel(c, hw) * per_pixel(0.9 + 0.2 * xx[..., 0]), hh, axis=0)
        for _ in range(int(rng.integers(2, 6))):
            x0, y0 = int(rng.integers(0, hw)), int(rng.integers(0, hh))
            x1, y1 = x0 + int(rng.integers(20, hw // 2 + 21)), y0 + int(rng.integers(20, hh // 2 + 21))
            cv2.rectangle(img, (x0, y0), (x1, y1), (c * rng.uniform(0.4, 0.8)).tolist(), int(rng.integers(1, 4)))
            if rng.random() < 0.4:
                for k in range(y0 + 6, min(y1, hh) - 4, 7):  # vent slots
                    cv2.line(img, (x0 + 8, k), (min(x1, hw) - 8, k), (c * 0.35).tolist(), 2)
    elif kind == "pipes":
        img = per_channel(_colour(rng, 80, 200), hw) * per_pixel(0.8 + 0.4 * noise(rng, hh, hw, 80))
        for _ in range(int(rng.integers(1, 4))):
            horiz = rng.random() < 0.5
            length = hh if horiz else hw
            centre, radius = rng.uniform(0, length), rng.uniform(10, length / 4)
            axis = (yy[:, :, 0] * hh) if horiz else (xx[:, :, 0] * hw)
            t = (axis - centre) / radius
            inside = np.abs(t) < 1
            shade = np.sqrt(np.clip(1 - t * t, 0, 1)) * (0.7 + 0.3 * np.clip(-t + 0.3, -1, 1))
            pc = _colour(rng)
            pipe = pc * (0.25 + 0.85 * shade[..., None])
            if horiz:
                img[inside[:, 0]] = np.repeat(pipe[inside[:, 0]], hw, axis=1)
            else:
                img[:, inside[0]] = pipe[:, inside[0]]
    elif kind == "sky":
        top, bottom = np.array([200, 140, 90], np.float32), np.array([235, 215, 200], np.float32)
        img = top * (1 - yy) + bottom * yy
        clouds = per_pixel(np.clip(noise(rng, hh, hw, 120, 4) * 1.6 - 0.6, 0, 1))
        img = np.repeat(img, hw, axis=1) * (1 - clouds) + 245 * clouds
        if sky is not None:
            img = sky(hw, hh)
        if rng.random() < 0.5:  # structures against the sky: a steel frame
            for _ in range(int(rng.integers(1, 4))):
                x = int(rng.integers(0, hw))
                cv2.line(img, (x, 0), (x + int(rng.integers(-80, 80)), hh), (60, 60, 60), int(rng.integers(3, 12)))
    elif kind == "foliage":
        n1, n2 = noise(rng, hh, hw, 24, 4), noise(rng, hh, hw, 8, 2)
        leaf = np.clip((n1 + n2) - 0.8, 0, 1)
        img = (per_channel(np.array([40, 90, 50], np.float32), hw) * per_pixel(0.4 + leaf * 1.5)
               + per_channel(np.array([10, 20, 30]), hw) * per_pixel(n2) * 2)
        if leaves is not None:
            img = leaves(hw, hh)
    elif kind == "substation":
        img = _substation(rng, hw, hh, yy, sky)
    else:  # tank
        img = _tank(rng, hw, hh, xx, yy)
    objects = (sky is None or kind not in ("sky", "substation")) and (leaves is None or kind != "foliage")
    return _clutter(rng, np.ascontiguousarray(img, np.float32), hw, hh, kind, surfaces, objects), kind


def _substation(rng, w: int, h: int, yy: np.ndarray, sky=None) -> np.ndarray:
    """Outdoor switchyard behind the meter: sky, steel lattice towers and gantries, insulator stacks, conductors.

    `sky`: as in `background_layer`."""
    top = np.array([rng.uniform(170, 230), rng.uniform(130, 190), rng.uniform(80, 140)], np.float32)
    bottom = np.array([rng.uniform(210, 245)] * 3, np.float32) * np.array([1.0, 0.98, 0.95], np.float32)
    if rng.random() < 0.3:  # overcast
        top = bottom = np.full(3, rng.uniform(170, 225), np.float32)
    img = np.ascontiguousarray(np.repeat(top * (1 - yy) + bottom * yy, w, axis=1), np.float32)
    if sky is not None:
        img = np.ascontiguousarray(sky(w, h), np.float32)
    steel = (rng.uniform(60, 130),) * 3
    for _ in range(int(rng.integers(1, 4))):  # lattice towers: two legs with zig-zag bracing
        x = float(rng.uniform(0, w))
        width, t = float(rng.uniform(0.05, 0.2) * w), int(rng.integers(1, 4))
        top_y = int(rng.uniform(-0.2, 0.4) * h)
        legs = [(x, x + width * 0.3), (x + width, x + width * 0.7)]
        for x0, x1 in legs:
            cv2.line(img, (int(x0), h), (int(x1), top_y), steel, t + 1, cv2.LINE_AA)
        n = int(rng.integers(4, 10))
        ys = np.linspace(h, top_y, n + 1)
        for k in range(n):
            f0, f1 = (h - ys[k]) / max(h - top_y, 1), (h - ys[k + 1]) / max(h - top_y, 1)
            a = (legs[0][0] + (legs[0][1] - legs[0][0]) * f0, ys[k])
            b = (legs[1][0] + (legs[1][1] - legs[1][0]) * f1, ys[k + 1])
            cv2.line(img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), steel, t, cv2.LINE_AA)
            c = (legs[1][0] + (legs[1][1] - legs[1][0]) * f0, ys[k])
            cv2.line(img, (int(a[0]), int(a[1])), (int(c[0]), int(c[1])), steel, t, cv2.LINE_AA)
    if rng.random() < 0.6:  # a gantry beam with hanging insulator strings
        y = int(rng.uniform(0.05, 0.4) * h)
        cv2.line(img, (0, y), (w, y + int(rng.integers(-20, 20))), steel, int(rng.integers(3, 9)), cv2.LINE_AA)
        colour = (60, 80, 140) if rng.random() < 0.5 else (200, 200, 195)  # brown porcelain or grey composite
        for _ in range(int(rng.integers(1, 5))):
            x = int(rng.uniform(0, w))
            disc = max(3, int(rng.uniform(0.01, 0.03) * w))
            for k in range(int(rng.integers(5, 14))):
                cv2.ellipse(img, (x, y + 4 + k * max(2, disc // 2)), (disc, max(1, disc // 3)), 0, 0, 360,
                            colour, -1, cv2.LINE_AA)
    for _ in range(int(rng.integers(0, 5))):  # conductors sagging across the frame
        y0, y1 = rng.uniform(0, h * 0.6, 2)
        xs = np.linspace(0, w, 24)
        sag = rng.uniform(0, 0.1 * h) * (1 - (2 * xs / w - 1) ** 2)
        pts = np.stack([xs, y0 + (y1 - y0) * xs / w + sag], axis=1).astype(np.int32)
        cv2.polylines(img, [pts], False, (50, 50, 50), int(rng.integers(1, 3)), cv2.LINE_AA)
    if rng.random() < 0.5:  # gravel ground
        ground = int(rng.uniform(0.6, 0.95) * h)
        g = rng.uniform(110, 170)
        grain = rng.random((h - ground, w), dtype=np.float32)
        img[ground:] = per_pixel(g * (0.8 + 0.4 * grain)) * per_channel(np.array([0.95, 1.0, 1.02], np.float32), w)
    return img


def _tank(rng, w: int, h: int, xx: np.ndarray, yy: np.ndarray) -> np.ndarray:
    """A transformer tank or switchgear enclosure: painted steel with cooling fins or stiffeners, bolted flanges."""
    c = np.asarray(SCENE_PAINTS[int(rng.integers(len(SCENE_PAINTS)))], np.float32) * rng.uniform(0.7, 1.05)
    pitch = rng.uniform(0.02, 0.08) * w
    phase = rng.uniform(0, 2 * np.pi)
    fins = np.cos(2 * np.pi * xx[0, :, 0] * w / pitch + phase)  # shading across the fins
    light = 0.75 + 0.25 * np.sign(fins) * np.abs(fins) ** 0.5
    if rng.random() < 0.4:  # a flat wall with stiffener ribs instead of fins
        light = np.where(np.cos(2 * np.pi * xx[0, :, 0] * w / (pitch * 6) + phase) > 0.95, 0.65, 0.95)
    # (c × light per column) × shade per row, as an outer product of a row and a column (one element each).
    img = ((0.85 + 0.3 * (1 - yy)).reshape(h, 1) * (c * light[None, :, None]).reshape(1, w * 3)).reshape(h, w, 3)
    img = np.ascontiguousarray(img + 10 * (per_pixel(noise(rng, h, w, 64)) - 0.5), np.float32)
    for _ in range(int(rng.integers(0, 3))):  # flanges with bolt rows
        y = int(rng.uniform(0, h))
        cv2.rectangle(img, (0, y), (w, y + int(rng.integers(4, 12))), (c * 0.7).tolist(), -1)
        step = int(rng.integers(12, 30))
        for x in range(int(rng.integers(0, step)), w, step):
            cv2.circle(img, (x, y + 3), 2, (c * 0.45).tolist(), -1, cv2.LINE_AA)
    if rng.random() < 0.5:  # rust and dirt streaks running down
        streaks = cv2.resize(rng.random((2, int(rng.integers(10, 40))), dtype=np.float32), (w, h),
                             interpolation=cv2.INTER_CUBIC)
        img *= per_pixel(1 - 0.25 * np.clip(streaks - 0.5, 0, 1))
    return img


def _flat(layer: np.ndarray, draw, colour, roundness: float) -> None:
    """Generator 6's clutter: `draw(image, colour)` paints a flat shape."""
    draw(layer, colour)


def _skip(layer: np.ndarray, draw, colour, roundness: float) -> None:
    """Generator 8's clutter against a sky: none (its draws are still made)."""


def _clutter(rng, img: np.ndarray, w: int, h: int, kind: str, surfaces=None, objects: bool = True) -> np.ndarray:
    """Blurred random objects (boxes, discs, cables, labels) in front of the background of `kind`.

    The draws are generator 6's whatever `surfaces` paints with, so generator 7's scenes keep every object;
    without `objects` (generator 8's skies, where boxes and cards would float in the air) they are drawn and
    not painted.
    """
    layer = img.copy()
    paint = _skip if not objects else _flat if surfaces is None else surfaces.solid
    for _ in range(int(rng.integers(0, 6))):
        c = (_colour(rng, 10, 240) if rng.random() < 0.92 else rng.integers(0, 255, 3).astype(np.float32)).tolist()
        k = rng.random()
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        s = int(rng.integers(5, max(6, min(w, h) // 3)))
        if k < 0.35:  # boxes: cabinets, junction boxes, plates
            y1 = y + int(s * rng.uniform(0.3, 2))
            paint(layer, lambda im, col: cv2.rectangle(im, (x, y), (x + s, y1), col, -1), c, 1.5)
        elif k < 0.6:  # round covers, gland nuts, lamps
            paint(layer, lambda im, col: cv2.circle(im, (x, y), s // 2, col, -1, cv2.LINE_AA), c, s / 5)
        elif k < 0.85:  # cables
            pts = (np.cumsum(rng.normal(0, s / 3, (6, 2)), axis=0) + [x, y]).astype(np.int32)
            t = int(rng.integers(2, 8))
            paint(layer, lambda im, col: cv2.polylines(im, [pts], False, col, t, cv2.LINE_AA), c, t / 2)
        else:
            lw, lh = s, max(6, s // 3)  # a printed label: light card with dark lines of text
            paint(layer, lambda im, col: cv2.rectangle(im, (x, y), (x + lw, y + lh), col, -1), (225, 225, 220), 1.0)
            for k in range(y + 3, y + lh - 2, 5):
                end = x + 3 + int(rng.integers(lw // 3, lw)) - 6
                if objects:
                    cv2.line(layer, (x + 3, k), (end, k), (40, 40, 40), 1)
    if surfaces is not None:
        layer = surfaces.wear(layer, kind)
    # Depth of field: a meter photographed up close blurs what is behind it, but often the background is sharp too.
    sigma = float(rng.choice([0.0, 0.7, 1.5, 3.0, 6.0], p=(0.25, 0.25, 0.2, 0.18, 0.12)))
    return cv2.GaussianBlur(layer, (0, 0), sigma) if sigma > 0 else layer


@dataclass(frozen=True)
class CameraPose:
    """A pinhole view of a meter: template px of the dial plane, or of a plane `depth` template px behind it, → image px.

    The plane's template coordinates (x right, y down) and its depth (away from the camera) form a
    right-handed frame; `rotation` turns it into the camera's, which looks along +z from `focal` away.
    """

    rotation: np.ndarray
    focal: float
    scale: float  # world units per template px
    origin: tuple[float, float]  # template point on the optical axis of the meter (its plate centre)
    centre: tuple[float, float]  # image point of `origin`

    def camera_points(self, points, depth=0.0) -> np.ndarray:
        """Camera-frame 3-D points (N × 3) of template points at `depth` (a scalar or one per point)."""
        p = np.asarray(points, float).reshape(-1, 2)
        z = np.broadcast_to(np.asarray(depth, float), (len(p),))
        world = np.c_[(p - self.origin) * self.scale, z * self.scale]
        return world @ self.rotation.T + [0.0, 0.0, self.focal]

    def project(self, points, depth=0.0) -> np.ndarray:
        cam = self.camera_points(points, depth)
        return self.focal * cam[:, :2] / cam[:, 2:3] + np.asarray(self.centre, float)

    def homography(self, depth: float = 0.0) -> np.ndarray:
        """Template → image homography of the plane `depth` template px behind the dial."""
        corners = np.array([[0, 0], [TEMPLATE_SIZE, 0], [TEMPLATE_SIZE, TEMPLATE_SIZE], [0, TEMPLATE_SIZE]], float)
        proj = self.project(corners, depth)
        return cv2.getPerspectiveTransform(corners.astype(np.float32), proj.astype(np.float32)).astype(np.float64)

    def normal(self, template_normal) -> np.ndarray:
        """A direction given in the template frame (x, y, depth) expressed in the camera frame."""
        return self.rotation @ np.asarray(template_normal, float)


def camera_pose(rng, meter: MeterType, centre, size: float, tilt_max: float = 45.0,
                roll_max: float = 20.0, image_width: int = 1280) -> CameraPose:
    """A camera pose that sees `meter` `size` px wide at image point `centre`: tilt, in-plane roll, perspective."""
    outline = meter.outer_outline()
    extent = float(np.max(np.ptp(outline, axis=0)))
    s = size / extent
    tilt = np.deg2rad(tilt_max * min(1.0, abs(rng.normal(0, 0.45))))
    axis = rng.uniform(0, np.pi)
    roll = np.deg2rad(rng.uniform(-roll_max, roll_max))
    ax = np.array([np.cos(axis), np.sin(axis), 0.0])
    k = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
    r_tilt = np.eye(3) + np.sin(tilt) * k + (1 - np.cos(tilt)) * k @ k
    r_roll = np.array([[np.cos(roll), -np.sin(roll), 0], [np.sin(roll), np.cos(roll), 0], [0, 0, 1]])
    f = image_width * rng.uniform(0.7, 2.5)
    oc = meter.plate_centre
    return CameraPose(r_roll @ r_tilt, float(f), float(s), (float(oc[0]), float(oc[1])),
                      (float(centre[0]), float(centre[1])))


def camera_homography(rng, meter: MeterType, centre, size: float, tilt_max: float = 45.0,
                      roll_max: float = 20.0, image_width: int = 1280) -> np.ndarray:
    """Template → image homography of the dial plane of a `camera_pose`."""
    return camera_pose(rng, meter, centre, size, tilt_max, roll_max, image_width).homography()


def project(h: np.ndarray, points) -> np.ndarray:
    """Continuous coordinates through homography `h` (N × 2)."""
    p = np.asarray(points, float).reshape(-1, 2)
    q = np.c_[p, np.ones(len(p))] @ h.T
    return q[:, :2] / q[:, 2:3]


def composite(image: np.ndarray, rgb: np.ndarray, alpha: np.ndarray, h: np.ndarray, rng, gain: np.ndarray) -> None:
    """Warp the rendered meter (template frame) into `image` in place, with a soft cast shadow behind it."""
    H, W = image.shape[:2]
    outline = project(h, [[0, 0], [rgb.shape[1], 0], [rgb.shape[1], rgb.shape[0]], [0, rgb.shape[0]]])
    pad = 24
    x0, y0 = np.floor(outline.min(axis=0)).astype(int) - pad
    x1, y1 = np.ceil(outline.max(axis=0)).astype(int) + pad
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(W, x1), min(H, y1)
    if x1 <= x0 or y1 <= y0:
        return
    # Anti-aliasing: shrink the template to roughly the output scale before the perspective warp.
    jac = np.sqrt(cv2.contourArea(outline.astype(np.float32)) / float(rgb.shape[0] * rgb.shape[1]))
    # Colour and alpha are resized and warped as one BGRA image: the same pixels as two passes, in half the time.
    meter = cv2.merge([rgb, alpha])
    scale = 1.0
    if jac < 0.6:
        scale = max(jac * 1.4, 8.0 / rgb.shape[0])
        size = (max(8, int(round(rgb.shape[1] * scale))), max(8, int(round(rgb.shape[0] * scale))))
        scale = size[0] / rgb.shape[1]
        meter = cv2.resize(meter, size, interpolation=cv2.INTER_AREA)
    hs = h @ np.diag([1 / scale, 1 / scale, 1.0])
    roi_h = np.array([[1, 0, -x0], [0, 1, -y0], [0, 0, 1]], float) @ hs
    m = to_opencv_homography(roi_h)
    size = (x1 - x0, y1 - y0)
    meter = cv2.warpPerspective(meter, m, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    warped = cv2.cvtColor(meter, cv2.COLOR_BGRA2BGR)
    a = meter[..., 3].astype(np.float32) / 255.0
    # The soft shadow cast behind the meter, computed at quarter resolution (it is smooth anyway).
    sh_off = rng.normal(0, 0.04, 2) * max(size)
    q = 4 if min(size) >= 64 else 1
    small = cv2.resize(a, (max(1, size[0] // q), max(1, size[1] // q)), interpolation=cv2.INTER_AREA)
    small = cv2.warpAffine(small, np.float32([[1, 0, sh_off[0] / q], [0, 1, sh_off[1] / q]]), small.shape[::-1])
    small = cv2.GaussianBlur(small, (0, 0), max(0.5, 0.03 * max(size) / q))
    sh = cv2.resize(small, size, interpolation=cv2.INTER_LINEAR)
    darkness = rng.uniform(0.2, 0.6)
    out, g = image[y0:y1, x0:x1], gain[y0:y1, x0:x1, 0]
    for r in row_strips(*out.shape[:2]):
        roi = out[r].astype(np.float32)
        roi *= per_pixel(1 - darkness * sh[r])
        ar = per_pixel(a[r])
        roi *= 1 - ar
        ar *= per_pixel(g[r])
        ar *= warped[r]
        roi += ar
        out[r] = np.clip(roi, 0, 255, out=roi).astype(np.uint8)
