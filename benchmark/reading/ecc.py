"""Dense template → image alignment by ECC, the matcher's stage for meters keypoints cannot match.

Also the meter patches both stages cut: `_native_cut` renders a meter with the patch protocol at the
resolution the camera saw it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from benchmark.geometry import affine_as_3x3, apply_affine, patch_affine, warp_patch
from benchmark.reading.coordinates import Box
from benchmark.reading.plausibility import _plate_outlines
from benchmark.reading.scale import project_points
from pointer10k.protocol import PATCH_SCALE


def _box_to_box_homography(template_box: Box, image_box: Box) -> np.ndarray:
    """The axis-aligned map of the template box onto the image box (3 × 3): the start of the dense search."""
    tx, ty, tw, th = template_box
    ix, iy, iw, ih = image_box
    sx, sy = iw / tw, ih / th
    return np.array([[sx, 0.0, ix - sx * tx], [0.0, sy, iy - sy * ty], [0.0, 0.0, 1.0]])


def _rotation_about(centre, degrees: float) -> np.ndarray:
    """3 × 3 rotation by `degrees` (clockwise on screen, y down) about `centre`."""
    a = np.deg2rad(degrees)
    c, s = np.cos(a), np.sin(a)
    cx, cy = centre
    return np.array([[c, -s, cx - c * cx + s * cy], [s, c, cy - s * cx - c * cy], [0.0, 0.0, 1.0]])


# Continuous coordinates (pixel centres at i + 0.5) → OpenCV's (pixel centres at integers).
_TO_OPENCV = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])
_FROM_OPENCV = np.linalg.inv(_TO_OPENCV)


def _native_cut(image: np.ndarray, bbox: Box, at_least: int) -> np.ndarray:
    """A meter cut with the patch protocol at its native resolution (1.25 × its larger side), ≥ `at_least` px:
    the start for rendering a large template down to the resolution a camera saw, by area averaging."""
    native = max(int(np.ceil(PATCH_SCALE * max(bbox[2], bbox[3]))), at_least)
    return warp_patch(image, patch_affine(bbox, native), native)


def _gray_patch(image: np.ndarray, bbox: Box, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(affine, float32 gray patch) of a meter cut with the patch protocol at `size` px.

    Larger meters are cut at their native resolution and area-averaged down, so a 640 px template seen
    at 120 px is blurred the way a camera would see it rather than aliased by point sampling.
    """
    patch = _native_cut(image, bbox, size)
    gray = cv2.cvtColor(patch, cv2.COLOR_BGR2GRAY) if patch.ndim == 3 else patch
    if patch.shape[0] > size:
        gray = cv2.resize(gray, (size, size), interpolation=cv2.INTER_AREA)
    return patch_affine(bbox, size), gray.astype(np.float32)


def _without_shading(gray: np.ndarray, sigma: float) -> np.ndarray:
    """`gray` minus its Gaussian blur of `sigma` px (a high-pass; `sigma` ≤ 0 leaves it as it is).

    Ticks, numerals and rims stay; the slow shading that an uneven light, haze or a glare spot lays over
    a capture (and the clean template lacks) goes. σ = 0.05 × the patch size; `benchmarks/ecc_variants.py`
    compares other values.
    """
    if sigma <= 0:
        return gray
    return gray - cv2.GaussianBlur(gray, (0, 0), sigma)


def _plate_mask(size: int, affine: np.ndarray, bbox: Box, inset: float) -> np.ndarray:
    """uint8 mask of the ellipse inscribed in the meter box (shrunk by `inset`) in patch pixels.

    It lies on the plate of round and square meters alike, so the template's own background never counts.
    """
    x, y, w, h = bbox
    (cx, cy), = apply_affine(affine, [(x + w / 2.0, y + h / 2.0)])
    k = float(affine[0][0])
    yy, xx = np.mgrid[0:size, 0:size] + 0.5
    inside = ((xx - cx) / (inset * k * w / 2.0)) ** 2 + ((yy - cy) / (inset * k * h / 2.0)) ** 2 <= 1.0
    return inside.astype(np.uint8) * 255


MOTIONS = {"translation": cv2.MOTION_TRANSLATION, "euclidean": cv2.MOTION_EUCLIDEAN, "affine": cv2.MOTION_AFFINE,
           "homography": cv2.MOTION_HOMOGRAPHY}


def _affine_approximation(homography: np.ndarray, width: int, height: int) -> np.ndarray:
    """The affine map (3 × 3) closest to `homography` in least squares over a grid on the width × height patch.

    ECC's affine motion keeps only the first two rows of its start; a tilted view's perspective row must
    be folded into them first, or the start (and the fit put back under that row) is off the true view.
    """
    homography = np.asarray(homography, dtype=np.float64)
    if np.allclose(homography[2], [0.0, 0.0, 1.0]):
        return homography
    u, v = np.meshgrid(np.linspace(0.0, width, 5), np.linspace(0.0, height, 5))
    source = np.stack([u.ravel(), v.ravel()], axis=1)
    target = project_points(homography, source)
    design = np.hstack([source, np.ones((len(source), 1))])
    affine, *_ = np.linalg.lstsq(design, target, rcond=None)
    return np.vstack([affine.T, [0.0, 0.0, 1.0]])


