"""One meter patch through the whole pipeline, keeping every intermediate for the debug writer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .binarise import binarise, normalised_grey, pointer_polarities, roi_mask, thin
from .centre import RotationCentre, centre_hypotheses
from .lines import LineSegment, PointerLine, hough_segments, line_segments, orient, select_pointers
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
    hypotheses: tuple[RotationCentre, ...]
    stages: tuple[PolarityStage, ...]
    lines: tuple[LineSegment, ...]
    pointers: tuple[PointerLine, ...]


def read_patch(patch_bgr: np.ndarray, params: HoughParams) -> PatchReading:
    """Grey → CLAHE → adaptive binarisation → clean-up → skeleton → Hough lines → pointers.

    Of the rotation-centre hypotheses, the one whose pointers score highest in total is kept
    (the first on ties: dial circle, then hubs, then the patch centre).
    """
    size = patch_bgr.shape[0]
    grey = normalised_grey(patch_bgr, params)
    roi = roi_mask(size, params)
    hypotheses = centre_hypotheses(grey, params)
    stages, lines = [], []
    for polarity in pointer_polarities(grey, roi, params):
        binary = binarise(grey, roi, polarity, params)
        skeleton = thin(binary)
        segments = hough_segments(skeleton, params)
        stages.append(PolarityStage(polarity, binary, skeleton, segments))
        lines += line_segments(skeleton, grey, params, polarity, hypotheses, segments)
    binaries = {s.polarity: s.binary for s in stages}
    readings = [select_pointers(orient(lines, h, binaries, params), params) for h in hypotheses]
    best = max(range(len(hypotheses)), key=lambda k: sum(p.score for p in readings[k]))
    return PatchReading(hypotheses[best], tuple(hypotheses), tuple(stages), tuple(lines), tuple(readings[best]))
