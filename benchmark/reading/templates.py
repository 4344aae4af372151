"""Templates: VIA 2 / VIA 3 projects of frontal meter images labelled with meter boxes and scale points.

`load_templates` reads a project (or a folder of them) into `Template`s by name; its docstring gives the
labelling convention. A dataset keeps its templates in `ROOT/templates` (`TEMPLATES_DIR`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import cv2
import numpy as np

from benchmark.reading.coordinates import Box, Point
from benchmark.reading.fields import _number, _text, _typed
from benchmark.reading.scale import Scale, first_reversal
from pointer10k.groundtruth import DatasetError, read_json
from pointer10k.via import KEYPOINT_ATTRIBUTE, KEYPOINT_ROLES


TEMPLATES_DIR = "templates"
VALUE_ATTRIBUTE = "value"      # region attribute of a scale point: its scale value
DIAL_ATTRIBUTE = "dial"        # optional region attribute grouping the scale points of one dial
TYPE_ATTRIBUTE = "meter_type"  # file attribute naming the template (else the image's file stem)
_VIA2_COORDS = {"rect": ("x", "y", "width", "height"), "point": ("cx", "cy")}
_VIA3_SHAPES = {1: "point", 2: "rect", 3: "circle", 4: "ellipse", 5: "line", 6: "polyline", 7: "polygon",
                8: "extreme_rect", 9: "extreme_circle"}  # via3 `_VIA_RSHAPE`
# A scale point may sit a little outside its meter's box (a scale running past the plate's edge, a
# click beside the border): up to this fraction of the box's larger side it still belongs to it.
POINT_BOX_TOLERANCE = 0.1

log = logging.getLogger(__name__)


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
    are scale points (a point whose `keypoint` attribute says tip or tail is a pointer, and skipped),
    each belonging to the smallest box that contains it (else the box it lies just
    outside of, within POINT_BOX_TOLERANCE of the box size) and grouped into dials by
    an optional `dial` region attribute; the file attribute `meter_type` names the template (else the
    image's file stem). Image paths are relative to the project file's folder, and the image must exist.
    A field of the wrong JSON type, a number that is not finite, a lone surrogate in a name, two scale
    points of one dial with one value or a `value`/`dial` on another shape is a DatasetError naming the
    file, the image, the region and the field.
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
        _check_version(path, data.get("_via_data_format_version"), 2)
        entries = list(_via2_entries(path, data["_via_img_metadata"]))
    elif isinstance(data, dict) and {"file", "view", "metadata"} <= data.keys():
        project = _typed(data.get("project", {}), dict, str(path), "project")
        _check_version(path, project.get("data_format_version"), 3)
        entries = list(_via3_entries(path, data))
    elif isinstance(data, dict) and data and all(isinstance(v, dict) and "filename" in v for v in data.values()):
        entries = list(_via2_entries(path, data))
    else:
        raise DatasetError(f"{path}: not a VIA 2 or VIA 3 project")
    if not entries:
        raise DatasetError(f"{path}: the VIA project holds no images")
    return [_template(path, *entry) for entry in entries]


def _check_version(path: Path, version: Any, major: int) -> None:
    """A DatasetError unless the project's data format `version` (where given) is `major`.x."""
    if version is not None and str(version).split(".")[0].strip() != str(major):
        raise DatasetError(f"{path}: unknown VIA version {version!r}: templates are VIA 2.x or VIA 3.x projects")


def _via2_entries(path: Path, metadata: Any) -> Iterable[tuple[str, dict, list]]:
    """(image, file attributes, regions) per image of a VIA 2 `_via_img_metadata` (or export) object."""
    if not isinstance(metadata, dict):
        raise DatasetError(f"{path}: '_via_img_metadata' must be an object keyed by filename+size")
    for key, entry in metadata.items():
        if not isinstance(entry, dict) or not isinstance(entry.get("filename"), str):
            raise DatasetError(f"{path}: entry {key!r}: field 'filename' is missing")
        image = _text(entry["filename"], f"{path}: entry {key!r}", "filename")
        ctx = f"{path}: image '{image}'"
        regions = []
        for k, r in enumerate(_typed(entry.get("regions", []), list, ctx, "regions")):
            here = f"{ctx}: region #{k}"
            r = _typed(r, dict, here)
            if "shape_attributes" not in r:
                raise DatasetError(f"{here}: field 'shape_attributes' is missing")
            shape = _typed(r["shape_attributes"], dict, here, "shape_attributes")
            attributes = _typed(r.get("region_attributes", {}), dict, here, "region_attributes")
            name = _text(shape.get("name"), here, "name")
            coords = [shape.get(f) for f in _VIA2_COORDS.get(name, ())]
            regions.append((f"region #{k} ({name})", name, coords, attributes))
        yield image, _typed(entry.get("file_attributes", {}), dict, ctx, "file_attributes"), regions


