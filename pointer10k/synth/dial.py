"""Dial drawing in the template frame: the static face (plate, scale, numerals, text) and the layer over the pointers."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cv2
import matplotlib
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .types import TEMPLATE_SIZE, DialSpec, MeterType, make_type

SHIFT = 4  # OpenCV sub-pixel bits
_ONE = 1 << SHIFT
_FONT_DIR = Path(matplotlib.get_data_path()) / "fonts" / "ttf"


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


def rounded_rect(centre, half, corner, n: int = 8) -> np.ndarray:
    """Polygon of a rounded rectangle."""
    cx, cy = centre
    hw, hh = half
    r = min(corner, hw, hh)
    pts = []
    for (sx, sy, a0) in ((1, 1, 0), (-1, 1, 90), (-1, -1, 180), (1, -1, 270)):
        ox, oy = cx + sx * (hw - r), cy + sy * (hh - r)
        for a in np.deg2rad(np.linspace(a0, a0 + 90, n)):
            pts.append((ox + r * np.cos(a), oy + r * np.sin(a)))
    return np.array(pts)


@lru_cache(maxsize=16)
def _font(name: str, size: int) -> ImageFont.FreeTypeFont:
    return ImageFont.truetype(str(_FONT_DIR / name), size)


def _fmt(v: float) -> str:
    return f"{v:g}" if abs(v) >= 1 or v == 0 else f"{v:.2g}".lstrip("0") if v > 0 else f"{v:g}"


def _metal(shape, mask, centre, inner: float, outer: float, colour, light: float) -> np.ndarray:
    """Shaded metal ring: angular lighting for a turned bezel plus a rounded radial profile."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32) + 0.5
    dx, dy = xx - centre[0], yy - centre[1]
    phi = np.arctan2(dy, dx)
    r = np.sqrt(dx * dx + dy * dy)
    t = np.clip((r - inner) / max(outer - inner, 1.0), 0, 1)
    profile = 0.55 + 0.45 * np.clip(np.sin(np.pi * t), 0, 1) ** 0.6
    angular = 0.6 + 0.4 * np.cos(2 * (phi - light)) * (1 - t) + 0.25 * np.cos(phi - light)
    shade = (profile * angular)[..., None]
    out = np.clip(np.asarray(colour, np.float32) * shade * 1.1, 0, 255)
    return np.where(mask[..., None], out, 0).astype(np.uint8)


def _draw_scale(face: np.ndarray, dial: DialSpec, ink, pil_draw, font_name: str) -> None:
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
    if dial.numerals:
        size = int(max(10, r * 0.12))
        font = _font(font_name, size)
        rn = r - tick_dir * 0.0 + (-0.2 * r if dial.tick_outward else -0.27 * r)
        for i, (v, f) in enumerate(zip(dial.values, fracs)):
            if dial.sweep >= 360 and i == len(fracs) - 1:
                continue
            x, y = dial.point(dial.start + dial.sweep * f, rn)
            pil_draw.text((x, y), _fmt(v), fill=tuple(int(c) for c in ink), font=font, anchor="mm")


def _tick(face, dial: DialSpec, angle: float, r0: float, r1: float, width: float, ink) -> None:
    a, b = dial.point(angle, r0), dial.point(angle, r1)
    d = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    n = np.array([-d[1], d[0]]) * width / 2
    fill_poly(face, np.array([a + n, b + n, b - n, a - n]), ink)


