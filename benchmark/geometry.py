"""The one geometry module (DESIGN §7): meter patches, their inverse, and the paper's perturbations.

All points are continuous image coordinates (pixel (i, j) covers [i, i+1) × [j, j+1)); affines are
2 × 3 float64 matrices mapping original-image points to patch points. `warp_patch` converts to
OpenCV's pixel-centre convention internally, so a point and the pixels under it move together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pointer10k.pixel_centres import to_opencv_homography
from pointer10k.protocol import (
    MASK_SIGMA, MASK_TAIL_GAMMAS, MASK_TIP_GAMMAS, PAPER_INPUT_SIZE, PATCH_SCALE, SCALE_FACTORS,
)

Box = tuple[float, float, float, float]


def patch_affine(bbox: Box, size: int, scale: float = 1.0) -> np.ndarray:
    """Affine from the original image to a `size`×`size` patch of meter box `bbox`.

    The patch is the square of side PATCH_SCALE·max(w, h) centred on the box; `scale` then
    magnifies its content about the patch centre (the scale perturbation: s > 1 crops, s < 1 pads).
    """
    _check_size(size)
    x, y, w, h = bbox
    side = PATCH_SCALE * max(w, h)
    if side <= 0:
        raise ValueError(f"meter box {bbox} has no extent")
    k = scale * size / side
    cx, cy = x + w / 2.0, y + h / 2.0
    return np.array([[k, 0.0, size / 2.0 - k * cx], [0.0, k, size / 2.0 - k * cy]])


def _check_size(size: int) -> None:
    """A patch side must be a positive integer (OpenCV reads a (0, 0) output size as "the source's size")."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise ValueError(f"patch size must be a positive integer, got {size!r}")


def invert_affine(affine: np.ndarray) -> np.ndarray:
    return cv2.invertAffineTransform(np.asarray(affine, dtype=np.float64))


def affine_as_3x3(affine: np.ndarray) -> np.ndarray:
    """A 2 × 3 affine as the 3 × 3 homography it is, to compose or invert with homographies."""
    return np.vstack([np.asarray(affine, dtype=np.float64), [0.0, 0.0, 1.0]])


