"""OKS on the tip (DESIGN §6) through pycocotools' COCOeval, and the COCO structures it reads.

The ground truth is one COCO annotation per pointer whose only keypoint is the tip, with
area = the meter box area. Each detection is given the box of its meter as `bbox`, so that
`COCO.loadRes` gives it that area (COCO decides by it whether an unmatched detection belongs
to the medium or large range; the keypoint extent of a single tip would be 0).
"""

from __future__ import annotations

import contextlib
import io
import logging
from typing import Iterator, Sequence

import numpy as np
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from pointer10k.groundtruth import ImageRecord, Meter, Pointer
from pointer10k.protocol import CATEGORY, CATEGORY_ID, MAX_DETS, OKS_SIGMA, STAT_KEYS

from ..predictions import Prediction

log = logging.getLogger(__name__)

TIP_CATEGORY = {**CATEGORY, "keypoints": ["tip"], "skeleton": []}


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Silence pycocotools, which reports progress with print()."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def oks(dt_tip: np.ndarray, gt_tip: np.ndarray, gt_area: np.ndarray) -> np.ndarray:
    """COCO OKS of one keypoint (broadcasting over leading axes), in pycocotools' own operation order."""
    var = ((np.array([OKS_SIGMA]) * 2) ** 2)[0]
    dx = dt_tip[..., 0] - gt_tip[..., 0]
    dy = dt_tip[..., 1] - gt_tip[..., 1]
    with np.errstate(over="ignore"):  # a tip ~1e154 px off squares to inf: OKS exp(-inf) = 0, as it should be
        e = (dx ** 2 + dy ** 2) / var / (gt_area + np.spacing(1)) / 2
    return np.exp(-e)


def stats_dict(stats: Sequence[float]) -> dict[str, float]:
    """COCOeval's keypoint `stats` (already in STAT_KEYS order) as a dict of Python floats."""
    return {key: float(value) for key, value in zip(STAT_KEYS, stats)}


class PointerEval(COCOeval):
    """pycocotools' keypoint COCOeval set up for pointers: OKS σ = 0.1 on the tip, maxDets 20, no prints."""

    def __init__(self, coco_gt: COCO | None = None, coco_dt: COCO | None = None):
        with quiet():
            super().__init__(coco_gt, coco_dt, iouType="keypoints")
        self.params.kpt_oks_sigmas = np.array([OKS_SIGMA])
        self.params.maxDets = [MAX_DETS]

    def run(self) -> dict[str, float]:
        """evaluate → accumulate → summarize, silently; the ten stats by STAT_KEYS."""
        with quiet():
            self.evaluate()
            self.accumulate()
            self.summarize()
        return stats_dict(self.stats)

    def _scored_pairs(self, img_id: int, cat_id: int) -> tuple[list[dict], list[dict]] | None:
        """(gts, dts) of one image as computeOks sees them: dts by score, top maxDets; None if either is empty."""
        gts = self._gts[img_id, cat_id]
        dts = self._dts[img_id, cat_id]
        order = np.argsort([-d["score"] for d in dts], kind="mergesort")
        dts = [dts[i] for i in order[: self.params.maxDets[-1]]]
        if not gts or not dts:
            return None
        return gts, dts


def sorted_images(images: Sequence[ImageRecord]) -> list[ImageRecord]:
    return sorted(images, key=lambda im: im.id)


def scoring_order(image: ImageRecord) -> list[tuple[Meter, Pointer]]:
    """An image's pointers (with their meters) in the order the scorer hands them to COCOeval: the order of
    their annotations in the file (`Pointer.order`), then by id for pointers made in code. COCOeval gives a
    detection that is exactly as close to two pointers to the later one, so this resolves ties as
    pycocotools run on the file itself does, even where the pointers of two meters interleave."""
    return sorted(((m, p) for m in image.meters for p in m.pointers), key=lambda mp: (mp[1].order, mp[1].id))


