"""`python -m benchmark.run --method vdn`: score a method on a split and print Table I and Table II lines."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Sequence

from pointer10k import fileio
from pointer10k.argtypes import int_at_least, positive_int
from pointer10k.groundtruth import DatasetError

from .allocator import keep_freed_memory
from .geometry import Perturbation
from .method import add_method_option_argument, parse_method_options
from .runner import DEFAULT_BATCH_SIZE, resolve_data, run, table_two_line


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m benchmark.run",
        description="Run a pointer detection method on a split, score it (OKS, VDS, vector AP) and write "
                    "predictions.json, metrics.json, timing.json, table.md and table.csv to a run folder.")
    parser.add_argument("--method", default="vdn",
                        help="vdn, vdn-tta (flip test-time augmentation), vdn-ensemble (the 256 and 384 px "
                             "VDNs pooled), hough, or a plugin as package.module:ClassName (default vdn)")
    parser.add_argument("--data", type=Path,
                        help="dataset root (DESIGN §2 layout); default: the embedded Pointer-Synth set, built on first use")
    parser.add_argument("--split", default="test", help="train, val or test (default test)")
    parser.add_argument("--checkpoint", type=Path, help="model weights for methods that take them (vdn)")
    add_method_option_argument(parser)
    parser.add_argument("--perturb", metavar="KIND=V", help="scale=0.5, mask_tip=5 or mask_tail=11 (DESIGN §7)")
    parser.add_argument("--limit", type=positive_int, help="only the first N images of the split")
    parser.add_argument("--batch-size", type=positive_int, default=DEFAULT_BATCH_SIZE,
                        help=f"patches per method call (default {DEFAULT_BATCH_SIZE})")
    parser.add_argument("--device", help="cpu or cuda (methods that use torch)")
    parser.add_argument("--out", type=Path,
                        help="run folder (default results/<method>-<split>[-<perturbation>])")
    parser.add_argument("--visualize", type=int_at_least(0), default=0, metavar="K",
                        help="also write visualize.png: K patches with ground truth and detections, failures in red")
    parser.add_argument("--force", action="store_true", help="replace an existing run folder")
    parser.add_argument("--quiet", action="store_true", help="no progress bars or log lines, only the tables")
    # Leaderboard shortcut (issue 8): score the finished run folder again as entry NAME.
    parser.add_argument("--submit", metavar="NAME", help="also record the run as leaderboard entry NAME")
    parser.add_argument("--entries", type=Path, help="leaderboard entries folder for --submit (default leaderboard/entries)")
    parser.add_argument("--submit-read", action="store_true",
                        help="with --submit: also read the pointers end to end (leaderboard.submit --read)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="%(message)s")
    keep_freed_memory()  # every method timed under the same allocator (benchmark.allocator)
    try:
        if args.submit_read and not args.submit:
            print("error: --submit-read goes with --submit NAME", file=sys.stderr)
            return 2
        if args.submit and (args.limit or Perturbation.parse(args.perturb).kind != "none"):
            print("error: --submit needs a full, unperturbed run (no --limit, no --perturb)", file=sys.stderr)
            return 2
        if args.submit:  # a bad or taken name, or a set --submit-read cannot read, is refused before the run
            from leaderboard.submit import new_entry_path, reading_inputs

            new_entry_path(args.submit, *([args.entries] if args.entries else []))
            if args.submit_read:
                reading_inputs(resolve_data(args.data))
        result = run(args.method, args.data, args.split, checkpoint=args.checkpoint, perturb=args.perturb,
                     limit=args.limit, batch_size=args.batch_size, device=args.device, out=args.out,
                     visualize=args.visualize, force=args.force, progress=not args.quiet,
                     method_options=parse_method_options(args.method_option))
    except (DatasetError, ValueError, FileExistsError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from .tables import table_text

    print(f"data: {result.timing['data']} ({result.timing['split']})")
    perturbation = result.timing["perturbation"]
    condition = "no perturbation" if perturbation == "none" else f"perturbation {perturbation}"
    print(f"Table I  {result.timing['method']} on {result.timing['split']}, {condition}")
    print(table_text(result.table), end="")
    print(table_two_line(result.metrics, result.timing))
    if result.out_dir is not None:
        print(f"results: {result.out_dir}")
    if args.submit:
        return _submit(result.out_dir, args)
    return 0


def _submit(run_dir: Path, args: argparse.Namespace) -> int:
    """`--submit NAME`: hand the run folder to the leaderboard (python -m leaderboard.submit's API)."""
    from leaderboard.submit import submit_run

    options = {"entries_dir": args.entries} if args.entries else {}
    options.update(read=args.submit_read, progress=not args.quiet)
    try:
        entry = submit_run(run_dir, args.submit, args.data, args.split, **options)
    except (ValueError, FileExistsError) as e:
        print(f"error: --submit: {e}", file=sys.stderr)
        return 2
    print(f"leaderboard entry: {entry} (rebuild the board with python -m leaderboard.build)")
    return 0


if __name__ == "__main__":
    with fileio.sigterm_as_interrupt():  # `kill` cleans up the temporary output as Ctrl-C does
        raise SystemExit(main())