@lru_cache(maxsize=48)
def render_layers(type_id: int, meter: MeterType | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(face BGR, over-layer BGRA, silhouette mask) of a meter type in the template frame; cached per type."""
    m = meter if meter is not None else make_type(type_id)
    T = TEMPLATE_SIZE
    rng = np.random.default_rng([0xFACE, type_id])
    face = np.zeros((T, T, 3), np.uint8)
    over = np.zeros((T, T, 4), np.uint8)
    sil = np.zeros((T, T), np.uint8)
    light = float(rng.uniform(-np.pi, np.pi))
    c = m.plate_centre
    # Plate with a gentle radial gradient (printed faces are never perfectly flat in a photograph).
    if m.plate == "circle":
        fill_circle(sil, c, m.plate_size[0] + m.bezel_width, 255)
        plate_mask = np.zeros_like(sil)
        fill_circle(plate_mask, c, m.plate_size[0], 255)
    else:
        fill_poly(sil, rounded_rect(c, np.add(m.plate_size, m.bezel_width), m.corner + m.bezel_width), 255)
        plate_mask = np.zeros_like(sil)
        fill_poly(plate_mask, rounded_rect(c, m.plate_size, m.corner), 255)
    yy, xx = np.mgrid[0:T, 0:T].astype(np.float32)
    rad = np.sqrt((xx - c[0]) ** 2 + (yy - c[1]) ** 2) / (T / 2)
    grad = (1.0 - 0.08 * rad ** 2)[..., None]
    face[:] = np.clip(np.asarray(m.face, np.float32) * grad, 0, 255).astype(np.uint8)
    pil = Image.fromarray(face[..., ::-1].copy())
    draw = ImageDraw.Draw(pil)
    for dial in m.dials:
        if dial.disc_radius > 0 and not dial.disc_over:
            fill_circle(face, dial.pivot, dial.disc_radius, dial.disc_colour)
    pil = Image.fromarray(face[..., ::-1].copy())
    draw = ImageDraw.Draw(pil)
    ink = tuple(int(v) for v in m.ink[::-1])
    tmp = face.copy()
    for dial in m.dials:
        _draw_scale(tmp, dial, m.ink, draw, m.font)
    # Ticks were drawn with OpenCV on `tmp`, numerals with PIL on `pil`: merge them.
    text = np.asarray(pil)[..., ::-1]
    face = np.where(np.any(text != face, axis=2, keepdims=True), text, tmp).astype(np.uint8)
    pil = Image.fromarray(face[..., ::-1].copy())
    draw = ImageDraw.Draw(pil)
    d0 = m.dials[0]
    fs = int(max(12, d0.radius * 0.1))
    if m.window is not None:
        wx0, wy0, wx1, wy1 = m.window
        draw.text(((wx0 + wx1) / 2, wy1 + 0.35 * fs), m.unit, fill=ink, font=_font(m.font, fs), anchor="mt")
    else:
        below = d0.pivot[1] + d0.radius * 0.45
        draw.text((d0.pivot[0], below), m.unit, fill=ink, font=_font(m.font, fs), anchor="mm")
        draw.text((d0.pivot[0], d0.pivot[1] - d0.radius * 0.4), m.brand, fill=ink,
                  font=_font("DejaVuSans-Bold.ttf", int(fs * 0.8)), anchor="mm")
    face = np.asarray(pil)[..., ::-1].copy()
    if m.counter:
        _counter(face, m, rng)
    face[plate_mask == 0] = 0
    # Over-layer: window housing, inner discs over the pointers, caps, bezel.
    if m.window is not None:
        housing = plate_mask.copy()
        wx0, wy0, wx1, wy1 = m.window
        win = np.zeros_like(sil)
        fill_poly(win, rounded_rect(((wx0 + wx1) / 2, (wy0 + wy1) / 2), ((wx1 - wx0) / 2, (wy1 - wy0) / 2), 6), 255)
        housing = cv2.subtract(housing, win)
        hc = np.asarray(m.bezel_colour if m.bezel == "painted" else rng.integers(60, 210, 3), np.float32)
        shade = (1.0 - 0.12 * (yy - wy0) / T)[..., None]
        over[..., :3] = np.where(housing[..., None] > 0, np.clip(hc * shade, 0, 255), over[..., :3])
        over[..., 3] = np.maximum(over[..., 3], housing)
        fs2 = int(fs * 0.9)
        pil = Image.fromarray(np.ascontiguousarray(over[..., :3][..., ::-1]))
        dr = ImageDraw.Draw(pil)
        tc = (235, 235, 235) if hc.mean() < 120 else (25, 25, 25)
        dr.text((c[0], wy1 + 2.2 * fs2), m.brand, fill=tc, font=_font("DejaVuSans-Bold.ttf", fs2), anchor="mt")
        dr.text((c[0], wy1 + 3.6 * fs2), "JCQ-" + str(10 + m.type_id % 7), fill=tc, font=_font(m.font, fs2),
                anchor="mt")
        over[..., :3] = np.where(housing[..., None] > 0, np.asarray(pil)[..., ::-1], over[..., :3])
    for dial in m.dials:
        if dial.disc_radius > 0 and dial.disc_over:
            _over_circle(over, dial.pivot, dial.disc_radius, dial.disc_colour)
        if dial.cap_radius > 0:
            _over_circle(over, dial.pivot, dial.cap_radius, dial.cap_colour)
            hl = np.asarray(dial.cap_colour, float) * 0.5 + 110
            p = np.asarray(dial.pivot) + dial.cap_radius * 0.3 * np.array([np.cos(light), np.sin(light)])
            tmp = over.copy()
            fill_circle(tmp, p, dial.cap_radius * 0.35, (*np.clip(hl, 0, 255).astype(int).tolist(), 255))
            blur = cv2.GaussianBlur(tmp, (0, 0), max(1.0, dial.cap_radius * 0.2))
            cap_mask = np.zeros_like(sil)
            fill_circle(cap_mask, dial.pivot, dial.cap_radius - 0.5, 255)
            over[cap_mask > 0] = blur[cap_mask > 0]
            over[..., 3][cap_mask > 0] = 255
    bezel_mask = cv2.subtract(sil, plate_mask) > 0
    outer_r = m.plate_size[0] + m.bezel_width if m.plate == "circle" else max(m.plate_size) + m.bezel_width
    inner_r = m.plate_size[0] if m.plate == "circle" else min(m.plate_size)
    metal = _metal((T, T), bezel_mask, c, inner_r, outer_r, m.bezel_colour, light)
    over[..., :3][bezel_mask] = metal[bezel_mask]
    over[..., 3][bezel_mask] = 255
    for k in range(m.screws):
        a = np.pi / 4 + k * 2 * np.pi / max(m.screws, 1)
        rr = (outer_r + inner_r) / 2 if m.plate == "circle" else None
        p = (np.asarray(c) + rr * np.array([np.cos(a), np.sin(a)])) if rr else (
            np.asarray(c) + (np.asarray(m.plate_size) + m.bezel_width / 2) * np.sign([np.cos(a), np.sin(a)]))
        sr = max(3.0, m.bezel_width * 0.28)
        _over_circle(over, p, sr, (150, 150, 150))
        q = cv_points([p - [sr * 0.8, 0], p + [sr * 0.8, 0]])
        cv2.line(over, tuple(q[0]), tuple(q[1]), (50, 50, 50, 255), max(1, int(sr * 0.3)), cv2.LINE_AA, SHIFT)
    return face, over, sil


def _over_circle(over, centre, radius, colour) -> None:
    fill_circle(over, centre, radius, (*[int(v) for v in colour], 255))


def _counter(face: np.ndarray, m: MeterType, rng) -> None:
    """A digit-counter window (water meters, energy meters) above the pivot."""
    d = m.dials[0]
    w, h = d.radius * 0.9, d.radius * 0.22
    cx, cy = d.pivot[0], d.pivot[1] - d.radius * 0.55 if m.family != "water" else d.pivot[1] + d.radius * 0.55
    if m.family == "water":
        cy = m.plate_centre[1] - m.plate_size[0] * 0.55
    fill_poly(face, rounded_rect((cx, cy), (w / 2, h / 2), 4), (20, 20, 20))
    n = 5
    font = _font("DejaVuSansMono-Bold.ttf", int(h * 0.75))
    pil = Image.fromarray(face[..., ::-1].copy())
    dr = ImageDraw.Draw(pil)
    for i in range(n):
        x = cx - w / 2 + (i + 0.5) * w / n
        col = (230, 230, 230) if i < n - 1 else (220, 40, 40)
        dr.text((x, cy), str(int(rng.integers(0, 10))), fill=col, font=font, anchor="mm")
    face[:] = np.asarray(pil)[..., ::-1]
