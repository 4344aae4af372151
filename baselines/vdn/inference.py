"""Pointer read-out from VDN outputs: max-pool NMS peaks of the heatmap, sub-pixel refinement, (α, β) at each peak."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from benchmark.geometry import apply_affine, apply_linear, invert_affine


@dataclass(frozen=True)
class Peak:
    """A heatmap peak in continuous heatmap coordinates, its score and the scalar map (α, β) there."""

    x: float
    y: float
    score: float
    alpha: float
    beta: float


# (α, β) is the heatmap-weighted mean over the (2r + 1)² pixels about the peak: on v2 val with the
# shipped model, r = 2 gave AP^vd 0.659 against 0.643 for the peak pixel alone (r = 0, the paper's
# read-out); docs/sections/vdn.md.
DIRECTION_RADIUS = 2


def extract_peaks(heatmap: Tensor, scalar: Tensor, threshold: float = 0.1, min_distance: int = 3,
                  max_peaks: int = 20, direction_radius: int = DIRECTION_RADIUS) -> list[list[Peak]]:
    """Local maxima of each N×1×h×w heatmap above `threshold`, at least `min_distance` px (Chebyshev) apart.

    Each peak is refined by a parabola through the log-heatmap along x and y (exact for the
    Gaussian the network is trained to produce) and reported at the pixel centre (i + 0.5) plus
    that offset; (α, β) is read at the peak, averaged over the pixels within `direction_radius`
    (Chebyshev) with the heatmap as weights, which damps the scalar map's pixel noise.
    """
    heatmap = heatmap.float()
    scalar = scalar.float()
    n, _, h, w = heatmap.shape
    pooled = F.max_pool2d(heatmap, 2 * min_distance + 1, stride=1, padding=min_distance)
    is_peak = (heatmap == pooled) & (heatmap > threshold)
    logh = torch.log(heatmap.clamp_min(1e-6))
    padded = F.pad(logh, (1, 1, 1, 1), mode="replicate").cpu().numpy()
    if direction_radius > 0:  # window sums by box filter: the ratio is the weighted mean, clipped at the border
        side = 2 * direction_radius + 1
        total = F.avg_pool2d(heatmap, side, stride=1, padding=direction_radius)
        scalar = F.avg_pool2d(scalar * heatmap, side, stride=1, padding=direction_radius) / total
    values = scalar.cpu().numpy()  # per-peak reads from numpy: tensor indexing costs microseconds each
    results: list[list[Peak]] = []
    for b in range(n):
        ys, xs = torch.nonzero(is_peak[b, 0], as_tuple=True)
        scores = heatmap[b, 0, ys, xs]
        order = torch.argsort(scores, descending=True)[:max_peaks].tolist()
        ys, xs, scores = ys.tolist(), xs.tolist(), scores.tolist()
        logb, vb = padded[b, 0], values[b]
        peaks = []
        for k in order:
            y, x = ys[k], xs[k]
            c = logb[y + 1, x + 1]
            dx = _vertex(logb[y + 1, x], c, logb[y + 1, x + 2])
            dy = _vertex(logb[y, x + 1], c, logb[y + 2, x + 1])
            peaks.append(Peak(x + 0.5 + dx, y + 0.5 + dy, scores[k], float(vb[0, y, x]), float(vb[1, y, x])))
        results.append(peaks)
    return results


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
