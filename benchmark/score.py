"""`python -m benchmark.score`: score a prediction file against a split, print Table I, write metrics.json.

Exit status 0 on success, 2 on invalid input (the message names the file, record, field and image
id) and when the output exists and --force was not given.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import Sequence

from pointer10k.fileio import OutputExistsError, check_output_path
from pointer10k.groundtruth import DatasetError, load_coco, split_paths
from pointer10k.protocol import canonical_split

from .breakdown import GROUPINGS, breakdown, breakdown_table
from .metrics import evaluate, save_metrics
from .perturb import load_export, to_source
from .predictions import PredictionError, load_predictions
from .tables import errors_line, metrics_table, table_csv, table_markdown, table_text

log = logging.getLogger("benchmark.score")
FORMATS = {"text": table_text, "markdown": table_markdown, "csv": table_csv}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m benchmark.score",
        description="Score pointer predictions (DESIGN §5 format) with OKS, VDS and the joint vector metric.")
    parser.add_argument("--pred", required=True, type=Path, help="prediction file (wrapped object or bare list)")
    truth = parser.add_mutually_exclusive_group(required=True)
    truth.add_argument("--data", type=Path, help="dataset root in the COCO layout (use with --split)")
    truth.add_argument("--gt", type=Path, help="a COCO annotation file instead of --data/--split")
    parser.add_argument("--split", default="test_pointer", type=_split,
                        help="split under --data: train, val or test (default test)")
    parser.add_argument("--out", type=Path, help="write metrics.json here")
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")
    parser.add_argument("--format", choices=sorted(FORMATS), default="text", help="table style printed (default text)")
    parser.add_argument("--by", choices=sorted(GROUPINGS),
                        help="also print scores per subset: hard vs regular types, meter family or meter type")
    return parser


def _split(name: str) -> str:
    try:
        return canonical_split(name)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        gt_path = args.gt if args.gt is not None else split_paths(args.data, args.split)[0]
        images = load_coco(gt_path)
        predictions = load_predictions(args.pred, image_ids={im.id for im in images})
        if args.gt is None and predictions.split not in (None, args.split):
            log.warning("%s was made for %s but is scored against %s", args.pred, predictions.split, args.split)
        if predictions.image_ids is not None and len(predictions.image_ids) < len(images):  # ids are unique
            log.info("%s covers %d of the %d images (its image_ids, e.g. a --limit run): scored on those",
                     args.pred, len(predictions.image_ids), len(images))
            images = predictions.covered(images)
        # Every file of the dataset is an input when scoring against it (not only this split's), also when
        # --gt names one of its annotation files (DESIGN §2: ROOT/annotations/ann_*.json).
        in_dataset = args.gt is None or Path(gt_path).absolute().parent.name == "annotations"
        inputs = [args.pred, Path(gt_path).absolute().parent.parent if in_dataset else gt_path]
        if args.out is not None:
            check_output_path(args.out, args.force, inputs=inputs)  # before the scoring
            if Path(args.out).is_dir():
                raise OutputExistsError(f"{args.out}: is a folder; --out names the metrics.json file to write")
        scored = predictions.predictions
        exported = load_export(gt_path)
        if exported is not None:  # an exported perturbed patch set: score in the source's original pixels
            images, scored = to_source(scored, exported, image_ids=[im.id for im in images])
        metrics = evaluate(images, scored)
        subsets = None if args.by is None else breakdown(images, scored, args.by, overall=metrics)
    except (PredictionError, DatasetError, OutputExistsError) as e:  # exit 2, as every command of the suite
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.out is not None:  # before the table, so that a closed stdout (`| head`) loses nothing
        save_metrics(args.out, metrics, force=args.force, inputs=inputs)
        log.info("wrote %s", args.out)
    try:
        sys.stdout.write(FORMATS[args.format](metrics_table(metrics)))
        if args.format == "text":
            sys.stdout.write(errors_line(metrics["errors"]))
        if subsets is not None:
            sys.stdout.write(("\n" if args.format != "csv" else "") + breakdown_table(subsets, args.format))
        sys.stdout.flush()
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly (Python docs' recipe)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


if __name__ == "__main__":
    sys.exit(main())
