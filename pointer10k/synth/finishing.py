"""Generator 10's finish of what holds a meter: smoothly shaded cylinders, and panels as slabs of painted steel.

Up to generator 9 a pipe was shaded in nine flat strips and a cabinet panel was one flat quad with a dark
rim and a card of ruled lines, which read as paper cut-outs. Here a cylinder is shaded in 32 strips (its
highlight resolves), and a panel is a slab of painted sheet steel: a soft shadow behind it, the edges a tilted
view shows, its face lit with a fall-off towards the light and bevelled rims lit by the way they face; its
legend plate has engraved text and its indicator lamps sit in bezels. `mount` still makes all of its draws,
so no scene moves; what is new draws from a stream of its own (`finish_stream`). Everything lies behind the
dial plane, so no label moves.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np
from PIL import Image, ImageDraw

from ..pixel_centres import to_opencv_homography
from .dial import SHIFT, cv_points, load_font
from .scene import CameraPose
from .shading import fill_convex as _fill
from .shading import shade as _shade
from .types import circle_polygon

SMOOTH_STRIPS = 32  # strips across a cylinder (generator 9: 9)
FACE_BANDS = 12  # bands of a panel face's light fall-off
LEGENDS = ("OIL TEMP", "WINDING TEMP", "SF6 DENSITY", "PRESSURE", "OIL LEVEL", "TANK PRESS.", "COOLING WATER",
           "A PHASE", "B PHASE", "C PHASE", "110 kV", "35 kV", "10 kV", "No.1 MAIN TRANSF.", "OLTC", "BUCHHOLZ",
           "GAS PRESS.", "N2 PRESS.", "HYDRAULIC", "LUBE OIL")
TAGS = ("TI", "PI", "LI", "PT", "TT", "PDI", "FI")
LEGEND_FONT = "DejaVuSans-Bold.ttf"
FAR_BACKGROUNDS = ("sky", "substation", "foliage")  # scene kinds too far behind a meter to take its panel's shadow


def finish_stream(seed: int, index: int) -> np.random.Generator:
    """Generator 10's draws for image `index` of a run with `seed`, apart from every other stream."""
    return np.random.default_rng([seed, index, 10])


@dataclass
class Finish:
    """Generator 10's finishing of one image's mounts: its stream, and what a panel's shadow may fall on.

    A shadow falls on the wall where one is drawn (`wall_alpha`, half resolution, 0…1) and on a near
    background, never on a sky, a switchyard or a canopy far behind. A wall drawn behind a panel meter lies
    just behind the panel (`wall.draw_wall`), so there the panel is a thin plate on it (`panel`).
    """

    rng: np.random.Generator
    kind: str
    wall_alpha: np.ndarray | None
    size: tuple[int, int]  # the image's (w, h)
    _receives: np.ndarray | None = field(default=None, repr=False)

    def receives(self) -> np.ndarray | float:
        """Where a shadow may fall: 1.0 everywhere, 0.0 nowhere, or an H × W float32 map."""
        beyond = 0.0 if self.kind in FAR_BACKGROUNDS else 1.0
        if self.wall_alpha is None or beyond == 1.0:
            return beyond
        if self._receives is None:
            self._receives = cv2.resize(self.wall_alpha.astype(np.float32), self.size, interpolation=cv2.INTER_LINEAR)
        return self._receives


