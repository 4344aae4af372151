"""Accuracy of the VDN read-out per peak setting: NMS distance, the second (residual) pass and the score rule.

    python benchmarks/peak_passes.py --split val [--data ROOT] [--checkpoint FILE] [--tta none|flip]
        [--thresholds 0.1,0.05] [--residuals none,0.05,0.1] [--min-distances 3,1] [--scores heatmap,joint]

The network runs once over the split's patches (as `VDNMethod(tta=...)` runs it); each setting is
then read from the same maps by `inference.extract_peaks` and scored with the suite's `evaluate`.
`residual_threshold` None is DESIGN §9's NMS peaks alone. This is how the default first-pass and
second-pass thresholds and the score rule were chosen (docs/sections/vdn.md).
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import pandas as pd
import torch

from baselines.vdn.inference import SCORE_RULES, extract_peaks, peaks_to_image
from baselines.vdn.method import VDNMethod
from baselines.vdn.tta import VIEW_SETS, averaged_outputs
from benchmark.metrics import evaluate
from benchmark.patches import iter_image_patches, stack
from benchmark.predictions import Prediction
from benchmark.runner import resolve_data
from pointer10k.groundtruth import load_split

CHUNK = 64
MIN_DISTANCES = (3, 1)
RESIDUAL_THRESHOLDS = (None, 0.05, 0.1, 0.15, 0.2)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="val")
    parser.add_argument("--checkpoint", type=Path, help="VDN weights (default: the shipped checkpoint)")
    parser.add_argument("--tta", default="none", choices=tuple(VIEW_SETS), help="view set the maps average over")
    parser.add_argument("--thresholds", type=_numbers, help="first-pass peak thresholds (default: the method's)")
    parser.add_argument("--residuals", type=_numbers, default=RESIDUAL_THRESHOLDS,
                        help="second-pass thresholds, 'none' for NMS alone (default none,0.05,0.1,0.15,0.2)")
    parser.add_argument("--min-distances", type=lambda s: tuple(int(v) for v in s.split(",")), default=MIN_DISTANCES,
                        help="NMS distances in heatmap px (default 3,1)")
    parser.add_argument("--scores", type=_score_rules, default=("joint",),
                        help=f"score rules ({', '.join(SCORE_RULES)}; default joint)")
    args = parser.parse_args()
    records, image_dir = load_split(resolve_data(args.data), args.split)
    method = VDNMethod(args.checkpoint, tta=args.tta)
    patches = [p for _, ps in iter_image_patches(records, image_dir, method.input_size) for p in ps]
    maps = [averaged_outputs(method.forward, stack(patches[i:i + CHUNK]), method.views)
            for i in range(0, len(patches), CHUNK)]
    heatmap, scalar = torch.cat([h for h, _ in maps]), torch.cat([s for _, s in maps])
    stride = method.input_size / heatmap.shape[-1]
    rows = []
    thresholds = args.thresholds or (method.threshold,)
    for threshold, min_distance, residual, rule in itertools.product(thresholds, args.min_distances, args.residuals,
                                                                      args.scores):
        peaks = extract_peaks(heatmap, scalar, threshold, min_distance, residual_threshold=residual,
                              sigma=method.config.sigma, score=rule)
        predictions = [Prediction(patch.image_id, tip, direction, score, patch.meter_id)
                       for patch, patch_peaks in zip(patches, peaks)
                       for tip, direction, score in peaks_to_image(patch_peaks, stride, patch.affine)]
        metrics = evaluate(records, predictions)
        rows.append({"threshold": threshold, "min_distance": min_distance,
                     "residual_threshold": "none" if residual is None else residual, "score": rule,
                     "detections": len(predictions), "AP_kp": metrics["oks"]["AP"], "AP_vd": metrics["vds"]["AP"],
                     "AP_vec": metrics["vector"]["AP"], "recall_oks50": metrics["errors"]["recall_oks50"]})
    print(f"{args.split}: {len(patches)} patches, {sum(len(m.pointers) for r in records for m in r.meters)} pointers, "
          f"tta {args.tta}, {method.checkpoint}")
    print(pd.DataFrame(rows).to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    return 0


def _score_rules(text: str) -> tuple[str, ...]:
    """'heatmap,joint' as a tuple of score rules of `inference.extract_peaks`."""
    rules = tuple(v.strip() for v in text.split(","))
    unknown = [r for r in rules if r not in SCORE_RULES]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown score rule {unknown[0]!r}: expected {', '.join(SCORE_RULES)}")
    return rules


def _numbers(text: str) -> tuple[float | None, ...]:
    """'0.05,0.1' or 'none,0.1' as a tuple (none: None)."""
    return tuple(None if v.strip().lower() == "none" else float(v) for v in text.split(","))


if __name__ == "__main__":
    raise SystemExit(main())