def coco_ground_truth(images: Sequence[ImageRecord]) -> COCO:
    """pycocotools ground truth: one annotation per pointer, ids 1…N by image, then `scoring_order`."""
    annotations = []
    for image in sorted_images(images):
        for meter, pointer in scoring_order(image):
            annotations.append({
                "id": len(annotations) + 1, "image_id": image.id, "category_id": CATEGORY_ID,
                "keypoints": [pointer.tip[0], pointer.tip[1], 2], "num_keypoints": 1,
                "bbox": list(meter.bbox), "area": meter.area, "iscrowd": 0,
                "direction": list(pointer.direction),
            })
    coco = COCO()
    coco.dataset = {
        "images": [{"id": im.id, "width": im.width, "height": im.height, "file_name": im.file_name}
                   for im in sorted_images(images)],
        "annotations": annotations,
        "categories": [dict(TIP_CATEGORY)],
    }
    with quiet():
        coco.createIndex()
    return coco


def detection_boxes(images: Sequence[ImageRecord], predictions: Sequence[Prediction]) -> np.ndarray:
    """The meter box [x, y, w, h] each detection is given as its COCO `bbox` (and so its area).

    The meter named by `meter_id` if the image has it; else the smallest meter box holding the tip;
    else the meter box nearest to the tip; an image without meters gives a zero box at the tip.
    """
    index = {im.id: i for i, im in enumerate(images)}
    per_image = max([len(im.meters) for im in images] + [1])
    padded = np.full((len(images) + 1, per_image, 4), np.nan)  # last row: predictions of unknown images
    for i, im in enumerate(images):
        for j, m in enumerate(im.meters):
            padded[i, j] = m.bbox
    tips = np.array([p.tip for p in predictions], dtype=float).reshape(-1, 2)
    rows = np.array([index.get(p.image_id, len(images)) for p in predictions], dtype=int)

    out = np.column_stack([tips, np.zeros((len(tips), 2))])
    for lo in range(0, len(tips), 4096):
        box, tip = padded[rows[lo:lo + 4096]], tips[lo:lo + 4096, None, :]
        gap = np.maximum(np.maximum(box[..., :2] - tip, tip - box[..., :2] - box[..., 2:]), 0)
        with np.errstate(over="ignore"):  # a tip beyond ~1e154 px is infinitely far from every box
            gap = np.where(np.isnan(box[..., 0]), np.inf, (gap ** 2).sum(-1))
        area = box[..., 2] * box[..., 3]
        nearest = gap == gap.min(-1, keepdims=True)
        choice = np.argmin(np.where(nearest, area, np.inf), axis=-1)
        has_meter = np.isfinite(gap.min(-1))
        out[lo:lo + 4096][has_meter] = box[has_meter, choice[has_meter]]

    named = {(im.id, m.id): m.bbox for im in images for m in im.meters}
    unknown = []
    for k, p in enumerate(predictions):
        if p.meter_id is not None:
            if (p.image_id, p.meter_id) in named:
                out[k] = named[p.image_id, p.meter_id]
            else:
                unknown.append(p)
    if unknown:
        log.warning("%d prediction(s) name a meter_id their image does not have (e.g. image %d, meter_id %d); "
                    "their box comes from the tip's position instead", len(unknown), unknown[0].image_id,
                    unknown[0].meter_id)
    return out


def coco_results(images: Sequence[ImageRecord], predictions: Sequence[Prediction],
                 boxes: np.ndarray | None = None) -> list[dict]:
    """Detections as COCO keypoint results (tip only), each with its meter box and its direction.

    `boxes` are the `detection_boxes` of the predictions, computed here when not given.
    """
    boxes = detection_boxes(images, predictions) if boxes is None else boxes
    return [{"image_id": p.image_id, "category_id": CATEGORY_ID, "keypoints": [p.tip[0], p.tip[1], 1],
             "score": p.score, "bbox": [float(v) for v in box], "direction": list(p.direction)}
            for p, box in zip(predictions, boxes)]


def load_results(coco_gt: COCO, results: list[dict]) -> COCO:
    """`COCO.loadRes`, which also accepts an empty result list (pycocotools itself fails on one)."""
    with quiet():
        if results:
            return coco_gt.loadRes(results)
        coco = COCO()
        coco.dataset = {"images": list(coco_gt.dataset["images"]), "annotations": [],
                        "categories": list(coco_gt.dataset["categories"])}
        coco.createIndex()
    return coco
