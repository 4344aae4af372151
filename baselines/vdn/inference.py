"""Pointer read-out from VDN outputs: max-pool NMS peaks of the heatmap, sub-pixel refinement, (α, β) at each peak."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
import torch.nn.functional as F
from scipy.ndimage import maximum_filter
from torch import Tensor

from benchmark.geometry import apply_affine, apply_linear, invert_affine


@dataclass(frozen=True)
class Peak:
    """A heatmap peak in continuous heatmap coordinates, its score and the (α, β) read out for it."""

    x: float
    y: float
    score: float
    alpha: float
    beta: float


DIRECTION_READOUTS = ("disk", "peak")
SCORE_RULES = ("joint", "heatmap")
RESIDUAL_THRESHOLD = 0.05  # second-pass tips: 0.1 until session 24, then 0.05 by v6 val AP^kp (docs/sections/vdn.md)


def extract_peaks(heatmap: Tensor, scalar: Tensor, threshold: float = 0.1, min_distance: int = 3,
                  max_peaks: int = 20, direction: str = "disk", residual_threshold: float | None = None,
                  sigma: float = 3.0, score: str = "joint") -> list[list[Peak]]:
    """Local maxima of each N×1×h×w heatmap above `threshold`, at least `min_distance` px (Chebyshev) apart.

    Each peak is refined by a parabola through the log-heatmap along x and y (exact for the
    Gaussian the network is trained to produce) and reported at the pixel centre (i + 0.5) plus
    that offset. With `residual_threshold`, a second pass adds the tips those peaks do not
    explain (`residual_peaks`): pointers whose tips lie too close to make maxima of their own.
    It leaves the first pass's peaks as they are; its own (α, β) are solved with them.
    (α, β): "disk" (default) inverts the training target, which holds at each pixel the mean
    unit vector of every pointer whose disk of radius 3σ (the target's `sigma`) covers it
    (`disk_directions`); "peak" reads the scalar map at the peak pixel, as the paper does.
    `score`: "heatmap" is the heatmap's value at the peak (the paper's); "joint" (default) multiplies
    it by the length of the peak's (α, β), capped at 1 (`joint_score`), and each patch's peaks
    come out sorted by the score they end with.
    """
    if direction not in DIRECTION_READOUTS:
        raise ValueError(f"direction read-out {direction!r}: expected one of {', '.join(DIRECTION_READOUTS)}")
    if score not in SCORE_RULES:
        raise ValueError(f"score rule {score!r}: expected one of {', '.join(SCORE_RULES)}")
    heatmap = heatmap.float()
    disk_radius = 3 * sigma
    n, _, h, w = heatmap.shape
    pooled = F.max_pool2d(heatmap, 2 * min_distance + 1, stride=1, padding=min_distance)
    is_peak = (heatmap == pooled) & (heatmap > threshold)
    logh = torch.log(heatmap.clamp_min(1e-6))
    padded = F.pad(logh, (1, 1, 1, 1), mode="replicate").cpu().numpy()
    values = scalar.float().cpu().numpy()  # per-peak reads from numpy: tensor indexing costs microseconds each
    results: list[list[Peak]] = []
    for b in range(n):
        ys, xs = torch.nonzero(is_peak[b, 0], as_tuple=True)
        scores = heatmap[b, 0, ys, xs]
        order = torch.argsort(scores, descending=True)[:max_peaks].tolist()
        ys, xs, scores = ys.tolist(), xs.tolist(), scores.tolist()
        logb, vb = padded[b, 0], values[b]
        refined = []
        for k in order:
            y, x = ys[k], xs[k]
            c = logb[y + 1, x + 1]
            dx = _vertex(logb[y + 1, x], c, logb[y + 1, x + 2])
            dy = _vertex(logb[y, x + 1], c, logb[y + 2, x + 1])
            refined.append((x + 0.5 + dx, y + 0.5 + dy, scores[k], vb[:, y, x]))
        if direction == "disk" and refined:
            vectors = list(disk_directions(np.array([(px, py) for px, py, _, _ in refined]), vb, disk_radius))
        else:
            vectors = [v for _, _, _, v in refined]
        if residual_threshold is not None and refined:
            found = np.array([(px, py, value) for px, py, value, _ in refined])
            extra = residual_peaks(heatmap[b, 0].cpu().numpy(), found, sigma, residual_threshold, min_distance)
            extra = [(px, py, value, vb[:, int(py), int(px)]) for px, py, value in extra][:max_peaks - len(refined)]
            if direction == "disk" and extra:
                joint = disk_directions(np.array([(px, py) for px, py, _, _ in refined + extra]), vb, disk_radius)
                vectors += list(joint[len(refined):])
            else:
                vectors += [v for _, _, _, v in extra]
            refined += extra
        peaks = [Peak(px, py, value, float(v[0]), float(v[1])) for (px, py, value, _), v in zip(refined, vectors)]
        if score == "joint":
            peaks = sorted((replace(p, score=joint_score(p)) for p in peaks), key=lambda p: -p.score)
        results.append(peaks)
    return results


def joint_score(peak: Peak) -> float:
    """The heatmap score times the length of the peak's (α, β), capped at 1.

    The scalar map holds a unit vector where the network is sure of one pointer's direction and a
    shorter one where it blends or doubts (close tips, peaks on no pointer), so a peak's length
    ranks it by how much its direction can be trusted as well as its tip (v5 val, shipped weights:
    AP^vd 0.841 → 0.848, AP^kp 0.969 → 0.968; docs/sections/vdn.md).
    """
    return peak.score * min(1.0, float(np.hypot(peak.alpha, peak.beta)))


def explained_heatmap(peaks: np.ndarray, sigma: float, h: int, w: int) -> np.ndarray:
    """The h×w heatmap that K peaks (rows x, y, score; heatmap px) account for: the training target's
    maximum over tips of a σ-Gaussian, each scaled to its peak's score."""
    d2 = ((np.arange(w) + 0.5)[None, None, :] - peaks[:, 0, None, None]) ** 2 + \
         ((np.arange(h) + 0.5)[None, :, None] - peaks[:, 1, None, None]) ** 2
    return (peaks[:, 2, None, None] * np.exp(-d2 / (2 * sigma ** 2))).max(axis=0)


