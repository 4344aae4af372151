"""One synthetic image: meter poses and readings, per-meter rendering in the dial frame, warping, degradation, labels."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache, partial

import cv2
import numpy as np

from . import photo, wall
from . import pointers as ptr
from .degrade import camera_pipeline, glass, illumination
from .dial import fill_circle, fill_poly, layers_at, rounded_rect
from .finishing import Finish, finish_stream
from .foliage import foliage
from .mount import body_outline_points, draw_case_side, draw_mount
from .pixels import box_strips, nonzero_box, per_pixel, row_strips
from .scene import (IMAGE_SIZE_WEIGHTS, IMAGE_SIZES, CameraPose, background, background_layer, camera_pose, composite,
                    finish_background, project)
from .sky import SkyPainter, near
from .types import GENERATOR_VERSION, TEMPLATE_SIZE, DialSpec, MeterType, check_version
from .weather import crack_glass, weather_case



@dataclass
class MeterLabel:
    """Everything known about one rendered meter, in image coordinates unless named `_template`."""

    meter_type: MeterType
    homography: np.ndarray  # template → image (continuous coordinates)
    bbox: tuple[float, float, float, float]  # dial plate, x y w h
    pointers: list[ptr.PlacedPointer] = field(default_factory=list)


@dataclass
class ImageLabel:
    width: int
    height: int
    meters: list[MeterLabel]
    jpeg_quality: int


def choose_type(seed: int, index: int, types: list[MeterType]) -> MeterType:
    """The meter type of image `index`: the first draw of its RNG (so schedulers can group by type cheaply)."""
    rng = np.random.default_rng([seed, index])
    return types[int(rng.integers(len(types)))]


DRAG_BESIDE_SHARE = 0.6  # drag/max pointers that sit just ahead of the main one (they are pushed along by it)
DRAG_BESIDE_GAP = (5.0, 25.0)  # degrees ahead of the main pointer for those
MIN_POINTER_GAP = 4.0  # degrees between any two pointers of one dial


def _reading_fraction(rng, dial: DialSpec) -> float:
    """An angle fraction of the sweep: anywhere on the scale, sometimes just beyond it (the paper's rare readings)."""
    if dial.sweep >= 360:
        return float(rng.uniform(0, 1))
    if rng.random() < 0.07:
        return float(rng.choice([rng.uniform(-0.06, 0.0), rng.uniform(1.0, 1.06)]))
    return float(rng.uniform(0, 1))


def _readings(rng, m: MeterType, dial: DialSpec) -> list[tuple[float, float]]:
    """(reading, angle) per pointer; drag/max pointers mostly sit a few degrees ahead of the main one.

    A maximum or drag pointer is pushed up the scale by the main pointer and stays where it was left, so in
    photographs it is usually right beside it: the case real detectors confuse.
    """
    out: list[tuple[float, float]] = []
    for spec in dial.pointers:
        beside = spec.role != "main" and bool(out) and rng.random() < DRAG_BESIDE_SHARE
        for _ in range(50):
            if beside:
                f = dial.fraction(out[0][0]) + float(rng.uniform(*DRAG_BESIDE_GAP)) / dial.sweep
            else:
                f = _reading_fraction(rng, dial)
            reading = dial.value_at(f)
            angle = dial.angle(reading)
            _, tip, _ = ptr.place(dial, 0, spec, reading)
            if not ptr.visible(m, dial, tip):
                beside = False  # no room ahead of the main pointer: anywhere else on the scale
                continue
            if all(abs((angle - a + 180) % 360 - 180) >= MIN_POINTER_GAP for _, a in out):
                break
        out.append((float(reading), float(angle)))
    return out


def place_pointers(rng, m: MeterType) -> tuple[list[ptr.PlacedPointer], list[tuple]]:
    """Every pointer of the meter at a drawn reading with its labels, and the draw list (spec, tip, pivot, tail)
    in drawing order: main pointers on top of drag/max pointers, whose tails they may hide like a cap does."""
    at = []  # (dial index, spec, reading, angle, tip, tail) per pointer, in dial order
    for di, dial in enumerate(m.dials):
        for spec, (reading, angle) in zip(dial.pointers, _readings(rng, m, dial)):
            _, tip, tail = ptr.place(dial, di, spec, reading)
            at.append((di, spec, reading, angle, tip, tail))
    order = sorted(range(len(at)), key=lambda i: at[i][1].role == "main")
    draws = [(at[i][1], at[i][4], np.asarray(m.dials[at[i][0]].pivot, float), at[i][5]) for i in order]
    placed = []
    for i, (di, spec, reading, angle, tip, tail) in enumerate(at):
        covers = [shape for d in draws[order.index(i) + 1:] for shape in ptr.outline(*d)]
        placed.append(ptr.PlacedPointer(spec, di, reading, angle, tip, tail,
                                        ptr.visible_tail(m, m.dials[di], tail, tip, covers)))
    return placed, draws


LEVELS = (160, 320, 640)  # working resolutions of the dial frame; the smallest ≥ 1.25 × the meter's size is used


def _level(size_px: float) -> int:
    return next((L for L in LEVELS if L >= 1.25 * size_px), LEVELS[-1])


def _render_meter(rng, m: MeterType, side: int, photo_rng=None, case_rng=None,
                  aged: bool = False) -> tuple[np.ndarray, np.ndarray, list[ptr.PlacedPointer]]:
    """The meter at `side` px (template × side / TEMPLATE_SIZE) with its pointers placed and its glass degraded.

    Labels are computed in the template frame; pixels are drawn at the working scale. `photo_rng` (generator 7
    on): the stream of the photographic layer, which ages the face and mirrors the surroundings in the glass.
    `case_rng` (generator 8): the stream that weathers the case; `aged` (generator 9): with dirt in the
    bezel's groove, and the glass of a few meters cracked.
    """
    k = side / TEMPLATE_SIZE
    face, _, sil = layers_at(m.type_id, m, side)
    plate = _plate_mask(m, side)
    img = face.copy()  # the face layer is cached per type: every image draws on its own copy
    if photo_rng is not None:
        img = photo.age_face(photo_rng, img, plate)
    placed, draws = place_pointers(rng, m)
    # Every pointer casts a soft shadow on the dial.
    off = rng.normal(0, 3.0, 2)
    shadow = np.zeros(img.shape[:2], np.uint8)
    for spec, tip, pivot, tail in draws:
        ptr.draw(shadow, spec, tip + off, pivot + off, tail + off, colour=255, scale=k)
    shadow = cv2.GaussianBlur(shadow, (0, 0), max(0.8, 2.5 * k))
    # The shade leaves a pixel as it is where the shadow is zero: it runs inside the shadow's box only.
    rows, cols = nonzero_box(shadow)
    for r in box_strips(rows, cols):
        shade = per_pixel(1 - 0.45 / 255.0 * shadow[r, cols].astype(np.float32))
        img[r, cols] = (img[r, cols] * shade).astype(np.uint8)
    for spec, tip, pivot, tail in draws:
        colour = tuple(int(np.clip(c * rng.uniform(0.85, 1.1), 0, 255)) for c in spec.colour)
        ptr.draw(img, spec, tip, pivot, tail, colour, scale=k)
    keep, add = _overlay_blend(m, side)
    for r in row_strips(*img.shape[:2]):
        o = img[r].astype(np.float32)
        o *= keep[r]
        o += add[r]
        img[r] = o.astype(np.uint8)
    centre, radius = np.asarray(m.plate_centre) * k, float(max(m.plate_size)) * k
    img = glass(rng, img, plate, centre, radius)
    if photo_rng is not None:
        img = photo.reflect(photo_rng, img, plate, centre, radius)
    if case_rng is not None:
        img = weather_case(case_rng, img, sil, plate, groove=aged)
        if aged:
            img = crack_glass(case_rng, img, plate, centre, radius)
    return img, sil, placed


@lru_cache(maxsize=4)
def _overlay_blend(m: MeterType, side: int) -> tuple[np.ndarray, np.ndarray]:
    """The overlay layer at `side` px as (1 − alpha, colour × alpha), float32: it is blended over every image of
    the type, so its products are computed once (jobs come grouped by type)."""
    over = layers_at(m.type_id, m, side)[1]
    a = per_pixel(over[..., 3].astype(np.float32) * (1 / 255.0))
    return 1 - a, cv2.cvtColor(over, cv2.COLOR_BGRA2BGR) * a


@lru_cache(maxsize=24)
def _plate_mask(m: MeterType, side: int) -> np.ndarray:
    k = side / TEMPLATE_SIZE
    plate = np.zeros((side, side), np.uint8)
    if m.plate == "circle":
        fill_circle(plate, np.asarray(m.plate_centre) * k, m.plate_size[0] * k, 255)
    else:
        fill_poly(plate, rounded_rect(m.plate_centre, m.plate_size, m.corner) * k, 255)
    return plate


def _poses(rng, m: MeterType, w: int, h: int) -> list[CameraPose]:
    """1–3 camera poses of non-overlapping meters (dial, bezel and case) inside the frame."""
    n = int(rng.choice([1, 2, 3], p=(0.78, 0.14, 0.08)))
    boxes: list[np.ndarray] = []
    poses = []
    for i in range(n):
        for _ in range(30):
            lo = 60.0
            hi = min(w, h) * (0.95 if n == 1 else 0.5)
            size = float(np.exp(rng.uniform(np.log(lo), np.log(max(hi, lo + 1)))))
            if n == 1 and rng.random() < 0.6:  # most photographs are taken to read one meter: it fills the frame
                size = float(rng.uniform(0.35, 0.95) * min(w, h))
            centre = rng.uniform([size / 2, size / 2], [max(w - size / 2, size / 2 + 1), max(h - size / 2, size / 2 + 1)])
            pose = camera_pose(rng, m, centre, size, image_width=w)
            hm = pose.homography()
            outer = np.r_[project(hm, m.outer_outline(48)), body_outline_points(m, pose)]
            box = np.r_[outer.min(axis=0), outer.max(axis=0)]
            plate = project(hm, m.plate_outline(48))
            if plate.min() < 1 or plate[:, 0].max() > w - 1 or plate[:, 1].max() > h - 1:
                continue
            if any(not (box[2] < b[0] or b[2] < box[0] or box[3] < b[1] or b[3] < box[1]) for b in boxes):
                continue
            boxes.append(box)
            poses.append(pose)
            break
        if not poses:  # always one meter: a frontal, centred fallback
            pose = camera_pose(rng, m, (w / 2, h / 2), 0.6 * min(w, h), tilt_max=0.0, roll_max=0.0, image_width=w)
            boxes.append(np.r_[project(pose.homography(), m.outer_outline(48)).min(axis=0), 0, 0])
            poses.append(pose)
    return poses


def _gain_at(gain: np.ndarray, point) -> float:
    h, w = gain.shape[:2]
    return float(gain[int(np.clip(point[1], 0, h - 1)), int(np.clip(point[0], 0, w - 1)), 0])


_PIPELINES: dict[int, object] = {}  # the camera pipeline of each generator version, built once per process


def render_image(seed: int, index: int, types: list[MeterType], camera=None,
                 version: int = GENERATOR_VERSION) -> tuple[np.ndarray, ImageLabel]:
    """Render image `index` of a run with `seed` (BGR uint8) and its exact labels, as generator `version` does.

    Version 7 is version 6's scene (the same draws, the same labels) under the photographic layer of
    `photo`, drawn from a stream of its own; version 8 is version 7 with `sky`'s skies (which cast shadows
    leave alone), the wall of `wall` behind the first meter and `weather`'s weathered cases, from a third
    stream; version 9 is version 8 with fixtures that stand out of the wall and cast shadows on it, dirt in
    the bezels' grooves, cracked glass on a few meters and canopies of leaves for generator 6's foliage; version
    10 is version 9 with `finishing`'s mounts (cylinders shaded in fine strips, panels as slabs of painted
    steel with engraved legends), from a fourth stream.
    `camera` replaces the camera pipeline by an equivalent callable (one that records which effects an image
    got, say); it receives the same random seed.
    """
    check_version(version)
    rng = np.random.default_rng([seed, index])
    photo_rng = photo.photo_stream(seed, index) if version >= 7 else None
    m = types[int(rng.integers(len(types)))]
    w, h = IMAGE_SIZES[int(rng.choice(len(IMAGE_SIZES), p=IMAGE_SIZE_WEIGHTS))]
    if rng.random() < 0.5 and w > h and rng.random() < 0.2:
        w, h = h, w
    gain = illumination(rng, w, h)
    surfaces = None if photo_rng is None else photo.Surfaces(photo_rng)
    backdrop = wall_alpha = wall_rng = None
    if version < 8:
        image = background(rng, w, h, gain, surfaces)
        poses = _poses(rng, m, w, h)
    else:  # the wall goes into the background before it is lit and brought to full size
        wall_rng = wall.wall_stream(seed, index)
        painter = SkyPainter(wall_rng)
        leaves = partial(foliage, wall_rng) if version >= 9 else None
        layer, kind = background_layer(rng, w, h, surfaces, painter, leaves)
        poses = _poses(rng, m, w, h)
        wall_alpha = wall.draw_wall(wall_rng, layer, m, poses[0], (w, h), p=wall.WALL_SHARE[kind],
                                    solid=version >= 9)
        image = finish_background(layer, w, h, gain)
        backdrop = image.copy() if painter.drawn else None
    # Everything behind the dials first (mounts, then cases), so that no dial is ever covered.
    gains = [_gain_at(gain, pose.centre) for pose in poses]
    finish = Finish(finish_stream(seed, index), kind, wall_alpha, (w, h)) if version >= 10 else None
    lights = [draw_mount(image, m, pose, rng, g, crowded=len(poses) > 1, finish=finish)
              for pose, g in zip(poses, gains)]
    for pose, light, g in zip(poses, lights, gains):
        draw_case_side(image, m, pose, light, g)
    # Generator 8's sky is far behind the meters: a near shadow falls on what stands in front of it (mounts, cases,
    # the wall and, below, the meters), not on it, nor on the meters' own shadows cast on it.
    near_mask = None if backdrop is None else near(image, backdrop, wall_alpha)
    labels = []
    for pose in poses:
        hm = pose.homography()
        outline = project(hm, m.outer_outline(48))
        size = float(np.sqrt(cv2.contourArea(outline.astype(np.float32))))
        side = _level(size)
        rgb, sil, placed = _render_meter(rng, m, side, photo_rng, wall_rng, aged=version >= 9)
        composite(image, rgb, sil, hm @ np.diag([TEMPLATE_SIZE / side, TEMPLATE_SIZE / side, 1.0]), rng, gain)
        if near_mask is not None:
            fill_poly(near_mask, outline, 255)
        plate = project(hm, m.plate_outline())
        x0, y0 = plate.min(axis=0)
        x1, y1 = plate.max(axis=0)
        image_ptrs = [ptr.PlacedPointer(p.spec, p.dial_index, p.reading, p.angle, project(hm, p.tip)[0],
                                        project(hm, p.tail_true)[0],
                                        None if p.tail_visible is None else project(hm, p.tail_visible)[0])
                      for p in placed]
        labels.append(MeterLabel(m, hm, (float(x0), float(y0), float(x1 - x0), float(y1 - y0)), image_ptrs))
    if photo_rng is not None:
        receives = None if near_mask is None else near_mask.astype(np.float32) * (1 / 255)
        image = photo.expose(photo_rng, photo.cast_shadow(photo_rng, image, receives=receives))
    if camera is None:
        if version not in _PIPELINES:
            _PIPELINES[version] = camera_pipeline(version)
        camera = _PIPELINES[version]
    camera.set_random_seed(int(rng.integers(2**31 - 1)))
    image = camera(image=image)["image"]
    if photo_rng is not None:
        image = photo.sharpen(photo_rng, image)
    quality = int(rng.choice([int(rng.integers(30, 60)), int(rng.integers(60, 96))], p=(0.25, 0.75)))
    return image, ImageLabel(w, h, labels, quality)

