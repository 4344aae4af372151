"""Generator 8's wall: the surface a meter hangs on, textured and foreshortened exactly as the dial is, with the
conduits and junction boxes fixed to it.

A photograph of a meter shows the brickwork, blockwork, cast concrete, tiles, ribbed sheet or bolted
panels it is mounted on, in the same perspective as its dial. Generator 6's backgrounds lie flat in the
image plane, so nothing in them agrees with the dial's tilt. The wall is a plane behind the meter's
case, drawn before any mount or meter, so no label changes; it draws from a random stream of its own.

The patterns are evaluated per pixel from the plane coordinates (in cm) and filtered over each pixel's
footprint on the plane, so joints stay crisp nearby and average out, instead of aliasing, far away.
Generator 8 paints the conduits and boxes on the plane; generator 9 stands them out of it, where the camera
sees them, with the sides it sees and their shadows on the wall.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from .mount import PIPE_PAINTS, body_depth
from .photo import wear
from .pixels import per_pixel
from .scene import CameraPose
from .types import SCENE_PAINTS, MeterType

WALLS = ("brick", "block", "formwork", "tile", "sheet", "panel")
WALL_WEIGHTS = (0.2, 0.17, 0.18, 0.13, 0.16, 0.16)
# The share of the images of each background kind that get a wall: most of the flat indoor kinds, which gave
# generator 6's scenes away as rendered; some of the outdoor ones, where a sky or a switchyard is the point.
WALL_SHARE = {"gradient": 0.8, "concrete": 0.8, "painted": 0.8, "cabinet": 0.8, "pipes": 0.5, "tank": 0.5,
              "sky": 0.3, "foliage": 0.3, "substation": 0.3}
# BGR: red, orange, buff, blue and dark red bricks; white, cream, pale blue, pale green and grey tiles
BRICKS = ((55, 75, 150), (60, 95, 165), (140, 165, 185), (85, 90, 105), (45, 60, 120))
TILES = ((232, 236, 238), (205, 225, 232), (215, 220, 200), (200, 215, 205), (180, 185, 190))
GRAIN = {"brick": (0.3, 0.12), "block": (0.4, 0.1), "formwork": (0.4, 0.15), "tile": (0.05, 0.03),
         "sheet": (0.1, 0.08), "panel": (0.08, 0.08)}  # (fine, coarse) albedo noise of each wall: pores, cloud
_NOISE = 256  # side of the periodic noise tile
WALL_SIDE = 320  # the longest side a wall is drawn at, px (a 1280 px frame's background layer is 640)


def wall_stream(seed: int, index: int) -> np.random.Generator:
    """The random stream of image `index`'s wall, apart from the streams of its scene and its photographic layer."""
    return np.random.default_rng([seed, index, 8])


def periodic_noise(rng, side: int = _NOISE, slope: float = 1.8) -> np.ndarray:
    """A `side`² tile of 1/f^`slope` noise (zero mean, unit deviation) that wraps around both ways, as natural
    surfaces' albedo does over a range of scales."""
    fy = np.fft.fftfreq(side)[:, None]
    fx = np.fft.rfftfreq(side)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    spectrum = (rng.normal(size=f.shape) + 1j * rng.normal(size=f.shape)) / f ** (slope / 2 + 0.5)
    spectrum[0, 0] = 0
    tile = np.fft.irfft2(spectrum, s=(side, side)).astype(np.float32)
    return tile / (float(tile.std()) + 1e-9)


@lru_cache(maxsize=2)
def noise_bank(slope: float, n: int = 8) -> tuple[np.ndarray, ...]:
    """`n` fixed `periodic_noise` tiles of `slope`, made once per process (the same in every worker); a wall picks one
    and where on it its origin falls."""
    rng = np.random.default_rng([8, int(slope * 100)])
    return tuple(periodic_noise(rng, slope=slope) for _ in range(n))


