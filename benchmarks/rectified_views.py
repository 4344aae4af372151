"""What the VDN's readings would gain from a second pass on each meter's view rectified by its homography.

The VDN sees a tilted meter foreshortened. Given the template → image homography H, the meter can be
warped back into the template's frontal frame (at the meter's own resolution: the template scaled so
that its box has the image box's longer side), cut by the patch protocol around the template box, read
by the VDN there, and its tips and directions mapped back into the image through H. This script
compares, with the TRUE homography (so that matching errors stay out), the readings of the VDN's
detections on the original patches (a prediction file of `benchmark.run`) with those of the rectified
pass, on the meters whose view is at least as tilted as `--max-aniso` says (the ratio of the smaller to
the larger singular value of H's Jacobian at the template centre: 1 frontal, cos 45° ≈ 0.71 at 45°).

    python -m benchmark.run --method vdn --split val --out results/vdn-val
    python benchmarks/rectified_views.py --split val --pred results/vdn-val/predictions.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from tqdm import tqdm

from baselines.vdn.method import VDNMethod
from benchmark.defaults import default_dataset_root
from benchmark.patches import meter_patch, read_image, to_original
from benchmark.predictions import load_predictions
from benchmark.reading.evaluation import _homographies, _pair, _row, prediction_candidates, reading_metrics
from benchmark.reading.pipeline import Candidate
from benchmark.reading.scale import project_points
from benchmark.reading.templates import TEMPLATES_DIR, load_templates
from benchmark.reading.truth import load_truth
from pointer10k.groundtruth import Meter, load_split
from pointer10k.synth.scene import to_opencv_h
from pointer10k.synth.types import TEMPLATE_SIZE


def anisotropy(homography: np.ndarray, at=(TEMPLATE_SIZE / 2, TEMPLATE_SIZE / 2)) -> float:
    """Smaller over larger singular value of the homography's Jacobian at `at` (template pixels)."""
    p = homography @ np.array([at[0], at[1], 1.0])
    jacobian = (homography[:2, :2] * p[2] - np.outer(p[:2], homography[2, :2])) / p[2] ** 2
    s = np.linalg.svd(jacobian, compute_uv=False)
    return float(s[1] / s[0])


def rectified_candidates(vdn: VDNMethod, image: np.ndarray, homography: np.ndarray, template_box, image_box
                         ) -> list[Candidate]:
    """The VDN's pointers on the meter's frontal view, in image pixels."""
    f = max(image_box[2], image_box[3]) / max(template_box[2], template_box[3])
    to_frontal = np.diag([f, f, 1.0]) @ np.linalg.inv(homography)  # image → frontal view at the meter's scale
    side = int(np.ceil(TEMPLATE_SIZE * f))
    frontal = cv2.warpPerspective(image, to_opencv_h(to_frontal), (side, side), flags=cv2.INTER_LINEAR)
    patch = meter_patch(frontal, 0, Meter(0, 0, tuple(float(v) * f for v in template_box)), vdn.input_size)
    (estimates,) = vdn.predict_patches(patch.pixels[None])
    back = np.linalg.inv(to_frontal)
    out = []
    for p in to_original(estimates, patch.affine, 0, 0):
        d = np.asarray(p.direction, float) / np.hypot(*p.direction)
        tip, behind = project_points(back, [p.tip, np.asarray(p.tip, float) - d])
        out.append(Candidate(tuple(tip), tuple(tip - behind), None, p.score))
    return out


def compare(root: Path, split: str, pred: Path, max_aniso: float, vdn: VDNMethod) -> pd.DataFrame:
    """readings.csv rows of both passes (column `views`: original or rectified) on the selected meters."""
    records, image_dir = load_split(root, split)
    found = prediction_candidates(load_predictions(pred, image_ids={r.id for r in records}).predictions, records)
    truth, templates = load_truth(root, records), load_templates(root / TEMPLATES_DIR)
    rows = []
    for record in tqdm(records, desc="rectified views", unit="image"):
        views, image = _homographies(record, None, truth, templates, None, {}), None
        for meter in record.meters:
            true_meter = truth[(record.id, meter.id)]
            t_meter, homography = views[meter.id]
            if t_meter is None or anisotropy(true_meter.homography) >= max_aniso:
                continue
            image = read_image(image_dir, record) if image is None else image
            rectified = rectified_candidates(vdn, image, true_meter.homography, t_meter.bbox, meter.bbox)
            for views_name, candidates in (("original", found.get((record.id, meter.id), [])),
                                           ("rectified", rectified)):
                paired = _pair(true_meter.pointers, candidates)
                rows += [{**_row(true_meter, p, t_meter, homography, paired.get(k)), "views": views_name}
                         for k, p in enumerate(true_meter.pointers)]
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="val")
    parser.add_argument("--pred", type=Path, required=True, help="the VDN's prediction file on that split")
    parser.add_argument("--checkpoint", type=Path, help="VDN weights (default: the shipped ones)")
    parser.add_argument("--max-aniso", type=float, default=1.01,
                        help="only meters whose view is more tilted than this (default 1.01: all)")
    args = parser.parse_args()
    rows = compare(args.data or default_dataset_root(), args.split, args.pred, args.max_aniso,
                   VDNMethod(args.checkpoint))
    table = {views: reading_metrics(part) for views, part in rows.groupby("views")}
    print(pd.DataFrame({views: {"pointers": m["n_pointers"], **{f"±{k}%": 100 * v for k, v in m["within_pct"].items()}}
                        for views, m in table.items()}).T.to_string(float_format=lambda v: f"{v:.2f}"))


if __name__ == "__main__":
    main()