def _ecc(template: np.ndarray, image: np.ndarray, template_mask: np.ndarray, image_mask: np.ndarray,
         warp: np.ndarray, motion: str, criteria: tuple, gauss_filt_size: int) -> tuple[float, np.ndarray]:
    """One ECC fit of `image` to `template` → (correlation, 3 × 3 warp template → image, OpenCV pixels).

    Only the template's masked pixels count (OpenCV ≥ 4.13 has the template mask; older versions
    count the whole template patch), and only image pixels inside the image.
    """
    kind = MOTIONS[motion]
    if kind != cv2.MOTION_HOMOGRAPHY:
        warp = _affine_approximation(warp, template.shape[1], template.shape[0])
    start = np.ascontiguousarray(warp if kind == cv2.MOTION_HOMOGRAPHY else warp[:2], dtype=np.float32)
    if hasattr(cv2, "findTransformECCWithMask"):
        correlation, fitted = cv2.findTransformECCWithMask(template, image, template_mask, image_mask, start, kind,
                                                           criteria, gauss_filt_size)
    else:
        correlation, fitted = cv2.findTransformECC(template, image, start, kind, criteria, image_mask,
                                                   gauss_filt_size)
    if kind != cv2.MOTION_HOMOGRAPHY:
        fitted = np.vstack([fitted, warp[2:]])
    return float(correlation), fitted