def _nearest(x: np.ndarray, period: float, offset: float = 0.0) -> np.ndarray:
    """x minus the nearest of offset + k · period (signed; floor and products, as NumPy's float `mod` is slow)."""
    y = x - np.float32(offset)
    k = y * np.float32(1 / period)
    k += np.float32(0.5)
    np.floor(k, out=k)
    k *= np.float32(period)
    y -= k
    return y


def line_coverage(x: np.ndarray, period: float, width: float, footprint: np.ndarray) -> np.ndarray:
    """How much of each pixel (footprint wide along x) lines `width` wide at every multiple of `period` cover.

    A box filter of the pixel's footprint over the lines, faded to the lines' mean cover where a pixel
    spans more than a quarter of a period.
    """
    d = np.abs(_nearest(x, period))  # distance to the nearest line's centre
    half = footprint * np.float32(0.5)
    cover = np.minimum(d + half, np.float32(width / 2))
    d -= half
    cover -= np.maximum(d, np.float32(-width / 2), out=d)
    np.maximum(cover, 0, out=cover)
    cover /= footprint
    far = footprint * np.float32(4 / period)
    far -= 1
    np.clip(far, 0, 1, out=far)
    cover += far * (np.float32(width / period) - cover)
    return cover


def _step(x: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Anti-aliased 0 → 1 step at x = 0 over a pixel's footprint."""
    return np.clip(x / footprint + 0.5, 0, 1)


class _Plane:
    """A wall plane's coordinates in cm (u right, v down, as the template's axes, from `origin`) at every pixel of a
    half-resolution grid, with each pixel's footprint along u and v (`su`, `sv`, and the larger, `s`), and how far
    the plane lies in front of the camera there (`valid`, 0…1: beyond the horizon it does not show)."""

    def __init__(self, pose: CameraPose, depth: float, w: int, h: int, cm_per_px: float, origin, turn: float,
                 size=None, step: int = 8):
        # `size`: the (w, h) of the full image the grid covers (default twice the grid's). Computed every `step`
        # px and interpolated linearly: the map is smooth, and this costs a 64th.
        sx, sy = (2.0, 2.0) if size is None else (size[0] / w, size[1] / h)
        self.grid = (w, h)
        cw, ch = -(-(w - 1) // step) + 1, -(-(h - 1) // step) + 1
        g = np.linalg.inv(pose.homography(depth))
        # Coarse samples at every `step`-th pixel centre of the grid, from its first to past its last, as
        # full-resolution continuous coordinates.
        xs = (np.arange(cw) * step + 0.5) * sx
        ys = (np.arange(ch) * step + 0.5) * sy
        xs, ys = np.meshgrid(xs, ys)
        q = g[2, 0] * xs + g[2, 1] * ys + g[2, 2]
        centre = np.asarray(pose.centre, float)
        ahead = np.sign(g[2, 0] * centre[0] + g[2, 1] * centre[1] + g[2, 2])
        valid = q * ahead > 1e-9
        q = np.where(valid, q, ahead)
        u = (g[0, 0] * xs + g[0, 1] * ys + g[0, 2]) / q
        v = (g[1, 0] * xs + g[1, 1] * ys + g[1, 2]) / q
        # d(u, v)/d(x, y) of the projective map, per pixel of the grid
        dudx, dudy = sx * (g[0, 0] - u * g[2, 0]) / q, sy * (g[0, 1] - u * g[2, 1]) / q
        dvdx, dvdy = sx * (g[1, 0] - v * g[2, 0]) / q, sy * (g[1, 1] - v * g[2, 1]) / q
        c, s = np.cos(turn), np.sin(turn)
        u, v = u - origin[0], v - origin[1]
        su = np.hypot(c * dudx - s * dvdx, c * dudy - s * dvdy) * cm_per_px + 1e-3
        sv = np.hypot(s * dudx + c * dvdx, s * dudy + c * dvdy) * cm_per_px + 1e-3
        su[~valid] = sv[~valid] = 1e6
        self.coarse = ((c * u - s * v) * cm_per_px, (s * u + c * v) * cm_per_px, np.maximum(su, sv))
        self.upsample = np.float32([[1 / step, 0, 0], [0, 1 / step, 0]])
        self.u, self.v, self.su, self.sv, self.valid, self.s = (
            self._up(f) for f in (*self.coarse[:2], su, sv, valid.astype(np.float32), self.coarse[2]))
        # The camera's foot on the plane (cm, as u and v) and its distance from the plane (template px), for what
        # stands out of the wall (generator 9's fixtures).
        eye = -pose.focal * pose.rotation[2] / pose.scale  # the camera centre in the template frame (x, y, depth)
        fx, fy = eye[0] + pose.origin[0] - origin[0], eye[1] + pose.origin[1] - origin[1]
        self.foot = np.array([c * fx - s * fy, s * fx + c * fy]) * cm_per_px
        self.distance = depth - eye[2]
        self.cm_per_px = cm_per_px

    def _up(self, field: np.ndarray) -> np.ndarray:
        """A field of the coarse grid at every pixel (linear interpolation)."""
        return cv2.warpAffine(np.clip(field, -1e7, 1e7).astype(np.float32), self.upsample, self.grid,
                              flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)

    def shift(self, du: float, dv: float) -> None:
        """Move the plane's origin by (du, dv) cm."""
        self.u += np.float32(du)
        self.v += np.float32(dv)
        self.coarse = (self.coarse[0] + du, self.coarse[1] + dv, self.coarse[2])
        self.foot = self.foot + (du, dv)

    def shrink(self, height: float) -> float:
        """How a plane `height` cm in front of the wall shows on it: its points seen at the wall's points
        foot + (x − foot) / shrink, where foot is the camera's foot on the wall (< 1: nearer, so larger)."""
        return 1 - height / (self.cm_per_px * self.distance)

    def raised(self, height: float) -> tuple[np.ndarray, np.ndarray]:
        """The (u, v) cm, at every pixel, of the plane `height` cm in front of the wall: what the face of a box
        that stands out of the wall, or the crown of a conduit, shows there."""
        k = np.float32(self.shrink(height))
        fu, fv = (np.float32(f) for f in self.foot)
        return (self.u - fu) * k + fu, (self.v - fv) * k + fv

    def lift(self, points, height: float) -> np.ndarray:
        """Where points (N × 2 cm) `height` cm in front of the wall show on it."""
        return self.foot + (np.asarray(points, float) - self.foot) / self.shrink(height)

    def sample(self, tile: np.ndarray, cm: float, smooth: bool = False) -> np.ndarray:
        """`tile` (wrapping around), one of its px to `cm` of wall, at every pixel; faded out where a pixel spans
        several of its px. `smooth`: sampled on the coarse grid and interpolated, for features of many pixels."""
        k = np.float32(1 / cm)
        if smooth:
            u, v, spread = (f.astype(np.float32) for f in self.coarse)
            out = cv2.remap(tile, u * k, v * k, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
            return self._up(out * np.clip(2 - spread * k, 0, 1))
        out = cv2.remap(tile, self.u * k, self.v * k, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        fade = self.s * -k
        fade += 2
        out *= np.clip(fade, 0, 1, out=fade)
        return out


def _cell_jitter(rng, row: np.ndarray, col: np.ndarray, amount: float) -> np.ndarray:
    """A random factor around 1 per (row, col) cell of a pattern (a brick, a tile), repeating every 64 cells."""
    lut = rng.uniform(1 - amount, 1 + amount, (64, 64)).astype(np.float32)
    return cv2.remap(lut, col, row, cv2.INTER_NEAREST, borderMode=cv2.BORDER_WRAP)


def _joints(p: _Plane, pw: float, ph: float, width: float, x=None) -> np.ndarray:
    """How much of each pixel the joints of a grid of `pw` × `ph` cm cells cover (`x`: the u of shifted courses)."""
    across = line_coverage(p.v, ph, width, p.sv)
    along = line_coverage(p.u if x is None else x, pw, width, p.su)
    across -= 1
    along -= 1
    across *= along
    return np.subtract(1, across, out=across)


def _masonry(rng, p: _Plane, unit, joint: float, bond: float, colour, mortar, jitter: float):
    """Brick or block courses: units `unit` (w, h cm, joint included), each course shifted by `bond` of a unit."""
    uw, uh = unit
    row = np.floor(p.v * np.float32(1 / uh))
    uu = p.u + (row - 2 * np.floor(row * np.float32(0.5))) * np.float32(bond * uw)  # odd courses shift
    col = np.floor(uu * np.float32(1 / uw))
    cover = _joints(p, uw, uh, joint, uu)
    fade = np.clip(2 - 4 * np.maximum(p.su * np.float32(1 / uw), p.sv * np.float32(1 / uh)), 0, 1)
    tint = _cell_jitter(rng, row, col, jitter)  # cell tints average out far away
    tint -= 1
    tint *= fade
    tint += 1
    tint *= 1 - cover
    return [tint, cover], [colour, mortar]


def _brick(rng, p, light: float):
    colour = np.asarray(BRICKS[int(rng.integers(len(BRICKS)))], np.float32) * rng.uniform(0.8, 1.1)
    mortar = np.full(3, rng.uniform(120, 205), np.float32)
    return _masonry(rng, p, (rng.uniform(22, 25), rng.uniform(7, 8)), rng.uniform(0.8, 1.3), 0.5, colour, mortar, 0.12)


def _block(rng, p, light: float):
    grey = rng.uniform(110, 200)
    colour = np.array([grey, grey * 1.01, grey * rng.uniform(0.98, 1.06)], np.float32)
    bond = 0.5 if rng.random() < 0.7 else 0.0
    return _masonry(rng, p, (40.0, 20.0), rng.uniform(0.8, 1.3), bond, colour, colour * rng.uniform(0.75, 1.15), 0.06)


def _tile(rng, p, light: float):
    side = float(rng.choice([10.0, 15.0, 20.0, 30.0]))
    colour = np.asarray(TILES[int(rng.integers(len(TILES)))], np.float32) * rng.uniform(0.85, 1.02)
    grout = np.full(3, rng.uniform(90, 190), np.float32)
    return _masonry(rng, p, (side, side), rng.uniform(0.2, 0.5), 0.0, colour, grout, 0.03)


def _formwork(rng, p, light: float):
    """Cast concrete: formwork panel seams and rows of tie holes."""
    grey = rng.uniform(105, 185)
    pw, ph = rng.uniform(90, 150), rng.uniform(45, 75)
    base = np.array([grey, grey, grey * rng.uniform(0.97, 1.05)], np.float32)
    seams = _joints(p, pw, ph, 0.4)
    hole = _step(1.3 - np.hypot(_nearest(p.u, pw / 2, pw / 4), _nearest(p.v, ph, ph / 2)), p.s)
    return [1 - 0.25 * seams - 0.45 * hole], [base]


def _sheet(rng, p, light: float):
    """Ribbed or corrugated steel sheet: its profile lit from one side."""
    pitch = rng.uniform(7, 20)
    ribs_along_v = rng.random() < 0.75
    x, s = (p.u, p.su) if ribs_along_v else (p.v, p.sv)
    phase = x * np.float32(1 / pitch)
    phase -= np.floor(phase)
    if rng.random() < 0.5:  # corrugated: a sine profile
        slope = np.cos(np.float32(2 * np.pi) * phase)
    else:  # trapezoidal: flat crests and troughs, two sloped webs
        slope = (phase < 0.2).astype(np.float32) - ((phase >= 0.5) & (phase < 0.7))
    slope *= np.clip(2 - 4 * s / np.float32(pitch), 0, 1)
    colour = (np.full(3, rng.uniform(150, 200), np.float32) if rng.random() < 0.5
              else np.asarray(SCENE_PAINTS[int(rng.integers(len(SCENE_PAINTS)))], np.float32))
    return [1 + np.float32(light * 0.3) * slope], [colour]


def _panel(rng, p, light: float):
    """Painted steel panels: dark seams with bolt heads along them."""
    pw, ph = rng.uniform(50, 120), rng.uniform(80, 200)
    colour = np.asarray(SCENE_PAINTS[int(rng.integers(len(SCENE_PAINTS)))], np.float32) * rng.uniform(0.8, 1.1)
    seams = _joints(p, pw, ph, 0.5)
    step = rng.uniform(10, 25)
    su, sv = _nearest(p.u, pw), _nearest(p.v, ph)
    d = np.minimum(np.hypot(np.abs(su) - 2, _nearest(p.v, step)), np.hypot(np.abs(sv) - 2, _nearest(p.u, step)))
    bolt = _step(0.7 - d, p.s)  # zinc-plated heads, lighter than the paint
    return [(1 - 0.45 * seams) * (1 - bolt) + 1.3 * bolt], [colour]


# Each kind's pattern(rng, plane, light) → (layers, colours); `light`, the cosine of the light's direction across
# the wall, shapes only the sheet's relief.
PATTERNS = {"brick": _brick, "block": _block, "tile": _tile, "formwork": _formwork, "sheet": _sheet, "panel": _panel}


def _run(rng, reach: float):
    """Where a conduit runs: along u or along v, its centre line (cm across the run) and its radius (cm)."""
    along_u = rng.random() < 0.5
    return along_u, rng.uniform(-1.5, 1.5) * reach, rng.uniform(0.8, 3.0)


def _section(x: np.ndarray, footprint: np.ndarray, centre: float, radius: float):
    """A run's cover across it (anti-aliased) and where each pixel lies on its section (t, −1…1)."""
    t = np.clip((x - np.float32(centre)) * np.float32(1 / radius), -1, 1)
    return t, _step(np.float32(radius) - np.abs(x - np.float32(centre)), footprint)


def _clamped(rng, y: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """The shade a conduit keeps between its clamps, one every half metre or so along it (y)."""
    return 1 - 0.3 * line_coverage(y, rng.uniform(50, 100), 2.0, footprint)


def _pipe_colour(rng) -> np.ndarray:
    return np.asarray(PIPE_PAINTS[int(rng.integers(len(PIPE_PAINTS)))], np.float32)


def _conduit(rng, p: _Plane, reach: float):
    """A conduit or small pipe run along the wall near the meter, with its round shading and a clamp every half
    metre or so: (cover, shade, colour)."""
    along_u, centre, radius = _run(rng, reach)
    x, s, y, t_s = (p.v, p.sv, p.u, p.su) if along_u else (p.u, p.su, p.v, p.sv)
    t, cover = _section(x, s, centre, radius)
    side = float(rng.choice([-1.0, 1.0]))  # which side of it faces the light
    bulge = np.sqrt(1 - t * t)
    shade = 0.35 + 0.5 * bulge + 0.25 * side * t + 0.5 * np.exp(-((t + side * 0.45) * 6) ** 2)
    shade *= _clamped(rng, y, t_s)
    return cover, shade.astype(np.float32), _pipe_colour(rng)


def _box_place(rng, reach: float):
    """Where a junction box sits beside the meter (its centre, cm) and its width and height (cm)."""
    angle = rng.uniform(-np.pi, np.pi)
    centre = np.array([np.cos(angle), np.sin(angle)]) * rng.uniform(1.2, 3.0) * reach
    bw, bh = rng.uniform(8, 30, 2)
    return centre, bw, bh


def _rectangle(p: _Plane, du: np.ndarray, dv: np.ndarray, bw: float, bh: float) -> np.ndarray:
    """How much of each pixel a `bw` × `bh` cm rectangle centred at du = dv = 0 covers."""
    return _step(np.float32(bw / 2) - np.abs(du), p.su) * _step(np.float32(bh / 2) - np.abs(dv), p.sv)


def _screws(p: _Plane, du: np.ndarray, dv: np.ndarray, bw: float, bh: float) -> np.ndarray:
    """The screw heads 2 cm in from the corners of a box's face centred at du = dv = 0."""
    corner = np.hypot(np.abs(du) - np.float32(bw / 2 - 2), np.abs(dv) - np.float32(bh / 2 - 2))
    return _step(np.float32(0.6) - corner, p.s)


def _box_colour(rng) -> np.ndarray:
    """Light grey plastic, or one of the scene's paints."""
    return (np.asarray((200, 200, 196), np.float32) if rng.random() < 0.5
            else np.asarray(SCENE_PAINTS[int(rng.integers(len(SCENE_PAINTS)))], np.float32))


def _box(rng, p: _Plane, reach: float):
    """A junction box or terminal box fixed to the wall beside the meter, its edges lit from the top left and
    screwed at the corners: (cover, shade, colour)."""
    (cu, cv), bw, bh = _box_place(rng, reach)
    du, dv = p.u - np.float32(cu), p.v - np.float32(cv)
    cover = _rectangle(p, du, dv, bw, bh)
    rim = np.float32(1.2)
    lit = _step(rim - (du + np.float32(bw / 2)), p.su) + _step(rim - (dv + np.float32(bh / 2)), p.sv)
    dark = _step(rim - (np.float32(bw / 2) - du), p.su) + _step(rim - (np.float32(bh / 2) - dv), p.sv)
    shade = (1 + 0.25 * np.minimum(lit, 1) - 0.3 * np.minimum(dark, 1)) * (1 - 0.5 * _screws(p, du, dv, bw, bh))
    return cover, shade.astype(np.float32), _box_colour(rng)


def _convex(p: _Plane, points, soft: float = 0.0) -> np.ndarray:
    """How much of each pixel the convex hull of `points` (N × 2 cm, on the wall) covers, anti-aliased over the
    pixel's footprint (and `soft` cm more: a penumbra)."""
    u, v = p.u, p.v
    hull = cv2.convexHull(np.asarray(points, np.float32)).reshape(-1, 2).astype(float)
    middle = hull.mean(axis=0)
    cover = None
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        n = np.array([a[1] - b[1], b[0] - a[0]]) / (np.hypot(*(b - a)) + 1e-12)
        n = n if n @ (middle - a) >= 0 else -n  # towards the inside
        inside = u * np.float32(n[0]) + v * np.float32(n[1]) - np.float32(n @ a)
        width = p.su * np.float32(abs(n[0])) + p.sv * np.float32(abs(n[1])) + np.float32(soft + 1e-3)
        step = _step(inside, width)
        cover = step if cover is None else np.minimum(cover, step, out=cover)
    return cover


def _raised_conduit(rng, p: _Plane, reach: float, light, elevation: float):
    """Generator 9's conduit: a cylinder on the wall, its crown seen where the camera sees it, lit from the wall's
    light and casting its shadow beside it: (cover, shade, colour, shadow)."""
    along_u, centre, radius = _run(rng, reach)
    ru, rv = p.raised(radius)  # its axis stands a radius out of the wall
    x, s, y, t_s, across = (rv, p.sv, p.u, p.su, light[1]) if along_u else (ru, p.su, p.v, p.sv, light[0])
    t, cover = _section(x, s, centre, radius)
    bulge = np.sqrt(1 - t * t)
    towards = np.cos(elevation) * across  # the light's component across the run, towards +x
    lit = np.clip(bulge * np.float32(np.sin(elevation)) + t * np.float32(towards), 0, 1)
    shade = 0.35 + 0.75 * lit + 0.45 * np.exp(-((t - np.float32(0.5 * np.sign(towards))) * 6) ** 2)
    shade *= _clamped(rng, y, t_s)
    colour = _pipe_colour(rng)
    # The shadow of a cylinder a radius off the wall: a band beside it, away from the light.
    g = towards / np.sin(elevation)
    wall_x = p.v if along_u else p.u
    band = np.float32(radius * np.hypot(1, g)) - np.abs(wall_x - np.float32(centre - g * radius))
    shadow = _step(band, s + np.float32(0.15 * radius * (1 + abs(g))))
    return cover, shade.astype(np.float32), colour, shadow


def _raised_box(rng, p: _Plane, reach: float, light, elevation: float):
    """Generator 9's junction box: a block standing out of the wall, with the sides the camera sees, a face whose
    edges catch the wall's light, screws at its corners, and its shadow on the wall: (cover, shade, colour,
    shadow)."""
    centre, bw, bh = _box_place(rng, reach)
    # At most half-way to the camera, which a close-up of a small meter can bring within a box's depth of the wall.
    depth = min(rng.uniform(0.25, 0.6) * min(bw, bh), 0.5 * p.cm_per_px * p.distance)
    base = centre + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * (bw / 2, bh / 2)  # clockwise in (u, v)
    face = p.lift(base, depth)
    cover = _convex(p, np.vstack([base, face]))
    fu, fv = p.raised(depth)
    du, dv = fu - np.float32(centre[0]), fv - np.float32(centre[1])
    on_face = _rectangle(p, du, dv, bw, bh)
    rim = np.float32(1.2)
    edges = ((du + np.float32(bw / 2), p.su, (-1, 0)), (np.float32(bw / 2) - du, p.su, (1, 0)),
             (dv + np.float32(bh / 2), p.sv, (0, -1)), (np.float32(bh / 2) - dv, p.sv, (0, 1)))
    shade = np.ones_like(du)
    for inset, footprint, outward in edges:  # a bevel that faces the light is lit, one that faces away is dark
        facing = float(np.dot(outward, light))
        shade += np.float32(0.3 * facing) * _step(rim - inset, footprint)
    shade *= 1 - 0.5 * _screws(p, du, dv, bw, bh)
    # The sides that face the camera's foot show between the box's base and its face.
    sides = np.zeros_like(shade)
    for i in range(4):
        a, b = base[i], base[(i + 1) % 4]
        outward = np.array([b[1] - a[1], a[0] - b[0]]) / np.hypot(*(b - a))
        if outward @ (p.foot - (a + b) / 2) > 0:
            bright = 0.45 + 0.7 * np.cos(elevation) * max(0.0, float(outward @ light))
            sides += np.float32(bright) * _convex(p, [a, b, face[(i + 1) % 4], face[i]])
    shade = on_face * shade + (1 - on_face) * sides
    colour = _box_colour(rng)
    reach_out = -np.asarray(light) * depth * np.cos(elevation) / np.sin(elevation)
    shadow = _convex(p, np.vstack([base, base + reach_out]), soft=0.1 * depth)
    return cover, shade.astype(np.float32), colour, shadow


def _fixtures(rng, p: _Plane, reach: float, light=None) -> list:
    """What is fixed to the wall around the meter (its cm coordinates still centred on the meter): none to three
    conduits and junction boxes, each as (cover, shade, colour, shadow).

    `light` (generator 9): the wall's light direction (unit, in u and v), for fixtures that stand out of the
    wall and cast shadows; generator 8's are painted on it (shadow None)."""
    n = int(rng.choice(4, p=(0.3, 0.4, 0.2, 0.1)))
    if light is None:
        return [(_conduit if rng.random() < 0.6 else _box)(rng, p, reach) + (None,) for _ in range(n)]
    elevation = rng.uniform(0.5, 1.2)  # the light's height above the wall, radians
    conduits, boxes = [], []
    for _ in range(n):
        if rng.random() < 0.6:
            conduits.append(_raised_conduit(rng, p, reach, light, elevation))
        else:
            boxes.append(_raised_box(rng, p, reach, light, elevation))
    return conduits + boxes  # a box stands further out than a conduit: over it


def _bounds(rng, p: _Plane, reach: float) -> np.ndarray:
    """Where the wall is (0…1, anti-aliased): everywhere, or ended by 1–3 edges beyond the meter (a corner, a
    roof line)."""
    inside = np.clip(p.valid, 0, 1)
    if rng.random() < 0.5:
        return inside
    for side in rng.permutation(4)[: int(rng.integers(1, 4))]:
        edge = rng.uniform(1.3, 5.0) * reach
        x, s = (p.u, p.su) if side < 2 else (p.v, p.sv)
        inside *= _step(edge - (x if side % 2 == 0 else -x), s)
    return inside


def draw_wall(rng, layer: np.ndarray, m: MeterType, pose: CameraPose, size, p: float = 0.5,
              solid: bool = False) -> np.ndarray | None:
    """In a share `p` of the images, paint into `layer` (the unlit half-resolution background of an image of `size`
    (w, h), BGR float32, in place) the wall behind meter `m` seen through `pose`: just behind a panel meter's
    case, up to 3 radii behind the others. Returns where the wall is (half resolution, 0…1), or None.

    `solid` (generator 9): the conduits and boxes stand out of the wall and cast shadows on it."""
    if rng.random() >= p:
        return None
    lh, lw = layer.shape[:2]
    # Drawn at most WALL_SIDE px across and resized to the layer: a wall is texture, and it costs per pixel.
    f = min(1.0, WALL_SIDE / max(lw, lh))
    w, h = max(2, round(lw * f)), max(2, round(lh * f))
    radius = float(np.max(np.ptp(m.outer_outline(48), axis=0))) / 2
    depth = body_depth(m) + radius * rng.uniform(0.02, 0.1 if m.mount == "panel" else 3.0)
    dial_cm = rng.uniform(8, 30)  # the case's real size: a panel meter's 8 cm to a tank gauge's 30
    plane = _Plane(pose, depth, w, h, dial_cm / (2 * radius), m.plate_centre, rng.normal(0, 0.03), size)
    alpha = _bounds(rng, plane, dial_cm)
    # The light's direction along the wall; generator 9 draws it before the fixtures, which it lights.
    a = rng.uniform(-np.pi, np.pi) if solid else None
    fixtures = _fixtures(rng, plane, dial_cm, None if a is None else (np.cos(a), np.sin(a)))
    plane.shift(rng.uniform(0, 1000), rng.uniform(0, 1000))  # the courses and joints do not line up with the meter
    kind = WALLS[int(rng.choice(len(WALLS), p=WALL_WEIGHTS))]
    a = rng.uniform(-np.pi, np.pi) if a is None else a
    layers, colours = PATTERNS[kind](rng, plane, float(np.cos(a)))
    darkness = rng.uniform(0.35, 0.6) if solid else 0.0  # how much of the light a fixture's shadow takes
    for cover, look, colour, shadow in fixtures:  # each over what lies under it, with its shadow on that
        if shadow is not None:
            layers = [layer_ * (1 - darkness * shadow) for layer_ in layers]
        layers = [layer_ * (1 - cover) for layer_ in layers] + [cover * look]
        colours = [*colours, colour]
    fine, coarse = GRAIN[kind]
    pores, cloud = noise_bank(1.8), noise_bank(2.2)
    detail = (fine * plane.sample(pores[int(rng.integers(len(pores)))], rng.uniform(0.05, 0.2))
              + coarse * plane.sample(cloud[int(rng.integers(len(cloud)))], rng.uniform(0.6, 1.5), smooth=True))
    light = 1 + rng.uniform(0, 0.25) * np.tanh((np.cos(a) * plane.u + np.sin(a) * plane.v) / (dial_cm * 4))
    shade = (rng.uniform(0.65, 1.1) * light * (1 + 0.35 * np.clip(detail, -2.5, 2.5))).astype(np.float32)
    # Σ layer × colour, under the shade: one colour transform of the stacked layers
    mix = cv2.merge([layer_ * shade for layer_ in layers])
    wall = cv2.transform(mix, np.stack(colours, axis=1).astype(np.float32))
    wall = wear(rng, wall, kind)
    sigma = float(rng.choice([0.0, 0.0, 0.6, 1.2, 2.5]))
    if sigma > 0:
        wall = cv2.GaussianBlur(wall, (0, 0), sigma)
    if (w, h) != (lw, lh):
        wall = cv2.resize(wall, (lw, lh), interpolation=cv2.INTER_LINEAR)
        alpha = cv2.resize(alpha, (lw, lh), interpolation=cv2.INTER_LINEAR)
    if alpha.min() >= 1:
        layer[...] = wall
    else:
        a3 = per_pixel(alpha)
        layer *= 1 - a3
        wall *= a3
        layer += wall
    return alpha