def _via3_entries(path: Path, data: dict) -> Iterable[tuple[str, dict, list]]:
    """(image, file attributes, regions) per view of a VIA 3 project."""
    names = {}
    for aid, a in _typed(data.get("attribute", {}), dict, str(path), "attribute").items():
        names[str(aid)] = _text(_typed(a, dict, f"{path}: attribute {aid!r}").get("aname", str(aid)),
                                f"{path}: attribute {aid!r}", "aname")
    files = _typed(data["file"], dict, str(path), "file")
    view_image: dict[str, str] = {}
    for vid, view in _typed(data["view"], dict, str(path), "view").items():
        ctx = f"{path}: view {vid!r}"
        fids = _typed(_typed(view, dict, ctx).get("fid_list"), list, ctx, "fid_list")
        if len(fids) != 1:
            raise DatasetError(f"{ctx} shows {len(fids)} files; a template view shows one image")
        file = files.get(str(fids[0]))
        if not isinstance(file, dict):
            raise DatasetError(f"{ctx}: file {str(fids[0])!r} is not in 'file'")
        view_image[str(vid)] = _text(file.get("fname"), f"{path}: file {str(fids[0])!r}", "fname")
    entries: dict[str, tuple[dict, list]] = {v: ({}, []) for v in view_image}
    for mid, m in _typed(data["metadata"], dict, str(path), "metadata").items():
        ctx = f"{path}: metadata {mid!r}"
        m = _typed(m, dict, ctx)
        vid = str(m.get("vid"))
        if vid not in entries:
            raise DatasetError(f"{ctx}: view {vid!r} is not in 'view'")
        ctx = f"{path}: image '{view_image[vid]}': metadata {mid!r}"
        if m.get("z"):
            raise DatasetError(f"{ctx}: temporal (video/audio) annotations are not supported")
        attributes = {names.get(str(k), str(k)): v for k, v in _typed(m.get("av", {}), dict, ctx, "av").items()}
        xy = _typed(m.get("xy", []), list, ctx, "xy")
        if not xy:
            entries[vid][0].update(attributes)
            continue
        code = _number(xy[0], ctx, "xy[0]")
        if not code.is_integer():
            raise DatasetError(f"{ctx}: field 'xy[0]' (the shape code) must be an integer, got {xy[0]!r}")
        shape = _VIA3_SHAPES.get(int(code), f"shape code {int(code)}")
        entries[vid][1].append((f"metadata {mid!r} ({shape})", shape, xy[1:], attributes))
    for vid, image in view_image.items():
        yield image, *entries[vid]


def _label(value: Any, ctx: str, field: str) -> str:
    """An attribute's text, stripped; an integer reads as its digits, another JSON type is a DatasetError."""
    if isinstance(value, int) and not isinstance(value, bool):
        value = str(value)
    return _text(value, ctx, field).strip()


def _box_gap(box: Box, point: Point) -> float:
    """Distance from `point` to `box` (0 inside)."""
    x, y, w, h = box
    return float(np.hypot(max(x - point[0], 0.0, point[0] - x - w), max(y - point[1], 0.0, point[1] - y - h)))


def _dial_order(name: str) -> tuple:
    """Dials named 0, 1, 2 … in numeric order (Pointer-Synth's dial indices), other names after, by name."""
    return (0, int(name), "") if name.isdecimal() else (1, 0, name)


