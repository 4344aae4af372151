"""What holds a meter in the scene, drawn in perspective behind its dial: the case's depth, stems, pipes, poles, panels.

Real meters are not stickers on a wall: a tilted gauge shows the side of its case, a pressure gauge
sits on a stem and a pipe, a water meter on a line pipe, an arrester monitor on a pole, a panel meter
in a cabinet door. Everything here lies behind the dial plane, so no label changes; it is drawn before
any dial is composited, so it never covers one.
"""

from __future__ import annotations

import cv2
import numpy as np

from . import finishing
from .dial import rounded_rect
from .scene import CameraPose
from .shading import fill_convex as _fill
from .shading import shade as _shade
from .types import MeterType, paint

BODY_COLOURS = {"chrome": (150, 150, 156), "black": (34, 34, 37), "brass": (55, 135, 170)}  # BGR; painted: its paint
PIPE_PAINTS = ((150, 150, 150), (60, 60, 62), (40, 40, 160), (95, 120, 80), (50, 130, 190), (120, 110, 100))
BRASS = (60, 140, 175)  # BGR of fittings: stems, nuts, unions
COARSE_STRIPS = 9  # strips across a cylinder up to generator 9 (generator 10: finishing.SMOOTH_STRIPS)


def _pipe_paint(rng, gain: float) -> np.ndarray:
    """A pipe's paint under the scene's illumination `gain`."""
    return np.asarray(PIPE_PAINTS[int(rng.integers(len(PIPE_PAINTS)))], float) * gain


def _light(rng) -> np.ndarray:
    """A unit vector towards the main light, on the camera's side of the scene (camera frame, z forward)."""
    v = np.array([rng.uniform(-1, 1), rng.uniform(-1, 0.6), -rng.uniform(0.4, 1.5)])
    return v / np.linalg.norm(v)


def body_depth(m: MeterType) -> float:
    """Depth of the case behind the dial plane, template px."""
    return m.case_depth * _radius(m)


def _radius(m: MeterType) -> float:
    return float(max(m.plate_size)) + m.bezel_width


def body_outline_points(m: MeterType, pose: CameraPose) -> np.ndarray:
    """Image points of the case's back outline (for the overlap test of multi-meter scenes)."""
    return pose.project(_back_outline(m), body_depth(m))


def _front_outline(m: MeterType) -> np.ndarray:
    """The case's front outline (template px): the bezel's circle, or the housing's rounded rectangle."""
    if m.plate == "circle":
        return m.outer_outline(64)
    b = m.bezel_width
    return rounded_rect(m.plate_centre, (m.plate_size[0] + b, m.plate_size[1] + b), m.corner + 0.5 * b, n=6)


def _back_outline(m: MeterType) -> np.ndarray:
    c = np.asarray(m.plate_centre, float)
    return c + (_front_outline(m) - c) * m.case_taper


def draw_case_side(image: np.ndarray, m: MeterType, pose: CameraPose, light: np.ndarray, gain: float) -> None:
    """The visible side of the case between the dial's outer outline and the case's back outline."""
    front_t = _front_outline(m)
    back_t = _back_outline(m)
    n = len(front_t)
    depth = body_depth(m)
    front, back = pose.project(front_t), pose.project(back_t, depth)
    cam_front, cam_back = pose.camera_points(front_t), pose.camera_points(back_t, depth)
    colour = np.asarray(m.bezel_colour if m.bezel == "painted" else BODY_COLOURS[m.bezel], float) * gain
    gloss = {"chrome": 0.5, "brass": 0.35, "black": 0.15, "painted": 0.1}[m.bezel]
    centre = np.asarray(m.plate_centre, float)
    for i in range(n):
        j = (i + 1) % n
        edge = front_t[j] - front_t[i]
        normal = np.array([edge[1], -edge[0], 0.0])
        if normal[:2] @ ((front_t[i] + front_t[j]) / 2 - centre) < 0:
            normal = -normal
        normal[2] = -(1 - m.case_taper) * np.linalg.norm(normal[:2]) * _radius(m) / max(depth, 1e-6)
        n_cam = pose.normal(normal)
        mid = (cam_front[i] + cam_front[j] + cam_back[i] + cam_back[j]) / 4
        if n_cam @ mid >= 0:
            continue  # the side faces away from the camera: hidden behind the dial
        _fill(image, np.array([front[i], front[j], back[j], back[i]]), _shade(colour, n_cam, light, gloss))


