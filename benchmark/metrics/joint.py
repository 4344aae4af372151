"""OKS, VDS and Vector in one evaluation pass that gives exactly what three COCOeval runs give.

Three separate COCOeval runs would each rebuild the per-image lists and redo the per-image
greedy matching in pure Python. Here the pointer/detection pairs are formed once, the three
similarities are computed on them as arrays, and COCO's matching (`COCOeval.evaluateImg`: by
score, the most similar still-free pointer at or above each threshold, pointers outside the
area range only as a last resort) runs vectorised over images and thresholds. Its output is
`evalImgs` in pycocotools' layout, so accumulation and the summary stay pycocotools' own.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from pointer10k.groundtruth import ImageRecord
from pointer10k.protocol import CATEGORY_ID, MAX_DETS

from ..predictions import Prediction
from .oks import PointerEval, oks, quiet, scoring_order, sorted_images, stats_dict
from .vds import vds
from .vector import vector_similarity

METRICS = ("oks", "vds", "vector")
_CHUNK_ELEMENTS = 1 << 21  # bound on the padded (images × thresholds or detections × pointers) arrays


@dataclass(frozen=True)
class JointResult:
    """Stats per metric, and the (prediction index, pointer index) pairs matched at OKS ≥ 0.5 over all areas."""

    stats: dict[str, dict[str, float]]
    oks50_pairs: tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class _Truth:
    """Ground-truth pointers in COCO annotation order (ids 1…N), grouped by image."""

    tip: np.ndarray
    direction: np.ndarray
    area: np.ndarray
    count: np.ndarray  # pointers per image
    start: np.ndarray  # index of each image's first pointer


@dataclass(frozen=True)
class _Detections:
    """The detections COCO looks at: per image by descending score, at most maxDets; grouped by image."""

    index: np.ndarray  # prediction index of each kept detection
    image: np.ndarray  # image row of each
    rank: np.ndarray  # its place in its image's score order
    score: np.ndarray
    area: np.ndarray  # of its meter box: decides its area range when unmatched
    count: np.ndarray  # kept detections per image
    start: np.ndarray


@dataclass(frozen=True)
class _Pairs:
    """Every (kept detection, pointer of the same image) pair once, grouped by image, and its similarities."""

    detection: np.ndarray  # index into _Detections
    pointer: np.ndarray  # index into _Truth
    start: np.ndarray  # first pair of each image
    similarity: dict[str, np.ndarray]


def joint_evaluate(images: Sequence[ImageRecord], predictions: Sequence[Prediction],
                   boxes: np.ndarray) -> JointResult:
    """Score `predictions` (each given the meter box `boxes[k]`) against `images` with all three metrics."""
    images = sorted_images(images)
    truth = _truth(images)
    dets = _detections(images, predictions, boxes)
    pairs = _pairs(truth, dets, predictions)
    evaluator = PointerEval()
    params = evaluator.params
    params.imgIds, params.catIds = [im.id for im in images], [CATEGORY_ID]
    thresholds = np.minimum(params.iouThrs, 1 - 1e-10)  # evaluateImg's own cap

    evals = {name: [[None] * len(images) for _ in params.areaRng] for name in METRICS}
    matched = []
    for lo, hi in _chunks(dets.count, truth.count, len(thresholds)):
        chunk = _Chunk(lo, hi, params.imgIds, truth, dets, pairs)
        for name in METRICS:
            sim = chunk.similarity(pairs.similarity[name])
            for a, area_range in enumerate(params.areaRng):
                results, pointer_of = chunk.evaluate(sim, area_range, thresholds)
                for i, result in zip(range(lo, hi), results):
                    evals[name][a][i] = result
                if name == "oks" and a == 0:
                    matched.append(chunk.matched(pointer_of[:, 0, :]))

    stats = {}
    for name in METRICS:
        evaluator.evalImgs = [e for per_area in evals[name] for e in per_area]
        evaluator._paramsEval = copy.deepcopy(params)
        with quiet():
            evaluator.accumulate()
            evaluator.summarize()
        stats[name] = stats_dict(evaluator.stats)
    dt_index = np.concatenate([m[0] for m in matched] + [np.zeros(0, int)])
    gt_index = np.concatenate([m[1] for m in matched] + [np.zeros(0, int)])
    return JointResult(stats=stats, oks50_pairs=(dets.index[dt_index], gt_index))


class _Chunk:
    """Images lo…hi-1 as padded arrays: detection slots (row, rank) and pointer slots (row, position)."""

    def __init__(self, lo: int, hi: int, image_ids: Sequence[int], truth: _Truth, dets: _Detections,
                 pairs: _Pairs):
        self.lo, self.hi, self.image_ids = lo, hi, image_ids[lo:hi]
        rows = np.arange(lo, hi)
        self.n_det, self.n_gt = dets.count[lo:hi], truth.count[lo:hi]
        self.D, self.G = max(int(self.n_det.max()), 1), max(int(self.n_gt.max()), 1)
        kept = slice(dets.start[lo], dets.start[hi - 1] + dets.count[hi - 1])
        self.slot = np.full((hi - lo, self.D), -1)  # kept-detection index per slot
        self.slot[dets.image[kept] - lo, dets.rank[kept]] = np.arange(kept.start, kept.stop)
        self.has_gt = np.arange(self.G)[None, :] < self.n_gt[:, None]
        self.gt = np.where(self.has_gt, truth.start[rows, None] + np.arange(self.G)[None, :], -1)
        self.gt_area = _take(truth.area, self.gt, np.nan)
        self.dt_area = _take(dets.area, self.slot, np.nan)
        self.dt_ids = _take(dets.index + 1, self.slot, 0)  # COCO.loadRes numbers results 1…N
        self.scores = _take(dets.score, self.slot, np.nan)
        self.pairs = slice(pairs.start[lo], pairs.start[hi - 1] + dets.count[hi - 1] * truth.count[hi - 1])
        pd, pg = pairs.detection[self.pairs], pairs.pointer[self.pairs]
        self.pair_slot = (dets.image[pd] - lo, dets.rank[pd], pg - truth.start[dets.image[pd]])

    def similarity(self, values: np.ndarray) -> np.ndarray:
        """(rows, detections, pointers) similarity, -inf in padding."""
        sim = np.full((self.hi - self.lo, self.D, self.G), -np.inf)
        sim[self.pair_slot] = values[self.pairs]
        return sim

    def evaluate(self, sim: np.ndarray, area_range: Sequence[float], thresholds: np.ndarray):
        """`evaluateImg` for every image of the chunk: its result dicts, and the matched pointer per slot."""
        a_lo, a_hi = area_range
        ignore = ~((self.gt_area >= a_lo) & (self.gt_area <= a_hi))
        order = np.argsort(np.where(self.has_gt, ignore.astype(int), 2), axis=1, kind="stable")  # ignored last
        ignore, gt = np.take_along_axis(ignore, order, 1), np.take_along_axis(self.gt, order, 1)
        match = _greedy_match(np.take_along_axis(sim, order[:, None, :], 2), ignore, thresholds, self.n_det)
        hit = match >= 0
        at = np.maximum(match, 0)
        shape = (*match.shape[:2], self.G)
        pointer_of = np.where(hit, np.take_along_axis(np.broadcast_to(gt[:, None, :], shape), at, 2), -1)
        outside = ~((self.dt_area >= a_lo) & (self.dt_area <= a_hi))
        dt_ignore = np.where(hit, np.take_along_axis(np.broadcast_to(ignore[:, None, :], shape), at, 2),
                             outside[:, None, :])
        gt_matches = np.zeros(shape)
        r, t, d = np.nonzero(hit)
        gt_matches[r, t, match[r, t, d]] = self.dt_ids[r, d]
        dt_matches = (pointer_of + 1).astype(float)  # pointer ids; 0 = unmatched
        gt_ignore = ignore.astype(int)
        results = []
        for row, image_id in enumerate(self.image_ids):
            nd, ng = int(self.n_det[row]), int(self.n_gt[row])
            results.append(None if nd == 0 and ng == 0 else {
                "image_id": image_id, "category_id": CATEGORY_ID, "aRng": [a_lo, a_hi], "maxDet": MAX_DETS,
                "dtIds": self.dt_ids[row, :nd], "gtIds": gt[row, :ng] + 1,
                "dtMatches": dt_matches[row, :, :nd], "gtMatches": gt_matches[row, :, :ng],
                "dtScores": self.scores[row, :nd],
                "gtIgnore": gt_ignore[row, :ng], "dtIgnore": dt_ignore[row, :, :nd],
            })
        return results, pointer_of

    def matched(self, pointer_of: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(kept-detection index, pointer index) of the matched slots of a (rows, detections) array."""
        r, d = np.nonzero(pointer_of >= 0)
        return self.slot[r, d], pointer_of[r, d]


