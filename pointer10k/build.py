"""The whole pipeline into the DESIGN §2 layout: VIA → COCO → 7:2:1 split → ≤1280 px `%012d.jpg` images → meta.json.

Everything is built in a temporary sibling of the output folder and renamed into place at the end,
so a failure leaves no dataset behind. The output is a function of the inputs and the seed only:
`content_hash` in meta.json (annotations + images) is identical for identical inputs and seeds.
"""

from __future__ import annotations

import datetime
import os
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

from . import __version__, coco, fileio, resize
from . import split as splitting
from .argtypes import positive_int
from .groundtruth import DatasetError, ImageRecord, image_file_name, load_coco, read_json
from .parallel import thread_map
from .portable import portable_opencv
from .protocol import HARD_TEST_FRACTION, MAX_IMAGE_WIDTH, PROTOCOL_VERSION, SPLITS


CONTENT_HASH_METHOD = ("sha256 of the sorted lines '<sha256>  <path>' over annotations/*.json and "
                       "images/<split>/*.jpg (paths relative to the dataset root)")


def build(via_files: Sequence[str | Path], images_dir: str | Path, out_root: str | Path, seed: int = 0,
          force: bool = False, *, hard_fraction: float = HARD_TEST_FRACTION, hard_types: Sequence[str] | None = None,
          name: str | None = None, workers: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Build a dataset at `out_root` from VIA files and their image folder; return the meta.json dict."""
    via_files = [Path(p) for p in via_files]
    images_dir, out_root = Path(images_dir), Path(out_root)
    workers = workers or min(8, os.cpu_count() or 1)

    with fileio.atomic_output_dir(out_root, force=force, inputs=[*via_files, images_dir]) as tmp:
        records, infos = coco.convert(via_files, images_dir, workers=workers, progress=progress)
        result = splitting.split(records, seed=seed, hard_fraction=hard_fraction, hard_types=hard_types)
        jobs: list[tuple[str, ImageRecord]] = [(s, r) for s in SPLITS for r in result.splits[s]]
        for s in SPLITS:
            (tmp / "images" / s).mkdir(parents=True)

        def export(job: tuple[str, ImageRecord]) -> tuple[int, int]:
            s, r = job
            return resize.export_image(infos[r.file_name], tmp / "images" / s / image_file_name(r.id))

        # OpenCV's portable code, set once around all threads (the switch is process-wide): the
        # resized images come out the same on every CPU.
        with portable_opencv():
            sizes = thread_map(export, jobs, workers, "writing images", progress)

        out: dict[str, list[ImageRecord]] = {s: [] for s in SPLITS}
        for (s, r), (w, h) in zip(jobs, sizes):
            out[s].append(replace(resize.scale_record(r, w, h), file_name=image_file_name(r.id)))
        relpaths = []
        for s in SPLITS:
            rel = f"annotations/ann_{s}.json"
            fileio.atomic_write_json(tmp / rel, coco.from_records(out[s]))
            relpaths.append(rel)
            relpaths.extend(f"images/{s}/{r.file_name}" for r in out[s])

        meta = {
            "name": name or out_root.name,
            "tool": "pointer10k", "tool_version": __version__, "protocol": PROTOCOL_VERSION,
            "sources": {"via": [{"path": str(p), "sha256": fileio.sha256_file(p)} for p in via_files],
                        "images": str(images_dir)},
            **result.summary(),
            "max_image_width": MAX_IMAGE_WIDTH,
            "resized_images": sum(infos[r.file_name].width > MAX_IMAGE_WIDTH for _, r in jobs),
            "reencoded_images": sum(resize.needs_reencode(infos[r.file_name]) for _, r in jobs),
            "content_hash": fileio.manifest_hash(tmp, relpaths),
            "content_hash_method": CONTENT_HASH_METHOD,
            "source_files": {str(r.id): r.file_name for _, r in sorted(jobs, key=lambda j: j[1].id)},
            "built_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        }
        fileio.atomic_write_json(tmp / "meta.json", meta, indent=2)
    return meta  # reported by the CLI: make_synthetic builds into a temporary folder, whose name means nothing


def content_hash(root: str | Path) -> str:
    """Recompute a built dataset's `content_hash` from the files under `root` (see CONTENT_HASH_METHOD)."""
    root = Path(root)
    relpaths = [f"annotations/{p.name}" for p in (root / "annotations").glob("ann_*.json")]
    relpaths += [f"images/{s}/{p.name}" for s in SPLITS for p in (root / "images" / s).glob("*.jpg")]
    if not relpaths:
        raise DatasetError(f"{root}: no annotation or image files (expected the DESIGN §2 layout)")
    return fileio.manifest_hash(root, relpaths)


def verify(root: str | Path) -> tuple[bool, str, str]:
    """(matches, recorded hash, recomputed hash) of the dataset at `root` against its meta.json."""
    root = Path(root)
    meta = read_json(root / "meta.json")
    recorded = meta.get("content_hash") if isinstance(meta, dict) else None
    if not isinstance(recorded, str):
        raise DatasetError(f"{root / 'meta.json'}: field 'content_hash' is missing or not a string, got {recorded!r}")
    actual = content_hash(root)
    return actual == recorded, recorded, actual


def file_differences(root: str | Path) -> list[str]:
    """Where a dataset's files and its annotations disagree: per split, images named but missing, images
    present but not named. (meta.json keeps one hash over all files, so a changed file cannot be named.)"""
    root = Path(root)
    lines = []
    for s in SPLITS:
        ann = root / "annotations" / f"ann_{s}.json"
        if not ann.is_file():
            lines.append(f"{ann}: missing")
            continue
        named = {r.file_name for r in load_coco(ann)}
        present = {p.name for p in (root / "images" / s).glob("*.jpg")}
        for kind, names in (("missing", named - present), ("not in the annotations", present - named)):
            if names:
                shown = ", ".join(sorted(names)[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
                lines.append(f"images/{s}: {len(names)} {kind}: {shown}")
    return lines


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "build", help="VIA files + images → a dataset in the DESIGN §2 layout",
        description="Convert, split 7:2:1 (hard types only in test), write images as %012d.jpg (wider than "
                    f"{MAX_IMAGE_WIDTH} px scaled to {MAX_IMAGE_WIDTH} px, labels with them) and meta.json, "
                    "atomically into ROOT.")
    p.add_argument("--via", required=True, nargs="+", action="extend", metavar="FILE", help="VIA file(s); repeatable")
    p.add_argument("--images", required=True, metavar="DIR", help="folder the VIA file names are relative to")
    p.add_argument("--out", required=True, metavar="ROOT", help="dataset folder to create")
    splitting.add_split_arguments(p)
    p.add_argument("--name", default=None, help="dataset name for meta.json (default: the folder name)")
    p.add_argument("--workers", type=positive_int, default=None, help="image writer threads (default: CPU count, ≤ 8)")
    p.add_argument("--force", action="store_true", help="replace an existing non-empty ROOT")
    p.set_defaults(func=_run_build)


def register_verify(subparsers) -> None:
    p = subparsers.add_parser("verify", help="check a built dataset's files against meta.json's content_hash",
                              description="Recompute the content hash of ROOT's annotation and image files and "
                                          "compare it with meta.json (exit 1 on a mismatch).")
    p.add_argument("root", metavar="ROOT", help="dataset root (DESIGN §2 layout)")
    p.set_defaults(func=_run_verify)


def _run_verify(args) -> int:
    ok, recorded, actual = verify(args.root)
    if ok:
        print(f"{args.root}: ok, content hash {actual}")
        return 0
    print(f"{args.root}: MISMATCH: meta.json says {recorded}, the files hash to {actual}")
    for line in file_differences(args.root) or ["every image the annotations name is there and no other: an "
                                                "annotation file or an image's content changed"]:
        print(f"  {line}")
    return 1


def _run_build(args) -> int:
    meta = build(args.via, args.images, args.out, seed=args.seed, force=args.force,
                 hard_fraction=args.hard_fraction, hard_types=splitting.parse_types(args.hard_types),
                 name=args.name, workers=args.workers, progress=not args.quiet)
    counts = ", ".join(f"{s} {c['images']}" for s, c in meta["counts"].items())
    print(f"built {args.out}: {counts} images; test hard share {100 * meta['hard_share_test']:.1f}%; "
          f"content hash {meta['content_hash'][:16]}")
    return 0