@dataclass
class EccAligner:
    """Template → image homography by dense intensity alignment (OpenCV's ECC, Evangelidis & Psarakis 2008).

    It works where keypoints cannot (small, blurred or glared meters): both meters are cut with the patch
    protocol at the image meter's own resolution (between `min_size` and `max_size` px), so the template
    is rendered down to the scale at which the camera saw the meter, and ECC maximises the correlation of
    the template's plate (the ellipse inscribed in its box, inset by `plate_inset`) with the image, coarse
    to fine over one pyramid level per entry of `motions` (halving each; affine on the coarse levels,
    where 8 homography parameters on a 40 px image diverge), from every start homography given.
    `starts` gives the box-to-box map, turned by each of `rotations` (degrees). `align` returns the
    converged candidates; the matcher accepts the best one with a correlation ≥ `min_correlation` that
    passes its plausibility check and a box IoU ≥ `min_box_iou` (ECC can slide the template inside the
    box to a wrong optimum, so this is stricter than the keypoint stage's). The threshold and the rotations
    (captures roll up to ±20°, and a tilt turns a dial further) were chosen on Pointer-Synth v6 val in
    session 30. Both patches are compared without their shading (`highpass`, see `_without_shading`):
    ECC's correlation is blind to one gain and offset, not to the illumination gradients, haze and glare
    of a capture, which pull it off the dial.
    `search` is the last resort of the matcher: the box starts on a fine grid of in-plane rotations
    (every `search_step`° within ±`search_range`°), each scored by its correlation as it stands, with no
    iterations. On a meter under 100 px ECC can drift off even the true view, while the best-scored start
    lies within a few % of the meter's size of it. The matcher takes the best start where its correlation
    reaches `min_search_correlation`, chosen on Pointer-Synth v6 val in session 32 (docs/sections/reading.md).
    """

    max_size: int = 160
    min_size: int = 32
    motions: tuple[str, ...] = ("affine", "affine", "homography")
    iterations: int = 40
    epsilon: float = 1e-4
    gauss_filt_size: int = 5
    min_correlation: float = 0.4
    min_box_iou: float = 0.8
    rotations: tuple[float, ...] = (0.0, -10.0, 10.0, -20.0, 20.0, -30.0, 30.0)
    plate_inset: float = 0.95
    highpass: float = 0.05
    search_range: float = 30.0
    search_step: float = 2.0
    min_search_correlation: float = 0.1

    def starts(self, template_box: Box, image_box: Box, rotations: Sequence[float] | None = None) -> list[np.ndarray]:
        """Box-to-box starts: per in-plane rotation of the template about its box centre (`rotations`, the
        aligner's own where None), the rotated plate (round: its inscribed ellipse; square: its corners) is
        fitted into the image box."""
        x, y, w, h = template_box
        out = []
        for r in self.rotations if rotations is None else rotations:
            rotation = _rotation_about((x + w / 2.0, y + h / 2.0), r)
            for outline in (_plate_outlines(template_box) if r else _plate_outlines(template_box)[:1]):
                q = project_points(rotation, outline)
                fitted = (*q.min(axis=0), *(q.max(axis=0) - q.min(axis=0)))
                out.append(_box_to_box_homography(fitted, image_box) @ rotation)
        return out

    def align(self, template_image: np.ndarray, template_box: Box, image: np.ndarray, image_box: Box,
              starts: Sequence[np.ndarray]) -> list[tuple[float, np.ndarray]]:
        """(correlation, template → image homography in full-image coordinates) per start that converged,
        best first."""
        size, t_affine, t_gray, t_mask, i_affine, i_gray, i_valid = self._patches(template_image, template_box,
                                                                                  image, image_box)
        pyramid = []
        levels = len(self.motions)
        for level in range(levels - 1, -1, -1):
            n = max(int(round(size / 2 ** level)), 8)
            shrink = np.diag([n / size, n / size, 1.0])

            def resize(a, interpolation, n=n):
                return a if n == size else cv2.resize(a, (n, n), interpolation=interpolation)

            pyramid.append((self.motions[levels - 1 - level], shrink,
                            resize(t_gray, cv2.INTER_AREA), resize(i_gray, cv2.INTER_AREA),
                            resize(t_mask, cv2.INTER_NEAREST), resize(i_valid, cv2.INTER_NEAREST)))
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, self.iterations, self.epsilon)
        to_i, to_t = affine_as_3x3(i_affine), affine_as_3x3(t_affine)
        out = []
        for start in starts:
            warp = to_i @ np.asarray(start, dtype=np.float64) @ np.linalg.inv(to_t)  # template patch → image patch
            correlation = None
            for motion, shrink, t_level, i_level, t_mask_level, i_valid_level in pyramid:
                level_warp = _TO_OPENCV @ shrink @ warp @ np.linalg.inv(shrink) @ _FROM_OPENCV
                level_warp = (level_warp / level_warp[2, 2]).astype(np.float32)
                try:
                    correlation, level_warp = _ecc(t_level, i_level, t_mask_level, i_valid_level, level_warp,
                                                   motion, criteria, self.gauss_filt_size)
                except cv2.error:
                    # ECC diverged, or this level has too little contrast: a coarse level hands its start
                    # on to the next (a 60 px meter's coarsest level is 19 px); a failed finest level
                    # leaves no correlation, so the start gives no result.
                    correlation = None
                    continue
                warp = np.linalg.inv(shrink) @ _FROM_OPENCV @ level_warp.astype(np.float64) @ _TO_OPENCV @ shrink
            if correlation is None or not np.isfinite(correlation) or abs(np.linalg.det(warp)) < 1e-12:
                continue
            full = np.linalg.inv(to_i) @ warp @ to_t
            out.append((float(correlation), full / full[2, 2]))
        return sorted(out, key=lambda c: -c[0])

    def search(self, template_image: np.ndarray, template_box: Box, image: np.ndarray,
               image_box: Box) -> list[tuple[float, np.ndarray]]:
        """(correlation, template → image homography in full-image coordinates) of each box start on the fine
        rotation grid, scored as it stands (no iterations), best first."""
        size, t_affine, t_gray, t_mask, i_affine, i_gray, i_valid = self._patches(template_image, template_box,
                                                                                  image, image_box)
        to_i, from_t = affine_as_3x3(i_affine), np.linalg.inv(affine_as_3x3(t_affine))
        rotations = np.arange(-self.search_range, self.search_range + self.search_step / 2, self.search_step)
        out = []
        for start in self.starts(template_box, image_box, rotations):
            # The image patch seen through the start, in the template patch's pixels (OpenCV's inverse map).
            warp = _TO_OPENCV @ to_i @ start @ from_t @ _FROM_OPENCV
            seen = cv2.warpPerspective(i_gray, warp, (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
            valid = cv2.warpPerspective(i_valid, warp, (size, size), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP)
            counted = (t_mask > 0) & (valid > 0)
            if counted.sum() < 16:
                continue
            a, b = t_gray[counted] - t_gray[counted].mean(), seen[counted] - seen[counted].mean()
            norm = float(np.sqrt((a * a).sum() * (b * b).sum()))
            if norm > 0:
                out.append((float((a * b).sum()) / norm, start))
        return sorted(out, key=lambda c: -c[0])

    def _patches(self, template_image: np.ndarray, template_box: Box, image: np.ndarray, image_box: Box):
        """(size, template affine, gray, plate mask, image affine, gray, valid mask): both meters cut at the image
        meter's resolution without their shading, the template's plate and the image patch's pixels in the image."""
        size = int(np.clip(round(PATCH_SCALE * max(image_box[2], image_box[3])), self.min_size, self.max_size))
        i_affine, i_gray = _gray_patch(image, image_box, size)
        t_affine, t_gray = _gray_patch(template_image, template_box, size)
        i_gray, t_gray = (_without_shading(g, self.highpass * size) for g in (i_gray, t_gray))
        t_mask = _plate_mask(size, t_affine, template_box, self.plate_inset)
        # Pixels of the image patch that lie outside the image (a meter at the border) never count.
        i_valid = warp_patch(np.full(image.shape[:2], 255, np.uint8), i_affine, size)
        return size, t_affine, t_gray, t_mask, i_affine, i_gray, i_valid
