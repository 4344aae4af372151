"""Flat shading of the solids drawn behind a dial (cases, pipes, panels): Lambert plus a soft highlight, and
anti-aliased convex fills with sub-pixel vertices."""

from __future__ import annotations

import cv2
import numpy as np

from .dial import SHIFT, cv_points


def fill_convex(image: np.ndarray, polygon: np.ndarray, colour) -> None:
    """A convex polygon in continuous image coordinates, anti-aliased, with sub-pixel vertices."""
    cv2.fillConvexPoly(image, cv_points(polygon), [float(c) for c in colour], cv2.LINE_AA, SHIFT)


def shade(colour, normal_cam: np.ndarray, light: np.ndarray, gloss: float) -> np.ndarray:
    """Lambert plus a soft specular term for a surface facing `normal_cam` (camera frame, z forward)."""
    n = normal_cam / (np.linalg.norm(normal_cam) + 1e-12)
    diffuse = max(0.0, float(n @ light))
    half = light + np.array([0.0, 0.0, -1.0])
    half /= np.linalg.norm(half)
    spec = gloss * max(0.0, float(n @ half)) ** 24
    return np.clip(np.asarray(colour, float) * (0.3 + 0.75 * diffuse) + 255 * spec, 0, 255)
