"""`python -m pointer10k SUBCOMMAND`: one argparse parser; each module registers its own subcommands."""

from __future__ import annotations

import argparse
import logging
import os
import sys

from . import __version__
from .build import register as register_build
from .build import register_verify
from .coco import register as register_convert
from .fileio import OutputExistsError, sigterm_as_interrupt
from .show import register as register_show
from .split import register as register_split
from .stats import register as register_stats
from .synth.cli import register as register_synth

log = logging.getLogger("pointer10k")

REGISTRARS = [
    register_convert,
    register_split,
    register_build,
    register_verify,
    register_stats,
    register_show,
    register_synth,
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m pointer10k",
        description="Pointer-10K dataset tooling: VIA → COCO, 7:2:1 split with held-out hard types, "
                    "≤1280 px resizing, statistics and contact sheets.")
    parser.add_argument("--version", action="version", version=f"pointer10k {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bars, warnings only")
    subparsers = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", required=True)
    for register in REGISTRARS:
        register(subparsers)
    for sub in subparsers.choices.values():  # the global flags also work after the subcommand
        sub.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="debug logging")
        sub.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                         help="no progress bars, warnings only")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        with sigterm_as_interrupt():
            return int(args.func(args) or 0)
    except (ValueError, OutputExistsError) as e:  # DatasetError is a ValueError
        if args.verbose:
            log.exception("failed")
        print(f"error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly (Python docs' recipe)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except KeyboardInterrupt:
        print("error: interrupted; no partial output was left", file=sys.stderr)
        return 130
