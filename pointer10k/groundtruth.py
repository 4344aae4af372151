"""Typed, read-only view of a COCO pointer dataset (DESIGN §2): images → meters → pointers.

Coordinates are continuous image coordinates in which pixel (i, j) covers [i, i+1) × [j, j+1);
a pixel's centre is therefore (i + 0.5, j + 0.5). Extension keys are optional on read, so the
public Pointer-10K files (without `meters`, `meter_id`, `meter_type`, `hard`, `source`) load too.
"""

from __future__ import annotations

import json
import math
import posixpath
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .protocol import CATEGORY_ID, IMAGE_NAME_FORMAT, canonical_split

Point = tuple[float, float]
Box = tuple[float, float, float, float]


class DatasetError(ValueError):
    """A dataset file that does not follow DESIGN §2; the message names the file and record."""


@dataclass(frozen=True)
class Pointer:
    """One labelled pointer: tip and tail (visible-end rule) in original image pixels.

    `order`: the annotation's position in the COCO file it was read from (0 for pointers made in code).
    COCOeval breaks an exact tie between two pointers by the order of the file, so the scorer keeps it;
    it is not part of the label, so records compare equal wherever they were read from.
    """

    id: int
    meter_id: int
    tip: Point
    tail: Point
    order: int = field(default=0, compare=False)

    @property
    def direction(self) -> Point:
        """Tail → tip vector (not normalised)."""
        return (self.tip[0] - self.tail[0], self.tip[1] - self.tail[1])


@dataclass(frozen=True)
class Meter:
    """A meter's dial-plate box `[x, y, w, h]` and its pointers (possibly none)."""

    id: int
    image_id: int
    bbox: Box
    pointers: tuple[Pointer, ...] = ()

    @property
    def area(self) -> float:
        return float(self.bbox[2] * self.bbox[3])


@dataclass(frozen=True)
class ImageRecord:
    id: int
    file_name: str
    width: int
    height: int
    meters: tuple[Meter, ...]
    meter_type: str | None = None
    hard: bool = False
    source: str | None = None

    @property
    def pointers(self) -> tuple[Pointer, ...]:
        return tuple(p for m in self.meters for p in m.pointers)


_BOX_TOLERANCE = 0.01  # px: a meter's box written twice may differ by rounding, not more


def split_paths(root: str | Path, split: str) -> tuple[Path, Path]:
    """(annotation file, image folder) of `split` under dataset `root`."""
    split = canonical_split(split)
    root = Path(root)
    return root / "annotations" / f"ann_{split}.json", root / "images" / split


def image_file_name(image_id: int) -> str:
    return IMAGE_NAME_FORMAT.format(image_id)


def read_json(path: str | Path, error: type[Exception] = DatasetError) -> Any:
    """Read a JSON file (UTF-8, BOM tolerated); raise `error` naming the file if it is missing or malformed."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: file not found") from None
    except OSError as e:  # a folder, no permission
        raise error(f"{path}: cannot read: {e.strerror or e}") from None
    return parse_json(raw, str(path), error)


def parse_json(raw: bytes, name: str, error: type[Exception] = DatasetError) -> Any:
    """JSON from the bytes of file `name` (UTF-8, BOM tolerated); `error` naming it if they are not JSON."""
    try:
        return json.loads(raw.decode("utf-8-sig"), object_pairs_hook=_unique_keys)
    except (ValueError, RecursionError) as e:  # JSONDecodeError, bad UTF-8, an integer of > 4300 digits
        raise error(f"{name}: malformed JSON: {e}") from None


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object as a dict; ValueError on a repeated key, which `json` would settle silently by the last value."""
    obj = dict(pairs)
    if len(obj) < len(pairs):
        keys = [k for k, _ in pairs]
        repeated = next(k for i, k in enumerate(keys) if k in keys[:i])
        record = f"; image_id {obj['image_id']!r}" if "image_id" in obj else ""
        raise ValueError(f"key {repeated!r} appears twice in one object (keys {', '.join(keys)}{record})")
    return obj


