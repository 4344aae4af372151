"""What the VDN's readings gain from detecting on each meter's rectified (frontal) view, by how tilted the view is.

`benchmark.read --rectify` runs the method on each meter's view warped back through its homography into
the template's frame (`benchmark.reading.rectify`). This script compares, with the TRUE homography (so
that matching errors stay out), the readings of the VDN's detections on the plain patches (a prediction
file of `benchmark.run`) with those on the rectified views, on the meters whose view is at least as
tilted as `--max-aniso` says (the ratio of the smaller to the larger singular value of H's Jacobian at
the template centre: 1 frontal, cos 45° ≈ 0.71 at 45°).

    python -m benchmark.run --method vdn --split val --out results/vdn-val
    python benchmarks/rectified_views.py --split val --pred results/vdn-val/predictions.json

`--rectify-scale` sets the frontal patch's side or sides (× the template box; default the VDN's own: 1.0,
1.1 and 1.25 pooled since session 33, 1.1 in sessions 28–32; session 27's numbers were measured at the
protocol's 1.25).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from baselines.vdn.method import VDNMethod
from benchmark.defaults import default_dataset_root
from benchmark.predictions import load_predictions
from benchmark.reading import load_truth, read_split, reading_metrics
from pointer10k.argtypes import positive_float
from pointer10k.groundtruth import load_split
from pointer10k.synth.types import TEMPLATE_SIZE


def anisotropy(homography: np.ndarray, at=(TEMPLATE_SIZE / 2, TEMPLATE_SIZE / 2)) -> float:
    """Smaller over larger singular value of the homography's Jacobian at `at` (template pixels)."""
    p = homography @ np.array([at[0], at[1], 1.0])
    jacobian = (homography[:2, :2] * p[2] - np.outer(p[:2], homography[2, :2])) / p[2] ** 2
    s = np.linalg.svd(jacobian, compute_uv=False)
    return float(s[1] / s[0])


def compare(root: Path, split: str, pred: Path, max_aniso: float, vdn: VDNMethod,
            rectify_scale: float | Sequence[float] | None = None) -> pd.DataFrame:
    """readings.csv rows of both passes (column `views`: original or rectified) on the selected meters."""
    records, _ = load_split(root, split)
    records = load_predictions(pred, image_ids={r.id for r in records}).covered(records)  # both passes: its images
    tilted = {key for key, meter in load_truth(root, records).items() if anisotropy(meter.homography) < max_aniso}
    original = read_split(root, split, predictions=pred, oracle_homography=True, meters=tilted)
    rectified = read_split(root, split, vdn, oracle_homography=True, meters=tilted, rectify=True,
                           rectify_scale=rectify_scale)
    return pd.concat([original.assign(views="original"), rectified.assign(views="rectified")], ignore_index=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="val")
    parser.add_argument("--pred", type=Path, required=True, help="the VDN's prediction file on that split")
    parser.add_argument("--checkpoint", type=Path, help="VDN weights (default: the shipped ones)")
    parser.add_argument("--max-aniso", type=float, default=1.01,
                        help="only meters whose view is more tilted than this (default 1.01: all)")
    parser.add_argument("--rectify-scale", type=positive_float, nargs="+",
                        help="frontal patch side(s) × the template box, several pooled "
                             "(default: the VDN's own, 1 1.1 1.25)")
    args = parser.parse_args()
    rows = compare(args.data or default_dataset_root(), args.split, args.pred, args.max_aniso,
                   VDNMethod(args.checkpoint), args.rectify_scale)
    table = {views: reading_metrics(part) for views, part in rows.groupby("views")}
    print(pd.DataFrame({views: {"pointers": m["n_pointers"], **{f"±{k}%": 100 * v for k, v in m["within_pct"].items()}}
                        for views, m in table.items()}).T.to_string(float_format=lambda v: f"{v:.2f}"))


if __name__ == "__main__":
    main()
