"""Which keypoint model should the reading matcher keep? Every candidate against the true homography.

For each meter of a Pointer-Synth split, each detector's sequential fit is run through all its rounds
(nothing counts as sure) and an affine model is fitted to the same matches. Each candidate's error is
the largest distance between the template's scale points projected by it and by the true homography,
as % of the meter box. The script then replays the selection policies on these candidates and counts
meters read right (error ≤ --good %), wrong, and failed (before the dense stage, which is left out):

    nice -n 10 python benchmarks/homography_policy.py --split val
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np
import pandas as pd
from tqdm import tqdm

from benchmark import reading
from benchmark.runner import resolve_data
from pointer10k.groundtruth import load_split


def candidates(root, split: str, limit: int | None, progress: bool) -> pd.DataFrame:
    """One row per candidate model (detector, kind, order, box IoU, inliers, error %) plus one per meter (kind "",
    with the true homography's box IoU)."""
    records, image_dir = load_split(root, split)
    records = records[:limit] if limit else records
    truth = reading.load_truth(root, records)
    templates = reading.load_templates(root / "templates")
    # Nothing is sure, every physical model is kept, the affine model is always returned: all candidates.
    # The plain patches only, as when the policies were chosen (session 9; the equalised round came in session 25).
    matcher = reading.HomographyMatcher(refine="none", sure_box_iou=2.0, min_box_iou=0.0, affine_box_iou=0.0,
                                        affine_min_inliers=0, equalize=None)
    template_images, rows = {}, []
    for record in tqdm(records, disable=not progress, desc="meters"):
        image = cv2.imread(str(image_dir / record.file_name), cv2.IMREAD_COLOR)
        for meter in record.meters:
            true = truth[(record.id, meter.id)]
            template = templates[true.template]
            t_box, box = template.meters[0].bbox, meter.bbox
            if true.template not in template_images:
                template_images[true.template] = template.image()
            points = np.vstack([d.points for d in template.meters[0].dials])
            at = reading.project_points(true.homography, points)
            size = max(box[2], box[3])
            rows.append({"meter": meter.id, "size": size, "detector": "", "kind": "", "order": -1,
                         "iou": reading.box_agreement(true.homography, t_box, box)})  # the true view's IoU
            seen_at = matcher.seen_at(box)
            for d, (name, features, norm, equalized) in enumerate(matcher._extractors):
                template_image = template_images[true.template]
                fit = matcher._match(matcher._describe(features, template_image, t_box, seen_at, equalized),
                                     matcher._describe(features, image, box, equalized=equalized), norm, t_box, box)
                found = [("homography", k, h) for k, h in enumerate(fit.weak)]
                found += [("affine", 0, fit.affine)] if fit.affine is not None else []
                for kind, k, h in found:
                    error = np.abs(reading.project_points(h.homography, points) - at).max() / size * 100
                    rows.append({"meter": meter.id, "size": size, "detector": d, "kind": kind, "order": k,
                                 "iou": reading.box_agreement(h.homography, t_box, box), "inliers": h.n_inliers,
                                 "error_pct": error})
    return pd.DataFrame(rows)


def first(found: pd.DataFrame) -> pd.Series | None:
    return found.sort_values(["detector", "order"]).iloc[0] if len(found) else None


def session8(g: pd.DataFrame) -> pd.Series | None:
    """The matcher before session 9: the first homography (SIFT, then ORB) with box IoU ≥ 0.6."""
    return first(g[(g.kind == "homography") & (g.iou >= 0.6)])


def policy(sure: float, affine_iou: float, affine_inliers: int):
    """The current policy: a sure homography, else an affine model that fills the box, else IoU ≥ 0.6."""
    def choose(g: pd.DataFrame) -> pd.Series | None:
        homographies = g[g.kind == "homography"]
        affine = g[(g.kind == "affine") & (g.iou >= affine_iou) & (g.inliers >= affine_inliers)]
        for found in (homographies[homographies.iou >= sure], affine, homographies[homographies.iou >= 0.6]):
            if len(found):
                return first(found)
        return None
    return choose


def tally(rows: pd.DataFrame, choose, good: float) -> dict:
    out = {"right": 0, "wrong": 0, "failed": 0}
    for _, g in rows.groupby("meter"):
        chosen = choose(g[g.kind != ""])
        out["failed" if chosen is None else "right" if chosen.error_pct <= good else "wrong"] += 1
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default=None, help="dataset root (default: the embedded Pointer-Synth)")
    parser.add_argument("--split", default="val")
    parser.add_argument("--limit", type=int, default=None, help="first N images only")
    parser.add_argument("--good", type=float, default=3.0, help="a model is right within this %% of the box")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args()
    rows = candidates(resolve_data(args.data), args.split, args.limit, not args.quiet)
    true_iou = rows[rows.kind == ""].iou
    print(f"the true homography's box IoU: {true_iou.min():.3f}–{true_iou.max():.3f} over {len(true_iou)} meters\n")
    first_found = pd.DataFrame([c for _, g in rows.groupby("meter") if (c := session8(g)) is not None])
    bins = pd.cut(first_found.iou, [0.6, 0.7, 0.8, 0.85, 0.9, 0.93, 0.95, 1.0], include_lowest=True)
    print("first homography with IoU ≥ 0.6, by its box IoU: wrong (error > --good) and right")
    verdict = np.where(first_found.error_pct > args.good, "wrong", "right")
    print(pd.crosstab(bins, verdict, rownames=["box IoU"], colnames=["model"]).to_string(), "\n")
    policies = {"session 8: first IoU ≥ 0.6": session8}
    for sure in (0.8, 0.9, 0.93, 0.95):
        policies[f"sure {sure}, affine IoU 0.9 / 8 inliers"] = policy(sure, 0.9, 8)
    policies["sure 0.93, no affine"] = policy(0.93, 2.0, 0)
    table = pd.DataFrame({name: tally(rows, choose, args.good) for name, choose in policies.items()}).T
    print(f"{rows.meter.nunique()} meters of {args.split}, right = scale points within {args.good:g} % of the box")
    print(table.to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
