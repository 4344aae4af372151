"""`VDNEnsembleMethod` (`--method vdn-ensemble`): several VDNs read every patch, and their pointers are pooled.

The shipped pair is the 256 px network and the 384 px one fine-tuned from it (docs/sections/vdn.md, item
18): the larger input places tips more finely where a meter has the pixels, the smaller one finds more tips
on small meters. Each patch goes to every member at the member's own input size (resized from the
ensemble's, the largest member's), and the members' pointers of one patch are pooled as the views of one
meter are (`benchmark.reading.pooling.pool_views`), the meter's size taken as the patch side / PATCH_SCALE,
the patch protocol's box. Chosen on Pointer-Synth val in session 34 (docs/sections/reading.md, "v6, session 34").
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from benchmark.method import PatchMethod, PointerEstimate
from benchmark.reading.pipeline import Candidate
from benchmark.reading.pooling import pool_views
from pointer10k.protocol import PATCH_SCALE

from .method import DEFAULT_CHECKPOINT, VDNMethod

WEIGHTS = DEFAULT_CHECKPOINT.parent
DEFAULT_MEMBERS = (DEFAULT_CHECKPOINT, WEIGHTS / "vdn_r18_384_synth.pt")


class VDNEnsembleMethod(PatchMethod):
    """The VDNs of `checkpoints` (default: the shipped 256 px and 384 px networks) on every patch, pooled.

    `checkpoints`: two or more distinct VDN checkpoints (`--method-option checkpoints='["a.pt", "b.pt"]'`);
    `device`, `batch_size`, `precision` and `tta` are passed to every member (`VDNMethod`).
    """

    name = "vdn-ensemble"
    frontal_patch_scale = VDNMethod.frontal_patch_scale

    def __init__(self, checkpoints: Sequence[str | Path] | None = None, checkpoint: str | Path | None = None,
                 device: str = "cpu", batch_size: int = 8, precision: str = "auto", tta: str = "none"):
        if checkpoint is not None:
            raise ValueError("vdn-ensemble reads several networks: give them as --method-option "
                             "checkpoints='[\"a.pt\", \"b.pt\"]', not --checkpoint")
        paths = DEFAULT_MEMBERS if checkpoints is None else _checked_paths(checkpoints)
        self._setup([VDNMethod(path, device, batch_size, precision, tta=tta) for path in paths])

    @classmethod
    def from_members(cls, members: Sequence[VDNMethod]) -> "VDNEnsembleMethod":
        """An ensemble of VDN methods already built (`VDNMethod.from_model` for networks in memory)."""
        if len(members) < 2:
            raise ValueError(f"an ensemble needs two or more members, got {len(members)}")
        method = cls.__new__(cls)
        method._setup(list(members))
        return method

    def _setup(self, members: list[VDNMethod]) -> None:
        self.members = members
        self.input_size = max(member.input_size for member in members)
        self.name = "+".join(member.name for member in members)

    def predict_patches(self, patches: np.ndarray) -> list[list[PointerEstimate]]:
        """For an N × S × S × 3 uint8 BGR batch, every member's pointers pooled per patch, in patch pixels."""
        patches = np.asarray(patches)
        if len(patches) == 0:
            return []
        if patches.ndim != 4 or patches.shape[3] != 3 or patches.shape[1] != patches.shape[2]:
            raise ValueError(f"patches must be N × S × S × 3 BGR, got shape {patches.shape}")
        side = patches.shape[1]
        per_member = [_member_pointers(member, patches) for member in self.members]
        pooled = [pool_views([found[i] for found in per_member], side / PATCH_SCALE) for i in range(len(patches))]
        return [[PointerEstimate(c.tip, c.direction, c.score) for c in patch] for patch in pooled]

    def model_size_mb(self) -> float:
        """All members' parameters and buffers at 4 bytes each, in MiB."""
        return sum(member.model_size_mb() for member in self.members)


def _checked_paths(checkpoints) -> tuple[Path, ...]:
    """`checkpoints` as two or more distinct paths of existing files, else a ValueError saying what was given."""
    if isinstance(checkpoints, (str, Path)) or not isinstance(checkpoints, Sequence):
        raise ValueError(f"checkpoints must be a list of two or more VDN checkpoints, not {checkpoints!r}")
    if not all(isinstance(p, (str, Path)) and str(p) for p in checkpoints):
        raise ValueError(f"checkpoints must be paths, got {list(checkpoints)!r}")
    paths = tuple(Path(p) for p in checkpoints)
    if len(paths) < 2 or len(set(paths)) != len(paths):
        raise ValueError(f"checkpoints must name two or more distinct VDN checkpoints, got {list(checkpoints)!r}")
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise ValueError(f"{', '.join(missing)}: no VDN checkpoint there (--method-option checkpoints names the "
                         "ensemble's networks; train one with `python -m baselines.vdn.train`)")
    return paths


def _member_pointers(member: VDNMethod, patches: np.ndarray) -> list[list[Candidate]]:
    """`member`'s pointers on `patches` resized to its input size, as candidates in the patches' own pixels
    (continuous coordinates scale exactly with the resize)."""
    side, size = patches.shape[1], member.input_size
    if size != side:
        interpolation = cv2.INTER_AREA if size < side else cv2.INTER_LINEAR
        patches = np.stack([cv2.resize(p, (size, size), interpolation=interpolation) for p in patches])
    scale = side / size
    return [[Candidate((e.tip[0] * scale, e.tip[1] * scale), e.direction, None, e.score) for e in found]
            for found in member.predict_patches(patches)]