def _template(path: Path, image: str, file_attributes: Mapping, regions: list) -> Template:
    """Assemble one template: give each scale point to the smallest box containing it, group by dial."""
    boxes: list[Box] = []
    points: list[tuple[str, Point, float, str]] = []
    for where, shape, coords, attributes in regions:
        ctx = f"{path}: image '{image}': {where}"
        for attribute in (VALUE_ATTRIBUTE, DIAL_ATTRIBUTE):  # on a box or a pointer: a mislabelled scale point
            if shape != "point" and _label(attributes.get(attribute, ""), ctx, attribute):
                raise DatasetError(f"{ctx}: region attribute '{attribute}' belongs to a scale point (a point region)")
        if shape == "rect":
            if len(coords) != 4:
                raise DatasetError(f"{ctx}: a meter box needs x, y, width, height")
            x, y, w, h = (_number(c, ctx, f) for c, f in zip(coords, ("x", "y", "width", "height")))
            if w <= 0 or h <= 0:
                raise DatasetError(f"{ctx}: meter box has zero or negative size ({w} x {h})")
            boxes.append((x, y, w, h))
        elif shape == "point":
            if _is_pointer_keypoint(attributes, ctx):
                continue  # a pointer labelled as tip/tail points (DESIGN §3) in the template's image
            if len(coords) != 2:
                raise DatasetError(f"{ctx}: a scale point needs cx, cy")
            if VALUE_ATTRIBUTE not in attributes:
                raise DatasetError(f"{ctx}: a scale point needs region attribute '{VALUE_ATTRIBUTE}'")
            xy = (_number(coords[0], ctx, "cx"), _number(coords[1], ctx, "cy"))
            points.append((where, xy, _number(attributes[VALUE_ATTRIBUTE], ctx, VALUE_ATTRIBUTE),
                           _label(attributes.get(DIAL_ATTRIBUTE, ""), ctx, DIAL_ATTRIBUTE)))
        # Pointers and other shapes are not part of the template.
    ctx = f"{path}: image '{image}'"
    name = _label(file_attributes.get(TYPE_ATTRIBUTE, ""), ctx, TYPE_ATTRIBUTE) or Path(image).stem
    if not boxes:
        raise DatasetError(f"{ctx}: template '{name}' has no meter box (rect region)")
    dials: list[dict[str, list[tuple[str, Point, float]]]] = [{} for _ in boxes]
    for where, xy, value, dial in points:
        inside = [i for i, b in enumerate(boxes) if _box_gap(b, xy) <= POINT_BOX_TOLERANCE * max(b[2], b[3])]
        if not inside:
            raise DatasetError(f"{ctx}: {where}: scale point ({xy[0]:g}, {xy[1]:g}) lies in no meter box")
        owner = min(inside, key=lambda i: (_box_gap(boxes[i], xy) > 0, boxes[i][2] * boxes[i][3]))
        dials[owner].setdefault(dial, []).append((where, xy, value))
    meters = []
    for k, (box, by_dial) in enumerate(zip(boxes, dials)):
        if not by_dial:
            raise DatasetError(f"{ctx}: meter box #{k} of template '{name}' has no scale points")
        scales = []
        for dial, labelled in sorted(by_dial.items(), key=lambda kv: _dial_order(kv[0])):
            here = f"{ctx}: meter box #{k}, dial {dial!r}"
            _distinct_values(labelled, here)
            try:
                scale = Scale.from_unordered([p for _, p, _ in labelled], [v for _, _, v in labelled], dial)
            except ValueError as e:
                raise DatasetError(f"{here}: {e}") from None
            _check_scale_path(scale, {v: where for where, _, v in labelled}, here)
            scales.append(scale)
        meters.append(TemplateMeter(box, tuple(scales)))
    image_path = (path.parent / image).resolve()
    if path.parent.resolve() not in image_path.parents:
        raise DatasetError(f"{ctx} escapes the template folder")
    if not image_path.is_file():
        raise DatasetError(f"{ctx}: template image {image_path} not found")
    return Template(name=name, image_path=image_path, meters=tuple(meters))


def _check_scale_path(scale: Scale, regions: Mapping[float, str], here: str) -> None:
    """Refuse a scale that turns back on itself in value order (two end values swapped, which the crossing test
    of `Scale` cannot see), and warn of a full circle labelled without its closing point."""
    turn = first_reversal(scale.points)
    if turn is not None:
        value = scale.values[turn]
        raise DatasetError(f"{here}: {regions[value]}: in value order the scale turns back on itself at {value:g} "
                           f"(from {scale.values[turn - 1]:g}, on to {scale.values[turn + 1]:g}): a point's value is "
                           "probably mislabelled (two end values swapped?)")
    steps = np.hypot(*np.diff(scale.points, axis=0).T)
    gap = float(np.hypot(*(scale.points[-1] - scale.points[0])))
    if not scale.closed and len(steps) >= 3 and gap <= 1.5 * float(np.median(steps)):
        log.warning("%s: the scale's ends (%g and %g) lie a step apart, as on a full-circle dial: label its start "
                    "once more with the end value (%g … %g, the last point on the first) so that readings wrap "
                    "around; as labelled, it is an open scale of span %g", here, scale.values[0], scale.values[-1],
                    scale.values[0], scale.values[-1] + (scale.values[-1] - scale.values[-2]),
                    scale.span)


def _is_pointer_keypoint(attributes: Mapping, ctx: str) -> bool:
    """Whether a point region is a pointer's tip or tail (region attribute `keypoint`) and carries no scale
    value; a point that claims both is a DatasetError, since it cannot be both."""
    role = _label(attributes.get(KEYPOINT_ATTRIBUTE, ""), ctx, KEYPOINT_ATTRIBUTE).lower()
    if role not in KEYPOINT_ROLES:
        return False
    value = attributes.get(VALUE_ATTRIBUTE)
    if value is not None and str(value).strip():
        raise DatasetError(f"{ctx}: a point region with region attribute '{KEYPOINT_ATTRIBUTE}' = {role} "
                           f"is a pointer's {role}, not a scale point: it cannot also have '{VALUE_ATTRIBUTE}'")
    return True


def _distinct_values(labelled: Sequence[tuple[str, Point, float]], ctx: str) -> None:
    """A DatasetError naming both regions where two scale points of one dial carry the same value."""
    first: dict[float, str] = {}
    for where, _, value in labelled:
        if value in first:
            raise DatasetError(f"{ctx}: {first[value]} and {where} both have value {value:g}")
        first[value] = where