def residual_peaks(heatmap: np.ndarray, peaks: np.ndarray, sigma: float, threshold: float,
                   min_distance: int = 3) -> list[tuple[float, float, float]]:
    """Tips next to the detected `peaks` (rows x, y, score) that they leave unexplained, as (x, y, score).

    Two tips a few pixels apart (a drag pointer beside the main one, the hands of a small dial)
    merge into one maximum of the heatmap, and NMS keeps one of them. Subtracting what the found
    peaks explain (`explained_heatmap`) leaves the other standing. The residual's local maxima,
    `min_distance` apart as in the first pass, above `threshold` and between 1 px and 3σ from a
    found peak, are returned best first, at pixel centres. Each is scored by its residual (at most
    1) times the weakest found peak's score, so it ranks below every peak the first pass found
    (before `extract_peaks` weighs scores by direction length, under its default `score="joint"`).
    """
    if len(peaks) == 0:
        return []
    residual = heatmap - explained_heatmap(peaks, sigma, *heatmap.shape)
    local_max = maximum_filter(residual, size=2 * min_distance + 1, mode="constant", cval=-np.inf)
    ys, xs = np.nonzero((residual >= local_max) & (residual > threshold))
    weakest = float(peaks[:, 2].min())
    out = []
    for y, x in zip(ys.tolist(), xs.tolist()):
        distance = np.hypot(peaks[:, 0] - (x + 0.5), peaks[:, 1] - (y + 0.5)).min()
        if 1.0 <= distance <= 3 * sigma:
            out.append((x + 0.5, y + 0.5, min(float(residual[y, x]), 1.0) * weakest))
    return sorted(out, key=lambda t: -t[2])


def disk_directions(tips: np.ndarray, scalar: np.ndarray, radius: float) -> np.ndarray:
    """Per tip (K × 2, heatmap px), the (α, β) whose disk averages best explain a 2×h×w scalar map.

    The target map is, at each pixel, the mean of the unit vectors of the pointers whose disk of
    `radius` about the tip covers it, so close pointers share mixed values near their tips. With
    the detected tips standing in for the true ones, that model is linear in the K unknown
    vectors; its least-squares solution over the union of the disks returns each pointer's own
    direction (exactly, on a target map), and reduces to the disk mean for an isolated pointer.
    """
    _, h, w = scalar.shape
    d2 = ((np.arange(w) + 0.5)[None, None, :] - tips[:, 0, None, None]) ** 2 + \
         ((np.arange(h) + 0.5)[None, :, None] - tips[:, 1, None, None]) ** 2
    cover = d2 <= radius ** 2
    count = cover.sum(axis=0)
    inside = count > 0
    design = (cover[:, inside] / count[inside]).T
    vectors, *_ = np.linalg.lstsq(design, scalar[:, inside].T.astype(np.float64), rcond=None)
    return vectors


def _vertex(left: np.float32, centre: np.float32, right: np.float32) -> float:
    """Offset of the vertex of the parabola through (-1, left), (0, centre), (1, right), clamped to ±0.5."""
    curvature = float(left - 2 * centre + right)
    if curvature >= 0:  # flat or not a maximum along this axis
        return 0.0
    return max(-0.5, min(0.5, 0.5 * float(left - right) / curvature))


def peaks_to_image(peaks: list[Peak], stride: float, affine) -> list[tuple[tuple[float, float], tuple[float, float], float]]:
    """(tip, direction, score) in original image pixels for the peaks of one patch made with `affine`.

    Heatmap coordinates scale to patch coordinates by `stride` exactly (continuous convention);
    the patch affine's inverse maps the tip, its linear part the direction. Peaks with a zero
    (α, β) carry no direction and are dropped.
    """
    inverse = invert_affine(np.asarray(affine, dtype=np.float64))
    out = []
    for p in peaks:
        if p.alpha == 0.0 and p.beta == 0.0:
            continue
        tip = apply_affine(inverse, (p.x * stride, p.y * stride))
        direction = apply_linear(inverse, (p.alpha, p.beta))
        out.append(((float(tip[0]), float(tip[1])), (float(direction[0]), float(direction[1])), p.score))
    return out
