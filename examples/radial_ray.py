"""A plugin example: the pointer as the ray from the patch centre that contrasts most with the dial.

Run it with `python -m benchmark.run --method examples.radial_ray:RadialRayMethod`. It is a
deliberately small `PatchMethod`: it assumes one pointer pivoting near the meter centre, which the
patch protocol places at the patch centre, and reads the patch in polar coordinates.
"""

from __future__ import annotations

import cv2
import numpy as np

from benchmark.method import PatchMethod, PointerEstimate


class RadialRayMethod(PatchMethod):
    """One pointer per patch: the polar ray whose mean grey level stands out most from the others."""

    name = "radial-ray"

    def __init__(self, input_size: int = 256, angles: int = 360, inner: float = 0.15, outer: float = 0.95,
                 min_contrast: float = 2.0):
        self.input_size = input_size
        self.angles = angles
        self.inner, self.outer = inner, outer  # ray span, as fractions of the meter radius
        self.min_contrast = min_contrast  # robust z-score below which the patch is read as pointer-less

    def predict_patches(self, patches: np.ndarray) -> list[list[PointerEstimate]]:
        return [self._read(p) for p in patches]

    def _read(self, patch: np.ndarray) -> list[PointerEstimate]:
        size = patch.shape[0]
        radius = 0.4 * size  # the meter box spans the central 80 % of a protocol patch
        grey = cv2.cvtColor(patch, cv2.COLOR_BGR2GRAY).astype(np.float32)
        centre_cv = (size / 2.0 - 0.5, size / 2.0 - 0.5)  # OpenCV: integer coordinates are pixel centres
        n_r = int(radius)
        polar = cv2.warpPolar(grey, (n_r, self.angles), centre_cv, radius, cv2.WARP_POLAR_LINEAR)
        ray = polar[:, int(self.inner * n_r):int(self.outer * n_r)]
        profile = ray.mean(axis=1)
        deviation = profile - np.median(profile)
        spread = 1.4826 * np.median(np.abs(deviation)) + 1.0  # MAD, plus one grey level against flat dials
        z = np.abs(deviation) / spread
        best = int(np.argmax(z))
        if z[best] < self.min_contrast:
            return []
        # The tip: the farthest radius along the best ray that still differs like the pointer does.
        sign = np.sign(deviation[best])
        background = np.median(polar, axis=0)
        along = sign * (polar[best] - background)
        strong = np.nonzero(along > 0.5 * along[int(self.inner * n_r):int(self.outer * n_r)].max())[0]
        r_tip = (strong.max() + 0.5) * radius / n_r if strong.size else self.outer * radius
        theta = 2.0 * np.pi * (best + 0.5) / self.angles
        direction = (float(np.cos(theta)), float(np.sin(theta)))
        tip = (size / 2.0 + r_tip * direction[0], size / 2.0 + r_tip * direction[1])
        score = float(1.0 - np.exp(-(z[best] - self.min_contrast)))
        return [PointerEstimate(tip=tip, direction=direction, score=max(score, 1e-3))]
