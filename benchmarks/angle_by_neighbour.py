"""Recall and direction error of pointers against the distance to the nearest other tip of the same meter.

    python benchmarks/angle_by_neighbour.py --pred results/leaderboard/vdn-test/predictions.json [--data ROOT]

The distance is in heatmap pixels of the meter's patch (patch side 1.25 × the box's longer side,
over `--heatmap` pixels, 64 for `vdn_r18_256`), the unit in which the VDN's 3σ = 9 px target
disks overlap. Recall is at OKS ≥ 0.5, from the scorer's own matching (`joint_evaluate`: COCO's
greedy rule and its 20 detections per image). The angle is taken against the
nearest predicted tip of the image within 2 heatmap px. This is the analysis behind the disk
read-out and the second peak pass (docs/sections/vdn.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.geometry import PATCH_SCALE
from benchmark.metrics.joint import joint_evaluate
from benchmark.metrics.oks import detection_boxes, sorted_images
from benchmark.metrics.vds import included_angle
from benchmark.predictions import load_predictions
from benchmark.runner import resolve_data
from pointer10k.groundtruth import load_split

BINS = (0, 3, 6, 9, 12, 18, np.inf)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pred", type=Path, required=True, help="prediction JSON (DESIGN §5)")
    parser.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="test")
    parser.add_argument("--heatmap", type=int, default=64, help="heatmap side of the method (default 64)")
    args = parser.parse_args()
    records, _ = load_split(resolve_data(args.data), args.split)
    all_predictions = load_predictions(args.pred).predictions
    recalled = recalled_pointers(records, all_predictions)
    predictions: dict[int, list] = {}
    for p in all_predictions:
        predictions.setdefault(p.image_id, []).append(p)
    rows = []
    for record in records:
        found = predictions.get(record.id, [])
        tips_found = np.array([p.tip for p in found]).reshape(-1, 2)
        for meter in record.meters:
            px = PATCH_SCALE * max(meter.bbox[2], meter.bbox[3]) / args.heatmap
            tips = np.array([q.tip for q in meter.pointers]).reshape(-1, 2)
            for i, pointer in enumerate(meter.pointers):
                others = np.delete(tips, i, axis=0)
                nearest = np.hypot(*(others - tips[i]).T).min() / px if len(others) else np.inf
                angle = np.nan
                if len(found):
                    k = int(np.argmin(np.hypot(*(tips_found - tips[i]).T)))
                    if np.hypot(*(tips_found[k] - tips[i])) <= 2 * px:
                        angle = float(np.degrees(included_angle(np.asarray(pointer.direction, float),
                                                                np.asarray(found[k].direction, float))))
                rows.append({"nearest_tip_px": nearest, "recalled": pointer.id in recalled, "angle_deg": angle})
    df = pd.DataFrame(rows)
    df["bin"] = pd.cut(df.nearest_tip_px, BINS, right=True)
    df["beyond_13_5"] = df.angle_deg > 13.5
    table = df.groupby("bin", observed=True).agg(
        pointers=("angle_deg", "size"), recall_oks50=("recalled", "mean"), matched=("angle_deg", "count"),
        angle_median_deg=("angle_deg", "median"), share_beyond_13_5deg=("beyond_13_5", "mean"))
    print(f"{args.pred}: {len(df)} pointers; distance to the nearest other tip of the meter, heatmap px")
    print(table.to_string(float_format=lambda v: f"{v:.3f}"))
    return 0


def recalled_pointers(records, predictions) -> set[int]:
    """Ids of the pointers the suite's scorer matches at OKS ≥ 0.5 (`joint_evaluate`, COCO's greedy rule)."""
    images = sorted_images(records)
    result = joint_evaluate(images, predictions, detection_boxes(images, predictions))
    pointers = [q for im in images for m in im.meters for q in m.pointers]  # the scorer's pointer order
    return {pointers[i].id for i in result.oks50_pairs[1]}


if __name__ == "__main__":
    raise SystemExit(main())
