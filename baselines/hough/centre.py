"""The rotation centre: the centre of the dial's Hough circle, or the patch centre when none is found."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .params import HoughParams

# Under the patch protocol the meter box spans the central 80% of the patch (1 / PATCH_SCALE).
FALLBACK_RADIUS_FRAC = 0.4


@dataclass(frozen=True)
class RotationCentre:
    """Centre (continuous patch pixels), dial radius, and whether they came from a detected circle."""

    x: float
    y: float
    radius: float
    from_circle: bool


def rotation_centre(grey: np.ndarray, params: HoughParams) -> RotationCentre:
    """The dial circle nearest the patch centre (HOUGH_GRADIENT_ALT), else the patch centre."""
    size = grey.shape[0]
    half = size / 2.0
    blurred = cv2.GaussianBlur(grey, (5, 5), 0)
    circles = cv2.HoughCircles(
        blurred, cv2.HOUGH_GRADIENT_ALT, dp=1.5, minDist=max(1.0, params.circle_centre_tol_frac * size),
        param1=300, param2=params.circle_quality,
        minRadius=int(params.circle_min_frac * size), maxRadius=int(np.ceil(params.circle_max_frac * size)))
    if circles is not None:
        # OpenCV's integer coordinates are pixel centres; ours put the centre of pixel i at i + 0.5.
        found = circles.reshape(-1, 3).astype(np.float64) + np.array([0.5, 0.5, 0.0])
        offsets = np.hypot(found[:, 0] - half, found[:, 1] - half)
        best = int(np.argmin(offsets))
        if offsets[best] <= params.circle_centre_tol_frac * size:
            x, y, r = found[best]
            return RotationCentre(float(x), float(y), float(r), True)
    return RotationCentre(half, half, FALLBACK_RADIUS_FRAC * size, False)
