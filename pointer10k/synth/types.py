"""Meter type design: each type id deterministically expands into a full design (plate, dials, scales, pointers)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

GENERATOR_VERSION = 10  # the newest; bumped whenever the same seed renders different images
GENERATOR_VERSIONS = (6, 7, 8, 9, 10)  # the versions this code renders, each to the same bytes as when it was current
TEMPLATE_SIZE = 640  # side of the square template canvas (dial frame), px
N_TYPES = 240
FAMILIES = ("round", "square", "window", "dual", "water")
FAMILY_WEIGHTS = (0.38, 0.14, 0.18, 0.12, 0.18)
POINTER_STYLES = ("needle", "blade", "arrow", "fat")
PIVOT_STYLES = ("central", "eccentric", "hidden")
MOUNTS = ("stem", "pipe", "pole", "panel", "back")  # bottom stem on a pipe, line pipe, pole clamp, panel, wall/back
# Per family: (mount names, their weights); panel meters show little case, the others a full case.
_FAMILY_MOUNTS = {"round": (("stem", "panel", "back"), (0.5, 0.2, 0.3)), "water": (("pipe", "back"), (0.85, 0.15)),
                  "square": (("panel", "back"), (0.6, 0.4)), "window": (("pole", "back"), (0.45, 0.55)),
                  "dual": (("panel", "back"), (0.5, 0.5))}
# Hard-type candidates (~8% of images): the build holds out a subset of them so that 40% of test is hard.
HARD_TYPES_PER_FAMILY = 4
MIN_POINTER_CONTRAST = 90.0  # least BGR distance between a pointer's colour and the face it points at
MAX_SCALE_POINT_GAP = 3.0  # degrees between neighbouring scale points of a template
_TYPE_SEED = 0x5EED  # fixed: type designs are part of the dataset definition, not of the sampling seed

FACE_COLOURS = {
    "white": (246, 246, 242), "cream": (214, 232, 240), "black": (28, 28, 30),
    "grey": (168, 170, 172), "blue": (120, 72, 30), "green": (70, 110, 60), "yellow": (90, 210, 232),
}  # BGR
POINTER_COLOURS = {
    "black": (25, 25, 25), "red": (30, 30, 205), "white": (240, 240, 240), "orange": (20, 110, 235),
    "yellow": (40, 200, 235), "blue": (160, 60, 20), "darkgrey": (60, 58, 55),
}


@dataclass(frozen=True)
class PointerSpec:
    """One pointer of a dial: drawing style, colour, size (fractions of the scale radius) and role."""

    style: str
    colour: tuple[int, int, int]
    width: float  # px in the template
    length: float  # tip radius / scale radius
    counterweight: float  # tail extension beyond the pivot / scale radius (0: tail at the pivot)
    role: str  # "main", "drag" or "max"


@dataclass(frozen=True)
class DialSpec:
    """One dial: pivot, scale geometry and values, occluders and its pointers (template px)."""

    pivot: tuple[float, float]
    radius: float  # scale radius: the inner end of the ticks, where the scale points lie
    start: float  # angle of the scale's first value, degrees clockwise from up
    sweep: float  # degrees
    values: tuple[float, ...]  # values at the major ticks, increasing
    minor_per_major: int
    exponent: float  # 1: linear scale; otherwise value fraction = angle fraction ** exponent
    numerals: bool
    zones: tuple[tuple[float, float, tuple[int, int, int]], ...]  # (from, to) as fractions of the sweep
    tick_outward: bool  # ticks grow outward from the scale radius (else inward)
    cap_radius: float  # 0: no cap
    cap_colour: tuple[int, int, int]
    disc_radius: float  # 0: no inner disc; a disc over the pointers hides their inner part
    disc_colour: tuple[int, int, int]
    disc_over: bool  # True: the disc lies over the pointers (substation thermometers)
    pointers: tuple[PointerSpec, ...]
    pivot_style: str

    def fraction(self, value: float) -> float:
        """Angle fraction of the sweep at `value` (beyond the range extrapolated)."""
        lo, hi = self.values[0], self.values[-1]
        f = (value - lo) / (hi - lo)
        if self.exponent == 1.0:
            return f
        return float(np.sign(f) * abs(f) ** (1.0 / self.exponent))

    def value_at(self, fraction: float) -> float:
        """Inverse of `fraction`: the value at an angle fraction of the sweep."""
        lo, hi = self.values[0], self.values[-1]
        f = fraction if self.exponent == 1.0 else float(np.sign(fraction) * abs(fraction) ** self.exponent)
        return lo + f * (hi - lo)

    def scale_points(self) -> list[tuple[float, np.ndarray]]:
        """(value, template point) on the scale radius: at every major and minor tick, and between them every
        ≤ MAX_SCALE_POINT_GAP degrees (≥ 20 per interval on non-linear scales), where no tick need be drawn."""
        fracs = self.major_fractions()
        out = []
        # Dense points (every ≤ 3°, ≥ 20 per interval on non-linear scales) so that Eq. 2, which interpolates
        # along the chord between neighbours, stays exact to well under 0.1 % of the span.
        for i, f in enumerate(fracs):
            out.append((float(self.values[i]), self.point(self.start + self.sweep * f, self.radius)))
            if i + 1 < len(fracs):
                gap = abs(fracs[i + 1] - f) * self.sweep
                sub = max(self.minor_per_major, 1, int(np.ceil(gap / MAX_SCALE_POINT_GAP)))
                if self.exponent != 1.0:
                    sub = max(sub, 20)
                for k in range(1, sub):
                    fm = f + (fracs[i + 1] - f) * k / sub
                    out.append((self.value_at(fm), self.point(self.start + self.sweep * fm, self.radius)))
        return out

    def angle(self, value: float) -> float:
        return self.start + self.sweep * self.fraction(value)

    def point(self, angle_deg: float, radius: float) -> np.ndarray:
        """Template point at `angle_deg` (clockwise from up) and `radius` from the pivot."""
        a = np.deg2rad(angle_deg)
        return np.array([self.pivot[0] + radius * np.sin(a), self.pivot[1] - radius * np.cos(a)])

    def major_fractions(self) -> np.ndarray:
        lo, hi = self.values[0], self.values[-1]
        return np.array([self.fraction(v) for v in self.values]) if hi > lo else np.zeros(0)


def circle_polygon(centre, radius: float, n: int) -> np.ndarray:
    """A circle of `radius` about `centre` as an `n`-gon (n × 2)."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)], axis=1)