def load_coco(source: str | Path | Mapping[str, Any]) -> list[ImageRecord]:
    """Parse a COCO pointer file (path or already-loaded dict) into image records, sorted by image id.

    Every malformed record is a DatasetError naming the file, the record and the field.
    """
    name = str(source) if not isinstance(source, Mapping) else "<dict>"
    coco = read_json(source) if not isinstance(source, Mapping) else source
    if not isinstance(coco, Mapping) or not isinstance(coco.get("images"), list):
        raise DatasetError(f"{name}: not a COCO file: expected an object with an 'images' list")
    if "annotations" not in coco:  # an empty list is a split without pointers; no list at all is another file
        raise DatasetError(f"{name}: not a COCO annotation file: no 'annotations' list (give [] for no pointers)")
    images: dict[int, Mapping[str, Any]] = {}
    for k, im in enumerate(coco["images"]):
        where = f"image #{k}"
        image_id = _integer(_record(im, name, where).get("id"), name, where, "id")
        if image_id in images:
            raise DatasetError(f"{name}: image id {image_id} appears more than once in 'images'")
        images[image_id] = im

    meter_boxes: dict[int, dict[int, Box]] = {i: {} for i in images}
    meter_image: dict[int, int] = {}  # meter id → the image it belongs to (meter ids are unique in a file)
    for k, m in enumerate(_list(coco, "meters", name)):
        where = f"meter #{k} (id {m.get('id') if isinstance(m, Mapping) else '?'})"
        _record(m, name, where)
        meter_id, image_id = _integer(m.get("id"), name, where, "id"), _integer(m.get("image_id"), name, where,
                                                                                 "image_id")
        if image_id not in images:
            raise DatasetError(f"{name}: {where}: field 'image_id' {image_id} is not in 'images'")
        if meter_image.setdefault(meter_id, image_id) != image_id:
            raise DatasetError(f"{name}: meter {meter_id}: listed for images {meter_image[meter_id]} and {image_id}")
        meter_boxes[image_id][meter_id] = _box(m.get("bbox"), name, where)

    pointers: dict[int, list[Pointer]] = {}
    pointer_ids: dict[int, int] = {}  # annotation id → its index in the file
    next_meter_id = max([mid for boxes in meter_boxes.values() for mid in boxes] + [0]) + 1
    for k, ann in enumerate(_list(coco, "annotations", name)):
        where = f"annotation #{k} (id {ann.get('id') if isinstance(ann, Mapping) else '?'})"
        _record(ann, name, where)
        image_id = _integer(ann.get("image_id"), name, where, "image_id")
        if image_id not in images:
            raise DatasetError(f"{name}: {where}: image_id {image_id} is not in 'images'")
        kp = ann.get("keypoints")
        if not isinstance(kp, list) or len(kp) != 9:
            raise DatasetError(f"{name}: {where}: field 'keypoints' must hold 9 numbers (tip, mid, tail)")
        tip_x, tip_y, tail_x, tail_y = (_number(kp[i], name, where, "keypoints") for i in (0, 1, 6, 7))
        for label, i in (("tip", 2), ("tail", 8)):  # COCO's v = 0: not labelled, the coordinates mean nothing
            if _number(kp[i], name, where, "keypoints") == 0:
                raise DatasetError(f"{name}: {where}: field 'keypoints': the {label} has visibility 0 (not "
                                   f"labelled); every pointer needs its tip and tail (DESIGN §2, the tail by the "
                                   f"visible-end rule)")
        if "num_keypoints" in ann and _integer(ann["num_keypoints"], name, where, "num_keypoints") == 0:
            raise DatasetError(f"{name}: {where}: field 'num_keypoints' is 0, but its tip and tail are labelled; "
                               "COCOeval would ignore this pointer (DESIGN §2 has num_keypoints 3)")
        if _integer(ann.get("iscrowd", 0), name, where, "iscrowd") != 0:
            raise DatasetError(f"{name}: {where}: field 'iscrowd' is {ann['iscrowd']}: a crowd region is not a "
                               "pointer; every pointer is one annotation with iscrowd 0 (DESIGN §2)")
        box = _box(ann.get("bbox"), name, where)
        meter_id = ann.get("meter_id")
        if meter_id is None:  # public Pointer-10K: the meter is the distinct box
            boxes = meter_boxes[image_id]
            meter_id = next((mid for mid, b in boxes.items() if b == box), None)
            if meter_id is None:
                meter_id, next_meter_id = next_meter_id, next_meter_id + 1
                boxes[meter_id] = box
        meter_id = _integer(meter_id, name, where, "meter_id")
        if meter_image.setdefault(meter_id, image_id) != image_id:
            raise DatasetError(f"{name}: {where}: field 'meter_id' {meter_id} names a meter of image "
                               f"{meter_image[meter_id]}, not of its image {image_id}")
        known = meter_boxes[image_id].setdefault(meter_id, box)
        if max(abs(a - b) for a, b in zip(known, box)) > _BOX_TOLERANCE:
            raise DatasetError(f"{name}: {where}: field 'bbox' {list(box)} differs from the box {list(known)} of its "
                               f"meter {meter_id}; the pointers of a meter share its box (DESIGN §2)")
        if "category_id" in ann and _integer(ann["category_id"], name, where, "category_id") != CATEGORY_ID:
            raise DatasetError(f"{name}: {where}: field 'category_id' is {ann['category_id']}; pointers are "
                               f"category {CATEGORY_ID} (DESIGN §2)")
        pointer_id = _integer(ann.get("id", k + 1), name, where, "id")
        if pointer_id in pointer_ids:
            raise DatasetError(f"{name}: {where}: field 'id' {pointer_id} is already the id of annotation "
                               f"#{pointer_ids[pointer_id]}")
        pointer_ids[pointer_id] = k
        pointers.setdefault(meter_id, []).append(
            Pointer(id=pointer_id, meter_id=meter_id, tip=(tip_x, tip_y), tail=(tail_x, tail_y), order=k))

    records, files = [], {}
    for image_id in sorted(images):
        im, where = images[image_id], f"image {image_id}"
        for side in ("width", "height"):
            if _integer(im.get(side), name, where, side) < 1:
                raise DatasetError(f"{name}: {where}: field '{side}' must be at least 1, got {im.get(side)!r}")
        meters = tuple(
            Meter(id=mid, image_id=image_id, bbox=box, pointers=tuple(pointers.get(mid, ())))
            for mid, box in sorted(meter_boxes[image_id].items())
        )
        records.append(ImageRecord(
            id=image_id, file_name=_file_name(im.get("file_name", image_file_name(image_id)), name, where),
            width=_integer(im.get("width"), name, where, "width"), height=_integer(im.get("height"), name, where,
                                                                                  "height"),
            meters=meters, meter_type=_text(im.get("meter_type"), name, where, "meter_type"),
            hard=_flag(im.get("hard", False), name, where, "hard"), source=_text(im.get("source"), name, where, "source"),
        ))
        other = files.setdefault(inside_folder(records[-1].file_name), image_id)  # ./a.jpg is a.jpg
        if other != image_id:
            raise DatasetError(f"{name}: {where}: field 'file_name' {records[-1].file_name!r} is image {other}'s too")
    return records


