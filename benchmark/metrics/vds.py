"""VDS, the direction similarity of DESIGN §6, as a COCOeval subclass that replaces only the similarity.

VDS = exp(-θ² / (2κ²)) with θ ∈ [0, π] the included angle between the predicted and the true
tail → tip directions (wrap-aware: 359° and 1° are 2° apart) and κ = 0.2 rad, so VDS = 0.5 at
θ ≈ 13.5°. Matching, thresholds and accumulation stay pycocotools' own.
"""

from __future__ import annotations

import numpy as np

from pointer10k.protocol import VDS_KAPPA

from .oks import PointerEval


def _unit(v: np.ndarray) -> np.ndarray:
    """`v` scaled to unit length. Where the length of a vector near the float maximum (1e308, 1e308)
    overflows to inf (which would collapse it to ±0), it is first divided by its largest component."""
    with np.errstate(over="ignore"):  # an overflow is caught just below
        length = np.hypot(v[..., 0], v[..., 1])[..., None]
    if not np.isfinite(length).all():
        largest = np.abs(v).max(axis=-1, keepdims=True)
        v = np.where(np.isfinite(length), v, v / np.where(largest > 0, largest, 1.0))
        length = np.hypot(v[..., 0], v[..., 1])[..., None]
    return v / np.where(length > 0, length, 1.0)


def included_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in [0, π] between 2-D vectors `a` and `b` (broadcasting); atan2 keeps it exact near 0 and π.

    Both are first scaled to unit length, so vectors of any finite length (1e-300 or 1e308) give the same
    angle; a zero vector stays zero, and its angle to anything is 0 (a ground truth with tip = tail).
    """
    a, b = _unit(a), _unit(b)
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    return np.arctan2(np.abs(cross), dot)


def vds(dt_direction: np.ndarray, gt_direction: np.ndarray, kappa: float = VDS_KAPPA) -> np.ndarray:
    """Vector direction similarity of two directions of any non-zero length (broadcasting)."""
    theta = included_angle(dt_direction, gt_direction)
    return np.exp(-theta ** 2 / (2 * kappa ** 2))


class VDSeval(PointerEval):
    """COCOeval with the OKS of each detection/pointer pair replaced by their VDS."""

    def computeOks(self, imgId, catId):  # noqa: N802, N803 — pycocotools' seam and names
        pairs = self._scored_pairs(imgId, catId)
        if pairs is None:
            return []
        gts, dts = pairs
        return vds(np.array([d["direction"] for d in dts], dtype=float)[:, None, :],
                   np.array([g["direction"] for g in gts], dtype=float)[None, :, :])
