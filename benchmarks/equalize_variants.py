"""How do the matcher's contrast-equalisation settings read a split with true pointers? One setting per row.

Each `--variant` is `none` (no equalised round) or `CLIPxTILES` (CLAHE clip limit × tiles per side, as
`HomographyMatcher(equalize=CLIP, equalize_tiles=TILES)`); every split pointer is matched and read with
its true pointers, and each row gives the shares within ±x % of span and the failures:

    nice -n 10 python benchmarks/equalize_variants.py --split val --variant none --variant 4x4 \\
        --variant 2x8 --variant 8x4 --variant 4x2

Session 25 chose 4 × 4 this way on v6 val (docs/sections/reading.md).
"""

from __future__ import annotations

import argparse
import re

import pandas as pd

from benchmark import reading
from benchmark.runner import resolve_data


def parse_variant(text: str) -> dict:
    """`none` → {"equalize": None}; `4x4` → {"equalize": 4.0, "equalize_tiles": 4}."""
    if text == "none":
        return {"equalize": None}
    match = re.fullmatch(r"(\d+(?:\.\d+)?)x(\d+)", text)
    if match is None:
        raise SystemExit(f"--variant {text!r}: expected none or CLIPxTILES, such as 4x4")
    return {"equalize": float(match[1]), "equalize_tiles": int(match[2])}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="val")
    parser.add_argument("--variant", action="append", required=True, help="none or CLIPxTILES (repeatable)")
    parser.add_argument("--limit", type=int, help="only the first N images of the split")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args()
    root = resolve_data(args.data)
    table = {}
    for text in args.variant:
        matcher = reading.HomographyMatcher(**parse_variant(text))
        rows = reading.read_split(root, args.split, oracle_pointers=True, matcher=matcher, limit=args.limit,
                                  progress=not args.quiet)
        metrics = reading.reading_metrics(rows)
        table[text] = {**{f"±{k} %": 100 * v for k, v in metrics["within_pct"].items()},
                       "failed %": 100 * metrics["failure_rate"], **metrics["failures"]}
    print(pd.DataFrame(table).T.fillna(0).round(2).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
