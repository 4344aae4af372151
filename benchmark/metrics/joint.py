"""OKS, VDS and Vector in one evaluation pass that gives exactly what three COCOeval runs give.

Three separate COCOeval runs would each rebuild the per-image lists and redo the per-image
greedy matching in pure Python. Here the pointer/detection pairs are formed once, the three
similarities are computed on them as arrays, and COCO's matching (`COCOeval.evaluateImg`: by
score, the best-scoring still-free pointer at or above each threshold, pointers outside the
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
from .oks import PointerEval, oks, quiet, sorted_images, stats_dict
from .vds import vds
from .vector import vector_similarity

METRICS = ("oks", "vds", "vector")
_CHUNK_ELEMENTS = 1 << 21  # padded images × thresholds × pointers handled per vectorised step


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


def joint_evaluate(images: Sequence[ImageRecord], predictions: Sequence[Prediction],
                   boxes: np.ndarray) -> JointResult:
    """Score `predictions` (each given the meter box `boxes[k]`) against `images` with all three metrics."""
    images = sorted_images(images)
    truth = _truth(images)
    evaluator = PointerEval()
    params = evaluator.params
    params.imgIds = [im.id for im in images]
    params.catIds = [CATEGORY_ID]
    thresholds = np.minimum(params.iouThrs, 1 - 1e-10)

    index = {im.id: i for i, im in enumerate(images)}
    d_img = np.array([index[p.image_id] for p in predictions], dtype=int)
    d_score = np.array([p.score for p in predictions], dtype=float)
    d_tip = np.array([p.tip for p in predictions], dtype=float).reshape(-1, 2)
    d_dir = np.array([p.direction for p in predictions], dtype=float).reshape(-1, 2)
    d_area = boxes[:, 2] * boxes[:, 3] if len(boxes) else np.zeros(0)

    # Detections per image by descending score (stable, like COCO's mergesort), top maxDets kept.
    order = np.lexsort((-d_score, d_img))
    per_image = np.bincount(d_img, minlength=len(images))
    first = np.cumsum(per_image) - per_image
    rank = np.arange(len(order)) - first[d_img[order]]
    kept = order[rank < MAX_DETS]
    k_img, k_rank = d_img[kept], rank[rank < MAX_DETS]
    n_det = np.minimum(per_image, MAX_DETS)
    k_first = np.cumsum(n_det) - n_det

    # Every (kept detection, pointer of the same image) pair once, with the three similarities.
    reps = truth.count[k_img]
    pair_k = np.repeat(np.arange(len(kept)), reps)
    pair_pos = np.arange(len(pair_k)) - np.repeat(np.cumsum(reps) - reps, reps)
    pair_g = truth.start[k_img[pair_k]] + pair_pos
    tip_sim = oks(d_tip[kept[pair_k]], truth.tip[pair_g], truth.area[pair_g])
    dir_sim = vds(d_dir[kept[pair_k]], truth.direction[pair_g])
    similarity = {"oks": tip_sim, "vds": dir_sim, "vector": vector_similarity(tip_sim, dir_sim)}
    pair_first = np.cumsum(n_det * truth.count) - n_det * truth.count  # pairs are grouped by image

    evals = {name: [[None] * len(images) for _ in params.areaRng] for name in METRICS}
    matched_dt, matched_gt = [], []
    for lo, hi in _chunks(n_det, truth.count, len(thresholds)):
        rows = np.arange(lo, hi)
        D, G = max(int(n_det[lo:hi].max()), 1), max(int(truth.count[lo:hi].max()), 1)
        # Chunk-local padded arrays: detection slot (row, rank) and pointer slot (row, position).
        slot_k = np.full((hi - lo, D), -1)
        in_chunk = slice(k_first[lo], k_first[hi - 1] + n_det[hi - 1])
        slot_k[k_img[in_chunk] - lo, k_rank[in_chunk]] = np.arange(in_chunk.start, in_chunk.stop)
        has_gt = np.arange(G)[None, :] < truth.count[rows, None]
        g_index = np.where(has_gt, truth.start[rows, None] + np.arange(G)[None, :], -1)
        g_area = _take(truth.area, g_index, np.nan)
        d_slot_area = _take(d_area[kept], slot_k, np.nan)
        dt_ids = _take(kept + 1, slot_k, 0)
        scores = _take(d_score[kept], slot_k, np.nan)
        pairs = slice(pair_first[lo], pair_first[hi - 1] + n_det[hi - 1] * truth.count[hi - 1])
        pk, pg = pair_k[pairs], pair_g[pairs]
        p_row, p_rank, p_pos = k_img[pk] - lo, k_rank[pk], pg - truth.start[k_img[pk]]

        for name in METRICS:
            sim = np.full((hi - lo, D, G), -np.inf)
            sim[p_row, p_rank, p_pos] = similarity[name][pairs]
            for a, (a_lo, a_hi) in enumerate(params.areaRng):
                ignore = ~((g_area >= a_lo) & (g_area <= a_hi))
                perm = np.argsort(np.where(has_gt, ignore.astype(int), 2), axis=1, kind="stable")
                ig_sorted = np.take_along_axis(ignore, perm, 1)
                g_sorted = np.take_along_axis(g_index, perm, 1)
                match = _greedy_match(np.take_along_axis(sim, perm[:, None, :], 2), ig_sorted, thresholds,
                                      n_det[lo:hi])
                hit = match >= 0
                safe = np.maximum(match, 0)
                gt_of = np.take_along_axis(np.broadcast_to(g_sorted[:, None, :], (*match.shape[:2], G)), safe, 2)
                dt_ignore = np.where(hit, np.take_along_axis(
                    np.broadcast_to(ig_sorted[:, None, :], (*match.shape[:2], G)), safe, 2),
                    ~((d_slot_area >= a_lo) & (d_slot_area <= a_hi))[:, None, :])
                gt_matches = np.zeros((hi - lo, len(thresholds), G))
                r_i, t_i, d_i = np.nonzero(hit)
                gt_matches[r_i, t_i, match[r_i, t_i, d_i]] = dt_ids[r_i, d_i]
                dt_matches = np.where(hit, gt_of + 1, 0).astype(float)
                gt_ignore = ig_sorted.astype(int)
                for row in range(hi - lo):
                    i = lo + row
                    nd, ng = int(n_det[i]), int(truth.count[i])
                    if nd == 0 and ng == 0:
                        continue
                    evals[name][a][i] = {
                        "image_id": images[i].id, "category_id": CATEGORY_ID, "aRng": [a_lo, a_hi],
                        "maxDet": MAX_DETS, "dtIds": dt_ids[row, :nd], "gtIds": g_sorted[row, :ng] + 1,
                        "dtMatches": dt_matches[row, :, :nd], "gtMatches": gt_matches[row, :, :ng],
                        "dtScores": scores[row, :nd],
                        "gtIgnore": gt_ignore[row, :ng], "dtIgnore": dt_ignore[row, :, :nd],
                    }
                if name == "oks" and a == 0:
                    r_i, d_i = np.nonzero(hit[:, 0, :])
                    matched_dt.append(kept[slot_k[r_i, d_i]])
                    matched_gt.append(gt_of[r_i, 0, d_i])

    stats = {}
    for name in METRICS:
        evaluator.evalImgs = [e for per_area in evals[name] for e in per_area]
        evaluator._paramsEval = copy.deepcopy(params)
        with quiet():
            evaluator.accumulate()
            evaluator.summarize()
        stats[name] = stats_dict(evaluator.stats)
    pairs = (np.concatenate(matched_dt) if matched_dt else np.zeros(0, int),
             np.concatenate(matched_gt) if matched_gt else np.zeros(0, int))
    return JointResult(stats=stats, oks50_pairs=pairs)


def _take(values: np.ndarray, index: np.ndarray, fill: float) -> np.ndarray:
    """`values[index]`, with `fill` where `index` is -1 (padding)."""
    out = np.full(index.shape, fill, dtype=np.result_type(values, type(fill)))
    out[index >= 0] = values[index[index >= 0]]
    return out


def _truth(images: list[ImageRecord]) -> _Truth:
    pointers = [(m, p) for im in images for m in im.meters for p in m.pointers]
    count = np.array([len(im.pointers) for im in images], dtype=int)
    return _Truth(
        tip=np.array([p.tip for _, p in pointers], dtype=float).reshape(-1, 2),
        direction=np.array([p.direction for _, p in pointers], dtype=float).reshape(-1, 2),
        area=np.array([m.area for m, _ in pointers], dtype=float),
        count=count, start=np.cumsum(count) - count,
    )


def _chunks(n_det: np.ndarray, n_gt: np.ndarray, n_thresholds: int) -> list[tuple[int, int]]:
    """Runs of consecutive images whose padded arrays stay within _CHUNK_ELEMENTS."""
    chunks, lo, d_max, g_max = [], 0, 1, 1
    for i in range(len(n_det)):
        d, g = max(d_max, int(n_det[i])), max(g_max, int(n_gt[i]))
        if i > lo and (i - lo + 1) * max(d, n_thresholds) * g * 2 > _CHUNK_ELEMENTS:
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