def _clip(polygon: np.ndarray, direction: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The part of convex `polygon` with lo ≤ p · direction ≤ hi (Sutherland–Hodgman against two lines)."""
    for sign, bound in ((1.0, lo), (-1.0, -hi)):
        out = []
        s = sign * polygon @ direction - bound
        for k in range(len(polygon)):
            a, b, sa, sb = polygon[k], polygon[(k + 1) % len(polygon)], s[k], s[(k + 1) % len(polygon)]
            if sa >= 0:
                out.append(a)
            if (sa >= 0) != (sb >= 0):
                out.append(a + (b - a) * sa / (sa - sb))
        if len(out) < 3:
            return np.empty((0, 2))
        polygon = np.asarray(out)
    return polygon


def _light_along(pose: CameraPose, light: np.ndarray) -> np.ndarray:
    """The light's direction (camera frame) along the template plane: its template x and y components."""
    return np.array([light @ pose.normal((1.0, 0.0, 0.0)), light @ pose.normal((0.0, 1.0, 0.0))])


def _shadow(image: np.ndarray, quad: np.ndarray, offset: np.ndarray, sigma: float, darkness: float,
            receives: np.ndarray | float) -> None:
    """Darken `image` under `quad` moved by `offset` (image px), blurred by `sigma`, where it `receives` a shadow
    (`Finish.receives`); the blur is worked at a quarter size."""
    if isinstance(receives, float) and receives == 0.0:
        return
    q = quad + offset
    pad = 3 * sigma + 2
    h, w = image.shape[:2]
    x0, y0 = (max(0, int(np.floor(v - pad))) for v in q.min(axis=0))
    x1, y1 = (min(n, int(np.ceil(v + pad))) for v, n in zip(q.max(axis=0), (w, h)))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return
    k = 4 if min(x1 - x0, y1 - y0) >= 32 else 1
    small = np.zeros((max(1, (y1 - y0) // k), max(1, (x1 - x0) // k)), np.float32)
    cv2.fillConvexPoly(small, cv_points((q - (x0, y0)) / k), 1.0, cv2.LINE_AA, SHIFT)
    small = cv2.GaussianBlur(small, (0, 0), max(0.5, sigma / k))
    mask = cv2.resize(small, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
    if not isinstance(receives, float):
        mask *= receives[y0:y1, x0:x1]
    # The light left, in 1/255ths, per channel: one uint8 multiply over the region (a panel can fill the frame).
    left = cv2.cvtColor(cv2.convertScaleAbs(mask, alpha=-255 * darkness, beta=255), cv2.COLOR_GRAY2BGR)
    region = image[y0:y1, x0:x1]
    region[:] = cv2.multiply(region, left, scale=1 / 255)


def panel(image: np.ndarray, pose: CameraPose, corners: np.ndarray, depth: float, paint, light: np.ndarray,
          gain: float, size: float, finish: Finish) -> None:
    """A cabinet door, a slab of painted steel with its face `corners` (template px) at `depth` (`size`: the meter's
    radius, template px): a shadow behind it, the edges that face the camera, a lit face and bevelled rims.

    The slab is 0.06–0.2 radii thick and stands that far off what lies behind it; on a wall, which lies just
    behind a panel meter, it is a plate 0.01–0.02 radii thick. Its shadow falls away from the light, 0.5–1.5
    times as far beside it as the slab stands off."""
    paint, rng = np.asarray(paint, float), finish.rng
    thickness = size * (rng.uniform(0.06, 0.2) if finish.wall_alpha is None else rng.uniform(0.01, 0.02))
    front = pose.project(corners, depth)
    px = float(np.linalg.norm(front[1] - front[0]) / max(np.linalg.norm(corners[1] - corners[0]), 1e-9))
    away = -np.asarray(light[:2], float) / (np.linalg.norm(light[:2]) + 1e-9)
    _shadow(image, front, away * px * thickness * rng.uniform(0.5, 1.5), px * thickness * rng.uniform(0.4, 0.8) + 1,
            rng.uniform(0.25, 0.5), finish.receives())
    back = pose.project(corners, depth + thickness)
    cam_front, cam_back = pose.camera_points(corners, depth), pose.camera_points(corners, depth + thickness)
    centre = corners.mean(axis=0)
    normals = []
    for i in range(4):
        j = (i + 1) % 4
        edge = corners[j] - corners[i]
        n = np.array([edge[1], -edge[0]]) / (np.linalg.norm(edge) + 1e-12)
        n = n if n @ ((corners[i] + corners[j]) / 2 - centre) > 0 else -n
        normals.append(n)
        n_cam = pose.normal((n[0], n[1], 0.0))
        if n_cam @ ((cam_front[i] + cam_front[j] + cam_back[i] + cam_back[j]) / 4) < 0:  # faces the camera
            _fill(image, np.array([front[i], front[j], back[j], back[i]]), _shade(paint, n_cam, light, 0.1) * gain)
    face = _shade(paint, pose.normal((0.0, 0.0, -1.0)), light, 0.05) * gain
    towards = _light_along(pose, light)
    towards = towards / np.linalg.norm(towards) if np.linalg.norm(towards) > 1e-6 else np.array([0.0, -1.0])
    fall = rng.uniform(0.04, 0.14)
    s = corners @ towards
    edges = np.linspace(s.min(), s.max(), FACE_BANDS + 1)
    for k in range(FACE_BANDS):  # far from the light darker, near it brighter
        band = _clip(corners, towards, edges[k], edges[k + 1])
        if len(band):
            _fill(image, pose.project(band, depth), np.clip(face * (1 - fall + 2 * fall * (k + 0.5) / FACE_BANDS),
                                                             0, 255))
    for i in range(4):  # rims bevelled at 37° off the face: bright where they face the light, dark where not
        j = (i + 1) % 4
        rim = _shade(paint, pose.normal((0.6 * normals[i][0], 0.6 * normals[i][1], -0.8)), light, 0.3) * gain
        a, b = (tuple(int(v) for v in cv_points(q)) for q in (front[i], front[j]))
        cv2.line(image, a, b, rim.tolist(), 2, cv2.LINE_AA, SHIFT)


def lamp(image: np.ndarray, pose: CameraPose, centre, radius: float, depth: float, colour, light: np.ndarray,
         gain: float) -> None:
    """An indicator lamp of `radius` template px in a dark bezel 0.4 radii wide, its dome lit: a highlight, half the
    lamp's colour and half white, a quarter of its size, on its side towards the light."""
    _fill(image, pose.project(circle_polygon(centre, radius * 1.4, 24), depth), np.array((45.0, 45.0, 48.0)) * gain)
    _fill(image, pose.project(circle_polygon(centre, radius, 24), depth), np.asarray(colour, float) * gain)
    towards = _light_along(pose, light)
    spot = np.asarray(centre, float) + 0.45 * radius * towards / (np.linalg.norm(towards) + 1e-9)
    _fill(image, pose.project(circle_polygon(spot, radius * 0.28, 12), depth),
          np.clip(0.5 * np.asarray(colour, float) * gain + 0.5 * 255, 0, 255))


@lru_cache(maxsize=64)
def _legend_canvas(text: str, tag: str, width: int, height: int, card: tuple, ink: tuple) -> np.ndarray:
    """A legend plate of `width` × `height` px (BGR): its card, a thin border and one or two lines of text."""
    canvas = Image.new("RGB", (width, height), card[::-1])
    draw = ImageDraw.Draw(canvas)
    draw.rectangle((0, 0, width - 1, height - 1), outline=tuple(int(0.5 * c + 0.5 * i) for c, i in
                                                              zip(card[::-1], ink[::-1])), width=max(1, height // 14))
    lines = [text] if not tag else [text, tag]
    fs = max(6, int(height * (0.55 if len(lines) == 1 else 0.34)))
    while fs > 6 and max(draw.textlength(t, font=load_font(LEGEND_FONT, fs)) for t in lines) > 0.9 * width:
        fs -= 1
    font = load_font(LEGEND_FONT, fs)
    for k, line in enumerate(lines):
        y = height * (0.5 if len(lines) == 1 else 0.3 + 0.42 * k)
        draw.text((width / 2, y), line, fill=ink[::-1], font=font, anchor="mm")
    return np.asarray(canvas)[:, :, ::-1].copy()


def legend(image: np.ndarray, pose: CameraPose, box: tuple[float, float, float, float], depth: float, card,
           two_lines: bool, finish: Finish) -> None:
    """An engraved legend plate over template box (x0, y0, x1, y1) at `depth`, warped in perspective: a name
    (`LEGENDS`) and, on two-line plates, a tag number."""
    rng = finish.rng
    text = LEGENDS[int(rng.integers(len(LEGENDS)))]
    tag = f"{TAGS[int(rng.integers(len(TAGS)))]}-{int(rng.integers(100, 400))}" if two_lines else ""
    x0, y0, x1, y1 = box
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    quad = pose.project(corners, depth)
    h, w = image.shape[:2]
    bx0, by0 = (max(0, int(np.floor(v)) - 1) for v in quad.min(axis=0))
    bx1, by1 = (min(n, int(np.ceil(v)) + 1) for v, n in zip(quad.max(axis=0), (w, h)))
    if bx1 - bx0 < 3 or by1 - by0 < 3:
        return
    across = max(np.linalg.norm(quad[1] - quad[0]), np.linalg.norm(quad[2] - quad[3]))
    # Rendered a little finer than it is seen (and at least legible), then warped down into the image.
    width = int(np.clip(1.5 * across, 24, 400))
    height = max(8, int(round(width * (y1 - y0) / (x1 - x0))))
    card = np.clip(np.asarray(card, float), 0, 255)
    ink = tuple(int(v) for v in (255 - card) * 0.85)  # the engraving's fill: the card's opposite, a little dulled
    canvas = _legend_canvas(text, tag, width, height, tuple(int(v) for v in card), ink).astype(np.float32)
    to_template = np.array([[(x1 - x0) / width, 0, x0], [0, (y1 - y0) / height, y0], [0, 0, 1]])
    shift = np.array([[1, 0, -bx0], [0, 1, -by0], [0, 0, 1]], float)
    warp = to_opencv_homography(shift @ pose.homography(depth) @ to_template)
    size = (bx1 - bx0, by1 - by0)
    seen = cv2.warpPerspective(canvas, warp, size, flags=cv2.INTER_LINEAR)
    cover = np.zeros(size[::-1], np.float32)
    cv2.fillConvexPoly(cover, cv_points(quad - (bx0, by0)), 1.0, cv2.LINE_AA, SHIFT)
    region = image[by0:by1, bx0:bx1]
    region[:] = np.clip(region + (seen - region) * cover[..., None] + 0.5, 0, 255).astype(image.dtype)


__all__ = ["SMOOTH_STRIPS", "Finish", "finish_stream", "panel", "legend", "lamp"]
