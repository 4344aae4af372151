"""Exported perturbed patch sets (DESIGN §7): `python -m benchmark.perturb export ...`, and their way back.

An exported set is a COCO dataset in the DESIGN §2 layout whose images are the perturbed meter
patches, one meter per image, saved as PNG so that the pixels are exactly those the in-process
`--perturb` run gives a method. Each image's meter box is `patches.identity_box(size)`, so the patch
protocol applied again returns the patch unchanged; the ground truth is in patch pixels. The
annotation file also carries, under the top-level key `perturbed_patches`, each patch's
original-image affine and the original ground truth, so that predictions made on the patches are
scored in original image coordinates (`to_source`) and give the in-process run's numbers.
"""

from __future__ import annotations

import argparse
import logging
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import cv2
import numpy as np
from tqdm import tqdm

from pointer10k import fileio
from pointer10k.argtypes import int_at_least, positive_int
from pointer10k.groundtruth import (DatasetError, ImageRecord, first_images, load_coco, load_split, read_json,
                                    split_paths)
from pointer10k.protocol import CATEGORY, CATEGORY_ID, PROTOCOL_VERSION, canonical_split

from .geometry import Perturbation
from .method import PointerEstimate
from .metrics.oks import scoring_order
from .patches import identity_box, iter_image_patches, to_original, transform_meter
from .predictions import Prediction

log = logging.getLogger(__name__)

EXPORT_KIND = "pointer10k-perturbed-patches"
EXPORT_VERSION = 1
PATCH_NAME_FORMAT = "{:012d}.png"
DEFAULT_PATCH_SIZE = 256
MAX_PATCH_SIZE = 2048  # a patch beyond this only upsamples ≤ 1280 px images, and 13 sets of them fill memory


@dataclass(frozen=True)
class PatchOrigin:
    """Where an exported patch came from: source image and meter, and the affine original → patch."""

    source_image_id: int
    source_meter_id: int
    affine: np.ndarray


@dataclass(frozen=True)
class ExportedSet:
    """The back-mapping part of an exported set's annotation file."""

    perturbation: Perturbation
    patch_size: int
    origins: dict[int, PatchOrigin]  # patch image id → origin
    source_records: list[ImageRecord]
    source_split: str


def records_to_coco(records: Sequence[ImageRecord]) -> dict:
    """Image records back to a COCO dict with explicit meter ids (DESIGN §2) that `load_coco` reads unchanged,
    each image's pointers in the order the scorer hands them to COCOeval (`scoring_order`), which breaks exact
    ties by it."""
    images, meters, annotations = [], [], []
    for r in records:
        image = {"id": r.id, "file_name": r.file_name, "width": r.width, "height": r.height, "hard": r.hard}
        if r.meter_type is not None:
            image["meter_type"] = r.meter_type
        if r.source is not None:
            image["source"] = r.source
        images.append(image)
        meters += [{"id": m.id, "image_id": r.id, "bbox": list(m.bbox)} for m in r.meters]
        for m, p in scoring_order(r):
            mid = ((p.tip[0] + p.tail[0]) / 2.0, (p.tip[1] + p.tail[1]) / 2.0)
            annotations.append({
                "id": p.id, "image_id": r.id, "category_id": CATEGORY_ID, "meter_id": m.id,
                "bbox": list(m.bbox), "area": m.area, "iscrowd": 0, "num_keypoints": 3,
                "keypoints": [p.tip[0], p.tip[1], 2, mid[0], mid[1], 2, p.tail[0], p.tail[1], 2],
            })
    return {"images": images, "annotations": annotations, "meters": meters, "categories": [CATEGORY]}


