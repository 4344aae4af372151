"""`python -m pointer10k synth` and `make-synthetic`: thin argparse layers over `synthesize` and `make_synthetic`."""

from __future__ import annotations

import time

from ..argtypes import int_at_least, positive_int
from .generate import DEFAULT_IMAGES, make_synthetic, synthesize
from .types import GENERATOR_VERSION, GENERATOR_VERSIONS

MAX_IMAGES = 1_000_000  # a mistyped count (an extra zero or ten) fails at once instead of filling the disk


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "synth", help="render Pointer-Synth images with VIA labels and extras.json",
        description="Render procedural analog-meter photographs with exact labels: DIR/images/*.jpg, "
                    "DIR/via_project.json (meter rects, pointer polylines tip → tail), DIR/extras.json (pivots, "
                    "scale points, readings, true tails, template → image homographies); with --templates also "
                    "DIR/templates/ (each type's frontal template, for benchmark.read).")
    _common(p, "DIR", "output folder to create")
    p.add_argument("--images", type=int_at_least(1, MAX_IMAGES), required=True, metavar="N",
                   help=f"number of images (at most {MAX_IMAGES:,})")
    p.add_argument("--templates", action="store_true",
                   help="also write templates/ (make-synthetic always does; benchmark.read needs them)")
    p.set_defaults(func=_run_synth)
    q = subparsers.add_parser(
        "make-synthetic", help="synthesize and build the embedded default dataset (DESIGN §2 layout)",
        description="Synthesize Pointer-Synth images, then build them like real data (VIA → COCO, 7:2:1 split "
                    "with held-out hard types, ≤1280 px) into ROOT, with extras.json and templates/ alongside.")
    _common(q, "ROOT", "dataset folder to create")
    q.add_argument("--images", type=int_at_least(1, MAX_IMAGES), default=DEFAULT_IMAGES, metavar="N",
                   help=f"number of images (default {DEFAULT_IMAGES}, like Pointer-10K)")
    q.set_defaults(func=_run_make)


def _common(p, metavar: str, help_out: str) -> None:
    p.add_argument("--out", required=True, metavar=metavar, help=help_out)
    p.add_argument("--seed", type=int_at_least(0), default=0,
                   help="seed ≥ 0 (default 0); same seed and arguments, same bytes")
    p.add_argument("--types", default=None, metavar="T,...",
                   help="meter families (round, square, window, dual, water), type ids, id ranges (240-739) or names; "
                        "ids past 239 are designs outside the default pool (default: the 240 default types)")
    p.add_argument("--workers", type=positive_int, default=None, help="worker processes (default: CPU count)")
    p.add_argument("--force", action="store_true", help="replace an existing non-empty output folder")
    p.add_argument("--generator-version", type=int, choices=GENERATOR_VERSIONS, default=GENERATOR_VERSION,
                   metavar="V", help=f"render as generator version V ({', '.join(map(str, GENERATOR_VERSIONS))}; "
                                     f"default {GENERATOR_VERSION}); each version keeps its bytes, so version 6 "
                                     "rebuilds the benchmark's default dataset")


def _run_synth(args) -> int:
    start = time.perf_counter()
    out = synthesize(args.out, args.images, args.seed, types=args.types, workers=args.workers, force=args.force,
                     progress=not args.quiet, templates=args.templates, version=args.generator_version)
    dt = time.perf_counter() - start
    print(f"synthesized {args.images} images into {out} in {dt:.1f} s ({args.images / dt:.1f} images/s)")
    return 0


def _run_make(args) -> int:
    out = make_synthetic(args.out, args.images, args.seed, workers=args.workers, force=args.force, types=args.types,
                         progress=not args.quiet, version=args.generator_version)
    print(f"built Pointer-Synth dataset at {out}")
    return 0
