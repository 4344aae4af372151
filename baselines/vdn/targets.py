"""Training targets (Eqs. 5–9 with DESIGN §6's overlap fix): Gaussian tip heatmap and unit-direction scalar map."""

from __future__ import annotations

import numpy as np


def make_targets(tips, directions, size: int, sigma: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """Heatmap (size × size) and scalar map (2 × size × size) for pointers given in heatmap pixels.

    `tips` are continuous heatmap coordinates (a pixel centre is i + 0.5), `directions` tail → tip.
    The heatmap is the max over pointers of exp(-d²/2σ²); the scalar map holds the unit (α, β)
    of every pointer whose disk of radius 3σ covers a pixel, averaged over those pointers (all of
    them, whatever their signs: the paper's Eq. 9 counted only positive components), zero elsewhere.
    """
    tips = np.asarray(tips, dtype=np.float64).reshape(-1, 2)
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    heatmap = np.zeros((size, size), np.float64)
    total = np.zeros((2, size, size), np.float64)
    count = np.zeros((size, size), np.float64)
    centres = np.arange(size) + 0.5
    for tip, direction in zip(tips, directions):
        norm = np.hypot(direction[0], direction[1])
        if not norm > 0:
            raise ValueError(f"pointer at tip {tuple(tip)} has a zero direction")
        d2 = (centres[None, :] - tip[0]) ** 2 + (centres[:, None] - tip[1]) ** 2
        np.maximum(heatmap, np.exp(-d2 / (2 * sigma ** 2)), out=heatmap)
        disk = d2 <= (3 * sigma) ** 2
        total[0][disk] += direction[0] / norm
        total[1][disk] += direction[1] / norm
        count += disk
    scalar = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
    return heatmap.astype(np.float32), scalar.astype(np.float32)