def export(data: str | Path, split: str, perturbation: Perturbation | str, out: str | Path,
           size: int = DEFAULT_PATCH_SIZE, limit: int | None = None, force: bool = False,
           workers: int = 2, progress: bool = True) -> Path:
    """Write the perturbed patch set of `split` of dataset `data` to `out`; return `out`."""
    if isinstance(perturbation, str):
        perturbation = Perturbation.parse(perturbation)
    split = canonical_split(split)
    records, image_dir = load_split(data, split)
    if load_export(split_paths(data, split)[0]) is not None:
        raise DatasetError(f"{data}: split {split} is already an exported perturbed set; export from the source dataset")
    records = first_images(records, limit)
    box = identity_box(size)

    images, meters, annotations, origins = [], [], [], []
    with fileio.atomic_output_dir(out, force=force, inputs=[data]) as tmp:
        patch_dir = Path(tmp) / "images" / split
        patch_dir.mkdir(parents=True)
        n_meters = sum(len(r.meters) for r in records)
        bar = tqdm(total=n_meters, desc=f"export {perturbation.label}", unit="patch", disable=not progress)
        with ThreadPoolExecutor(max_workers=max(1, workers)) as writer:
            writes = []
            patch_id = 0
            for record, patches in iter_image_patches(records, image_dir, size, perturbation, workers=workers):
                for meter, patch in zip(record.meters, patches):
                    patch_id += 1
                    name = PATCH_NAME_FORMAT.format(patch_id)
                    writes.append(writer.submit(_write_png, patch_dir / name, patch.pixels))
                    images.append({"id": patch_id, "file_name": name, "width": size, "height": size,
                                   "hard": record.hard, "source": f"perturbed:{record.source or 'unknown'}",
                                   **({"meter_type": record.meter_type} if record.meter_type else {})})
                    meters.append({"id": patch_id, "image_id": patch_id, "bbox": list(box)})
                    origins.append({"image_id": patch_id, "source_image_id": record.id,
                                    "source_meter_id": meter.id, "affine": patch.affine.tolist()})
                    moved = transform_meter(meter, patch.affine, bbox=box)
                    for p in moved.pointers:
                        mid = ((p.tip[0] + p.tail[0]) / 2.0, (p.tip[1] + p.tail[1]) / 2.0)
                        annotations.append({
                            "id": len(annotations) + 1, "image_id": patch_id, "category_id": CATEGORY_ID,
                            "meter_id": patch_id, "source_pointer_id": p.id, "bbox": list(box),
                            "area": box[2] * box[3], "iscrowd": 0, "num_keypoints": 3,
                            "keypoints": [p.tip[0], p.tip[1], 2, mid[0], mid[1], 2, p.tail[0], p.tail[1], 2],
                        })
                    bar.update(1)
            for w in writes:
                w.result()
        bar.close()

        coco = {
            "info": {"description": f"Perturbed meter patches ({perturbation.label}) of {split}",
                     "protocol": PROTOCOL_VERSION},
            "images": images, "annotations": annotations, "meters": meters, "categories": [CATEGORY],
            "perturbed_patches": {
                "kind": EXPORT_KIND, "version": EXPORT_VERSION,
                "perturbation": {"kind": perturbation.kind, "value": perturbation.value, "label": perturbation.label},
                "patch_size": size, "source_split": split, "patches": origins,
                "source": records_to_coco(records),
            },
        }
        ann_dir = Path(tmp) / "annotations"
        ann_dir.mkdir()
        fileio.atomic_write_json(ann_dir / f"ann_{split}.json", coco)
        fileio.atomic_write_json(Path(tmp) / "meta.json", {
            "kind": EXPORT_KIND, "version": EXPORT_VERSION, "perturbation": perturbation.label,
            "patch_size": size, "split": split, "n_images": len(images), "n_pointers": len(annotations),
            "source": {"root": str(Path(data).resolve()), "split": split, "n_images": len(records),
                       "content_hash": _source_hash(data)},
        })
    log.info("exported %d patches (%s) to %s", len(images), perturbation.label, out)
    return Path(out)


def load_export(source: str | Path | Mapping[str, Any]) -> ExportedSet | None:
    """The back-mapping data of an exported set's annotation file, or None for an ordinary dataset."""
    name = str(source) if not isinstance(source, Mapping) else "<dict>"
    coco = read_json(source) if not isinstance(source, Mapping) else source
    block = coco.get("perturbed_patches") if isinstance(coco, Mapping) else None
    if block is None:
        return None
    try:
        if block["kind"] != EXPORT_KIND or int(block["version"]) != EXPORT_VERSION:
            raise DatasetError(f"{name}: 'perturbed_patches' is {block['kind']!r} v{block['version']}, "
                               f"expected {EXPORT_KIND!r} v{EXPORT_VERSION}")
        p = block["perturbation"]
        origins = {}
        for k, o in enumerate(block["patches"]):
            affine = np.asarray(o["affine"], dtype=np.float64)
            if affine.shape != (2, 3) or not np.isfinite(affine).all():
                raise DatasetError(f"{name}: perturbed_patches.patches[{k}] (image {o['image_id']}): "
                                   "field 'affine' must be a finite 2 × 3 matrix")
            origins[int(o["image_id"])] = PatchOrigin(int(o["source_image_id"]), int(o["source_meter_id"]), affine)
        source_records = load_coco(block["source"])
        meters = {(r.id, m.id) for r in source_records for m in r.meters}
        for k, (image_id, o) in enumerate(origins.items()):
            if (o.source_image_id, o.source_meter_id) not in meters:
                raise DatasetError(f"{name}: perturbed_patches.patches[{k}] (image {image_id}): fields "
                                   f"'source_image_id' {o.source_image_id} and 'source_meter_id' {o.source_meter_id} "
                                   "name no meter of the 'source' block")
        return ExportedSet(Perturbation(p["kind"], float(p["value"])), int(block["patch_size"]), origins,
                           source_records, str(block["source_split"]))
    except (KeyError, TypeError, ValueError) as e:
        if isinstance(e, DatasetError):
            raise
        raise DatasetError(f"{name}: malformed 'perturbed_patches' block: {e!r}") from None


