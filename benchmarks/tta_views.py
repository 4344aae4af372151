"""Accuracy of the VDN per test-time-augmentation view set (`baselines.vdn.tta`) on one split.

    python benchmarks/tta_views.py --split val [--data ROOT] [--checkpoint FILE]

Each of the eight dihedral views goes through the network once; every view set of
`VIEW_SETS` (and each single view) is then scored from the averaged maps with the suite's
`evaluate`, exactly as `VDNMethod(tta=...)` would predict. This is how `vdn-tta` was chosen.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd
import torch

from baselines.vdn.inference import peaks_to_image
from baselines.vdn.method import VDNMethod
from baselines.vdn.tta import VIEW_SETS, back_from_view, view_of
from benchmark.metrics import evaluate
from benchmark.patches import iter_image_patches, stack
from benchmark.predictions import Prediction
from benchmark.runner import resolve_data
from pointer10k.groundtruth import load_split

CHUNK = 64


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="val")
    parser.add_argument("--checkpoint", type=Path, help="VDN weights (default: the shipped checkpoint)")
    args = parser.parse_args()
    records, image_dir = load_split(resolve_data(args.data), args.split)
    method = VDNMethod(args.checkpoint)
    patches = [p for _, ps in iter_image_patches(records, image_dir, method.input_size) for p in ps]
    outputs = {}
    for view in VIEW_SETS["dihedral"]:
        maps = [back_from_view(*method.forward(view_of(stack(patches[i:i + CHUNK]), view)), view)
                for i in range(0, len(patches), CHUNK)]
        outputs[view] = (torch.cat([h for h, _ in maps]), torch.cat([s for _, s in maps]))
    rows = []
    candidates = {f"view k={k} flip={int(f)}": ((k, f),) for k, f in VIEW_SETS["dihedral"]}
    candidates.update({f"set {name}": views for name, views in VIEW_SETS.items()})
    for name, views in candidates.items():
        heatmap = sum(outputs[v][0] for v in views) / len(views)
        scalar = sum(outputs[v][1] for v in views) / len(views)
        peaks = method.peaks(heatmap, scalar)
        stride = method.input_size / heatmap.shape[-1]
        predictions = [Prediction(patch.image_id, tip, direction, score, patch.meter_id)
                       for patch, patch_peaks in zip(patches, peaks)
                       for tip, direction, score in peaks_to_image(patch_peaks, stride, patch.affine)]
        metrics = evaluate(records, predictions)
        rows.append({"views": name, "passes": len(views), "AP_kp": metrics["oks"]["AP"],
                     "AP_vd": metrics["vds"]["AP"], "AP_vec": metrics["vector"]["AP"],
                     "angle_median_deg": metrics["errors"]["angle_deg_median"],
                     "recall_oks50": metrics["errors"]["recall_oks50"]})
    print(f"{len(patches)} meter patches of {args.split}")
    print(pd.DataFrame(rows).to_string(index=False, float_format="%.3f"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
