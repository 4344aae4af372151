"""Where a method's readings go wrong: labelled pointers that no detection found, found but not used, or used.

The reading benchmark reads, per meter, the k best-scored detections (k = labelled pointers), paired to
the labels by tip distance (`benchmark.reading.evaluation`). This script counts, per family, how many
labelled pointers that pairing serves with a detection whose tip lies within `--tolerance` × the meter
box's larger side ("used"), how many have such a detection that the pairing did not use ("found, not
used": a spurious detection scored higher, or a neighbouring pointer took it), and how many have none
("missed").

`--pivot-rays OUT` also writes the predictions with each direction replaced by a tail at the true pivot
of the dial nearest the tip (from Pointer-Synth's extras.json), so that
`python -m benchmark.read --pred OUT --oracle-homography` shows what perfect directions would give.

    python benchmarks/pointer_recall_for_reading.py --pred results/leaderboard/vdn-test/predictions.json \
        --pivot-rays /tmp/vdn-pivot-rays.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.breakdown import meter_family
from benchmark.defaults import default_dataset_root
from benchmark.predictions import load_predictions
from benchmark.reading.evaluation import _pair, prediction_candidates
from benchmark.reading.truth import EXTRAS_FILE, TruePointer
from pointer10k import fileio
from pointer10k.groundtruth import ImageRecord, load_split, read_json

OUTCOMES = ("used", "found, not used", "missed")


def outcomes(records: list[ImageRecord], candidates: dict, tolerance: float) -> pd.DataFrame:
    """One row per labelled pointer: its family and what the reading's pairing made of it."""
    rows = []
    for record in records:
        for meter in record.meters:
            found = candidates.get((record.id, meter.id), [])
            truths = [TruePointer(p.id, 0, 0.0, p.tip, p.tail) for p in meter.pointers]
            paired = _pair(truths, found)
            limit = tolerance * max(meter.bbox[2], meter.bbox[3])
            for k, p in enumerate(meter.pointers):
                near = [c for c in found if np.hypot(c.tip[0] - p.tip[0], c.tip[1] - p.tip[1]) <= limit]
                used = k in paired and np.hypot(paired[k].tip[0] - p.tip[0], paired[k].tip[1] - p.tip[1]) <= limit
                outcome = OUTCOMES[0] if used else OUTCOMES[1 if near else 2]
                rows.append({"family": meter_family(record.meter_type), "outcome": outcome})
    return pd.DataFrame(rows)


def pivot_rays(root: Path, records: list[ImageRecord], predictions: dict) -> dict:
    """The prediction file with each record's direction replaced by a tail at the true pivot nearest its tip's dial."""
    extras = {e["image_id"]: e for e in read_json(root / EXTRAS_FILE)["images"]}
    dials = {}
    for record in records:
        entry = extras[record.id]
        s = np.array([record.width / entry["width"], record.height / entry["height"]])
        for meter, extra in zip(record.meters, entry["meters"]):
            dials[(record.id, meter.id)] = [(np.asarray(d["pivot"]) * s,
                                             np.array([p["xy"] for p in d["scale_points"]]) * s)
                                            for d in extra["dials"]]
    out = []
    for p in predictions["predictions"]:
        meter_dials = dials.get((p["image_id"], p.get("meter_id")))
        if not meter_dials:
            continue
        tip = np.asarray(p["tip"], dtype=np.float64)
        pivot = min(meter_dials, key=lambda d: np.hypot(*(d[1] - tip).T).min())[0]
        if np.hypot(*(tip - pivot)) > 0:
            out.append({**{k: v for k, v in p.items() if k != "direction"}, "tail": pivot.tolist()})
    return {**predictions, "predictions": out}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pred", type=Path, required=True, help="a prediction file (DESIGN §5)")
    parser.add_argument("--data", type=Path, default=None, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="test")
    parser.add_argument("--tolerance", type=float, default=0.04, help="tip distance as a fraction of the box's larger side")
    parser.add_argument("--pivot-rays", type=Path, default=None, help="also write the predictions with pivot tails here")
    parser.add_argument("--force", action="store_true", help="replace an existing --pivot-rays file")
    args = parser.parse_args()
    root = args.data or default_dataset_root()
    records, _ = load_split(root, args.split)
    predictions = load_predictions(args.pred, image_ids={r.id for r in records})
    records = predictions.covered(records)
    table = outcomes(records, prediction_candidates(predictions.predictions, records), args.tolerance)
    counts = pd.crosstab(table.family, table.outcome, margins=True, margins_name="all").reindex(
        columns=[*OUTCOMES, "all"], fill_value=0)
    print(f"labelled pointers of {root} ({args.split}) by what the reading's pairing made of them "
          f"(tip within {args.tolerance:g} × box):")
    print(counts.to_string())
    if args.pivot_rays is not None:
        raw = read_json(args.pred)
        rays = pivot_rays(Path(root), records, raw)
        fileio.atomic_write_json(args.pivot_rays, rays, force=args.force)
        print(f"{len(rays['predictions'])} predictions with pivot tails: {args.pivot_rays}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