def _take(values: np.ndarray, index: np.ndarray, fill: float) -> np.ndarray:
    """`values[index]`, with `fill` where `index` is -1 (padding)."""
    out = np.full(index.shape, fill, dtype=np.result_type(values, type(fill)))
    out[index >= 0] = values[index[index >= 0]]
    return out


def _truth(images: list[ImageRecord]) -> _Truth:
    pointers = [pair for im in images for pair in scoring_order(im)]
    count = np.array([len(im.pointers) for im in images], dtype=int)
    return _Truth(
        tip=np.array([p.tip for _, p in pointers], dtype=float).reshape(-1, 2),
        direction=np.array([p.direction for _, p in pointers], dtype=float).reshape(-1, 2),
        area=np.array([m.area for m, _ in pointers], dtype=float),
        count=count, start=np.cumsum(count) - count,
    )


def _detections(images: list[ImageRecord], predictions: Sequence[Prediction], boxes: np.ndarray) -> _Detections:
    row = {im.id: i for i, im in enumerate(images)}
    image = np.array([row[p.image_id] for p in predictions], dtype=int)
    score = np.array([p.score for p in predictions], dtype=float)
    order = np.lexsort((-score, image))  # by image, then by descending score, stable like COCO's mergesort
    per_image = np.bincount(image, minlength=len(images))
    rank = np.arange(len(order)) - (np.cumsum(per_image) - per_image)[image[order]]
    kept = order[rank < MAX_DETS]
    count = np.minimum(per_image, MAX_DETS)
    area = boxes[:, 2] * boxes[:, 3] if len(boxes) else np.zeros(0)
    return _Detections(index=kept, image=image[kept], rank=rank[rank < MAX_DETS], score=score[kept],
                       area=area[kept], count=count, start=np.cumsum(count) - count)


