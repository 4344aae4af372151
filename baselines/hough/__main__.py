"""`python -m baselines.hough --debug-dir DIR`: the Hough baseline's intermediate images for a few patches."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from benchmark.perturb import MAX_PATCH_SIZE
from pointer10k.argtypes import int_at_least, positive_int
from pointer10k.fileio import OutputExistsError
from pointer10k.groundtruth import DatasetError

from .debug import debug_split


def _folder(text: str) -> Path:
    """A non-empty path: `Path("")` would be the current folder."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path; give a new folder")
    return Path(text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.hough",
        description="Write, for the first meter patches of a split, the binarised image and skeleton of each "
                    "polarity and the detected lines, centre hypotheses and pointers (true pointers in magenta).")
    parser.add_argument("--debug-dir", type=_folder, required=True,
                        help="output folder (new, or an earlier debug folder with --force)")
    parser.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="val", help="train, val or test (default val)")
    parser.add_argument("--limit", type=positive_int, default=8, help="number of patches (default 8)")
    parser.add_argument("--size", type=int_at_least(1, MAX_PATCH_SIZE), default=256,
                        help=f"patch side in pixels (default 256, at most {MAX_PATCH_SIZE})")
    parser.add_argument("--perturb", metavar="KIND=V", help="scale=0.5, mask_tip=5 or mask_tail=11")
    parser.add_argument("--force", action="store_true", help="replace an existing debug folder")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        out = debug_split(args.data, args.split, args.debug_dir, args.limit, args.size, args.perturb, args.force)
    except (OutputExistsError, DatasetError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"debug images: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
