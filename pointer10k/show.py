"""Ground-truth drawing and contact sheets (`python -m pointer10k show ROOT --split test --n 16 --out grid.png`).

`draw_ground_truth` is the one way the suite draws labelled meters (box, tail → tip arrow, tip dot);
`draw_pointer` and `draw_box` are its parts, for drawing detections the same way.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable, Sequence

import cv2
import numpy as np

from . import fileio
from .argtypes import id_list, int_at_least, positive_int
from .groundtruth import DatasetError, ImageRecord, Meter, load_split
from .resize import scale_record

BOX_COLOR = (60, 200, 60)  # BGR
ARROW_COLOR = (0, 200, 255)
TIP_COLOR = (0, 0, 255)
_SHIFT = 4  # OpenCV fixed-point bits: sub-pixel drawing


def _cv(point: Sequence[float]) -> tuple[int, int]:
    """Continuous image coordinates → OpenCV fixed-point pixel-centre coordinates."""
    return (int(round((point[0] - 0.5) * (1 << _SHIFT))), int(round((point[1] - 0.5) * (1 << _SHIFT))))


def line_width(image: np.ndarray) -> int:
    """A stroke width that stays visible on large images: 1 px per 400 px of the longer side."""
    return max(1, int(round(max(image.shape[:2]) / 400)))


def draw_box(image: np.ndarray, bbox: Sequence[float], color=BOX_COLOR, thickness: int | None = None) -> None:
    """Draw an `[x, y, w, h]` box in place."""
    t = thickness or line_width(image)
    x, y, w, h = bbox
    cv2.rectangle(image, _cv((x + 0.5, y + 0.5)), _cv((x + w - 0.5, y + h - 0.5)), color, t, cv2.LINE_AA, _SHIFT)


def draw_pointer(image: np.ndarray, tip: Sequence[float], tail: Sequence[float] | None = None,
                 direction: Sequence[float] | None = None, color=ARROW_COLOR, tip_color=TIP_COLOR,
                 thickness: int | None = None, length: float | None = None) -> None:
    """Draw a pointer in place: an arrow tail → tip and a dot on the tip.

    Give `tail`, or a `direction` (tail → tip, any length) drawn `length` px long (default: 1/8 of the image).
    """
    t = thickness or line_width(image)
    if tail is None:
        if direction is None:
            raise ValueError("draw_pointer needs a tail or a direction")
        norm = math.hypot(direction[0], direction[1]) or 1.0
        length = length or max(image.shape[:2]) / 8
        tail = (tip[0] - direction[0] / norm * length, tip[1] - direction[1] / norm * length)
    span = math.hypot(tip[0] - tail[0], tip[1] - tail[1])
    head = min(0.3, 8 * t / span) if span > 0 else 0.3
    cv2.arrowedLine(image, _cv(tail), _cv(tip), color, t, cv2.LINE_AA, _SHIFT, tipLength=head)
    cv2.circle(image, _cv(tip), (t + 1) << _SHIFT, tip_color, -1, cv2.LINE_AA, _SHIFT)


def draw_ground_truth(image_bgr: np.ndarray, meters: Iterable[Meter], thickness: int | None = None) -> np.ndarray:
    """A copy of `image_bgr` with every meter box and every pointer (tail → tip arrow, tip dot) drawn."""
    out = image_bgr.copy() if image_bgr.ndim == 3 else cv2.cvtColor(image_bgr, cv2.COLOR_GRAY2BGR)
    for m in meters:
        draw_box(out, m.bbox, thickness=thickness)
        for p in m.pointers:
            draw_pointer(out, p.tip, p.tail, thickness=thickness)
    return out


CAPTION_HEIGHT = 18
MIN_CELL = 2 * CAPTION_HEIGHT  # the caption strip takes at most half a cell
MAX_CELL = 2048  # a larger cell only upsamples the ≤ 1280 px images (and can exhaust memory)


def _cell(image: np.ndarray, record: ImageRecord, size: int, caption: str, labels: bool = True) -> np.ndarray:
    """Letterbox `image` into a `size` × `size` cell, draw its ground truth at cell scale (unless not `labels`),
    add a caption strip."""
    cell = np.full((size, size, 3), 32, np.uint8)
    k = size / max(image.shape[:2])
    w, h = max(1, round(image.shape[1] * k)), max(1, round(image.shape[0] * k))
    x, y = (size - w) // 2, (size - h) // 2
    small = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    if labels:
        small = draw_ground_truth(small, scale_record(record, w, h).meters, thickness=1)
    cell[y:y + h, x:x + w] = small
    cv2.rectangle(cell, (0, size - CAPTION_HEIGHT), (size - 1, size - 1), (0, 0, 0), -1)
    cv2.putText(cell, caption, (4, size - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return cell


def contact_sheet(records: Sequence[ImageRecord], image_dir: str | Path, cell: int = 320,
                  columns: int | None = None, labels: bool = True) -> np.ndarray:
    """A grid of the records' images with their ground truth drawn (or, without `labels`, as they are: to judge
    how the images look), captioned with id, type and hard flag."""
    if not records:
        raise DatasetError("no images to show")
    columns = columns or math.ceil(math.sqrt(len(records)))
    rows = math.ceil(len(records) / columns)
    sheet = np.full((rows * cell, columns * cell, 3), 32, np.uint8)
    for k, r in enumerate(records):
        path = Path(image_dir) / r.file_name
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise DatasetError(f"{path}: missing or unreadable image (image id {r.id})")
        if (image.shape[1], image.shape[0]) != (r.width, r.height):
            raise DatasetError(f"{path}: image is {image.shape[1]}x{image.shape[0]} but its annotation (image id "
                               f"{r.id}) says {r.width}x{r.height}")
        caption = f"#{r.id} {r.meter_type or ''}{' HARD' if r.hard else ''} {len(r.pointers)}p"
        y, x = divmod(k, columns)
        sheet[y * cell:(y + 1) * cell, x * cell:(x + 1) * cell] = _cell(image, r, cell, caption, labels)
    return sheet


def sample(records: Sequence[ImageRecord], n: int, seed: int = 0) -> list[ImageRecord]:
    """`n` records drawn without replacement (all of them if fewer), in id order; deterministic per seed."""
    if n >= len(records):
        return list(records)
    picked = np.random.default_rng(seed).choice(len(records), size=n, replace=False)
    return [records[i] for i in sorted(picked)]


def pick(records: Sequence[ImageRecord], ids: Sequence[int], split: str) -> list[ImageRecord]:
    """The records of image `ids`, in that order; an id the split does not hold is an error that names it."""
    by_id = {r.id: r for r in records}
    missing = [i for i in ids if i not in by_id]
    if missing:
        raise DatasetError(f"--ids: split {split} holds no image with id {', '.join(map(str, missing))}")
    return [by_id[i] for i in ids]


def register(subparsers) -> None:
    p = subparsers.add_parser("show", help="contact sheet of samples with the ground truth drawn",
                              description="Draw meter boxes, tail → tip arrows and tip dots on sample images of "
                                          "one split and tile them into one PNG or JPEG.")
    p.add_argument("root", metavar="ROOT", help="dataset root (DESIGN §2 layout)")
    p.add_argument("--split", default="test", help="split (train/val/test or full name; default test)")
    p.add_argument("--n", type=positive_int, default=16, help="number of images (default 16)")
    p.add_argument("--seed", type=int_at_least(0), default=0, help="sampling seed ≥ 0 (default 0)")
    p.add_argument("--ids", type=id_list, default=None, metavar="ID,…",
                   help="these image ids of the split, in this order, instead of a sample (--n and --seed unused)")
    p.add_argument("--cell", type=int_at_least(MIN_CELL, MAX_CELL), default=320,
                   help=f"cell size in px (default 320, {MIN_CELL} to {MAX_CELL})")
    p.add_argument("--out", required=True, metavar="grid.png", help="PNG or JPEG (by extension) to write")
    p.add_argument("--plain", action="store_true",
                   help="the images as they are, without boxes and arrows (to judge how they look)")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    p.set_defaults(func=_run_show)


SHEET_FORMATS = {".png": [], ".jpg": [cv2.IMWRITE_JPEG_QUALITY, 90], ".jpeg": [cv2.IMWRITE_JPEG_QUALITY, 90]}


def _run_show(args) -> int:
    suffix = Path(args.out).suffix.lower()
    if suffix not in SHEET_FORMATS:
        raise DatasetError(f"{args.out}: the contact sheet is written as PNG or JPEG; name it .png or .jpg")
    fileio.check_output_path(args.out, args.force, inputs=[args.root])  # before the drawing
    records, image_dir = load_split(args.root, args.split)
    shown = sample(records, args.n, args.seed) if args.ids is None else pick(records, args.ids, args.split)
    sheet = contact_sheet(shown, image_dir, cell=args.cell, labels=not args.plain)
    ok, encoded = cv2.imencode(suffix, sheet, SHEET_FORMATS[suffix])
    if not ok:
        raise DatasetError(f"{args.out}: {suffix[1:].upper()} encoding failed")
    fileio.atomic_write_bytes(args.out, encoded.tobytes(), force=args.force, inputs=[args.root])
    print(f"wrote {args.out}: {len(shown)} images of {args.split}")
    return 0
