"""Dial drawing in the template frame: the static face (plate, scale, numerals, text) and the layer over the pointers."""

from __future__ import annotations

import dataclasses
import importlib.util
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .pixels import as_pixels, per_channel, per_pixel
from .types import TEMPLATE_SIZE, DialSpec, MeterType, make_type, paint, rounded_rect

SHIFT = 4  # OpenCV sub-pixel bits
_ONE = 1 << SHIFT
# The DejaVu fonts that ship with matplotlib (its `get_data_path()`), found without importing matplotlib,
# which would cost every generator process 0.1–0.3 s.
_FONT_DIR = Path(importlib.util.find_spec("matplotlib").origin).with_name("mpl-data") / "fonts" / "ttf"


def cv_points(points) -> np.ndarray:
    """Continuous template coordinates → OpenCV fixed-point pixel-centre coordinates."""
    return np.round((np.asarray(points, float) - 0.5) * _ONE).astype(np.int32)


def fill_poly(img, points, colour, aa: bool = True) -> None:
    cv2.fillPoly(img, [cv_points(points)], colour, cv2.LINE_AA if aa else cv2.LINE_8, SHIFT)


def fill_circle(img, centre, radius, colour) -> None:
    c = cv_points(centre)
    cv2.circle(img, (int(c[0]), int(c[1])), int(round(radius * _ONE)), colour, -1, cv2.LINE_AA, SHIFT)


def ring(img, centre, radius, width, colour) -> None:
    c = cv_points(centre)
    cv2.circle(img, (int(c[0]), int(c[1])), int(round(radius * _ONE)), colour, max(1, int(round(width))),
               cv2.LINE_AA, SHIFT)


WINDOW_CORNER = 6.0  # corner radius of an arrester monitor's window, template px
WINDOW_RIM_WIDTH = 3  # the dark rim drawn on the window's edge (half of it falls inside the window)
DISC_RING_WIDTH = 2  # the ring drawn on the edge of an inner disc over the pointers


@lru_cache(maxsize=16)
def load_font(name: str, size: int) -> ImageFont.FreeTypeFont:
    """One of matplotlib's DejaVu fonts at `size` px, loaded once per name and size."""
    return ImageFont.truetype(str(_FONT_DIR / name), size)


def _fmt(v: float) -> str:
    return f"{v:g}" if abs(v) >= 1 or v == 0 else f"{v:.2g}".lstrip("0") if v > 0 else f"{v:g}"


def _draw_scale(face: np.ndarray, dial: DialSpec, ink) -> None:
    """Zone bands, major/minor ticks and the scale arc (OpenCV, anti-aliased)."""
    r = dial.radius
    tick_dir = 1 if dial.tick_outward else -1
    for lo, hi, colour in dial.zones:
        angles = np.linspace(dial.start + dial.sweep * lo, dial.start + dial.sweep * hi, 40)
        inner = [dial.point(a, r + tick_dir * 0.02 * r) for a in angles]
        outer = [dial.point(a, r + tick_dir * 0.09 * r) for a in angles[::-1]]
        fill_poly(face, np.array(inner + outer), colour)
    fracs = dial.major_fractions()
    major_len, minor_len = 0.11 * r, 0.055 * r
    lw = max(1.5, r * 0.012)
    for i, f in enumerate(fracs):
        a = dial.start + dial.sweep * f
        if dial.sweep >= 360 and i == len(fracs) - 1:
            continue
        _tick(face, dial, a, r, r + tick_dir * major_len, lw * 1.6, ink)
        if i + 1 < len(fracs) and dial.minor_per_major > 1:
            for k in range(1, dial.minor_per_major):
                fm = f + (fracs[i + 1] - f) * k / dial.minor_per_major
                _tick(face, dial, dial.start + dial.sweep * fm, r, r + tick_dir * minor_len, lw, ink)
    if dial.sweep < 360 and dial.minor_per_major > 0:  # the scale arc
        angles = np.linspace(dial.start, dial.start + dial.sweep, 80)
        pts = cv_points([dial.point(a, r) for a in angles])
        cv2.polylines(face, [pts], False, ink, max(1, int(lw)), cv2.LINE_AA, SHIFT)


