"""Typed, read-only view of a COCO pointer dataset (DESIGN §2): images → meters → pointers.

Coordinates are continuous image coordinates in which pixel (i, j) covers [i, i+1) × [j, j+1);
a pixel's centre is therefore (i + 0.5, j + 0.5). Extension keys are optional on read, so the
public Pointer-10K files (without `meters`, `meter_id`, `meter_type`, `hard`, `source`) load too.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from .protocol import IMAGE_NAME_FORMAT, canonical_split

Point = tuple[float, float]
Box = tuple[float, float, float, float]


class DatasetError(ValueError):
    """A dataset file that does not follow DESIGN §2; the message names the file and record."""


@dataclass(frozen=True)
class Pointer:
    """One labelled pointer: tip and tail (visible-end rule) in original image pixels."""

    id: int
    meter_id: int
    tip: Point
    tail: Point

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
        with open(path, encoding="utf-8-sig") as f:
            return json.load(f)
    except FileNotFoundError:
        raise error(f"{path}: file not found") from None
    except (ValueError, RecursionError) as e:  # JSONDecodeError, bad UTF-8, an integer of > 4300 digits
        raise error(f"{path}: malformed JSON: {e}") from None


def load_coco(source: str | Path | Mapping[str, Any]) -> list[ImageRecord]:
    """Parse a COCO pointer file (path or already-loaded dict) into image records, sorted by image id."""
    name = str(source) if not isinstance(source, Mapping) else "<dict>"
    coco = read_json(source) if not isinstance(source, Mapping) else source
    try:
        image_ids = [int(im["id"]) for im in coco["images"]]
        annotations = coco.get("annotations", [])
    except (KeyError, TypeError, ValueError) as e:
        raise DatasetError(f"{name}: not a COCO file ('images' list with ids required): {e}") from None
    images = dict(zip(image_ids, coco["images"]))
    if len(images) < len(image_ids):
        twice = next(i for i in images if image_ids.count(i) > 1)
        raise DatasetError(f"{name}: image id {twice} appears more than once in 'images'")

    meter_boxes: dict[int, dict[int, Box]] = {i: {} for i in images}
    meter_image: dict[int, int] = {}  # meter id → the image it belongs to (meter ids are unique in a file)
    for m in coco.get("meters", []):
        meter_id, image_id = int(m["id"]), int(m["image_id"])
        if meter_image.setdefault(meter_id, image_id) != image_id:
            raise DatasetError(f"{name}: meter {meter_id}: listed for images {meter_image[meter_id]} and {image_id}")
        meter_boxes.setdefault(image_id, {})[meter_id] = _box(m["bbox"], name, f"meter {m['id']}")

    pointers: dict[int, list[Pointer]] = {}
    next_meter_id = max([mid for boxes in meter_boxes.values() for mid in boxes] + [0]) + 1
    for k, ann in enumerate(annotations):
        where = f"annotation #{k} (id {ann.get('id')})"
        image_id = int(ann.get("image_id", -1))
        if image_id not in images:
            raise DatasetError(f"{name}: {where}: image_id {image_id} is not in 'images'")
        kp = ann.get("keypoints")
        if not isinstance(kp, list) or len(kp) != 9:
            raise DatasetError(f"{name}: {where}: field 'keypoints' must hold 9 numbers (tip, mid, tail)")
        box = _box(ann.get("bbox"), name, where)
        meter_id = ann.get("meter_id")
        if meter_id is None:  # public Pointer-10K: the meter is the distinct box
            boxes = meter_boxes[image_id]
            meter_id = next((mid for mid, b in boxes.items() if b == box), None)
            if meter_id is None:
                meter_id, next_meter_id = next_meter_id, next_meter_id + 1
                boxes[meter_id] = box
        meter_id = int(meter_id)
        if meter_image.setdefault(meter_id, image_id) != image_id:
            raise DatasetError(f"{name}: {where}: field 'meter_id' {meter_id} names a meter of image "
                               f"{meter_image[meter_id]}, not of its image {image_id}")
        meter_boxes[image_id].setdefault(meter_id, box)
        pointers.setdefault(meter_id, []).append(
            Pointer(id=int(ann.get("id", k + 1)), meter_id=meter_id,
                    tip=(float(kp[0]), float(kp[1])), tail=(float(kp[6]), float(kp[7])))
        )

    records = []
    for image_id in sorted(images):
        im = images[image_id]
        meters = tuple(
            Meter(id=mid, image_id=image_id, bbox=box, pointers=tuple(pointers.get(mid, ())))
            for mid, box in sorted(meter_boxes[image_id].items())
        )
        records.append(ImageRecord(
            id=image_id, file_name=str(im.get("file_name", image_file_name(image_id))),
            width=int(im["width"]), height=int(im["height"]), meters=meters,
            meter_type=im.get("meter_type"), hard=bool(im.get("hard", False)), source=im.get("source"),
        ))
    return records


def load_split(root: str | Path, split: str) -> tuple[list[ImageRecord], Path]:
    """Image records of one split of a dataset in the DESIGN §2 layout, and its image folder."""
    ann, images = split_paths(root, split)
    return load_coco(ann), images


def _box(value: Any, name: str, where: str) -> Box:
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise DatasetError(f"{name}: {where}: field 'bbox' must be [x, y, w, h]")
    return tuple(float(v) for v in value)  # type: ignore[return-value]
