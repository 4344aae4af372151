"""Steps 1–3 of the pipeline: grey + local contrast normalisation, adaptive binarisation, thinning."""

from __future__ import annotations

import cv2
import numpy as np
from skimage.morphology import skeletonize

from .params import HoughParams


def normalised_grey(patch_bgr: np.ndarray, params: HoughParams) -> np.ndarray:
    """Grey patch with CLAHE local contrast normalisation (uint8)."""
    grey = cv2.cvtColor(patch_bgr, cv2.COLOR_BGR2GRAY)
    clahe = cv2.createCLAHE(clipLimit=params.clahe_clip, tileGridSize=(params.clahe_tiles, params.clahe_tiles))
    return clahe.apply(grey)


def roi_mask(size: int, params: HoughParams) -> np.ndarray:
    """The analysed disc about the patch centre, as a bool mask."""
    centre = size / 2.0
    coords = np.arange(size) + 0.5
    dx, dy = coords[None, :] - centre, coords[:, None] - centre
    return dx * dx + dy * dy <= (params.roi_frac * size) ** 2


def pointer_polarities(grey: np.ndarray, roi: np.ndarray, params: HoughParams) -> tuple[str, ...]:
    """The polarities to search: with "auto", pointers are taken to contrast with the (majority) face.

    The face fills most of the dial, so the median lies on its side of the Otsu split.
    """
    if params.polarity == "both":
        return ("dark", "light")
    if params.polarity != "auto":
        return (params.polarity,)
    values = grey[roi].reshape(-1, 1)
    otsu, _ = cv2.threshold(values, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return ("dark",) if np.median(values) >= otsu else ("light",)


def binarise(grey: np.ndarray, roi: np.ndarray, polarity: str, params: HoughParams) -> np.ndarray:
    """Adaptive-threshold foreground of one polarity inside the ROI, cleaned up (uint8 0/255).

    "dark" keeps pixels darker than their neighbourhood mean by the offset; "light" brighter ones.
    """
    size = grey.shape[0]
    block = max(3, int(round(params.block_frac * size)) | 1)
    mode = cv2.THRESH_BINARY_INV if polarity == "dark" else cv2.THRESH_BINARY
    # OpenCV compares with mean - C, so C = +offset for light-on-dark and -offset for dark-on-light.
    offset = params.threshold_offset if polarity == "dark" else -params.threshold_offset
    binary = cv2.adaptiveThreshold(grey, 255, cv2.ADAPTIVE_THRESH_MEAN_C, mode, block, offset)
    binary[~roi] = 0
    # Closing bridges one-pixel cracks in a pointer; small components are texture or noise.
    binary = cv2.morphologyEx(binary, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= params.min_component_frac * size * size
    keep[0] = False
    return np.where(keep[labels], 255, 0).astype(np.uint8)


def thin(binary: np.ndarray) -> np.ndarray:
    """One-pixel-wide skeleton of the foreground (scikit-image), uint8 0/255."""
    return np.where(skeletonize(binary > 0), 255, 0).astype(np.uint8)