def _draw_numerals(draw: ImageDraw.ImageDraw, dial: DialSpec, ink, font_name: str) -> None:
    if not dial.numerals:
        return
    r = dial.radius
    font = load_font(font_name, int(max(10, r * 0.12)))
    rn = r - (0.2 * r if dial.tick_outward else 0.27 * r)
    fracs = dial.major_fractions()
    for i, (v, f) in enumerate(zip(dial.values, fracs)):
        if dial.sweep >= 360 and i == len(fracs) - 1:
            continue
        x, y = dial.point(dial.start + dial.sweep * f, rn)
        draw.text((x, y), _fmt(v), fill=ink, font=font, anchor="mm")


def _tick(face, dial: DialSpec, angle: float, r0: float, r1: float, width: float, ink) -> None:
    a, b = dial.point(angle, r0), dial.point(angle, r1)
    d = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    n = np.array([-d[1], d[0]]) * width / 2
    fill_poly(face, np.array([a + n, b + n, b - n, a - n]), ink)


_T = TEMPLATE_SIZE
_YY, _XX = np.mgrid[0:_T, 0:_T].astype(np.float32) + 0.5
_RAD = np.sqrt((_XX - _T / 2) ** 2 + (_YY - _T / 2) ** 2)
_PHI = np.arctan2(_YY - _T / 2, _XX - _T / 2)
# Printed faces are never perfectly flat in a photograph: a gentle radial fall-off of the plate colour.
_FACE_FALLOFF = (1.0 - 0.08 * (_RAD / (_T / 2)) ** 2)[..., None]


@lru_cache(maxsize=16)
def _plain_face(colour: tuple[int, int, int]) -> np.ndarray:
    """The unprinted plate of one colour with its fall-off (read-only; copied before drawing)."""
    face = (np.asarray(colour, np.float32) * _FACE_FALLOFF).astype(np.uint8)
    face.flags.writeable = False
    return face


