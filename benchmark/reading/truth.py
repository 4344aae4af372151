"""True readings of a built Pointer-Synth split: its `extras.json` joined with the COCO records.

`load_truth` gives, per (image id, meter id), the meter's template name, its true template → image
homography and the true reading of each labelled pointer, with what kind of pointer it is where the
extras say (role, style, pivot style, how much of it shows), so that readings can be broken down by kind.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from benchmark.reading.coordinates import Box, Point
from benchmark.reading.fields import _number, _optional_text, _text, _typed
from pointer10k.groundtruth import DatasetError, ImageRecord, json_kind, read_json


EXTRAS_FILE = "extras.json"
# Extras and COCO describe the same point; they may differ by the 4-decimal rounding of both files.
_JOIN_TOLERANCE = 0.05


@dataclass(frozen=True)
class TruePointer:
    """A labelled pointer with its true reading: tip and labelled tail (image px), dial index, value.

    Where the extras describe it (Pointer-Synth's do): `role` (main, drag, max), `style` (needle, blade,
    arrow, fat, …), its dial's `pivot_style` (central, eccentric, hidden) and `visible_fraction`, the
    labelled tip → tail length over the true tip → tail length (below 1 where a cap, disc or window edge
    hides the pointer's inner part; `tail_true` in the extras). None where the extras do not say.
    """

    pointer_id: int
    dial: int
    value: float
    tip: Point
    tail: Point
    role: str | None = None
    style: str | None = None
    pivot_style: str | None = None
    visible_fraction: float | None = None


@dataclass(frozen=True)
class TrueMeter:
    """A meter's template name, true template → image homography and its labelled pointers' readings."""

    image_id: int
    meter_id: int
    bbox: Box
    template: str
    homography: np.ndarray
    pointers: tuple[TruePointer, ...]


def load_truth(root: str | Path, records: Sequence[ImageRecord]) -> dict[tuple[int, int], TrueMeter]:
    """True readings of the meters of `records` from `ROOT/extras.json`, keyed by (image id, meter id).

    The join goes by the entry's `image_id` (written by `make_synthetic`), else through the source
    file names of `meta.json`; the meters of an image are in the same order in both files, and each
    labelled pointer is found in the extras by its tip. Coordinates are scaled to the annotated image
    size where they differ.
    """
    root = Path(root)
    extras_path, meta_path = root / EXTRAS_FILE, root / "meta.json"
    if not extras_path.is_file():
        raise DatasetError(f"{extras_path}: file not found; the reading benchmark needs the true readings "
                           "that `python -m pointer10k make-synthetic` writes there")
    extras = read_json(extras_path)
    entries = extras.get("images") if isinstance(extras, dict) else extras
    if not isinstance(entries, list):
        raise DatasetError(f"{extras_path}: expected a list of image entries (or an object with 'images')")
    by_id: dict[int, Mapping[str, Any]] = {}
    first: dict[int, int] = {}
    for k, e in enumerate(entries):
        ctx = f"{extras_path}: image entry #{k}"
        if "image_id" in _typed(e, dict, ctx):
            image_id = _integer(e["image_id"], ctx, "image_id")
            if image_id in by_id:
                raise DatasetError(f"{extras_path}: image entries #{first[image_id]} and #{k} both have "
                                   f"image_id {image_id}")
            by_id[image_id], first[image_id] = e, k
    if not by_id:  # extras written before the build: join through meta.json's source file names
        by_id = _by_source_file(meta_path, {str(e.get("file_name")): e for e in entries})
    truth: dict[tuple[int, int], TrueMeter] = {}
    for record in records:
        if record.id not in by_id:
            raise DatasetError(f"{extras_path}: image {record.id} ({record.file_name}) has no extras entry")
        entry = by_id[record.id]
        name = entry.get("file_name", record.file_name)
        ctx = f"{extras_path}: image '{name}' (id {record.id})"
        meters = _typed(entry.get("meters", []), list, ctx, "meters")
        if len(meters) != len(record.meters):
            raise DatasetError(f"{ctx}: {len(meters)} meters in the extras, {len(record.meters)} in the annotations")
        width, height = (_number(entry.get(f, getattr(record, f)), ctx, f) for f in ("width", "height"))
        if width <= 0 or height <= 0:
            raise DatasetError(f"{ctx}: fields 'width' and 'height' must be positive, got {width:g} × {height:g}")
        sx, sy = record.width / width, record.height / height
        for k, (meter, extra) in enumerate(zip(record.meters, meters)):
            where = f"{ctx}: meter #{k}"
            truth[(record.id, meter.id)] = _true_meter(record.id, meter, _typed(extra, dict, where), sx, sy, where)
    return truth


def _by_source_file(meta_path: Path, by_name: Mapping[str, Mapping[str, Any]]) -> dict[int, Mapping[str, Any]]:
    """Extras entries by image id through meta.json's `source_files` (image id → source file name)."""
    meta = read_json(meta_path)
    sources = _typed(meta.get("source_files", {}) if isinstance(meta, dict) else {}, dict, str(meta_path),
                     "source_files")
    by_id = {}
    for i, name in sources.items():
        image_id = _integer(i, f"{meta_path}: source_files", "image id")
        name = _text(name, f"{meta_path}: source_files: image {image_id}", "file name")
        if name in by_name:
            by_id[image_id] = by_name[name]
    return by_id


def _integer(value: Any, ctx: str, field: str) -> int:
    """An integer from a JSON number or decimal text, else a DatasetError naming `ctx` and the field."""
    number = _number(value, ctx, field)
    if not number.is_integer():
        raise DatasetError(f"{ctx}: field '{field}' must be an integer, got {value!r}")
    return int(number)


def _field(record: Mapping[str, Any], key: str, ctx: str) -> Any:
    """`record[key]`, else a DatasetError saying that the field is missing."""
    if key not in record:
        raise DatasetError(f"{ctx}: field '{key}' is missing")
    return record[key]


def _numbers(value: Any, n: int, ctx: str, field: str) -> np.ndarray:
    """A list of `n` finite numbers as a float64 array, else a DatasetError naming the field (and the entry)."""
    if not isinstance(value, list) or len(value) != n:
        got = f"a list of {len(value)}" if isinstance(value, list) else json_kind(value)
        raise DatasetError(f"{ctx}: field '{field}' must be a list of {n} numbers, got {got}")
    return np.array([_number(v, ctx, f"{field}[{i}]") for i, v in enumerate(value)])


def _homography(value: Any, ctx: str) -> np.ndarray:
    """A 3 × 3 invertible matrix with h33 ≠ 0 from 3 lists of 3 numbers, else a DatasetError."""
    if not (isinstance(value, list) and len(value) == 3 and all(isinstance(r, list) and len(r) == 3 for r in value)):
        raise DatasetError(f"{ctx}: field 'homography' must be a 3 × 3 matrix (3 lists of 3 numbers)")
    h = np.array([_numbers(row, 3, ctx, f"homography[{i}]") for i, row in enumerate(value)])
    if h[2, 2] == 0 or np.linalg.matrix_rank(h) < 3:
        raise DatasetError(f"{ctx}: field 'homography' must be invertible with h33 ≠ 0")
    return h


def _true_meter(image_id: int, meter, extra: Mapping[str, Any], sx: float, sy: float, where: str) -> TrueMeter:
    """One meter's truth from its extras entry, in the annotated image's pixels."""
    bbox = _numbers(_field(extra, "bbox", where), 4, where, "bbox") * [sx, sy, sx, sy]
    if np.abs(bbox - meter.bbox).max() > _JOIN_TOLERANCE * max(1.0, sx, sy):
        raise DatasetError(f"{where}: box {bbox.round(2).tolist()} does not match annotation box {meter.bbox}")
    labelled = []
    for d, dial in enumerate(_typed(extra.get("dials", []), list, where, "dials")):
        ctx = f"{where}: dial {d}"
        pivot_style = _optional_text(_typed(dial, dict, ctx), "pivot_style", ctx)
        for j, q in enumerate(_typed(dial.get("pointers", []), list, ctx, "pointers")):
            here = f"{ctx}: pointer #{j}"
            visible = _typed(q, dict, here).get("visible", q.get("tail") is not None)
            if not isinstance(visible, bool):
                raise DatasetError(f"{here}: field 'visible' must be true or false, got {visible!r}")
            if visible:
                tip = _numbers(_field(q, "tip", here), 2, here, "tip") * [sx, sy]
                kind = {"role": _optional_text(q, "role", here), "style": _optional_text(q, "style", here),
                        "pivot_style": pivot_style, "visible_fraction": _visible_fraction(q, tip, sx, sy, here)}
                labelled.append((d, _number(_field(q, "reading", here), here, "reading"), tip, kind))
    pointers = []
    for p in meter.pointers:
        dist = [np.hypot(*(tip - p.tip)) for _, _, tip, _ in labelled]
        if not dist or min(dist) > _JOIN_TOLERANCE * max(1.0, sx, sy):
            raise DatasetError(f"{where}: pointer {p.id} (tip {p.tip}) has no true reading in the extras")
        d, value, _, kind = labelled[int(np.argmin(dist))]
        pointers.append(TruePointer(p.id, d, value, p.tip, p.tail, **kind))
    h = np.diag([sx, sy, 1.0]) @ _homography(_field(extra, "homography", where), where)
    template = _text(_field(extra, "meter_type", where), where, "meter_type")
    return TrueMeter(image_id, meter.id, meter.bbox, template, h / h[2, 2], tuple(pointers))


def _visible_fraction(pointer: Mapping[str, Any], tip: np.ndarray, sx: float, sy: float, ctx: str) -> float | None:
    """Labelled tip → tail length over the true one (`tail_true`), in [0, 1]; None where either tail is absent."""
    if pointer.get("tail") is None or pointer.get("tail_true") is None:
        return None
    tail = _numbers(pointer["tail"], 2, ctx, "tail") * [sx, sy]
    true_tail = _numbers(pointer["tail_true"], 2, ctx, "tail_true") * [sx, sy]
    full = float(np.hypot(*(true_tail - tip)))
    return None if full == 0.0 else min(float(np.hypot(*(tail - tip))) / full, 1.0)
