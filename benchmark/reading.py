"""The meter-reading pipeline of the paper's Sec. III-A: templates, box assignment, homography, Eqs. 1–2.

A template is a frontal image of a meter type (or of a checkpoint) with meter boxes and, per dial, its
scale points and their values. Reading one meter: pair its box with a template box (Hungarian on
centre distance), find the template → image homography by keypoint matching inside the two patches,
project the scale points into the image (Eq. 1), cut each pointer's ray with the scale polyline of the
nearest dial and interpolate the value along the crossed segment (Eq. 2).

Points are continuous image coordinates (pixel (i, j) covers [i, i+1) × [j, j+1)); homographies are
3 × 3 float64 matrices acting on such points.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from benchmark.geometry import apply_affine, patch_affine, warp_patch
from pointer10k.groundtruth import DatasetError, read_json

Point = tuple[float, float]
Box = tuple[float, float, float, float]

# Failure reasons, one per row of readings.csv where no value could be read.
OUT_OF_RANGE = "out_of_range"          # the pointer's ray misses the scale polyline
NO_POINTER = "no_pointer"              # the method found fewer pointers than the meter has
NO_TEMPLATE = "no_template"            # no template for the meter's type, or no template box assigned
FEW_KEYPOINTS = "few_keypoints"        # template or image patch has too few keypoints to match
FEW_MATCHES = "few_matches"            # too few matches survive the ratio test
NO_HOMOGRAPHY = "no_homography"        # RANSAC found no model with enough inliers
DEGENERATE_HOMOGRAPHY = "degenerate_homography"  # the model folds, flips or collapses the meter box

# The ray starts this fraction of the scale's extent (diagonal of its points' box) behind the tip when
# the tail is unknown: a tip drawn just beyond the scale still crosses it, while the far side of a
# wide (> 180°) scale stays out of reach.
RAY_BACKOFF = 0.25
# A scale whose ends lie closer than this fraction of its extent is a full circle.
CLOSED_TOLERANCE = 0.02


# ---------------------------------------------------------------------------------------------------
# Scales, Eq. 1 and Eq. 2


@dataclass(frozen=True)
class Scale:
    """One dial's scale: e ≥ 2 points in order along the scale and their strictly monotonic values."""

    points: np.ndarray
    values: np.ndarray
    name: str = ""

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=np.float64).reshape(-1, 2)
        vals = np.asarray(self.values, dtype=np.float64).reshape(-1)
        if len(pts) < 2 or len(pts) != len(vals):
            raise ValueError(f"scale {self.name!r}: needs ≥ 2 points with one value each, got "
                             f"{len(pts)} points and {len(vals)} values")
        if not (np.isfinite(pts).all() and np.isfinite(vals).all()):
            raise ValueError(f"scale {self.name!r}: points and values must be finite")
        steps = np.diff(vals)
        if not ((steps > 0).all() or (steps < 0).all()):
            raise ValueError(f"scale {self.name!r}: values must be strictly monotonic along the scale")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "values", vals)

    @classmethod
    def from_unordered(cls, points, values, name: str = "") -> "Scale":
        """A scale from points labelled in any order: they are ordered by value (scales are monotonic)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        vals = np.asarray(values, dtype=np.float64).reshape(-1)
        order = np.argsort(vals, kind="stable")
        return cls(pts[order], vals[order], name)

    @property
    def span(self) -> float:
        """|last value − first value|: the unit of the reading error (% of span)."""
        return float(abs(self.values[-1] - self.values[0]))

    @property
    def closed(self) -> bool:
        """A full-circle scale (water meters): its last point is its first, and readings wrap around."""
        return bool(np.hypot(*(self.points[-1] - self.points[0])) <= CLOSED_TOLERANCE * self.extent)

    @property
    def extent(self) -> float:
        """Diagonal of the box around the scale points, in pixels."""
        return float(np.hypot(*(self.points.max(axis=0) - self.points.min(axis=0))))

    def project(self, homography: np.ndarray) -> "Scale":
        """The scale seen through `homography` (Eq. 1: s^I = M s^T)."""
        return Scale(project_points(homography, self.points), self.values, self.name)

    def distance(self, point) -> float:
        """Distance from `point` to the scale polyline."""
        p = np.asarray(point, dtype=np.float64)
        a, b = self.points[:-1], self.points[1:]
        ab = b - a
        length2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
        u = np.clip(((p - a) * ab).sum(axis=1) / length2, 0.0, 1.0)
        return float(np.hypot(*(a + u[:, None] * ab - p).T).min())


def project_points(homography: np.ndarray, points) -> np.ndarray:
    """Map N × 2 points through a 3 × 3 homography (Eq. 1)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    h = np.asarray(homography, dtype=np.float64)
    mapped = np.hstack([pts, np.ones((len(pts), 1))]) @ h.T
    return mapped[:, :2] / mapped[:, 2:3]