def first_images(records: list[ImageRecord], limit: int | None) -> list[ImageRecord]:
    """The first `limit` records of a split (all of them for None); a limit below 1 is an error, not an empty run."""
    if limit is None:
        return records
    if limit < 1:
        raise ValueError(f"limit must be at least 1 image, got {limit}")
    return records[:limit]


def load_split(root: str | Path, split: str) -> tuple[list[ImageRecord], Path]:
    """Image records of one split of a dataset in the DESIGN §2 layout, and its image folder."""
    ann, images = split_paths(root, split)
    return load_coco(ann), images


def _list(coco: Mapping[str, Any], key: str, name: str) -> list:
    """An optional top-level list of the file (absent: empty)."""
    value = coco.get(key, [])
    if not isinstance(value, list):
        raise DatasetError(f"{name}: field '{key}' must be a list, got {type(value).__name__}")
    return value


def _text(value: Any, name: str, where: str, field: str) -> str | None:
    """An optional JSON string (absent or null: None)."""
    if value is None or isinstance(value, str):
        return value
    raise DatasetError(f"{name}: {where}: field '{field}' must be a string, got {value!r}")


def json_kind(value: Any) -> str:
    """The JSON type of a parsed value, for messages ("a list", "a boolean", …)."""
    if isinstance(value, bool):
        return "a boolean"
    return {dict: "an object", list: "a list", str: "a string", int: "a number", float: "a number"}.get(
        type(value), "null")


