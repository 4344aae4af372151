"""VGG Image Annotator files → labelled images (DESIGN §3).

Reads VIA 2 project files (`_via_img_metadata`), VIA 2 plain annotation exports (entries keyed by
filename+size) and VIA 3 project files. A meter is a rectangle; a pointer is a polyline, polygon or
line whose first point is the tip and last point the tail, or a pair of `point` regions with region
attributes `keypoint` (`tip`/`tail`) and `pointer` (an id shared by the two). Each pointer belongs
to the smallest meter box containing its tip. VIA coordinates are read as continuous image
coordinates (VIA's canvas origin is the image's top-left corner), so no half-pixel shift is applied.
Every problem raises `ViaError` naming the file, the image and the region: a field of the wrong JSON
type, an attribute value that is not text, a number or (checkboxes) an object, a non-integer VIA 3
shape code and a string that cannot be written as UTF-8 (a lone surrogate such as "\\udcff") included.
Image sizes are not known here: `coco.to_records` checks tips and tails against the image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from .groundtruth import DatasetError, inside_folder, json_kind, read_json, utf8_text

Point = tuple[float, float]
Box = tuple[float, float, float, float]

KEYPOINT_ATTRIBUTE = "keypoint"
POINTER_ATTRIBUTE = "pointer"
KEYPOINT_ROLES = ("tip", "tail")

# VIA 3 spatial shape codes (via3 `_VIA_RSHAPE`).
VIA3_SHAPES = {1: "point", 2: "rect", 3: "circle", 4: "ellipse", 5: "line", 6: "polyline", 7: "polygon",
               8: "extreme_rect", 9: "extreme_circle"}
POINTER_SHAPES = ("polyline", "polygon", "line")
VIA3_CHECKBOX = 2  # attribute type code

HARD_ATTRIBUTE = "hard"  # the file attribute that marks an image of a hard meter type
_TRUE = {"true", "1", "yes", "y", "hard"}
_FALSE = {"false", "0", "no", "n", ""}


class ViaError(DatasetError):
    """A VIA file that cannot be converted; the message names the file, image and region."""


@dataclass(frozen=True)
class LabelledPointer:
    tip: Point
    tail: Point
    region: str  # where it came from, for messages: "region #3 (polyline)"


@dataclass(frozen=True)
class LabelledMeter:
    bbox: Box
    pointers: tuple[LabelledPointer, ...]
    region: str


@dataclass(frozen=True)
class LabelledImage:
    """One image of a VIA file: its meters with their pointers and the file attributes."""

    file_name: str
    meters: tuple[LabelledMeter, ...]
    meter_type: str | None
    hard: bool
    source: str | None
    origin: str  # the VIA file it was read from

    @property
    def pointers(self) -> tuple[LabelledPointer, ...]:
        return tuple(p for m in self.meters for p in m.pointers)


@dataclass(frozen=True)
class _Region:
    where: str
    shape: str
    points: tuple[Point, ...]  # rect: (x, y), (w, h)
    attributes: Mapping[str, str]


def load(path: str | Path) -> list[LabelledImage]:
    """Read one VIA file (any supported version) into labelled images, in file order."""
    path = Path(path)
    if path.is_dir():
        raise ViaError(f"{path}: is a folder, expected a VIA JSON file")
    try:
        data = read_json(path)
    except OSError as e:  # unreadable (permissions, I/O); read_json already reports missing and malformed files
        raise ViaError(f"{path}: cannot read: {e.strerror or e}") from None
    origin = str(path)
    if isinstance(data, dict) and "_via_img_metadata" in data:
        _check_version(origin, data.get("_via_data_format_version"), 2)
        return _load_via2(origin, data["_via_img_metadata"], data.get("_via_attributes", {}))
    if isinstance(data, dict) and {"project", "file", "view", "metadata"} <= data.keys():
        project = data["project"] if isinstance(data["project"], dict) else {}
        _check_version(origin, project.get("data_format_version"), 3)
        return _load_via3(origin, data)
    if isinstance(data, dict) and data and all(
        isinstance(v, dict) and "filename" in v and "regions" in v for v in data.values()
    ):
        return _load_via2(origin, data, {})
    raise ViaError(
        f"{origin}: unknown VIA format: expected a VIA 2 project ('_via_img_metadata'), a VIA 2 annotation "
        "export (entries keyed by filename+size with 'filename' and 'regions') or a VIA 3 project "
        "('project', 'file', 'view', 'metadata')"
    )


def load_many(paths: Iterable[str | Path]) -> list[LabelledImage]:
    """Read several VIA files; an image labelled twice (in one file or across files) is an error."""
    seen: dict[str, str] = {}
    images: list[LabelledImage] = []
    for path in paths:
        for image in load(path):
            if image.file_name in seen:
                raise ViaError(f"{image.origin}: image '{image.file_name}' is labelled twice "
                               f"(also in {seen[image.file_name]})")
            seen[image.file_name] = image.origin
            images.append(image)
    return images


def _check_version(origin: str, version: Any, major: int) -> None:
    if version is None:
        return
    head = str(version).split(".")[0].strip()
    if head != str(major):
        raise ViaError(f"{origin}: unknown VIA version {version!r}: this reader supports VIA 2.x and VIA 3.x files")


# VIA 2 --------------------------------------------------------------------------------------------

def _load_via2(origin: str, metadata: Any, attributes: Any) -> list[LabelledImage]:
    if not isinstance(metadata, dict):
        raise ViaError(f"{origin}: '_via_img_metadata' must be an object keyed by filename+size")
    options = _via2_options(origin, attributes)
    images = []
    for key, entry in metadata.items():
        if not isinstance(entry, dict) or not isinstance(entry.get("filename"), str):
            raise ViaError(f"{origin}: entry {key!r}: field 'filename' is missing")
        image = utf8_text(entry["filename"], f"{origin}: entry {key!r}: field 'filename'", ViaError)
        regions_raw = entry.get("regions", [])
        if isinstance(regions_raw, dict):  # VIA 1.x style: regions keyed "0", "1", …
            regions_raw = [regions_raw[k] for k in sorted(regions_raw, key=_int_or_str)]
        if not isinstance(regions_raw, list):
            raise ViaError(f"{origin}: image '{image}': field 'regions' must be a list")
        regions = [_via2_region(origin, image, i, r, options.get("region", {})) for i, r in enumerate(regions_raw)]
        file_attributes = _attributes(entry.get("file_attributes", {}), options.get("file", {}),
                                      f"{origin}: image '{image}'", "file")
        images.append(_assemble(origin, image, regions, file_attributes))
    return images


def _via2_options(origin: str, attributes: Any) -> dict[str, dict[str, dict[str, str]]]:
    """{'region'|'file': {attribute name: {option id: description}}} from `_via_attributes`."""
    if not isinstance(attributes, dict):
        raise ViaError(f"{origin}: field '_via_attributes' must be an object, got {json_kind(attributes)}")
    out: dict[str, dict[str, dict[str, str]]] = {}
    for level in ("region", "file"):
        specs = attributes.get(level, {})
        if not isinstance(specs, dict):
            raise ViaError(f"{origin}: field '_via_attributes.{level}' must be an object keyed by attribute name, "
                           f"got {json_kind(specs)}")
        for name, spec in specs.items():
            ctx = f"{origin}: _via_attributes: {level} attribute '{name}'"
            if not isinstance(spec, dict):
                raise ViaError(f"{ctx}: must be an object, got {json_kind(spec)}")
            out.setdefault(level, {})[name] = _options(spec, ctx)
    return out


def _via2_region(origin: str, image: str, index: int, region: Any, options: Mapping[str, Mapping[str, str]]) -> _Region:
    where = f"region #{index}"
    if not isinstance(region, dict) or not isinstance(region.get("shape_attributes"), dict):
        raise ViaError(f"{origin}: image '{image}': {where}: field 'shape_attributes' is missing")
    shape_attributes = region["shape_attributes"]
    shape = str(shape_attributes.get("name", "?"))
    where = f"region #{index} ({shape})"
    ctx = f"{origin}: image '{image}': {where}"
    if shape == "rect":
        x, y, w, h = (_number(shape_attributes.get(k), ctx, k) for k in ("x", "y", "width", "height"))
        points: tuple[Point, ...] = ((x, y), (w, h))
    elif shape == "point":
        points = ((_number(shape_attributes.get("cx"), ctx, "cx"), _number(shape_attributes.get("cy"), ctx, "cy")),)
    elif shape in ("polyline", "polygon"):
        xs, ys = shape_attributes.get("all_points_x"), shape_attributes.get("all_points_y")
        if not isinstance(xs, list) or not isinstance(ys, list) or len(xs) != len(ys):
            raise ViaError(f"{ctx}: fields 'all_points_x' and 'all_points_y' must be lists of equal length")
        points = tuple((_number(px, ctx, "all_points_x"), _number(py, ctx, "all_points_y")) for px, py in zip(xs, ys))
    else:
        points = ()
    return _Region(where, shape, points, _attributes(region.get("region_attributes", {}), options, ctx, "region"))


# VIA 3 --------------------------------------------------------------------------------------------

def _load_via3(origin: str, data: dict) -> list[LabelledImage]:
    try:
        attributes = {str(aid): a for aid, a in data["attribute"].items()} if data.get("attribute") else {}
        files = {str(fid): f for fid, f in data["file"].items()}
        views = {str(vid): v for vid, v in data["view"].items()}
        metadata = data["metadata"]
        metadata_items = list(metadata.items())
    except (AttributeError, TypeError, KeyError) as e:
        raise ViaError(f"{origin}: malformed VIA 3 project: 'attribute', 'file', 'view' and 'metadata' "
                       f"must be objects ({e})") from None
    for aid, a in attributes.items():
        if not isinstance(a, dict):
            raise ViaError(f"{origin}: attribute {aid!r} must be an object, got {json_kind(a)}")
    names = {aid: str(a.get("aname", aid)) for aid, a in attributes.items()}
    options = {aid: _options(a, f"{origin}: attribute {aid!r}") for aid, a in attributes.items()}
    checkbox = {aid: a.get("type") == VIA3_CHECKBOX for aid, a in attributes.items()}

    view_file: dict[str, str] = {}
    for vid, view in views.items():
        if not isinstance(view, dict) or not isinstance(view.get("fid_list", []), list):
            raise ViaError(f"{origin}: view {vid!r} must be an object with a list 'fid_list' of file ids")
        fids = [str(f) for f in view.get("fid_list", [])]
        if len(fids) != 1:
            raise ViaError(f"{origin}: view {vid!r} shows {len(fids)} files; only one image per view is supported")
        if not isinstance(files.get(fids[0]), dict) or not isinstance(files[fids[0]].get("fname"), str):
            raise ViaError(f"{origin}: view {vid!r}: file {fids[0]!r} is not in 'file' or has no 'fname'")
        view_file[vid] = utf8_text(files[fids[0]]["fname"], f"{origin}: file {fids[0]!r}: field 'fname'", ViaError)

    regions: dict[str, list[_Region]] = {vid: [] for vid in view_file}
    file_attributes: dict[str, dict[str, str]] = {vid: {} for vid in view_file}
    for mid, m in metadata_items:
        vid = str(m.get("vid")) if isinstance(m, dict) else None
        if vid not in view_file:
            raise ViaError(f"{origin}: metadata {mid!r}: view {vid!r} is not in 'view'")
        image = view_file[vid]
        ctx = f"{origin}: image '{image}': metadata {mid!r}"
        if m.get("z"):
            raise ViaError(f"{ctx}: temporal (video/audio) annotations are not supported")
        if not isinstance(m.get("av") or {}, dict):
            raise ViaError(f"{ctx}: field 'av' must be an object of attribute values")
        av: dict[str, str] = {}
        for k, v in (m.get("av") or {}).items():
            name = names.get(str(k), str(k))
            read = _flag_value if name == HARD_ATTRIBUTE else _value
            av[name] = read(v, options.get(str(k), {}), f"{ctx}: attribute '{name}'", checkbox.get(str(k), False))
        xy = m.get("xy", [])  # VIA writes [] for file-level metadata; null is not a list either
        if not isinstance(xy, list):
            raise ViaError(f"{ctx}: field 'xy' must be a list: [shape code, coordinates…]")
        if not xy:  # no spatial extent: file-level attributes
            file_attributes[vid].update(av)
            continue
        code = _number(xy[0], ctx, "xy[0]")
        if not code.is_integer():
            raise ViaError(f"{ctx}: field 'xy[0]' (the shape code) must be an integer, got {xy[0]!r}")
        shape = VIA3_SHAPES.get(int(code), f"shape code {xy[0]}")
        ctx = f"{origin}: image '{image}': metadata {mid!r} ({shape})"
        coords = [_number(v, ctx, "xy") for v in xy[1:]]
        if shape == "rect":
            if len(coords) != 4:
                raise ViaError(f"{ctx}: a rectangle needs xy = [2, x, y, w, h]")
        elif shape == "point":
            if len(coords) != 2:
                raise ViaError(f"{ctx}: a point needs xy = [1, x, y]")
        elif shape in POINTER_SHAPES and len(coords) % 2:
            raise ViaError(f"{ctx}: field 'xy' must hold x, y pairs after the shape code")
        points = tuple(zip(coords[0::2], coords[1::2]))
        regions[vid].append(_Region(f"metadata {mid!r} ({shape})", shape, points, av))

    return [_assemble(origin, view_file[vid], regions[vid], file_attributes[vid]) for vid in view_file]


# shared -------------------------------------------------------------------------------------------

def _assemble(origin: str, image: str, regions: list[_Region], file_attributes: Mapping[str, str]) -> LabelledImage:
    """Validate one image's regions and give each pointer to the smallest meter box containing its tip."""
    file_name = _safe_name(origin, image)
    ctx = f"{origin}: image '{image}'"
    boxes: list[tuple[Box, str]] = []
    pointers: list[tuple[int, LabelledPointer]] = []  # (index of its first region, pointer): ids follow the file
    pairs: dict[str, dict[str, list[tuple[Point, str]]]] = {}
    first_region: dict[str, int] = {}
    for k, r in enumerate(regions):
        here = f"{ctx}: {r.where}"
        if r.shape == "rect":
            (x, y), (w, h) = r.points
            if w <= 0 or h <= 0:
                raise ViaError(f"{here}: meter box has zero or negative size ({w} x {h})")
            boxes.append(((x, y, w, h), r.where))
        elif r.shape in POINTER_SHAPES:
            points = list(r.points)
            if r.shape == "polygon" and len(points) > 2 and points[-1] == points[0]:
                points.pop()  # a closed polygon repeats its first point; the tail is the last distinct one
            if len(points) < 2:
                raise ViaError(f"{here}: a pointer needs at least 2 points (tip first, tail last), got {len(points)}")
            pointers.append((k, _pointer(points[0], points[-1], r.where, here)))
        elif r.shape == "point":
            role = r.attributes.get(KEYPOINT_ATTRIBUTE, "").strip().lower()
            if role not in KEYPOINT_ROLES:
                raise ViaError(f"{here}: a point region needs region attribute '{KEYPOINT_ATTRIBUTE}' = tip or tail "
                               f"(got {r.attributes.get(KEYPOINT_ATTRIBUTE)!r})")
            pid = r.attributes.get(POINTER_ATTRIBUTE, "").strip()
            if not pid:
                raise ViaError(f"{here}: a point region needs region attribute '{POINTER_ATTRIBUTE}' "
                               "(an id shared by the tip and the tail of one pointer)")
            pairs.setdefault(pid, {"tip": [], "tail": []})[role].append((r.points[0], r.where))
            first_region.setdefault(pid, k)
        else:
            raise ViaError(f"{here}: unsupported shape '{r.shape}': a meter is a rect, a pointer a polyline, "
                           "polygon, line or a tip/tail pair of points")
    for pid, roles in pairs.items():
        if len(roles["tip"]) != 1 or len(roles["tail"]) != 1:
            found = ", ".join(w for role in KEYPOINT_ROLES for _, w in roles[role])
            raise ViaError(f"{ctx}: pointer '{pid}' ({found}) needs exactly one tip and one tail point, "
                           f"got {len(roles['tip'])} tip and {len(roles['tail'])} tail")
        (tip, tip_where), (tail, tail_where) = roles["tip"][0], roles["tail"][0]
        where = f"pointer '{pid}' ({tip_where}, {tail_where})"
        pointers.append((first_region[pid], _pointer(tip, tail, where, f"{ctx}: {where}")))

    if pointers and not boxes:
        raise ViaError(f"{ctx}: image has {len(pointers)} pointer(s) but no meter box (rect region)")
    owned: list[list[LabelledPointer]] = [[] for _ in boxes]
    for _, p in sorted(pointers, key=lambda kp: kp[0]):
        inside = [i for i, (b, _) in enumerate(boxes)
                  if b[0] <= p.tip[0] <= b[0] + b[2] and b[1] <= p.tip[1] <= b[1] + b[3]]
        if not inside:
            raise ViaError(f"{ctx}: {p.region}: tip at ({p.tip[0]:g}, {p.tip[1]:g}) lies in no meter box")
        owned[min(inside, key=lambda i: boxes[i][0][2] * boxes[i][0][3])].append(p)
    meters = tuple(LabelledMeter(b, tuple(ps), where) for (b, where), ps in zip(boxes, owned))

    return LabelledImage(
        file_name=file_name, meters=meters,
        meter_type=file_attributes.get("meter_type", "").strip() or None,
        hard=_flag(file_attributes.get(HARD_ATTRIBUTE, ""), f"{ctx}: file attribute '{HARD_ATTRIBUTE}'"),
        source=file_attributes.get("source", "").strip() or None,
        origin=origin,
    )


