"""`python -m benchmark.read --method hough`: read meters end to end (Sec. III-A) and score the readings."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Sequence

from pointer10k import fileio
from pointer10k.argtypes import positive_int
from pointer10k.groundtruth import DatasetError

from .allocator import keep_freed_memory
from .method import add_method_option_argument, parse_method_options
from .reading import REFINEMENTS, meter_size_frame, metrics_frame, pointer_kind_frame, run_reading
from .reading.rectify import add_rectify_arguments, check_rectify_arguments, scale_label


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m benchmark.read",
        description="Read every labelled pointer of a split through the paper's pipeline (template, homography, "
                    "Eq. 1 projection of the scale points, Eq. 2 reading) and compare with the true readings of "
                    "extras.json. Writes readings.csv and reading_metrics.json to the output folder.")
    parser.add_argument("--method", help="vdn, vdn-tta (flip test-time augmentation), vdn-ensemble (the 256 and "
                                         "384 px VDNs pooled), hough, or a plugin as package.module:ClassName "
                                         "(not with --pred or --oracle-pointers)")
    parser.add_argument("--pred", type=Path,
                        help="read the pointers of this prediction file (DESIGN §5, as benchmark.run writes it) "
                             "instead of running a method; it is read as data, nothing in it runs")
    parser.add_argument("--data", type=Path, help="dataset root with extras.json and templates/ "
                                                  "(default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="test", help="train, val or test (default test)")
    parser.add_argument("--oracle-pointers", action="store_true",
                        help="read the labelled tip and tail instead of a method's pointers")
    parser.add_argument("--oracle-homography", action="store_true",
                        help="use the true template → image homography instead of keypoint matching")
    parser.add_argument("--interpolation", default="chord", choices=("chord", "arc"),
                        help="chord: the paper's Eq. 2 between scale points (default); arc: by angle on the "
                             "circle through a round scale's points, in the template frame")
    parser.add_argument("--detector", default="sift+orb", choices=("sift+orb", "sift", "orb"),
                        help="keypoints for matching; sift+orb tries ORB where SIFT fails (default)")
    parser.add_argument("--refine", default="ecc", choices=REFINEMENTS,
                        help="dense stage after the keypoints: ecc aligns template and image by intensity (ECC) "
                             "where keypoint matching fails (default); ecc+polish also polishes keypoint "
                             "homographies; none: keypoints only")
    parser.add_argument("--no-equalize", dest="equalize", action="store_false",
                        help="no second round of keypoints on contrast-equalised (CLAHE) patches, which is tried "
                             "where no detector is sure on the plain ones (the matcher before session 25)")
    parser.add_argument("--no-search", dest="search", action="store_false",
                        help="no rotation search where every other stage fails: such meters are reported as "
                             "failed (the matcher before session 32)")
    parser.add_argument("--rectify", action="store_true",
                        help="run the method on each meter's frontal view, warped back through its homography into "
                             "the template's frame, instead of on the image's patch (patch methods such as vdn; "
                             "meters without a homography are not detected)")
    add_rectify_arguments(parser)
    parser.add_argument("--checkpoint", type=Path, help="model weights for methods that take them (vdn)")
    add_method_option_argument(parser)
    parser.add_argument("--device", help="cpu or cuda (methods that use torch)")
    parser.add_argument("--batch-size", type=positive_int, default=16, help="patches per method call (default 16)")
    parser.add_argument("--limit", type=positive_int, help="only the first N images of the split")
    parser.add_argument("--out", type=Path,
                        help="output folder (default results/reading-<method>[-rect[<F> if given][-plain]]-<split>"
                             "[-oracle-h][-<detector>][-refine-<refine>][-no-eq][-no-search][-arc], each part only "
                             "where it differs from the default)")
    parser.add_argument("--force", action="store_true", help="replace an existing output folder")
    parser.add_argument("--quiet", action="store_true", help="no progress bars or log lines, only the table")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    check_rectify_arguments(parser, args)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="%(message)s")
    keep_freed_memory()  # every method timed under the same allocator (benchmark.allocator)
    try:
        _, metrics, out_dir = run_reading(
            args.method, args.data, args.split, oracle_pointers=args.oracle_pointers,
            oracle_homography=args.oracle_homography, out=args.out, checkpoint=args.checkpoint, device=args.device,
            batch_size=args.batch_size, detector=args.detector, refine=args.refine, equalize=args.equalize,
            interpolation=args.interpolation, limit=args.limit, force=args.force, progress=not args.quiet,
            method_options=parse_method_options(args.method_option), predictions=args.pred, rectify=args.rectify,
            rectify_scale=args.rectify_scale, search=args.search, plain_view=args.plain_view)
    except (DatasetError, ValueError, FileExistsError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rectified = ""
    if metrics["rectify"]:
        plain = " + plain view" if metrics["plain_view"] else ""
        rectified = f" on rectified views ({scale_label(metrics['rectify_scale'])} × box{plain})"
    label = metrics["method"] + rectified
    label += " + true homography" if metrics["oracle_homography"] else " + keypoint homography"
    label += f" ({metrics['interpolation']})"
    print(f"data: {metrics['data']} ({metrics['split']})")
    print(metrics_frame(metrics, label).to_string(float_format=lambda v: f"{v:.2f}"))
    sizes = meter_size_frame(metrics)
    if len(sizes):
        print(sizes.to_string(float_format=lambda v: f"{v:.2f}"))
    kinds = pointer_kind_frame(metrics)
    if len(kinds):
        print(kinds.to_string(float_format=lambda v: f"{v:.2f}"))
    if metrics["homography_stages"]:
        print("homography: " + ", ".join(f"{k} {v}" for k, v in metrics["homography_stages"].items()))
    if metrics["failures"]:
        print("failures: " + ", ".join(f"{k} {v}" for k, v in metrics["failures"].items()))
    print(f"results: {out_dir}")
    return 0


if __name__ == "__main__":
    with fileio.sigterm_as_interrupt():  # `kill` cleans up the temporary output as Ctrl-C does
        raise SystemExit(main())
