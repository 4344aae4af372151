"""The suite's continuous coordinates and OpenCV's: pixel (i, j) covers [i, i+1) here, OpenCV puts its centre at i."""

from __future__ import annotations

import numpy as np


def to_opencv_homography(homography: np.ndarray) -> np.ndarray:
    """A 3 × 3 homography of continuous coordinates in OpenCV's pixel-centre convention (for warpPerspective)."""
    shift = np.array([[1, 0, -0.5], [0, 1, -0.5], [0, 0, 1]])
    unshift = np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1]])
    return shift @ homography @ unshift