def to_source(predictions: Iterable[Prediction], exported: ExportedSet,
              image_ids: Iterable[int] | None = None) -> tuple[list[ImageRecord], list[Prediction]]:
    """Map predictions made on an exported set back to its source: (source ground truth, predictions).

    `image_ids` are the patch images the predictions cover (default: all); the ground truth keeps
    exactly the source meters those patches show, so a partial run is scored fairly.
    """
    covered = set(exported.origins) if image_ids is None else set(image_ids)
    unknown = covered - set(exported.origins)
    if unknown:
        raise DatasetError(f"patch image ids {sorted(unknown)[:5]} have no entry in 'perturbed_patches'")
    mapped = []
    for pred in predictions:
        origin = exported.origins.get(pred.image_id)
        if origin is None:
            raise DatasetError(f"prediction for image {pred.image_id}: not a patch of this exported set")
        est = [_as_estimate(pred)]
        mapped += to_original(est, origin.affine, origin.source_image_id, origin.source_meter_id)
    keep: dict[int, set[int]] = {}
    for pid in covered:
        o = exported.origins[pid]
        keep.setdefault(o.source_image_id, set()).add(o.source_meter_id)
    records = [
        ImageRecord(id=r.id, file_name=r.file_name, width=r.width, height=r.height,
                    meters=tuple(m for m in r.meters if m.id in keep[r.id]),
                    meter_type=r.meter_type, hard=r.hard, source=r.source)
        for r in exported.source_records if r.id in keep
    ]
    return records, mapped


def _as_estimate(pred: Prediction) -> PointerEstimate:
    return PointerEstimate(tip=pred.tip, direction=pred.direction, score=pred.score, meter_id=pred.meter_id)


def _write_png(path: Path, pixels: np.ndarray) -> None:
    ok, data = cv2.imencode(".png", pixels)
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    path.write_bytes(data.tobytes())


def _source_hash(root: str | Path) -> str | None:
    meta = Path(root) / "meta.json"
    if not meta.is_file():
        return None
    value = read_json(meta)
    return value.get("content_hash") if isinstance(value, dict) else None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m benchmark.perturb",
                                     description="Export the paper's scale / mask perturbations as a COCO patch dataset.")
    sub = parser.add_subparsers(dest="command", required=True)
    ex = sub.add_parser("export", help="write one perturbed patch set",
                        description="Write the perturbed meter patches of a split as a COCO dataset (PNG images, "
                                    "patch-pixel ground truth, plus what scoring needs to go back to the source).")
    ex.add_argument("--kind", required=True, choices=("scale", "mask_tip", "mask_tail", "none"))
    ex.add_argument("--value", type=float, help="scale factor s, or mask size γ (required unless --kind none)")
    ex.add_argument("--data", required=True, type=Path, help="source dataset root (DESIGN §2 layout)")
    ex.add_argument("--split", default="test", help="train, val or test (default test)")
    ex.add_argument("--out", required=True, type=Path, help="output dataset root (must not exist unless --force)")
    ex.add_argument("--size", type=int_at_least(1, MAX_PATCH_SIZE), default=DEFAULT_PATCH_SIZE,
                    help=f"patch side in pixels: the input size of the methods to run (default {DEFAULT_PATCH_SIZE}, "
                         f"at most {MAX_PATCH_SIZE})")
    ex.add_argument("--limit", type=positive_int, help="only the first N images of the split")
    ex.add_argument("--force", action="store_true", help="replace an existing output folder")
    ex.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if (args.value is None) != (args.kind == "none"):
        parser.error("--value is required with --kind scale/mask_tip/mask_tail, and meaningless with --kind none")
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="%(message)s")
    try:
        perturbation = Perturbation(args.kind, args.value if args.kind != "none" else 1.0)
        out = export(args.data, args.split, perturbation, args.out, size=args.size, limit=args.limit,
                     force=args.force, progress=not args.quiet)
    except (DatasetError, ValueError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    with fileio.sigterm_as_interrupt():  # `kill` cleans up the temporary output as Ctrl-C does
        raise SystemExit(main())