@lru_cache(maxsize=8)
def render_layers(type_id: int, meter: MeterType | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(face BGR, over-layer BGRA, silhouette mask) of a meter type in the template frame; cached per type."""
    m = meter if meter is not None else make_type(type_id)
    T = TEMPLATE_SIZE
    rng = np.random.default_rng([0xFACE, type_id])
    over = np.zeros((T, T, 4), np.uint8)
    sil = np.zeros((T, T), np.uint8)
    plate_mask = np.zeros((T, T), np.uint8)
    light = float(rng.uniform(-np.pi, np.pi))
    c = m.plate_centre
    if m.plate == "circle":
        fill_circle(sil, c, m.plate_size[0] + m.bezel_width, 255)
        fill_circle(plate_mask, c, m.plate_size[0], 255)
    else:
        fill_poly(sil, rounded_rect(c, np.add(m.plate_size, m.bezel_width), m.corner + m.bezel_width), 255)
        fill_poly(plate_mask, rounded_rect(c, m.plate_size, m.corner), 255)
    face = _plain_face(tuple(m.face)).copy()
    for dial in m.dials:
        if dial.disc_radius > 0 and not dial.disc_over:
            fill_circle(face, dial.pivot, dial.disc_radius, dial.disc_colour)
    for dial in m.dials:
        _draw_scale(face, dial, m.ink)
    if m.counter:
        _counter_box(face, m)
    pil = Image.fromarray(cv2.cvtColor(face, cv2.COLOR_BGR2RGB))
    draw = ImageDraw.Draw(pil)
    ink = tuple(int(v) for v in m.ink[::-1])
    for dial in m.dials:
        _draw_numerals(draw, dial, ink, m.font)
    d0 = m.dials[0]
    fs = int(max(12, d0.radius * 0.1))
    if len(m.dials) > 2:  # water meter with sub-dials: the legend sits in the middle of the plate
        d0 = dataclasses.replace(d0, pivot=m.plate_centre, radius=m.plate_size[0] * 0.5)
        fs = int(m.plate_size[0] * 0.07)
    if m.window is not None:
        wx0, wy0, wx1, wy1 = m.window
        draw.text(((wx0 + wx1) / 2, wy1 + 0.35 * fs), m.unit, fill=ink, font=load_font(m.font, fs), anchor="mt")
    else:
        draw.text((d0.pivot[0], d0.pivot[1] + d0.radius * 0.45), m.unit, fill=ink, font=load_font(m.font, fs),
                  anchor="mm")
        draw.text((d0.pivot[0], d0.pivot[1] - d0.radius * 0.4), m.brand, fill=ink,
                  font=load_font("DejaVuSans-Bold.ttf", int(fs * 0.8)), anchor="mm")
    if m.counter:
        _counter_digits(draw, m, rng)
    face = cv2.cvtColor(np.asarray(pil), cv2.COLOR_RGB2BGR)
    face = cv2.bitwise_and(face, face, mask=plate_mask)  # nothing outside the plate
    # Over-layer: window housing, inner discs over the pointers, caps, bezel.
    if m.window is not None:
        _housing(over, m, plate_mask, rng, fs)
    for dial in m.dials:
        if dial.disc_radius > 0 and dial.disc_over:
            _over_circle(over, dial.pivot, dial.disc_radius, dial.disc_colour)
            ring(over, dial.pivot, dial.disc_radius, DISC_RING_WIDTH, (*[int(v * 0.6) for v in dial.disc_colour], 255))
        if dial.cap_radius > 0:
            _cap(over, dial, light)
    bezel_mask = cv2.subtract(sil, plate_mask) > 0
    outer_r = m.plate_size[0] + m.bezel_width if m.plate == "circle" else max(m.plate_size) + m.bezel_width
    inner_r = m.plate_size[0] if m.plate == "circle" else min(m.plate_size)
    bezel = np.full((int(bezel_mask.sum()), 4), 255, np.uint8)
    bezel[:, :3] = _metal(bezel_mask, inner_r, outer_r, m.bezel_colour, light, m.bezel)
    as_pixels(over)[bezel_mask] = as_pixels(bezel)
    for k in range(m.screws):
        a = np.pi / 4 + k * 2 * np.pi / max(m.screws, 1)
        if m.plate == "circle":
            p = np.asarray(c) + (outer_r + inner_r) / 2 * np.array([np.cos(a), np.sin(a)])
        else:
            p = np.asarray(c) + (np.asarray(m.plate_size) + m.bezel_width / 2) * np.sign([np.cos(a), np.sin(a)])
        sr = max(3.0, m.bezel_width * 0.28)
        _over_circle(over, p, sr, (150, 150, 150))
        q = cv_points([p - [sr * 0.8, 0], p + [sr * 0.8, 0]])
        cv2.line(over, tuple(q[0]), tuple(q[1]), (50, 50, 50, 255), max(1, int(sr * 0.3)),
                 cv2.LINE_AA, SHIFT)
    return face, over, sil


@lru_cache(maxsize=24)
def layers_at(type_id: int, meter: MeterType, side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The layers resized to `side` px (continuous coordinates scale by side / TEMPLATE_SIZE)."""
    face, over, sil = render_layers(type_id, meter)
    if side == TEMPLATE_SIZE:
        return face, over, sil
    size = (side, side)
    return (cv2.resize(face, size, interpolation=cv2.INTER_AREA), cv2.resize(over, size, interpolation=cv2.INTER_AREA),
            cv2.resize(sil, size, interpolation=cv2.INTER_AREA))


def _metal(mask: np.ndarray, inner: float, outer: float, colour, light: float, kind: str) -> np.ndarray:
    """Shaded bezel pixels under `mask`: turned-metal angular highlights plus a rounded radial profile."""
    r, phi = _RAD[mask], _PHI[mask]
    t = np.clip((r - inner) / max(outer - inner, 1.0), 0, 1)
    profile = 0.55 + 0.45 * np.clip(np.sin(np.pi * t), 0, 1) ** 0.6
    if kind in ("chrome", "brass"):
        angular = 0.55 + 0.35 * np.cos(2 * (phi - light)) + 0.3 * np.cos(phi - light)
    else:  # painted or black housings: matte, lit from one side
        angular = 0.8 + 0.2 * np.cos(phi - light)
    shade = per_pixel((profile * angular)[:, None]).reshape(-1, 3)
    return np.clip(per_channel(np.asarray(colour, np.float32), len(shade)) * shade * 1.15, 0, 255).astype(np.uint8)


def _cap(over: np.ndarray, dial: DialSpec, light: float) -> None:
    """A domed pivot cap with a soft highlight, drawn into a small region of the over-layer."""
    rc = dial.cap_radius
    x0, y0 = int(max(0, dial.pivot[0] - rc - 4)), int(max(0, dial.pivot[1] - rc - 4))
    x1, y1 = int(min(_T, dial.pivot[0] + rc + 5)), int(min(_T, dial.pivot[1] + rc + 5))
    roi = over[y0:y1, x0:x1]
    local = np.asarray(dial.pivot) - (x0, y0)
    col = np.asarray(dial.cap_colour, np.float32)
    yy, xx = np.mgrid[0:y1 - y0, 0:x1 - x0].astype(np.float32) + 0.5
    hx, hy = local + rc * 0.35 * np.array([np.cos(light), np.sin(light)])
    hl = np.exp(-((xx - hx) ** 2 + (yy - hy) ** 2) / (2 * (0.3 * rc) ** 2))[..., None]
    shaded = np.clip(col * 0.8 + (col * 0.4 + 120) * hl, 0, 255).astype(np.uint8)
    mask = np.zeros(roi.shape[:2], np.uint8)
    fill_circle(mask, local, rc, 255)
    a = mask[..., None].astype(np.float32) / 255.0
    roi[..., :3] = (roi[..., :3] * (1 - a) + shaded * a).astype(np.uint8)
    roi[..., 3] = np.maximum(roi[..., 3], mask)


def _housing(over: np.ndarray, m: MeterType, plate_mask: np.ndarray, rng, fs: int) -> None:
    """Arrester-monitor front plate: everything but the window, with its legend."""
    wx0, wy0, wx1, wy1 = m.window
    c = m.plate_centre
    win = np.zeros_like(plate_mask)
    pts = rounded_rect(((wx0 + wx1) / 2, (wy0 + wy1) / 2), ((wx1 - wx0) / 2, (wy1 - wy0) / 2), WINDOW_CORNER)
    fill_poly(win, pts, 255)
    housing = cv2.subtract(plate_mask, win)
    hc = np.asarray(m.bezel_colour if m.bezel == "painted" else paint(rng), np.float32)
    shade = (1.0 - 0.12 * (_YY[:, :1] - wy0) / _T)[..., None]  # depends on y only
    colour = np.repeat(np.clip(hc * shade, 0, 255).astype(np.uint8), _T, axis=1)
    pil = Image.fromarray(cv2.cvtColor(colour, cv2.COLOR_BGR2RGB))
    dr = ImageDraw.Draw(pil)
    tc = (235, 235, 235) if hc.mean() < 120 else (25, 25, 25)
    fs2 = int(fs * 0.9)
    dr.text((c[0], wy1 + 2.2 * fs2), m.brand, fill=tc, font=load_font("DejaVuSans-Bold.ttf", fs2), anchor="mt")
    dr.text((c[0], wy1 + 3.6 * fs2), f"JCQ-{10 + m.type_id % 7}", fill=tc, font=load_font(m.font, fs2), anchor="mt")
    colour = cv2.cvtColor(np.asarray(pil), cv2.COLOR_RGB2BGR)
    np.copyto(as_pixels(over), as_pixels(np.dstack([colour, over[..., 3]])), where=housing > 0)
    over[..., 3] = np.maximum(over[..., 3], housing)
    # The window's inner edge: a dark rim where the plate's thickness shows.
    cv2.polylines(over, [cv_points(pts)], True, (30, 30, 30, 255), WINDOW_RIM_WIDTH, cv2.LINE_AA, SHIFT)


def _over_circle(over, centre, radius, colour) -> None:
    fill_circle(over, centre, radius, (*[int(v) for v in colour], 255))


def _counter_geometry(m: MeterType) -> tuple[float, float, float, float]:
    """Centre x, y and size of the digit-counter window: upper half of a water meter's plate, else above the pivot."""
    if m.family == "water":
        r = m.plate_size[0]
        return m.plate_centre[0], m.plate_centre[1] - r * 0.5, r * 0.7, r * 0.16
    d = m.dials[0]
    return d.pivot[0], d.pivot[1] - d.radius * 0.55, d.radius * 0.9, d.radius * 0.22


def _counter_box(face: np.ndarray, m: MeterType) -> None:
    """The frame of a digit-counter window (water meters, energy meters)."""
    cx, cy, w, h = _counter_geometry(m)
    fill_poly(face, rounded_rect((cx, cy), (w / 2 + 3, h / 2 + 3), 5), (90, 90, 90))
    fill_poly(face, rounded_rect((cx, cy), (w / 2, h / 2), 4), (20, 20, 20))


def _counter_digits(draw: ImageDraw.ImageDraw, m: MeterType, rng) -> None:
    cx, cy, w, h = _counter_geometry(m)
    font = load_font("DejaVuSansMono-Bold.ttf", int(h * 0.75))
    n = 5
    for i in range(n):
        x = cx - w / 2 + (i + 0.5) * w / n
        col = (230, 230, 230) if i < n - 1 else (220, 40, 40)
        draw.text((x, cy), str(int(rng.integers(0, 10))), fill=col, font=font, anchor="mm")
