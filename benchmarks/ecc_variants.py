"""How do the ECC stage's settings read the meters keypoints leave to it? True pointers, one setting per row.

The meters come from a readings.csv of `benchmark.read --oracle-pointers` on the same split: those whose
homography came from ECC or failed there (since session 25 also those that fell through ECC to an equalised
keypoint round's affine or weak model). Each is matched again by the full matcher with the ECC settings of
each `--variant` and read with its true pointers; every row counts the pointers within ±5 % and ±1 % of
span, failed, and read more than 5 % off (or out of range):

    python -m benchmark.read --oracle-pointers --split val --out results/read/oracle-pointers-val
    nice -n 10 python benchmarks/ecc_variants.py --readings results/read/oracle-pointers-val/readings.csv \\
        --variant default --variant highpass=0 --variant highpass=0.03 --variant rotations=0,-10,10,-20,20

A variant is `default` or comma-free `name=value` settings of `EccAligner` joined by `;` (a tuple setting
takes comma-separated numbers, `motions` names). Session 15 chose `highpass = 0.05` and the handing-on of
diverged pyramid levels this way, on the val readings of session 11's matcher (commit d2b92dc).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import pandas as pd

from benchmark import reading
from benchmark.runner import resolve_data

HANDED_TO_ECC = ("ecc", "")  # homography_stage of the meters the dense stage decides
# Since session 25, a meter that reaches the equalised round's affine or weak model went through the dense
# stage from the box first, and it failed there.
AFTER_ECC = ("-eq-affine", "-eq-weak")


def decided_by_ecc(stages: pd.Series) -> pd.Series:
    """Which readings.csv rows the dense stage decided (it gave the homography or failed before a fallback)."""
    return stages.isin(HANDED_TO_ECC) | stages.str.contains("|".join(AFTER_ECC), regex=True)


def parse_variant(text: str) -> dict:
    """`default` → {}; `highpass=0.03;rotations=0,-15,15` → EccAligner keyword arguments."""
    if text == "default":
        return {}
    fields = [f.name for f in dataclasses.fields(reading.EccAligner)]
    out = {}
    for part in text.split(";"):
        name, _, value = part.partition("=")
        if name not in fields or not value:
            raise SystemExit(f"--variant {text!r}: {part!r} is not name=value of an EccAligner setting "
                             f"({', '.join(fields)})")
        default = getattr(reading.EccAligner(), name)
        if isinstance(default, tuple):
            items = value.split(",")
            out[name] = tuple(items) if name == "motions" else tuple(float(v) for v in items)
        else:
            out[name] = type(default)(value)
    return out


def reread(root: Path, split: str, meters: set[tuple[int, int]], ecc: dict, progress: bool) -> pd.DataFrame:
    """readings.csv rows of `meters`, matched with the `ecc` settings and read with their true pointers."""
    matcher = reading.HomographyMatcher(ecc=reading.EccAligner(**ecc))
    return reading.read_split(root, split, oracle_pointers=True, matcher=matcher, meters=meters, progress=progress)


def counts(rows: pd.DataFrame) -> dict:
    error = pd.to_numeric(rows.error_pct, errors="coerce").abs()
    failure = rows.failure.fillna("").astype(str)
    failed = failure != ""
    return {"pointers": len(rows), "within ±5 %": int((error <= 5).sum()), "within ±1 %": int((error <= 1).sum()),
            "failed": int((failed & (failure != reading.OUT_OF_RANGE)).sum()),
            "wrong": int(((error > 5) | (failure == reading.OUT_OF_RANGE)).sum())}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--readings", type=Path, required=True, help="readings.csv of benchmark.read --oracle-pointers")
    parser.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="val")
    parser.add_argument("--variant", action="append", default=[], help="default, or name=value[;name=value]")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    variants = [(v, parse_variant(v)) for v in (args.variant or ["default"])]
    baseline = pd.read_csv(args.readings, keep_default_na=False)
    selected = baseline[decided_by_ecc(baseline.homography_stage)]
    root = resolve_data(args.data)
    meters = set(zip(selected.image_id, selected.meter_id))
    table = {"readings.csv as given": counts(selected)}
    for name, ecc in variants:
        table[name] = counts(reread(root, args.split, meters, ecc, not args.quiet))
    print(pd.DataFrame(table).T.to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
