"""Labelled images → COCO pointer files (DESIGN §2): one annotation per pointer with tip, computed mid, tail.

Ids are stable: images are numbered 1… in file-name order, meters and pointers 1… in image order,
then file order. `convert` is the whole VIA → one COCO file step behind `python -m pointer10k convert`.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from . import __version__, fileio, resize, via
from .argtypes import positive_int
from .groundtruth import DatasetError, ImageRecord, Meter, Pointer
from .parallel import thread_map
from .protocol import CATEGORY, CATEGORY_ID, PROTOCOL_VERSION

log = logging.getLogger(__name__)

_BOUNDS_TOLERANCE = 1.0  # px: VIA rounds clicks, so a point on the border may sit just outside


def to_records(images: Sequence[via.LabelledImage], sizes: Mapping[str, tuple[int, int]]) -> list[ImageRecord]:
    """Number labelled images (sorted by file name) and their meters and pointers; `sizes` maps file name → (w, h)."""
    records = []
    meter_id = pointer_id = 0
    for image_id, image in enumerate(sorted(images, key=lambda im: im.file_name), start=1):
        width, height = sizes[image.file_name]
        meters = []
        for m in image.meters:
            x, y, w, h = m.bbox
            if not (x < width and y < height and x + w > 0 and y + h > 0):
                raise DatasetError(f"{image.origin}: image '{image.file_name}': {m.region}: the meter box "
                                   f"[{x:g}, {y:g}, {w:g}, {h:g}] lies outside the {width}x{height} image")
            meter_id += 1
            pointers = []
            for p in m.pointers:
                for name, (x, y) in (("tip", p.tip), ("tail", p.tail)):
                    if not (-_BOUNDS_TOLERANCE <= x <= width + _BOUNDS_TOLERANCE
                            and -_BOUNDS_TOLERANCE <= y <= height + _BOUNDS_TOLERANCE):
                        raise DatasetError(f"{image.origin}: image '{image.file_name}': {p.region}: {name} at "
                                           f"({x:g}, {y:g}) lies outside the {width}x{height} image")
                pointer_id += 1
                pointers.append(Pointer(id=pointer_id, meter_id=meter_id, tip=p.tip, tail=p.tail))
            meters.append(Meter(id=meter_id, image_id=image_id, bbox=m.bbox, pointers=tuple(pointers)))
        records.append(ImageRecord(id=image_id, file_name=image.file_name, width=width, height=height,
                                   meters=tuple(meters), meter_type=image.meter_type, hard=image.hard,
                                   source=image.source))
    return records


def from_records(records: Iterable[ImageRecord], description: str = "Pointer-10K-format pointer dataset") -> dict[str, Any]:
    """The COCO dict of DESIGN §2; mid = (tip + tail) / 2 is computed here, never read."""
    images, annotations, meters = [], [], []
    for r in sorted(records, key=lambda r: r.id):
        image: dict[str, Any] = {"id": r.id, "file_name": r.file_name, "width": r.width, "height": r.height}
        if r.meter_type is not None:
            image["meter_type"] = r.meter_type
        image["hard"] = bool(r.hard)
        if r.source is not None:
            image["source"] = r.source
        images.append(image)
        for m in r.meters:
            bbox = [float(v) for v in m.bbox]
            meters.append({"id": m.id, "image_id": r.id, "bbox": bbox, "area": bbox[2] * bbox[3]})
            for p in m.pointers:
                mid = ((p.tip[0] + p.tail[0]) / 2.0, (p.tip[1] + p.tail[1]) / 2.0)
                annotations.append({
                    "id": p.id, "image_id": r.id, "category_id": CATEGORY_ID,
                    "keypoints": [float(p.tip[0]), float(p.tip[1]), 2, mid[0], mid[1], 2,
                                  float(p.tail[0]), float(p.tail[1]), 2],
                    "num_keypoints": 3, "bbox": bbox, "area": bbox[2] * bbox[3], "iscrowd": 0, "meter_id": m.id,
                })
    return {
        "info": {"description": description, "version": PROTOCOL_VERSION, "tool": f"pointer10k {__version__}"},
        "licenses": [],
        "categories": [dict(CATEGORY)],
        "images": images,
        "annotations": annotations,
        "meters": meters,
    }


def write(coco: Mapping[str, Any], path: str | Path, force: bool = False, inputs: Iterable[str | Path] = ()) -> Path:
    """Write a COCO dict atomically (refusing to replace an existing file unless `force`, or an input ever)."""
    return fileio.atomic_write_json(path, coco, force=force, inputs=inputs)


def probe_images(images_dir: str | Path, origins: Mapping[str, str], workers: int | None = None,
                 progress: bool = True) -> dict[str, resize.ImageInfo]:
    """Read every image's header and check its data decodes (file name → the VIA file naming it), in a thread pool."""
    images_dir = Path(images_dir)
    if not images_dir.is_dir():
        raise DatasetError(f"{images_dir}: image folder not found")
    names = sorted(origins)

    def probe(name: str) -> resize.ImageInfo:
        try:
            info = resize.probe(images_dir / name)
            resize.check_decodes(info.path)
            return info
        except DatasetError as e:
            raise DatasetError(f"{origins[name]}: image '{name}': {e}") from None

    infos = thread_map(probe, names, workers or 4, "reading images", progress, leave=False)
    return dict(zip(names, infos))


def convert(via_files: Sequence[str | Path], images_dir: str | Path, workers: int | None = None,
            progress: bool = True) -> tuple[list[ImageRecord], dict[str, resize.ImageInfo]]:
    """VIA files + image folder → numbered image records (original pixels) and the probed images."""
    if not via_files:
        raise DatasetError("no VIA file given")
    labelled = via.load_many(via_files)
    if not labelled:
        raise DatasetError(f"{', '.join(map(str, via_files))}: no images in the VIA file(s)")
    infos = probe_images(images_dir, {im.file_name: im.origin for im in labelled}, workers, progress)
    records = to_records(labelled, {name: (i.width, i.height) for name, i in infos.items()})
    log.info("converted %d images, %d meters, %d pointers", len(records),
             sum(len(r.meters) for r in records), sum(len(r.pointers) for r in records))
    return records, infos


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "convert", help="VIA 2/3 files → one COCO pointer file (DESIGN §2)",
        description="Convert VIA 2 projects, VIA 2 annotation exports and VIA 3 projects into one COCO "
                    "pointer file: one annotation per pointer (tip, computed mid, tail), meter boxes, meter ids.")
    p.add_argument("--via", required=True, nargs="+", action="extend", metavar="FILE", help="VIA file(s); repeatable")
    p.add_argument("--images", required=True, metavar="DIR", help="folder the VIA file names are relative to")
    p.add_argument("--out", required=True, metavar="ANN.json", help="COCO file to write")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    p.add_argument("--workers", type=positive_int, default=None, help="threads for reading the images")
    p.set_defaults(func=_run_convert)


def _run_convert(args) -> int:
    fileio.check_output_path(args.out, args.force, inputs=args.via)  # before the conversion, not after it
    records, _ = convert(args.via, args.images, workers=args.workers, progress=not args.quiet)
    # The labelled photographs are inputs too (--out may lie in their folder, but never be one of them).
    photos = [Path(args.images) / r.file_name for r in records]
    write(from_records(records), args.out, force=args.force, inputs=[*args.via, *photos])
    print(f"wrote {args.out}: {len(records)} images, {sum(len(r.meters) for r in records)} meters, "
          f"{sum(len(r.pointers) for r in records)} pointers")
    return 0
