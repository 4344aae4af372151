"""The matcher's box agreement for the TRUE template → image homography of every meter of a split.

The true view should agree with its meter box almost perfectly (≈ 1); where it does not, the matcher's
plate model (`benchmark.reading.plausibility`) does not fit the dataset's boxes, and correct keypoint
models get refused.

    python benchmarks/true_view_box_agreement.py --data ~/.cache/pointer10k/pointer-synth-v6 --split test
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from benchmark.reading.pipeline import template_meters_of
from benchmark.reading.plausibility import box_agreement
from benchmark.reading.templates import TEMPLATES_DIR, load_templates
from benchmark.reading.truth import load_truth
from pointer10k.groundtruth import load_split


def agreements(root: Path, split: str) -> pd.DataFrame:
    records, _ = load_split(root, split)
    truth, templates = load_truth(root, records), load_templates(root / TEMPLATES_DIR)
    rows = []
    for record in records:
        for meter in record.meters:
            true = truth[(record.id, meter.id)]
            template = templates[true.template]
            k = template_meters_of([meter.bbox], template)[0]
            rows.append({"family": true.template.split("-")[1],
                         "agreement": box_agreement(true.homography, template.meters[k].bbox, meter.bbox)})
    return pd.DataFrame(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--split", default="test")
    parser.add_argument("--below", type=float, default=0.93, help="count meters below this agreement")
    args = parser.parse_args()
    df = agreements(args.data.expanduser(), args.split)
    table = df.groupby("family").agreement.agg(["count", "median", "min"])
    table[f"below_{args.below}"] = df.assign(low=df.agreement < args.below).groupby("family").low.sum()
    print(table.to_string(float_format=lambda v: f"{v:.3f}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