def compose_affine(outer: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """The affine `outer ∘ inner` (apply `inner` first)."""
    return (affine_as_3x3(outer) @ affine_as_3x3(inner))[:2]


def apply_affine(affine: np.ndarray, points) -> np.ndarray:
    """Map points (N × 2, or a single (x, y)) through `affine`."""
    pts = np.asarray(points, dtype=np.float64)
    single = pts.ndim == 1
    pts = pts.reshape(-1, 2)
    out = pts @ np.asarray(affine)[:, :2].T + np.asarray(affine)[:, 2]
    return out[0] if single else out


def apply_linear(affine: np.ndarray, vectors) -> np.ndarray:
    """Map direction vectors (no translation) through the linear part of `affine`."""
    vec = np.asarray(vectors, dtype=np.float64)
    return vec @ np.asarray(affine)[:, :2].T


def to_opencv(affine: np.ndarray) -> np.ndarray:
    """The same map in OpenCV's convention, where integer coordinates are pixel centres."""
    a = np.asarray(affine, dtype=np.float64).copy()
    a[:, 2] += a[:, :2].sum(axis=1) * 0.5 - 0.5
    return a


def warp_patch(image: np.ndarray, affine: np.ndarray, size: int) -> np.ndarray:
    """Warp `image` into a `size`×`size` patch with `affine`; outside the image is zero."""
    _check_size(size)
    return cv2.warpAffine(image, to_opencv(affine), (size, size), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def warp_patch_homography(image: np.ndarray, homography: np.ndarray, size: int) -> np.ndarray:
    """Warp `image` into a `size`×`size` patch with a 3 × 3 image → patch homography; outside the image is zero."""
    _check_size(size)
    return cv2.warpPerspective(image, to_opencv_homography(np.asarray(homography, dtype=np.float64)), (size, size),
                               flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def mask_side(gamma: int, size: int) -> float:
    """Side of the paper's γσ + 1 mask at 384 px input, scaled for an input of `size` pixels."""
    return (gamma * MASK_SIGMA + 1) * size / PAPER_INPUT_SIZE


def mask_square(patch: np.ndarray, centre, side: float) -> np.ndarray:
    """A copy of `patch` with the pixels whose centres fall in the square of `side` about `centre` zeroed."""
    out = patch.copy()
    cx, cy = float(centre[0]), float(centre[1])
    half = side / 2.0
    # Pixel i has centre i + 0.5; it is masked when |i + 0.5 - c| <= half.
    x0 = max(int(np.ceil(cx - half - 0.5)), 0)
    x1 = min(int(np.floor(cx + half - 0.5)), patch.shape[1] - 1)
    y0 = max(int(np.ceil(cy - half - 0.5)), 0)
    y1 = min(int(np.floor(cy + half - 0.5)), patch.shape[0] - 1)
    if x0 <= x1 and y0 <= y1:
        out[y0:y1 + 1, x0:x1 + 1] = 0
    return out


def zero_outside_content(patch: np.ndarray, scale: float) -> np.ndarray:
    """Under scale s < 1, zero the border around the shrunk patch content: the paper pads with zeros.

    The content is the centred square of side s·size; pixels whose centres fall outside it are zeroed.
    """
    if scale >= 1.0:
        return patch
    size = patch.shape[0]
    outside = mask_square(np.ones(patch.shape[:2], bool), (size / 2.0, size / 2.0), scale * size)
    out = patch.copy()
    out[outside] = 0
    return out


MAX_SCALE = 16.0  # scale factors beyond 1/16 … 16 turn a meter into a dot or the patch into one pixel of it
MAX_GAMMA = 128.0  # (γσ + 1) px at the paper's 384 px: γ = 128 covers the whole patch


@dataclass(frozen=True)
class Perturbation:
    """One of the paper's input perturbations (Figs. 5–6): none, scale=s, mask_tip=γ or mask_tail=γ."""

    kind: str = "none"
    value: float = 1.0

    KINDS = ("none", "scale", "mask_tip", "mask_tail")

    def __post_init__(self):
        if self.kind not in self.KINDS:
            raise ValueError(f"unknown perturbation {self.kind!r}: expected scale=S, mask_tip=G or mask_tail=G")
        if not math.isfinite(self.value):
            raise ValueError(f"perturbation {self.kind}: the value must be a finite number, got {self.value}")
        if self.kind == "scale" and not 1 / MAX_SCALE <= self.value <= MAX_SCALE:
            raise ValueError(f"scale factor must lie in [1/{MAX_SCALE:g}, {MAX_SCALE:g}] (the paper's run "
                             f"0.5–1.5), got {self.value:g}")
        if self.kind.startswith("mask") and not 0 <= self.value <= MAX_GAMMA:
            raise ValueError(f"mask size γ must lie in [0, {MAX_GAMMA:g}] (the paper's run 3–15; γ = "
                             f"{MAX_GAMMA:g} already masks the whole patch), got {self.value:g}")

    @classmethod
    def parse(cls, text: str | None) -> "Perturbation":
        """Parse `scale=0.5`, `mask_tip=5`, `mask_tail=11` (or None / 'none')."""
        if not text or text == "none":
            return cls()
        kind, sep, value = text.partition("=")
        if not sep:
            raise ValueError(f"perturbation {text!r} must look like scale=0.5, mask_tip=5 or mask_tail=11")
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"perturbation {text!r}: {value!r} is not a number") from None
        return cls(kind.strip(), number)

    @property
    def label(self) -> str:
        if self.kind == "none":
            return "none"
        return f"{self.kind}={self.value:g}"

    @property
    def scale(self) -> float:
        return self.value if self.kind == "scale" else 1.0

    def affine(self, bbox: Box, size: int) -> np.ndarray:
        """The patch affine of `bbox` under this perturbation."""
        return patch_affine(bbox, size, self.scale)

    def apply(self, patch: np.ndarray, tips_patch, tails_patch) -> np.ndarray:
        """Finish a patch warped with `self.affine`: zero-pad a shrunk one (s < 1), or mask its pointers'
        tips or tails (given in patch pixels)."""
        if self.kind == "scale":
            return zero_outside_content(patch, self.value)
        if self.kind not in ("mask_tip", "mask_tail"):
            return patch
        centres = tips_patch if self.kind == "mask_tip" else tails_patch
        side = mask_side(self.value, patch.shape[0])
        for c in np.asarray(centres, dtype=np.float64).reshape(-1, 2):
            patch = mask_square(patch, c, side)
        return patch


def paper_perturbations() -> list[Perturbation]:
    """Every perturbation of the paper's Figs. 5 and 6, in plotting order."""
    return ([Perturbation("scale", s) for s in SCALE_FACTORS]
            + [Perturbation("mask_tip", g) for g in MASK_TIP_GAMMAS]
            + [Perturbation("mask_tail", g) for g in MASK_TAIL_GAMMAS])