def _pointer(tip: Point, tail: Point, where: str, ctx: str) -> LabelledPointer:
    if math.hypot(tip[0] - tail[0], tip[1] - tail[1]) == 0.0:
        raise ViaError(f"{ctx}: zero-length pointer: tip and tail are both at ({tip[0]:g}, {tip[1]:g})")
    return LabelledPointer(tip=tip, tail=tail, region=where)


def _safe_name(origin: str, name: str) -> str:
    """The file name as a relative POSIX path inside the image folder; escaping it is an error."""
    norm = inside_folder(name)
    if norm is None:
        raise ViaError(f"{origin}: image '{name}': file name escapes the image folder "
                       "(it must be a relative path inside --images)")
    return norm


def _number(value: Any, ctx: str, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ViaError(f"{ctx}: field '{field}' must be a number, got {value!r}")
    try:
        number = float(value)
    except ValueError:
        raise ViaError(f"{ctx}: field '{field}' must be a number, got {value!r}") from None
    except OverflowError:  # an integer beyond the float range, e.g. 10**400
        raise ViaError(f"{ctx}: field '{field}' must be finite, got an integer of {len(str(value))} digits") from None
    if not math.isfinite(number):
        raise ViaError(f"{ctx}: field '{field}' must be finite, got {value!r}")
    return number


def _value(value: Any, options: Mapping[str, str], ctx: str, checkbox: bool = False) -> str:
    """An attribute value as text, option ids mapped to their labels; `ctx` names the attribute.

    VIA stores option ids for radio/dropdown attributes, `{id: true}` (VIA 2) or "id,id" (VIA 3) for
    checkboxes; checked options are joined with commas. A number is read as its text; a list (or any
    other JSON type) is an error.
    """
    if isinstance(value, dict):
        return utf8_text(",".join(_resolve(str(k), options) for k, v in value.items() if v), ctx, ViaError)
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is not None and not isinstance(value, (str, int, float)):
        raise ViaError(f"{ctx}: must be text, a number or (checkbox) an object, got {json_kind(value)}")
    text = "" if value is None else str(value)
    if checkbox:
        return utf8_text(",".join(_resolve(part, options) for part in text.split(",") if part), ctx, ViaError)
    return utf8_text(_resolve(text, options), ctx, ViaError)


def _resolve(value: str, options: Mapping[str, str]) -> str:
    """Map one stored option id to its label; a value already naming a keypoint role is kept as it is,
    so `{"tip": "Tip of the pointer"}` still reads as tip."""
    if value.strip().lower() in KEYPOINT_ROLES or value not in options or not options[value].strip():
        return value
    return options[value]


def _flag_value(value: Any, options: Mapping[str, str], ctx: str, checkbox: bool = False) -> str:
    """The `hard` flag's stored value as text for `_flag`: an option id that is itself a flag word is
    kept (VIA 2 ids are the labeller's words, its labels free descriptions), else a label that is one;
    a ticked checkbox option that names neither reads as true."""
    ticks = isinstance(value, dict) or checkbox
    if isinstance(value, dict):
        stored = [str(k) for k, v in value.items() if v]
    else:
        text = _value(value, {}, ctx)  # bool, number or text; another JSON type is an error
        stored = [part for part in text.split(",") if part] if checkbox else [text]

    def word(option: str) -> str:
        if option.strip().lower() in _TRUE | _FALSE:
            return option
        label = options.get(option)  # only a defined option has a label; free text ("ture") stays itself
        if label is not None and label.strip().lower() in _TRUE | _FALSE:
            return label.strip()
        return "true" if ticks else option

    return ",".join(map(word, stored)) or "false"


def _attributes(raw: Any, options: Mapping[str, Mapping[str, str]], ctx: str, level: str) -> dict[str, str]:
    """A VIA 2 `file_attributes`/`region_attributes` object as text values; another JSON type is an error."""
    if not isinstance(raw, dict):
        raise ViaError(f"{ctx}: field '{level}_attributes' must be an object, got {json_kind(raw)}")
    return {str(k): (_flag_value if str(k) == HARD_ATTRIBUTE else _value)(
        v, options.get(str(k), {}), f"{ctx}: {level} attribute '{k}'") for k, v in raw.items()}


def _options(spec: Mapping[str, Any], ctx: str) -> dict[str, str]:
    """An attribute definition's {option id: label}; `options` must be an object when present."""
    options = spec.get("options", {})
    if not isinstance(options, dict):
        raise ViaError(f"{ctx}: field 'options' must be an object of option id → label, got {json_kind(options)}")
    return {str(k): str(v) for k, v in options.items()}


def _flag(value: str, ctx: str) -> bool:
    text = value.strip().lower()
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    raise ViaError(f"{ctx}: expected true/false, got {value!r}")


def _int_or_str(key: str) -> tuple[int, str]:
    return (int(key), "") if str(key).isdigit() else (1 << 62, str(key))
