"""Test-time augmentation for the VDN: the heatmap and scalar map averaged over flipped and rotated views.

A view is a quarter-turn count `k` and a horizontal flip, applied to the square input patch (flip
first, then `np.rot90` by `k`). Each view's outputs are mapped back to the original frame, moving
both the pixels and the (α, β) vectors, then averaged. Patches are square and the heatmap grid
divides the patch exactly, so flips and quarter turns are exact on both grids.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from torch import Tensor

View = tuple[int, bool]  # (quarter turns, horizontal flip)

VIEW_SETS: dict[str, tuple[View, ...]] = {
    "none": ((0, False),),
    "flip": ((0, False), (0, True)),
    "dihedral": tuple((k, flip) for k in range(4) for flip in (False, True)),
}


def view_of(patches: np.ndarray, view: View) -> np.ndarray:
    """The N × S × S × C patches as seen in `view` (flip, then `k` counter-clockwise quarter turns)."""
    k, flip = view
    if flip:
        patches = patches[:, :, ::-1]
    return np.ascontiguousarray(np.rot90(patches, k, axes=(1, 2)))


def back_from_view(heatmap: Tensor, scalar: Tensor, view: View) -> tuple[Tensor, Tensor]:
    """N×1×h×w heatmap and N×2×h×w (α, β) map of a view, in the original patch frame.

    A quarter turn maps an image point (x, y) of an S-wide patch to (y, S − x) and a vector (α, β)
    to (β, −α); undoing it maps (α′, β′) to (−β′, α′). A flip negates α.
    """
    k, flip = view
    heatmap = torch.rot90(heatmap, -k, dims=(2, 3))
    scalar = torch.rot90(scalar, -k, dims=(2, 3))
    for _ in range(k % 4):
        scalar = torch.stack([-scalar[:, 1], scalar[:, 0]], dim=1)
    if flip:
        heatmap = torch.flip(heatmap, dims=(3,))
        scalar = torch.flip(scalar, dims=(3,))
        scalar = torch.stack([-scalar[:, 0], scalar[:, 1]], dim=1)
    return heatmap, scalar


def averaged_outputs(forward: Callable[[np.ndarray], tuple[Tensor, Tensor]], patches: np.ndarray,
                     views: tuple[View, ...]) -> tuple[Tensor, Tensor]:
    """The mean heatmap and mean (α, β) map of `forward` over `views` of `patches`, in the original frame."""
    if views == VIEW_SETS["none"]:  # the patch as cut: one plain pass, nothing to map back
        return forward(patches)
    heatmap_sum = scalar_sum = None
    for view in views:
        heatmap, scalar = back_from_view(*forward(view_of(patches, view)), view)
        heatmap_sum = heatmap if heatmap_sum is None else heatmap_sum + heatmap
        scalar_sum = scalar if scalar_sum is None else scalar_sum + scalar
    return heatmap_sum / len(views), scalar_sum / len(views)
