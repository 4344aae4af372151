"""One meter patch through the whole pipeline, keeping every intermediate for the debug writer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .binarise import binarise, normalised_grey, pointer_polarities, roi_mask, thin
from .centre import RotationCentre, rotation_centre
from .lines import PointerLine, hough_segments, pointer_candidates, select_pointers
from .params import HoughParams


@dataclass(frozen=True)
class PolarityStage:
    """The binarised image, its skeleton and Hough segments for one pointer polarity."""

    polarity: str
    binary: np.ndarray
    skeleton: np.ndarray
    segments: np.ndarray


@dataclass(frozen=True)
class PatchReading:
    """Everything the pipeline saw in one patch, and the pointers it read (patch pixels)."""

    centre: RotationCentre
    stages: tuple[PolarityStage, ...]
    pointers: tuple[PointerLine, ...]


def read_patch(patch_bgr: np.ndarray, params: HoughParams) -> PatchReading:
    """Grey → CLAHE → adaptive binarisation → clean-up → skeleton → Hough lines → pointers."""
    size = patch_bgr.shape[0]
    grey = normalised_grey(patch_bgr, params)
    roi = roi_mask(size, params)
    centre = rotation_centre(grey, params)
    stages, candidates = [], []
    for polarity in pointer_polarities(grey, roi, params):
        binary = binarise(grey, roi, polarity, params)
        skeleton = thin(binary)
        segments = hough_segments(skeleton, params)
        stages.append(PolarityStage(polarity, binary, skeleton, segments))
        candidates += pointer_candidates(skeleton, binary, centre, params, polarity, segments)
    return PatchReading(centre, tuple(stages), tuple(select_pointers(candidates, params)))