@dataclass(frozen=True)
class Crossing:
    """Where a pointer's ray cuts a scale: the point p, the segment (s_q, s_q+1) and the fraction along it."""

    point: Point
    segment: int
    fraction: float
    value: float


def eq2_value(scale: Scale, segment: int, point) -> float:
    """Eq. 2: r = |s_q p| / |s_q s_q+1| · (v_q+1 − v_q) + v_q."""
    s_q, s_next = scale.points[segment], scale.points[segment + 1]
    ratio = np.hypot(*(np.asarray(point, dtype=np.float64) - s_q)) / np.hypot(*(s_next - s_q))
    return float(ratio * (scale.values[segment + 1] - scale.values[segment]) + scale.values[segment])


def pointer_ray(tip, direction, tail=None, backoff: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """(origin, unit direction, distance origin → tip) of a pointer's ray (tail → tip).

    The ray starts at the tail where it is known, else `backoff` pixels behind the tip.
    """
    tip = np.asarray(tip, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    norm = float(np.hypot(*d))
    if not (norm > 0 and np.isfinite(norm) and np.isfinite(tip).all()):
        raise ValueError(f"pointer at {tuple(tip)} has no usable direction {tuple(d)}")
    d = d / norm
    if tail is not None:
        origin = np.asarray(tail, dtype=np.float64)
        reach = float(np.dot(tip - origin, d))
        if reach > 0:
            return origin, d, reach
    origin = tip - backoff * d
    return origin, d, float(backoff)


def scale_crossing(scale: Scale, tip, direction, tail=None, backoff: float | None = None) -> Crossing | None:
    """The crossing of a pointer's ray (tail → tip) with the scale polyline nearest the tip; None if it misses.

    `backoff` (px) is how far behind the tip the ray starts when `tail` is None; default RAY_BACKOFF ×
    the scale's extent. A ray parallel to a segment does not cross it; a ray through a scale point
    reads that point's value.
    """
    if backoff is None:
        backoff = RAY_BACKOFF * scale.extent
    origin, d, reach = pointer_ray(tip, direction, tail, backoff)
    a, b = scale.points[:-1], scale.points[1:]
    ab = b - a
    ao = a - origin
    denom = d[0] * ab[:, 1] - d[1] * ab[:, 0]
    seg_len = np.hypot(ab[:, 0], ab[:, 1])
    usable = (np.abs(denom) > 1e-12 * np.maximum(seg_len, 1e-300)) & (seg_len > 0)
    safe = np.where(usable, denom, 1.0)
    t = (ao[:, 0] * ab[:, 1] - ao[:, 1] * ab[:, 0]) / safe   # distance along the ray
    u = (ao[:, 0] * d[1] - ao[:, 1] * d[0]) / safe            # fraction along the segment
    eps = 1e-9
    hit = usable & (t >= -eps * max(reach, 1.0)) & (u >= -eps) & (u <= 1 + eps)
    if not hit.any():
        return None
    candidates = np.flatnonzero(hit)
    q = int(candidates[np.argmin(np.abs(t[candidates] - reach))])
    fraction = float(np.clip(u[q], 0.0, 1.0))
    point = a[q] + fraction * ab[q]
    return Crossing(point=(float(point[0]), float(point[1])), segment=q, fraction=fraction,
                    value=eq2_value(scale, q, point))


def reading_error(scale: Scale, predicted: float, true: float) -> float:
    """Signed reading error as % of the scale's span; on a full-circle scale it wraps (9.9 vs 0.1 of 10 is 2 %)."""
    error = predicted - true
    if scale.closed:
        error = (error + scale.span / 2.0) % scale.span - scale.span / 2.0
    return 100.0 * error / scale.span


def nearest_dial(scales: Sequence[Scale], tip) -> int:
    """Index of the dial whose scale polyline is nearest the pointer's tip (k-NN with k = 1, Sec. III-A)."""
    if not scales:
        raise ValueError("a meter needs at least one dial scale")
    return int(np.argmin([s.distance(tip) for s in scales]))


# ---------------------------------------------------------------------------------------------------
# Box assignment


def box_centres(boxes: Sequence[Box]) -> np.ndarray:
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return b[:, :2] + b[:, 2:] / 2.0


def assign_boxes(image_boxes: Sequence[Box], template_boxes: Sequence[Box],
                 max_distance: float | None = None) -> list[tuple[int, int]]:
    """Pairs (image box index, template box index) minimising the summed centre distance (Hungarian).

    Where the counts differ, the surplus boxes stay unpaired; a pair farther apart than `max_distance`
    is dropped. Sorted by image box index.
    """
    if len(image_boxes) == 0 or len(template_boxes) == 0:
        return []
    ci, ct = box_centres(image_boxes), box_centres(template_boxes)
    cost = np.hypot(ci[:, None, 0] - ct[None, :, 0], ci[:, None, 1] - ct[None, :, 1])
    rows, cols = linear_sum_assignment(cost)
    pairs = [(int(r), int(c)) for r, c in zip(rows, cols)
             if max_distance is None or cost[r, c] <= max_distance]
    return sorted(pairs)


# ---------------------------------------------------------------------------------------------------
# Template → image homography by keypoint matching


@dataclass(frozen=True)
class HomographyResult:
    """A template → image homography in full-image coordinates, or the reason there is none."""

    homography: np.ndarray | None
    reason: str = ""
    n_matches: int = 0
    n_inliers: int = 0

    @property
    def ok(self) -> bool:
        return self.homography is not None


def _as_3x3(affine: np.ndarray) -> np.ndarray:
    return np.vstack([np.asarray(affine, dtype=np.float64), [0.0, 0.0, 1.0]])


def _box_mask(size: int, affine: np.ndarray, bbox: Box, grow: float) -> np.ndarray:
    """uint8 mask of the meter box (grown by `grow` × its size on each side) in patch pixels."""
    x, y, w, h = bbox
    (x0, y0), (x1, y1) = apply_affine(affine, [(x - grow * w, y - grow * h),
                                               (x + (1 + grow) * w, y + (1 + grow) * h)])
    mask = np.zeros((size, size), np.uint8)
    mask[max(int(np.floor(y0)), 0):max(int(np.ceil(y1)), 0), max(int(np.floor(x0)), 0):max(int(np.ceil(x1)), 0)] = 255
    return mask


@dataclass
class HomographyMatcher:
    """Template patch → image patch homography: SIFT (or ORB) keypoints, Lowe's ratio test, RANSAC.

    Both meters are cut with the suite's patch protocol (`benchmark.geometry.patch_affine`) at
    `patch_size` pixels and matched only inside their boxes (grown by `box_margin`), so the
    background never votes (Sec. III-A). A result that folds, mirrors or blows up the template box
    is rejected as degenerate rather than used.
    """

    detector: str = "sift"
    patch_size: int = 384
    max_features: int = 4000
    ratio: float = 0.75
    ransac_threshold: float = 3.0
    min_matches: int = 12
    min_inliers: int = 10
    box_margin: float = 0.05
    max_area_ratio: float = 8.0
    _features: object = field(default=None, init=False, repr=False)
    _norm: int = field(default=cv2.NORM_L2, init=False, repr=False)

    def __post_init__(self):
        if self.detector == "sift":
            self._features = cv2.SIFT_create(nfeatures=self.max_features)
            self._norm = cv2.NORM_L2
        elif self.detector == "orb":
            self._features = cv2.ORB_create(nfeatures=self.max_features)
            self._norm = cv2.NORM_HAMMING
        else:
            raise ValueError(f"keypoint detector {self.detector!r}: expected 'sift' or 'orb'")

    def _describe(self, image: np.ndarray, bbox: Box):
        affine = patch_affine(bbox, self.patch_size)
        patch = warp_patch(image, affine, self.patch_size)
        gray = cv2.cvtColor(patch, cv2.COLOR_BGR2GRAY) if patch.ndim == 3 else patch
        mask = _box_mask(self.patch_size, affine, bbox, self.box_margin)
        keypoints, descriptors = self._features.detectAndCompute(gray, mask)
        # OpenCV keypoints sit on pixel centres at integers; the suite's points at i + 0.5.
        points = np.array([k.pt for k in keypoints], dtype=np.float64).reshape(-1, 2) + 0.5
        return affine, points, descriptors

    def match(self, template_image: np.ndarray, template_box: Box,
              image: np.ndarray, image_box: Box) -> HomographyResult:
        """The homography mapping template pixels to image pixels of one meter, or a failure reason."""
        t_affine, t_pts, t_desc = self._describe(template_image, template_box)
        i_affine, i_pts, i_desc = self._describe(image, image_box)
        if t_desc is None or i_desc is None or len(t_pts) < 2 or len(i_pts) < 2:
            return HomographyResult(None, FEW_KEYPOINTS)
        matcher = cv2.BFMatcher(self._norm)
        good = [pair[0] for pair in matcher.knnMatch(t_desc, i_desc, k=2)
                if len(pair) == 2 and pair[0].distance < self.ratio * pair[1].distance]
        if len(good) < self.min_matches:
            return HomographyResult(None, FEW_MATCHES, n_matches=len(good))
        src = t_pts[[m.queryIdx for m in good]]
        dst = i_pts[[m.trainIdx for m in good]]
        h_patch, inliers = cv2.findHomography(src, dst, cv2.RANSAC, self.ransac_threshold)
        n_inliers = int(inliers.sum()) if inliers is not None else 0
        if h_patch is None or n_inliers < self.min_inliers:
            return HomographyResult(None, NO_HOMOGRAPHY, n_matches=len(good), n_inliers=n_inliers)
        full = np.linalg.inv(_as_3x3(i_affine)) @ h_patch @ _as_3x3(t_affine)
        full = full / full[2, 2]
        if not plausible_homography(full, template_box, image_box, self.max_area_ratio):
            return HomographyResult(None, DEGENERATE_HOMOGRAPHY, n_matches=len(good), n_inliers=n_inliers)
        return HomographyResult(full / full[2, 2], "", n_matches=len(good), n_inliers=n_inliers)


def plausible_homography(homography: np.ndarray, template_box: Box, image_box: Box,
                         max_area_ratio: float = 8.0) -> bool:
    """The template box maps to a convex, unmirrored quadrilateral whose area is within `max_area_ratio`
    of the image box's (a physical view of a flat dial never folds or mirrors it)."""
    x, y, w, h = template_box
    corners = np.array([(x, y), (x + w, y), (x + w, y + h), (x, y + h)], dtype=np.float64)
    mapped = np.hstack([corners, np.ones((4, 1))]) @ np.asarray(homography, dtype=np.float64).T
    if not (mapped[:, 2] > 0).all():
        return False  # a corner crosses the horizon line
    quad = mapped[:, :2] / mapped[:, 2:3]
    edges = np.roll(quad, -1, axis=0) - quad
    nxt = np.roll(edges, -1, axis=0)
    if not ((edges[:, 0] * nxt[:, 1] - edges[:, 1] * nxt[:, 0]) > 0).all():
        return False  # the corners keep their (y-down clockwise) order only if nothing folds or mirrors
    area = 0.5 * abs(np.dot(quad[:, 0], np.roll(quad[:, 1], -1)) - np.dot(quad[:, 1], np.roll(quad[:, 0], -1)))
    target = float(image_box[2] * image_box[3])
    return target > 0 and 1.0 / max_area_ratio <= area / target <= max_area_ratio


# ---------------------------------------------------------------------------------------------------
# Templates (VIA projects of frontal images with scale points)

VALUE_ATTRIBUTE = "value"      # region attribute of a scale point: its scale value
DIAL_ATTRIBUTE = "dial"        # optional region attribute grouping the scale points of one dial
TYPE_ATTRIBUTE = "meter_type"  # file attribute naming the template (else the image's file stem)
_VIA3_SHAPES = {1: "point", 2: "rect"}


@dataclass(frozen=True)
class TemplateMeter:
    """One labelled meter of a template: its box and the scale of each of its dials."""

    bbox: Box
    dials: tuple[Scale, ...]


@dataclass(frozen=True)
class Template:
    """A frontal template image (of a meter type or a checkpoint) with its labelled meters."""

    name: str
    image_path: Path
    meters: tuple[TemplateMeter, ...]

    def image(self) -> np.ndarray:
        image = cv2.imread(str(self.image_path), cv2.IMREAD_COLOR)
        if image is None:
            raise DatasetError(f"{self.image_path}: template '{self.name}': image missing or unreadable")
        return image


def load_templates(source: str | Path) -> dict[str, Template]:
    """Templates by name from a VIA project (or a folder of them) labelled with the convention below.

    Per image: `rect` regions are meters; `point` regions carrying a numeric `value` region attribute
    are scale points, each belonging to the smallest box that contains it and grouped into dials by
    an optional `dial` region attribute; the file attribute `meter_type` names the template (else the
    image's file stem). Image paths are relative to the project file's folder.
    """
    source = Path(source)
    files = sorted(source.glob("*.json")) if source.is_dir() else [source]
    if not files:
        raise DatasetError(f"{source}: no VIA project (*.json) found")
    templates: dict[str, Template] = {}
    for path in files:
        for template in _templates_of(path):
            if template.name in templates:
                raise DatasetError(f"{path}: template '{template.name}' is defined twice "
                                   f"(also by {templates[template.name].image_path})")
            templates[template.name] = template
    return templates


def _templates_of(path: Path) -> list[Template]:
    """Templates of one VIA 2 project / VIA 2 export / VIA 3 project file."""
    data = read_json(path)
    if isinstance(data, dict) and "_via_img_metadata" in data:
        entries = _via2_entries(path, data["_via_img_metadata"])
    elif isinstance(data, dict) and {"file", "view", "metadata"} <= data.keys():
        entries = _via3_entries(path, data)
    elif isinstance(data, dict) and data and all(isinstance(v, dict) and "filename" in v for v in data.values()):
        entries = _via2_entries(path, data)
    else:
        raise DatasetError(f"{path}: not a VIA 2 or VIA 3 project")
    return [_template(path, *entry) for entry in entries]


def _via2_entries(path: Path, metadata: Any) -> Iterable[tuple[str, dict, list]]:
    if not isinstance(metadata, dict):
        raise DatasetError(f"{path}: '_via_img_metadata' must be an object keyed by filename+size")
    for key, entry in metadata.items():
        if not isinstance(entry, dict) or not isinstance(entry.get("filename"), str):
            raise DatasetError(f"{path}: entry {key!r}: field 'filename' is missing")
        image = entry["filename"]
        regions = []
        for k, r in enumerate(entry.get("regions") or []):
            shape = (r.get("shape_attributes") or {}) if isinstance(r, dict) else {}
            where = f"image '{image}': region #{k} ({shape.get('name', '?')})"
            if shape.get("name") == "rect":
                coords = [shape.get(f) for f in ("x", "y", "width", "height")]
            elif shape.get("name") == "point":
                coords = [shape.get("cx"), shape.get("cy")]
            else:
                continue  # pointers or other shapes in a template project are not part of the template
            regions.append((where, shape["name"], coords, r.get("region_attributes") or {}))
        yield image, entry.get("file_attributes") or {}, regions


def _via3_entries(path: Path, data: dict) -> Iterable[tuple[str, dict, list]]:
    names = {str(k): str(a.get("aname", k)) for k, a in (data.get("attribute") or {}).items()}
    files = {str(k): f for k, f in data["file"].items()}
    view_image = {str(v): files[str(view["fid_list"][0])]["fname"] for v, view in data["view"].items()}
    entries: dict[str, tuple[dict, list]] = {v: ({}, []) for v in view_image}
    for mid, m in data["metadata"].items():
        vid = str(m.get("vid"))
        if vid not in entries:
            raise DatasetError(f"{path}: metadata {mid!r}: view {vid!r} is not in 'view'")
        attributes = {names.get(str(k), str(k)): v for k, v in (m.get("av") or {}).items()}
        xy = m.get("xy") or []
        if not xy:
            entries[vid][0].update(attributes)
        elif xy[0] in _VIA3_SHAPES:
            shape = _VIA3_SHAPES[xy[0]]
            entries[vid][1].append((f"image '{view_image[vid]}': metadata {mid!r} ({shape})", shape, list(xy[1:]),
                                    attributes))
    for vid, image in view_image.items():
        yield image, *entries[vid]


def _number(value: Any, ctx: str, field: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not np.isfinite(number):
        raise DatasetError(f"{ctx}: field '{field}' must be a finite number, got {value!r}")
    return number


def _template(path: Path, image: str, file_attributes: Mapping, regions: list) -> Template:
    """Assemble one template: give each scale point to the smallest box containing it, group by dial."""
    boxes: list[Box] = []
    points: list[tuple[str, Point, float, str]] = []
    for where, shape, coords, attributes in regions:
        ctx = f"{path}: {where}"
        if shape == "rect":
            if len(coords) != 4:
                raise DatasetError(f"{ctx}: a meter box needs x, y, width, height")
            x, y, w, h = (_number(c, ctx, f) for c, f in zip(coords, ("x", "y", "width", "height")))
            if w <= 0 or h <= 0:
                raise DatasetError(f"{ctx}: meter box has zero or negative size ({w} x {h})")
            boxes.append((x, y, w, h))
        else:
            if len(coords) != 2:
                raise DatasetError(f"{ctx}: a scale point needs cx, cy")
            if VALUE_ATTRIBUTE not in attributes:
                raise DatasetError(f"{ctx}: a scale point needs region attribute '{VALUE_ATTRIBUTE}'")
            xy = (_number(coords[0], ctx, "cx"), _number(coords[1], ctx, "cy"))
            points.append((ctx, xy, _number(attributes[VALUE_ATTRIBUTE], ctx, VALUE_ATTRIBUTE),
                           str(attributes.get(DIAL_ATTRIBUTE, "")).strip()))
    name = str(file_attributes.get(TYPE_ATTRIBUTE, "")).strip() or Path(image).stem
    if not boxes:
        raise DatasetError(f"{path}: image '{image}': template '{name}' has no meter box (rect region)")
    dials: list[dict[str, list[tuple[Point, float]]]] = [{} for _ in boxes]
    for ctx, xy, value, dial in points:
        inside = [i for i, (x, y, w, h) in enumerate(boxes) if x <= xy[0] <= x + w and y <= xy[1] <= y + h]
        if not inside:
            raise DatasetError(f"{ctx}: scale point ({xy[0]:g}, {xy[1]:g}) lies in no meter box")
        owner = min(inside, key=lambda i: boxes[i][2] * boxes[i][3])
        dials[owner].setdefault(dial, []).append((xy, value))
    meters = []
    for k, (box, by_dial) in enumerate(zip(boxes, dials)):
        if not by_dial:
            raise DatasetError(f"{path}: image '{image}': meter box #{k} of template '{name}' has no scale points")
        scales = []
        for dial, labelled in sorted(by_dial.items()):
            try:
                scales.append(Scale.from_unordered([p for p, _ in labelled], [v for _, v in labelled], dial))
            except ValueError as e:
                raise DatasetError(f"{path}: image '{image}': meter box #{k}, dial {dial!r}: {e}") from None
        meters.append(TemplateMeter(box, tuple(scales)))
    image_path = (path.parent / image).resolve()
    if path.parent.resolve() not in image_path.parents:
        raise DatasetError(f"{path}: image '{image}' escapes the template folder")
    return Template(name=name, image_path=image_path, meters=tuple(meters))
