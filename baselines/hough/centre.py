"""Rotation-centre hypotheses: the dial's Hough circle, small hub circles (the spindle cap), the patch centre."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .params import HoughParams

# Under the patch protocol the meter box spans the central 80% of the patch (1 / PATCH_SCALE).
FALLBACK_RADIUS_FRAC = 0.4


@dataclass(frozen=True)
class RotationCentre:
    """A centre in continuous patch pixels, the radius of the circle it came from, and which kind it is."""

    x: float
    y: float
    radius: float
    source: str  # "dial", "hub" or "patch"


def _circles(blurred: np.ndarray, min_radius: float, max_radius: float, min_dist: float,
             quality: float) -> np.ndarray:
    """HOUGH_GRADIENT_ALT circles (x, y, r) in continuous coordinates, strongest first."""
    found = cv2.HoughCircles(blurred, cv2.HOUGH_GRADIENT_ALT, dp=1.5, minDist=max(1.0, min_dist), param1=300,
                             param2=quality, minRadius=max(1, int(min_radius)), maxRadius=int(np.ceil(max_radius)))
    if found is None:
        return np.zeros((0, 3))
    # OpenCV's integer coordinates are pixel centres; ours put the centre of pixel i at i + 0.5.
    return found.reshape(-1, 3).astype(np.float64) + np.array([0.5, 0.5, 0.0])


def centre_hypotheses(grey: np.ndarray, params: HoughParams) -> list[RotationCentre]:
    """Where the pointers may turn: the dial circle nearest the patch centre, up to `max_hubs` hub
    circles inside the analysed disc, and always the patch centre (the fallback)."""
    size = grey.shape[0]
    half = size / 2.0
    blurred = cv2.GaussianBlur(grey, (5, 5), 0)
    out = []
    dials = _circles(blurred, params.circle_min_frac * size, params.circle_max_frac * size,
                     params.circle_centre_tol_frac * size, params.circle_quality)
    if len(dials):
        offsets = np.hypot(dials[:, 0] - half, dials[:, 1] - half)
        best = int(np.argmin(offsets))
        if offsets[best] <= params.circle_centre_tol_frac * size:
            x, y, r = dials[best]
            out.append(RotationCentre(float(x), float(y), float(r), "dial"))
    if params.max_hubs > 0:
        hubs = _circles(blurred, params.hub_min_frac * size, params.hub_max_frac * size,
                        params.hub_max_frac * size, params.circle_quality)
        inside = np.hypot(hubs[:, 0] - half, hubs[:, 1] - half) <= params.roi_frac * size
        out += [RotationCentre(float(x), float(y), float(r), "hub") for x, y, r in hubs[inside][:params.max_hubs]]
    out.append(RotationCentre(half, half, FALLBACK_RADIUS_FRAC * size, "patch"))
    return out