def _cylinder(image: np.ndarray, pose: CameraPose, a, b, radius: float, depth: float, colour, light: np.ndarray,
              gloss: float, strips: int = COARSE_STRIPS) -> None:
    """A cylinder of `radius` template px from template point `a` to `b` at `depth`, shaded across in strips."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = (b - a) / (np.linalg.norm(b - a) + 1e-12)
    side = np.array([-axis[1], axis[0]])
    edges = np.linspace(-1.0, 1.0, strips + 1)
    for u0, u1 in zip(edges[:-1], edges[1:]):
        u = (u0 + u1) / 2
        normal = np.array([side[0] * u, side[1] * u, -np.sqrt(max(0.0, 1 - u * u))])
        quad_t = np.array([a + side * u0 * radius, b + side * u0 * radius, b + side * u1 * radius,
                           a + side * u1 * radius])
        _fill(image, pose.project(quad_t, depth), _shade(colour, pose.normal(normal), light, gloss))


def _hex_nut(image: np.ndarray, pose: CameraPose, centre, axis, width: float, height: float, depth: float,
             colour, light: np.ndarray) -> None:
    """A hexagon nut seen across its flats: three faces, the middle one facing the camera."""
    centre, axis = np.asarray(centre, float), np.asarray(axis, float)
    side = np.array([-axis[1], axis[0]])
    for u0, u1, tilt in ((-1.0, -0.5, -0.87), (-0.5, 0.5, 0.0), (0.5, 1.0, 0.87)):
        quad_t = np.array([centre + side * u0 * width / 2 - axis * height / 2,
                           centre + side * u1 * width / 2 - axis * height / 2,
                           centre + side * u1 * width / 2 + axis * height / 2,
                           centre + side * u0 * width / 2 + axis * height / 2])
        normal = np.array([side[0] * tilt, side[1] * tilt, -0.5 if tilt else -1.0])
        _fill(image, pose.project(quad_t, depth), _shade(colour, pose.normal(normal), light, 0.4))


def _stem(image: np.ndarray, m: MeterType, pose: CameraPose, rng, light: np.ndarray, gain: float,
          strips: int = COARSE_STRIPS) -> None:
    """A pressure gauge's bottom connection: stem, hex nut, then the pipe it sits on (sometimes a tee)."""
    r = _radius(m)
    cx, cy = m.plate_centre
    depth = body_depth(m) * 0.5
    brass = np.asarray(BRASS, float) * gain
    top = cy + r * 0.9
    nut_y = cy + r * rng.uniform(1.15, 1.35)
    _cylinder(image, pose, (cx, top), (cx, nut_y), r * rng.uniform(0.07, 0.11), depth, brass, light, 0.5, strips)
    pipe_colour = _pipe_paint(rng, gain)
    end = nut_y + r * rng.uniform(0.6, 3.0)
    pipe_r = r * rng.uniform(0.14, 0.3)
    _cylinder(image, pose, (cx, nut_y), (cx, end), pipe_r, depth, pipe_colour, light, 0.25, strips)
    if rng.random() < 0.4:  # a tee into a horizontal line
        x0, x1 = cx - r * rng.uniform(2, 8), cx + r * rng.uniform(2, 8)
        _cylinder(image, pose, (x0, end), (x1, end), pipe_r * rng.uniform(1.5, 3.0), depth, pipe_colour, light,
                  0.25, strips)
    _hex_nut(image, pose, (cx, nut_y), (0.0, 1.0), r * rng.uniform(0.28, 0.4), r * rng.uniform(0.12, 0.2), depth,
             brass, light)


def _line_pipe(image: np.ndarray, m: MeterType, pose: CameraPose, rng, light: np.ndarray, gain: float,
               strips: int = COARSE_STRIPS) -> None:
    """A water meter's line pipe through its body, with union nuts at the joints."""
    r = _radius(m)
    cx, cy = m.plate_centre
    depth = body_depth(m) * 0.8
    colour = _pipe_paint(rng, gain)
    radius = r * rng.uniform(0.25, 0.4)
    y = cy + r * rng.uniform(-0.1, 0.3)
    reach = r * rng.uniform(1.5, 6.0)
    _cylinder(image, pose, (cx - reach, y), (cx + reach, y), radius, depth, colour, light, 0.3, strips)
    brass = np.asarray(BRASS, float) * gain
    for sx in (-1, 1):
        _hex_nut(image, pose, (cx + sx * r * 1.1, y), (1.0, 0.0), radius * 2.6, r * 0.22, depth, brass, light)