def utf8_text(text: str, ctx: str, error: type[Exception] = DatasetError) -> str:
    """`text` unchanged, unless it holds a lone surrogate (JSON's "\udcff"), which is no text and cannot be
    written as UTF-8: then `error` naming `ctx`, when it is read rather than when an output is written."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as e:
        raise error(f"{ctx}: {text!r} holds a lone surrogate ({text[e.start]!r}), which is not text and "
                    "cannot be written as UTF-8") from None
    return text


def inside_folder(name: str) -> str | None:
    """`name` as a normalised relative POSIX path, or None where it leaves its folder (absolute, a drive,
    a URL, or climbing above it with ..). VIA labels and COCO files name their images this way."""
    posix = name.replace("\\", "/")
    norm = posixpath.normpath(posix)
    if (not name or posix.startswith("/") or (len(posix) > 1 and posix[1] == ":")
            or norm == ".." or norm.startswith("../") or "://" in name):
        return None
    return norm


def _file_name(value: Any, name: str, where: str) -> str:
    """An image file name inside the split's image folder: a relative path that never climbs out of it."""
    if not isinstance(value, str) or not value:
        raise DatasetError(f"{name}: {where}: field 'file_name' must be a non-empty string, got {value!r}")
    if inside_folder(value) is None:
        raise DatasetError(f"{name}: {where}: field 'file_name' {value!r} leaves the image folder; "
                           "give a path relative to it")
    return value


def _flag(value: Any, name: str, where: str, field: str) -> bool:
    """A JSON boolean (the string "false" is not one: it would read as true)."""
    if isinstance(value, bool):
        return value
    raise DatasetError(f"{name}: {where}: field '{field}' must be true or false, got {value!r}")


def _record(value: Any, name: str, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise DatasetError(f"{name}: {where}: expected an object, got {type(value).__name__}")
    return value


def _integer(value: Any, name: str, where: str, field: str) -> int:
    """A JSON integer (an integral number such as 3.0 is accepted too)."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    got = "missing" if value is None else f"got {value!r}"
    raise DatasetError(f"{name}: {where}: field '{field}' must be an integer ({got})")


def _number(value: Any, name: str, where: str, field: str) -> float:
    """A finite JSON number (an integer beyond float range is not one)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if math.isfinite(number):
            return number
    raise DatasetError(f"{name}: {where}: field '{field}' must hold finite numbers, got {value!r:.40}")


def _box(value: Any, name: str, where: str) -> Box:
    """A meter box [x, y, w, h] of finite numbers with a positive width and height (its area scales OKS)."""
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise DatasetError(f"{name}: {where}: field 'bbox' must be [x, y, w, h]")
    box = tuple(_number(v, name, where, "bbox") for v in value)
    if box[2] < 0 or box[3] < 0:
        raise DatasetError(f"{name}: {where}: field 'bbox' {list(value)} has a negative width or height")
    if box[2] == 0 or box[3] == 0:
        raise DatasetError(f"{name}: {where}: field 'bbox' {list(value)} has a zero width or height: a meter box "
                           "needs an area (OKS is scaled by it)")
    return box  # type: ignore[return-value]