def rounded_rect(centre, half, corner, n: int = 8) -> np.ndarray:
    """Polygon of a rounded rectangle: `n` points per quarter-circle corner (radius clipped to the half sides)."""
    cx, cy = centre
    hw, hh = half
    r = min(corner, hw, hh)
    pts = []
    for (sx, sy, a0) in ((1, 1, 0), (-1, 1, 90), (-1, -1, 180), (1, -1, 270)):
        ox, oy = cx + sx * (hw - r), cy + sy * (hh - r)
        for a in np.deg2rad(np.linspace(a0, a0 + 90, n)):
            pts.append((ox + r * np.cos(a), oy + r * np.sin(a)))
    return np.array(pts)


@dataclass(frozen=True)
class MeterType:
    """A meter design: family, plate outline, face, bezel and housing, text and dials."""

    type_id: int
    family: str
    hard: bool
    plate: str  # "circle" or "rect"
    plate_centre: tuple[float, float]
    plate_size: tuple[float, float]  # circle: (radius, radius); rect: (half width, half height)
    corner: float  # rect corner radius
    face: tuple[int, int, int]
    ink: tuple[int, int, int]
    bezel: str  # "chrome", "black", "painted", "brass"
    bezel_colour: tuple[int, int, int]
    bezel_width: float
    screws: int
    window: tuple[float, float, float, float] | None  # x0, y0, x1, y1: the only visible part of the face
    unit: str
    brand: str
    counter: bool  # digit-counter window
    font: str
    dials: tuple[DialSpec, ...] = field(default=())
    mount: str = "back"  # what holds it (MOUNTS): the scene draws it behind the dial
    case_depth: float = 0.3  # depth of the case behind the dial plane / outer radius
    case_taper: float = 1.0  # back outline / front outline of the case

    @property
    def name(self) -> str:
        return f"synth-{self.family}-{self.type_id:03d}"

    def plate_outline(self, n: int = 96) -> np.ndarray:
        """Points of the dial-plate outline (template px), the meter box is their bounding box."""
        if self.plate == "circle":
            return circle_polygon(self.plate_centre, self.plate_size[0], n)
        return rounded_rect(self.plate_centre, self.plate_size, self.corner, n=max(2, n // 4))  # drawn rounded

    def outer_outline(self, n: int = 96) -> np.ndarray:
        """Outline including the bezel or housing (the silhouette composited onto the scene)."""
        cx, cy = self.plate_centre
        b = self.bezel_width
        if self.plate == "circle":
            return circle_polygon(self.plate_centre, self.plate_size[0] + b, n)
        hw, hh = self.plate_size[0] + b, self.plate_size[1] + b
        return np.array([[cx - hw, cy - hh], [cx + hw, cy - hh], [cx + hw, cy + hh], [cx - hw, cy + hh]], float)


UNITS = ("MPa", "bar", "kPa", "°C", "psi", "mA", "kV", "A", "m³", "MPa 20°C", "%", "V")
BRANDS = ("WIKA", "ABB", "ROSEMOUNT", "YB-150", "SIEMENS", "JCJ", "TRAFAG", "QUALITROL", "AKM", "SF6", "HZ-3", "ZDJ")
FONTS = ("DejaVuSans.ttf", "DejaVuSans-Bold.ttf", "DejaVuSerif.ttf", "DejaVuSansMono.ttf", "DejaVuSansDisplay.ttf")


def _choice(rng, items, p=None):
    keys = list(items)
    return keys[rng.choice(len(keys), p=p)]


# The generator's paint palettes (BGR), kept apart because each seed's images depend on their order.
# Scenes: light and dark grey cabinets, machine green, signal blue, beige, cream, olive, near-black.
SCENE_PAINTS = ((200, 200, 196), (120, 118, 115), (95, 120, 80), (140, 95, 40), (160, 185, 200), (205, 225, 230),
                (70, 100, 95), (60, 60, 62))
# Housings: greys, RAL 7035, machine green, signal blue, red, beige, black, yellow-orange.
HOUSING_PAINTS = ((120, 118, 115), (200, 200, 196), (95, 120, 80), (140, 95, 40), (40, 40, 170), (160, 185, 200),
                  (45, 45, 48), (30, 150, 210), (170, 160, 150))


def paint(rng) -> tuple[int, int, int]:
    """A housing paint with some fading and dirt."""
    base = np.asarray(HOUSING_PAINTS[int(rng.integers(len(HOUSING_PAINTS)))], float)
    return tuple(int(v) for v in np.clip(base * rng.uniform(0.75, 1.1) + rng.normal(0, 6, 3), 0, 255))


def _scale_values(rng) -> tuple[tuple[float, ...], int]:
    """Major tick values: a start, a step from the usual 1-2-2.5-5 series and a count."""
    n_major = int(rng.integers(4, 11))
    step = float(rng.choice([0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.5, 1, 2, 5, 10, 20, 25, 50, 100]))
    lo = float(rng.choice([0.0, 0.0, 0.0, -step * int(rng.integers(1, 4))]))
    values = tuple(round(lo + i * step, 6) for i in range(n_major + 1))
    return values, int(rng.choice([0, 1, 2, 4, 5, 5, 10]))


def _palette(rng, names: tuple[str, ...], p: tuple[float, ...], face) -> tuple[int, int, int]:
    """A pointer colour from `names` (weights `p`) that stands out from the face its tip lies on.

    Real pointers are always distinguishable from the scale they point at; colours closer than
    MIN_POINTER_CONTRAST to the face (white on white, black on black) are left out.
    """
    keep = [(n, w) for n, w in zip(names, p)
            if np.linalg.norm(np.subtract(POINTER_COLOURS[n], face)) >= MIN_POINTER_CONTRAST]
    weights = np.array([w for _, w in keep])
    return POINTER_COLOURS[keep[int(rng.choice(len(keep), p=weights / weights.sum()))][0]]


def _pointer(rng, role: str, family: str, scale_radius: float, hidden_pivot: bool, face,
             dark_ground: bool = False) -> PointerSpec:
    """One pointer over `face`; `dark_ground`: it sweeps over a dark disc (dark needles there are the hard real case)."""
    if family == "water" and role == "main":
        style = "fat"
    elif family == "window" or hidden_pivot:
        style = "needle" if rng.random() < 0.85 else "arrow"
    else:
        style = _choice(rng, ("needle", "blade", "arrow", "fat"), p=(0.35, 0.35, 0.2, 0.1))
    if role == "main":
        colour = _palette(rng, ("black", "red", "white", "darkgrey", "orange"), (0.4, 0.15, 0.2, 0.15, 0.1), face)
        if dark_ground and float(np.mean(face)) > 120 and rng.random() < 0.6:  # a light face around the dark disc
            colour = _palette(rng, ("black", "darkgrey"), (0.5, 0.5), face)
        if family == "water":
            colour = POINTER_COLOURS["red"]
    else:
        colour = _palette(rng, ("red", "orange", "yellow", "blue"), (0.6, 0.15, 0.15, 0.1), face)
    px_per_1000 = TEMPLATE_SIZE / 1000.0
    width = {"needle": rng.uniform(1.0, 3.5) * px_per_1000 * 1.6, "blade": rng.uniform(8, 18) * px_per_1000,
             "arrow": rng.uniform(3, 7) * px_per_1000, "fat": scale_radius * rng.uniform(0.14, 0.24)}[style]
    length = rng.uniform(0.92, 1.1) if role == "main" else rng.uniform(0.85, 1.05)
    counterweight = 0.0 if (hidden_pivot or rng.random() < 0.45) else rng.uniform(0.12, 0.35)
    return PointerSpec(style, colour, float(width), float(length), float(counterweight), role)


def _dial(rng, family: str, pivot, radius: float, face, ink, small: bool, half_limit: float = 180.0,
          hidden_pivot: bool = False) -> DialSpec:
    """One dial; `hidden_pivot`: the pivot lies under an inner disc (eccentric substation gauges)."""
    if family == "water" and small:  # a water meter's sub-dial: 0-9 all round, one fat red needle, a big hub
        sweep, start = 360.0, 0.0
    elif family == "window":
        sweep = float(min(rng.uniform(50, 95), 2 * half_limit))
        start = -sweep / 2
    elif family == "water":
        sweep = 360.0 if rng.random() < 0.6 else float(rng.uniform(270, 330))
        start = 0.0 if sweep == 360 else -sweep / 2
    elif half_limit < 180:
        sweep = float(rng.uniform(60, 2 * half_limit))
        start = -sweep / 2
    else:
        sweep = float(rng.choice([90, 120, 180, 240, 270, 270, 270, 300, 330, rng.uniform(60, 330)]))
        start = -sweep / 2 + float(rng.choice([0, 0, 0, rng.uniform(-60, 60)]))
    values, minor = _scale_values(rng)
    if family == "window" or sweep < 100:  # short arcs carry few numbered ticks
        values = values[: int(rng.integers(3, 6)) + 1]
    if family == "water":
        values, minor = tuple(float(v) for v in range(11)), int(rng.choice([0, 1, 2, 5]))
    exponent = 1.0 if rng.random() < 0.85 or family == "water" else float(rng.uniform(0.6, 1.6))
    zones = []
    if rng.random() < 0.45 and family != "water":
        for _ in range(int(rng.integers(1, 4))):
            a = float(rng.uniform(0, 0.8))
            zones.append((a, min(1.0, a + float(rng.uniform(0.08, 0.4))),
                          _choice(rng, {(40, 40, 200): 0, (50, 160, 50): 0, (40, 190, 230): 0})))
    windowed = family == "window"
    eccentric = abs(pivot[1] - TEMPLATE_SIZE / 2) > 25 and not small
    pivot_style = "hidden" if windowed or hidden_pivot else ("eccentric" if eccentric else "central")
    # Inner discs: over the pointers (substation thermometers: only the outer part of each pointer shows,
    # and the disc hides eccentric pivots) or printed under them (dark needles over dark discs).
    disc_over = hidden_pivot or ((not windowed) and family != "water" and rng.random() < 0.4)
    disc = 0.0
    if disc_over:  # up to 0.88: only the outer tenth of each pointer shows beside the scale
        disc = float(radius * rng.uniform(0.35, 0.88))
    elif not windowed and family != "water" and rng.random() < 0.3:
        disc = float(radius * rng.uniform(0.35, 0.7))
    dark = rng.random() < 0.5
    disc_colour = (tuple(int(c) for c in rng.integers(15, 60, 3)) if dark
                   else tuple(int(c) for c in np.clip(np.array(face) * rng.uniform(0.75, 0.95), 0, 255)))
    roles = ["main"]
    if not small and family != "water":
        k = rng.choice([1, 2, 3], p=(0.45, 0.42, 0.13))
        roles += ["drag", "max"][: k - 1]
    elif family != "water" and rng.random() < 0.25:
        roles.append("drag")
    dark_ground = disc > 0 and not disc_over and dark
    pointers = tuple(_pointer(rng, r, family, radius, windowed or hidden_pivot, face, dark_ground) for r in roles)
    cap = 0.0 if windowed else float(radius * rng.uniform(0.05, 0.16)) if rng.random() < 0.8 else 0.0
    if cap > 0 and rng.random() < 0.15:  # a big hub: the pointer shows only beyond it
        cap = float(radius * rng.uniform(0.2, 0.4))
    if family == "water":
        cap = float(radius * (rng.uniform(0.22, 0.38) if small else rng.uniform(0.18, 0.3)))
    cap_colour = tuple(int(c) for c in (rng.integers(10, 70, 3) if rng.random() < 0.6 else rng.integers(150, 230, 3)))
    return DialSpec(
        pivot=(float(pivot[0]), float(pivot[1])), radius=float(radius), start=start, sweep=sweep, values=values,
        minor_per_major=minor, exponent=exponent, numerals=rng.random() < 0.85, zones=tuple(zones),
        tick_outward=rng.random() < 0.7, cap_radius=cap, cap_colour=cap_colour, disc_radius=disc,
        disc_colour=disc_colour, disc_over=disc_over, pointers=pointers, pivot_style=pivot_style)


def make_type(type_id: int) -> MeterType:
    """Expand type `type_id` into its design (deterministic, independent of the sampling seed)."""
    rng = np.random.default_rng([_TYPE_SEED, type_id])
    family = FAMILIES[int(rng.choice(len(FAMILIES), p=FAMILY_WEIGHTS))]
    c = TEMPLATE_SIZE / 2
    face_name = _choice(rng, FACE_COLOURS, p=(0.45, 0.15, 0.18, 0.07, 0.05, 0.05, 0.05))
    if family == "water":
        face_name = _choice(rng, ("white", "cream", "black"), p=(0.6, 0.25, 0.15))
    face = FACE_COLOURS[face_name]
    ink = (235, 235, 235) if face_name in ("black", "blue", "green") else (20, 20, 20)
    bezel = _choice(rng, ("chrome", "black", "painted", "brass"), p=(0.4, 0.25, 0.25, 0.1))
    bezel_colour = {"chrome": (200, 200, 205), "black": (30, 30, 32), "brass": (60, 150, 190),
                    "painted": paint(rng)}[bezel]
    window = None
    dials: list[DialSpec] = []
    if family == "water" and rng.random() < 0.5:  # a counter and four small sub-dials (×0.1 … ×0.0001)
        plate, r = "circle", float(rng.uniform(250, 275))
        size, corner = (r, r), 0.0
        bezel_width = float(rng.uniform(12, 40))
        sub_r = r * rng.uniform(0.15, 0.19)
        for a in np.deg2rad((95.0, 150.0, 210.0, 265.0)):
            pivot = (c + 0.56 * r * np.sin(a), c - 0.56 * r * np.cos(a))
            dials.append(_dial(rng, family, pivot, sub_r, face, ink, small=True))
    elif family in ("round", "water"):
        plate, r = "circle", float(rng.uniform(250, 275))
        size, corner = (r, r), 0.0
        bezel_width = float(rng.uniform(12, 40))
        eccentric = family == "round" and rng.random() < 0.4
        pivot = (c, c + (r * rng.uniform(0.25, 0.45) if eccentric else 0.0))
        radius = r * (rng.uniform(0.62, 0.8) if family == "water" else rng.uniform(0.72, 0.86))
        if eccentric:
            radius = r * rng.uniform(1.0, 1.15)
        dials.append(_dial(rng, family, pivot, radius, face, ink, small=False,
                           half_limit=55.0 if eccentric else 180.0,
                           hidden_pivot=eccentric and rng.random() < 0.6))
    elif family == "square":
        plate, hw = "rect", float(rng.uniform(240, 270))
        size, corner = (hw, hw), float(rng.uniform(0, 60))
        bezel_width = float(rng.uniform(15, 45))
        pivot_y, radius = c + hw * rng.uniform(0.0, 0.3), hw * rng.uniform(0.7, 0.85)
        margin = 0.15 * radius  # outward ticks and zone bands
        half = np.degrees(np.arccos(np.clip((pivot_y - c - hw + margin) / (radius + margin), -1.0, 1.0)))
        dials.append(_dial(rng, family, (c, pivot_y), radius, face, ink, small=False, half_limit=float(half)))
    elif family == "window":
        plate = "rect"
        hw, hh = float(rng.uniform(210, 270)), float(rng.uniform(230, 275))
        size, corner = (hw, hh), float(rng.uniform(10, 50))
        bezel_width = float(rng.uniform(15, 35))
        wy0 = c - hh + rng.uniform(25, 60)
        wy1 = wy0 + rng.uniform(110, 190)
        wx = hw * rng.uniform(0.6, 0.85)
        window = (float(c - wx), float(wy0), float(c + wx), float(wy1))
        pivot_y = wy1 + rng.uniform(60, 220)
        radius = pivot_y - wy0 - rng.uniform(40, 60)
        # The scale (and pointer tips up to 1.1 radius) must stay inside the window.
        half_x = np.degrees(np.arcsin(min(1.0, (wx - 25) / (1.1 * radius))))
        half_y = np.degrees(np.arccos(min(1.0, (pivot_y - (wy1 - 25)) / radius)))
        dials.append(_dial(rng, family, (c, pivot_y), radius, face, ink, small=False,
                           half_limit=float(min(half_x, half_y)) * 0.92))
    else:  # dual: two dials in one rectangular housing
        plate = "rect"
        hw, hh = float(rng.uniform(255, 275)), float(rng.uniform(150, 200))
        size, corner = (hw, hh), float(rng.uniform(5, 40))
        bezel_width = float(rng.uniform(12, 30))
        dr = min(hw / 2 - 12, hh - 10) * rng.uniform(0.8, 0.92)
        for sx in (-1, 1):
            dials.append(_dial(rng, "round", (c + sx * hw / 2, c + hh * 0.08), dr, face, ink, small=True))
    design = MeterType(
        type_id=type_id, family=family, hard=False, plate=plate, plate_centre=(c, c), plate_size=size,
        corner=corner, face=face, ink=ink, bezel=bezel, bezel_colour=bezel_colour, bezel_width=bezel_width,
        screws=int(rng.choice([0, 0, 3, 4])) if plate == "rect" or bezel == "painted" else 0, window=window,
        unit=_choice(rng, UNITS), brand=_choice(rng, BRANDS),
        counter=(family == "water") or (family == "round" and rng.random() < 0.1),
        font=_choice(rng, FONTS), dials=tuple(dials))
    # Drawn last, so that the designs of generator 3 keep every earlier field.
    names, weights = _FAMILY_MOUNTS[family]
    mount = _choice(rng, names, p=weights)
    depth = float(rng.uniform(0.05, 0.15) if mount == "panel" else
                  rng.uniform(0.35, 0.7) if family in ("window", "water") else rng.uniform(0.2, 0.5))
    taper = float(rng.uniform(0.85, 1.0))
    return replace(design, mount=mount, case_depth=depth, case_taper=taper)


def _hard_ids(designs: Sequence[MeterType]) -> frozenset[int]:
    """The first HARD_TYPES_PER_FAMILY types of each family (by a fixed shuffle) are hard."""
    order = np.random.default_rng([_TYPE_SEED, 1_000_000]).permutation(len(designs))
    picked: dict[str, list[int]] = {f: [] for f in FAMILIES}
    for t in order:
        fam = designs[int(t)].family
        if len(picked[fam]) < HARD_TYPES_PER_FAMILY:
            picked[fam].append(int(t))
    return frozenset(i for ids in picked.values() for i in ids)


def meter_types(n_types: int = N_TYPES) -> list[MeterType]:
    """All default meter types with their hard flags (each design is made once)."""
    designs = [make_type(t) for t in range(n_types)]
    hard = _hard_ids(designs)
    return [MeterType(**{**m.__dict__, "hard": t in hard}) for t, m in enumerate(designs)]


def check_version(version: int) -> None:
    """Refuse a generator version this code does not render (before any work or output)."""
    if version not in GENERATOR_VERSIONS:
        raise ValueError(f"--generator-version {version}: this generator renders versions "
                         f"{', '.join(map(str, GENERATOR_VERSIONS))}")