def _pairs(truth: _Truth, dets: _Detections, predictions: Sequence[Prediction]) -> _Pairs:
    reps = truth.count[dets.image]
    detection = np.repeat(np.arange(len(dets.index)), reps)
    pointer = truth.start[dets.image[detection]] + np.arange(len(detection)) - np.repeat(np.cumsum(reps) - reps, reps)
    tips = np.array([p.tip for p in predictions], dtype=float).reshape(-1, 2)[dets.index]
    directions = np.array([p.direction for p in predictions], dtype=float).reshape(-1, 2)[dets.index]
    tip_sim = oks(tips[detection], truth.tip[pointer], truth.area[pointer])
    dir_sim = vds(directions[detection], truth.direction[pointer])
    per_image = dets.count * truth.count
    return _Pairs(detection=detection, pointer=pointer, start=np.cumsum(per_image) - per_image,
                  similarity={"oks": tip_sim, "vds": dir_sim, "vector": vector_similarity(tip_sim, dir_sim)})


def _chunks(n_det: np.ndarray, n_gt: np.ndarray, n_thresholds: int) -> list[tuple[int, int]]:
    """Runs of consecutive images whose padded arrays stay within _CHUNK_ELEMENTS."""
    chunks, lo, d_max, g_max = [], 0, 1, 1
    for i in range(len(n_det)):
        d, g = max(d_max, int(n_det[i])), max(g_max, int(n_gt[i]))
        if i > lo and (i - lo + 1) * max(d, n_thresholds) * max(d, g) > _CHUNK_ELEMENTS:
            chunks.append((lo, i))
            lo, d, g = i, max(int(n_det[i]), 1), max(int(n_gt[i]), 1)
        d_max, g_max = d, g
    if len(n_det):
        chunks.append((lo, len(n_det)))
    return chunks


def _greedy_match(sim: np.ndarray, ignore: np.ndarray, thresholds: np.ndarray, n_det: np.ndarray) -> np.ndarray:
    """COCO's greedy matching for a batch of images, all thresholds at once.

    `sim` is (images, detections by score, pointers with the ignored ones last), -inf where padded;
    `ignore` (images, pointers); `n_det` detections per image. Returns the matched pointer position
    per (image, threshold, detection), -1 where unmatched. As in `COCOeval.evaluateImg`, a detection
    takes the free pointer of highest similarity ≥ the threshold (the last one on ties), an ignored
    pointer only when no regular one qualifies.
    """
    n_img, n_det_max, n_gt = sim.shape
    by_count = np.argsort(-n_det, kind="stable")  # rows still holding a detection of rank r form a prefix
    sim, ignore, counts = sim[by_count], ignore[by_count], n_det[by_count]
    taken = np.zeros((n_img, len(thresholds), n_gt), dtype=bool)
    match = np.full((n_img, len(thresholds), n_det_max), -1)
    regular_gt = ~ignore[:, None, :]
    any_ignored = bool(ignore.any())
    thresholds = thresholds[None, :, None]
    for r in range(n_det_max):
        rows = int(np.count_nonzero(counts > r))
        s = sim[:rows, r, None, :]
        pool = ~taken[:rows] & (s >= thresholds)
        if any_ignored:
            regular = pool & regular_gt[:rows]
            pool = np.where(regular.any(-1, keepdims=True), regular, pool)
        value = np.where(pool, s, -np.inf)
        top = value.max(-1, keepdims=True)
        last = n_gt - 1 - np.argmax((value == top)[..., ::-1], axis=-1)
        hit = top[..., 0] > -np.inf
        match[:rows, :, r] = np.where(hit, last, -1)
        i_img, i_thr = np.nonzero(hit)
        taken[i_img, i_thr, last[i_img, i_thr]] = True
    unsorted = np.empty_like(match)
    unsorted[by_count] = match
    return unsorted