def _pole(image: np.ndarray, m: MeterType, pose: CameraPose, rng, light: np.ndarray, gain: float,
          strips: int = COARSE_STRIPS) -> None:
    """The pole or down-conductor an arrester monitor is clamped to, behind its case, with the clamp band."""
    r = _radius(m)
    cx, cy = m.plate_centre
    radius = r * rng.uniform(0.15, 0.35)
    depth = body_depth(m) + radius
    colour = _pipe_paint(rng, gain)
    x = cx + r * rng.uniform(-0.3, 0.3)
    _cylinder(image, pose, (x, cy - r * rng.uniform(2, 8)), (x, cy + r * rng.uniform(2, 8)), radius, depth, colour,
              light, 0.3, strips)
    steel = np.asarray((140, 140, 146), float) * gain
    for y in (cy - r * 0.6, cy + r * 0.6):
        _cylinder(image, pose, (x - radius * 1.6, y), (x + radius * 1.6, y), r * 0.05, depth - radius, steel,
                  light, 0.5, strips=max(3, strips // 4))


def _panel(image: np.ndarray, m: MeterType, pose: CameraPose, rng, light: np.ndarray, gain: float,
           reach: float, finish: finishing.Finish | None = None) -> None:
    """The cabinet door or panel a meter is set into, with a legend plate and neighbouring lamps.

    `finish` (generator 10, a `finishing.Finish`): the door as a slab of painted steel and the legend
    engraved (`finishing.panel`, `finishing.legend`); None: generator 4's flat quad and ruled card. The draws
    from `rng` are the same either way.
    """
    r = _radius(m)
    cx, cy = m.plate_centre
    depth = body_depth(m)
    x0, x1 = cx - r * rng.uniform(1.2, reach), cx + r * rng.uniform(1.2, reach)
    y0, y1 = cy - r * rng.uniform(1.2, reach), cy + r * rng.uniform(1.2, reach)
    colour = np.asarray(paint(rng), float)
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    if finish is None:
        flat = _shade(colour, pose.normal((0.0, 0.0, -1.0)), light, 0.05) * gain
        _fill(image, pose.project(corners, depth), flat)
        edge = np.clip(flat * 0.6, 0, 255)
        for a, b in zip(corners, np.roll(corners, -1, axis=0)):
            p = pose.project(np.array([a, b]), depth)
            cv2.line(image, tuple(int(v) for v in p[0]), tuple(int(v) for v in p[1]), edge.tolist(), 2, cv2.LINE_AA)
    else:
        finishing.panel(image, pose, corners, depth, colour, light, gain, r, finish)
    if rng.random() < 0.7:  # the legend plate above or below the meter
        ly = cy + (-1 if rng.random() < 0.5 else 1) * r * rng.uniform(1.15, 1.4)
        lw, lh = r * rng.uniform(0.5, 1.0), r * rng.uniform(0.12, 0.22)
        card = np.array((235, 235, 230) if rng.random() < 0.6 else (40, 40, 40), float) * gain
        rules = [(ly - lh * 0.35 + k * lh * 0.7, rng.uniform(0.4, 0.8), rng.uniform(0.4, 0.8))
                 for k in range(int(rng.integers(1, 3)))]
        if finish is None:
            _fill(image, pose.project(np.array([[cx - lw, ly - lh], [cx + lw, ly - lh], [cx + lw, ly + lh],
                                                [cx - lw, ly + lh]]), depth), card)
            for yy, left, right in rules:
                p = pose.project(np.array([[cx - lw * left, yy], [cx + lw * right, yy]]), depth)
                cv2.line(image, tuple(int(v) for v in p[0]), tuple(int(v) for v in p[1]), (255 - card).tolist(), 1,
                         cv2.LINE_AA)
        else:
            finishing.legend(image, pose, (cx - lw, ly - lh, cx + lw, ly + lh), depth, card, len(rules) == 2, finish)
    for _ in range(int(rng.integers(0, 4))):  # indicator lamps and switches beside the meter
        side = 1 if rng.random() < 0.5 else -1
        lx, ly = cx + side * r * rng.uniform(1.3, max(1.35, reach - 0.2)), cy + r * rng.uniform(-0.8, 0.8)
        lamp = np.array([(40, 40, 200), (40, 170, 40), (40, 200, 230), (200, 200, 200)][int(rng.integers(4))], float)
        if finish is None:
            pts = (lx + r * 0.12 * np.cos(np.linspace(0, 2 * np.pi, 16)),
                   ly + r * 0.12 * np.sin(np.linspace(0, 2 * np.pi, 16)))
            _fill(image, pose.project(np.stack(pts, axis=1), depth), lamp * gain)
        else:
            finishing.lamp(image, pose, (lx, ly), r * 0.12, depth, lamp, light, gain)


def draw_mount(image: np.ndarray, m: MeterType, pose: CameraPose, rng, gain: float, crowded: bool,
               finish: finishing.Finish | None = None) -> np.ndarray:
    """Draw what holds meter `m` (its type's `mount`) into `image`; returns the light direction used for its case.

    `crowded`: other meters share the image, so a panel stays close around this one. `finish` (generator 10,
    a `finishing.Finish`): cylinders in `finishing.SMOOTH_STRIPS` strips and finished panels; None:
    generators 4–9's mounts.
    """
    light = _light(rng)
    strips = COARSE_STRIPS if finish is None else finishing.SMOOTH_STRIPS
    if m.mount == "stem":
        _stem(image, m, pose, rng, light, gain, strips)
    elif m.mount == "pipe":
        _line_pipe(image, m, pose, rng, light, gain, strips)
    elif m.mount == "pole":
        _pole(image, m, pose, rng, light, gain, strips)
    elif m.mount == "panel":
        _panel(image, m, pose, rng, light, gain, reach=1.6 if crowded else 4.0, finish=finish)
    return light


__all__ = ["draw_mount", "draw_case_side", "body_outline_points", "body_depth"]
