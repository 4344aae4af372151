"""The Hough baseline on dials rendered here with OpenCV (no dependency on the Pointer-Synth generator)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from baselines.hough import HoughMethod, HoughParams
from baselines.hough.lines import refine_segment, select_pointers, PointerLine
from benchmark.geometry import apply_affine, apply_linear, invert_affine, patch_affine, to_opencv, warp_patch
from benchmark.method import load_method

SIZE = 256
SHIFT = 4


def _cv(p) -> tuple[int, int]:
    """Continuous coordinates → OpenCV fixed-point pixel-centre coordinates."""
    return int(round((p[0] - 0.5) * (1 << SHIFT))), int(round((p[1] - 0.5) * (1 << SHIFT)))


def render_dial(width: int, height: int, bbox, needles, light_face: bool = True, seed: int = 0):
    """A round dial filling `bbox`, with ticks, a hub and tapered needles given as (angle°, length as share of R).

    Angles are clockwise from the image's +x axis (y down). Returns the BGR image and the (tip, tail) pairs.
    """
    rng = np.random.default_rng(seed)
    background = rng.integers(60, 140, size=(height, width, 3)).astype(np.uint8)
    image = cv2.GaussianBlur(background, (0, 0), 3)
    x, y, w, h = bbox
    c = np.array([x + w / 2.0, y + h / 2.0])
    r = min(w, h) / 2.0
    face, ink = ((245, 245, 240), (25, 25, 25)) if light_face else ((30, 30, 35), (235, 235, 235))
    cv2.circle(image, _cv(c), int(r * (1 << SHIFT)), (90, 90, 90), -1, cv2.LINE_AA, SHIFT)
    cv2.circle(image, _cv(c), int(0.95 * r * (1 << SHIFT)), face, -1, cv2.LINE_AA, SHIFT)
    for k in range(11):
        a = math.radians(135 + 27 * k)
        u = np.array([math.cos(a), math.sin(a)])
        cv2.line(image, _cv(c + 0.78 * r * u), _cv(c + 0.9 * r * u), ink, 2, cv2.LINE_AA, SHIFT)
        cv2.putText(image, str(k), tuple(int(v) for v in c + 0.64 * r * u - (4, -4)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, ink, 1, cv2.LINE_AA)
    pointers = []
    for angle, length in needles:
        u = np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
        n = np.array([-u[1], u[0]])
        tip, tail = c + length * r * u, c - 0.15 * r * u
        half_base = 0.03 * r
        polygon = np.array([_cv(tail + half_base * n), _cv(tip), _cv(tail - half_base * n)], np.int32)
        cv2.fillPoly(image, [polygon], ink, cv2.LINE_AA, SHIFT)
        pointers.append((tip, tail))
    cv2.circle(image, _cv(c), int(0.06 * r * (1 << SHIFT)), ink, -1, cv2.LINE_AA, SHIFT)
    return image, pointers


def read_in_image(method, image, bbox):
    """Run `method` on the protocol patch of `bbox` and map its pointers back to image pixels."""
    affine = patch_affine(bbox, method.input_size)
    patch = warp_patch(image, affine, method.input_size)
    [found] = method.predict_patches(patch[None])
    back = invert_affine(affine)
    return [(apply_affine(back, p.tip), apply_linear(back, p.direction), p.score) for p in found]


def angle_between(u, v) -> float:
    cos = np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v))
    return math.degrees(math.acos(np.clip(cos, -1.0, 1.0)))


def assert_found(found, tip, tail, box_size):
    """Some detection has its tip within 3% of the box size and its direction within 3°."""
    direction = np.asarray(tip) - np.asarray(tail)
    errors = [(np.linalg.norm(t - tip) / box_size, angle_between(d, direction)) for t, d, _ in found]
    assert any(e <= 0.03 and a <= 3.0 for e, a in errors), f"no detection near tip {tip}: {errors}"


BBOX = (130.0, 70.0, 300.0, 300.0)


@pytest.mark.parametrize("angle", [-160, -95, -30, 20, 75, 140])
def test_one_dark_needle_on_light_face(angle):
    image, [(tip, tail)] = render_dial(560, 440, BBOX, [(angle, 0.8)])
    found = read_in_image(HoughMethod(), image, BBOX)
    assert len(found) >= 1
    assert_found(found[:1], tip, tail, math.sqrt(BBOX[2] * BBOX[3]))


@pytest.mark.parametrize("angle", [-120, 10, 100])
def test_one_light_needle_on_dark_face(angle):
    image, [(tip, tail)] = render_dial(560, 440, BBOX, [(angle, 0.8)], light_face=False)
    found = read_in_image(HoughMethod(), image, BBOX)
    assert_found(found[:1], tip, tail, math.sqrt(BBOX[2] * BBOX[3]))


def test_two_needles_both_found():
    image, pointers = render_dial(560, 440, BBOX, [(-60, 0.85), (150, 0.6)])
    found = read_in_image(HoughMethod(), image, BBOX)
    for tip, tail in pointers:
        assert_found(found, tip, tail, math.sqrt(BBOX[2] * BBOX[3]))


@pytest.mark.parametrize("value", [0, 128, 255])
def test_uniform_patch_has_no_pointers(value):
    patches = np.full((2, SIZE, SIZE, 3), value, np.uint8)
    assert HoughMethod().predict_patches(patches) == [[], []]


def test_blank_dial_has_no_pointers():
    image, _ = render_dial(560, 440, BBOX, [])
    assert read_in_image(HoughMethod(), image, BBOX) == []
