"""Score parameter variants of the Hough baseline on a dataset split (the suite's runner and scorer).

    python benchmarks/tune_hough.py --data ~/.cache/pointer10k/pointer-synth-v1 --split val --limit 300 \\
        --variant polarity=auto --variant max_hubs=0,max_start_frac=0.1

Each `--variant` is a comma-separated list of `HoughParams` fields to change from the defaults; the
defaults are always scored first. Tune on train or val, never on test.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path

import pandas as pd

from baselines.hough import HoughMethod, HoughParams
from benchmark.runner import run


def parse_variant(text: str) -> dict:
    """`a=1,b=x` → {"a": 1, "b": "x"}, typed like the `HoughParams` defaults."""
    defaults = HoughParams()
    out = {}
    for item in filter(None, text.split(",")):
        key, sep, value = item.partition("=")
        if not sep or not hasattr(defaults, key.strip()):
            raise SystemExit(f"variant {text!r}: {item!r} is not FIELD=VALUE of a HoughParams field")
        kind = type(getattr(defaults, key.strip()))
        try:
            out[key.strip()] = kind(value) if kind is not str else value
        except ValueError:
            raise SystemExit(f"variant {text!r}: {value!r} is not a {kind.__name__}") from None
    return out


def score_variants(data: Path, split: str, limit: int | None, variants: list[dict], size: int = 256) -> pd.DataFrame:
    """One row per variant: its changes, AP of OKS / VDS / Vector, Vector AR, median errors, patches/s."""
    rows = []
    for changes in variants:
        method = HoughMethod(input_size=size, params=dataclasses.replace(HoughParams(), **changes))
        result = run(method, data, split, limit=limit, write=False, progress=False)
        m, errors = result.metrics, result.metrics["errors"]
        rows.append({"variant": ",".join(f"{k}={v}" for k, v in changes.items()) or "defaults",
                     "OKS AP": m["oks"]["AP"], "VDS AP": m["vds"]["AP"], "Vector AP": m["vector"]["AP"],
                     "Vector AR": m["vector"]["AR"], "recall@OKS.5": errors["recall_oks50"],
                     "angle° median": errors["angle_deg_median"], "predictions": m["n_predictions"],
                     "patches/s": result.timing["patches_per_s"]})
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="dataset root (DESIGN §2 layout)")
    parser.add_argument("--split", default="val", help="train or val (default val)")
    parser.add_argument("--limit", type=int, default=300, help="first N images of the split (default 300)")
    parser.add_argument("--size", type=int, default=256, help="patch side (default 256)")
    parser.add_argument("--variant", action="append", default=[], help="FIELD=VALUE[,FIELD=VALUE…]; repeatable")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    variants = [{}] + [parse_variant(v) for v in args.variant]
    table = score_variants(args.data.expanduser(), args.split, args.limit, variants, args.size)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))


if __name__ == "__main__":
    main()
