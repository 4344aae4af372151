"""`HoughMethod`: the conventional binarise → thin → Hough pointer reader behind the suite's patch interface."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from benchmark.method import PatchMethod, PointerEstimate

from .debug import DebugWriter
from .params import HoughParams
from .pipeline import read_patch

log = logging.getLogger(__name__)


class HoughMethod(PatchMethod):
    """Reads pointers from meter patches with one global `HoughParams` (no per-meter tuning).

    Answers in continuous patch pixels; `debug_dir` receives the intermediate images of the first
    `debug_limit` patches.
    """

    name = "hough"

    def __init__(self, input_size: int = 256, params: HoughParams | None = None,
                 debug_dir: str | None = None, debug_limit: int = 8):
        if not isinstance(input_size, int) or input_size < 32:
            raise ValueError(f"input_size must be an integer of at least 32 pixels, got {input_size!r}")
        self.input_size = input_size
        if isinstance(params, dict):  # from --method-option params={...}
            try:
                params = HoughParams(**params)
            except TypeError as e:
                raise ValueError(f"params: {e}") from None
        if params is not None and not isinstance(params, HoughParams):
            raise ValueError(f"params must be HoughParams or a JSON object of its fields, got {params!r}")
        self.params = params if params is not None else HoughParams()
        if debug_dir is not None and not isinstance(debug_dir, str):
            raise ValueError(f"debug_dir must be a folder name, got {debug_dir!r}")
        if isinstance(debug_limit, bool) or not isinstance(debug_limit, int) or debug_limit < 0:
            raise ValueError(f"debug_limit must be a non-negative integer, got {debug_limit!r}")
        self.debug = DebugWriter(debug_dir, debug_limit) if debug_dir is not None else None

    def side_outputs(self) -> list[Path]:
        return [] if self.debug is None else [self.debug.folder]

    def predict_patches(self, patches: np.ndarray) -> list[list[PointerEstimate]]:
        """For an N × S × S × 3 uint8 BGR batch, the pointers of each patch, strongest first."""
        patches = np.asarray(patches)
        if patches.ndim != 4 or patches.shape[3] != 3 or patches.shape[1] != patches.shape[2]:
            raise ValueError(f"patches must be N × S × S × 3 BGR, got shape {patches.shape}")
        if patches.dtype != np.uint8:
            raise ValueError(f"patches must be uint8, got {patches.dtype}")
        if patches.shape[1] != self.input_size:
            log.warning("patch side %d differs from input_size %d; lengths scale with the patch",
                        patches.shape[1], self.input_size)
        out = []
        for patch in patches:
            reading = read_patch(np.ascontiguousarray(patch), self.params)
            if self.debug is not None:
                self.debug.write(patch, reading)
            out.append([PointerEstimate(p.tip, p.direction, p.score) for p in reading.pointers])
        return out
