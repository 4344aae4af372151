"""Test-time augmentation: each view's pixels and (α, β) vectors map back onto the original frame exactly."""

import numpy as np
import pytest
import torch

from baselines.vdn.targets import make_targets
from baselines.vdn.tta import VIEW_SETS, averaged_outputs, back_from_view, view_of

SIZE = 32


def view_point(point, view, size=SIZE):
    """Where continuous point (x, y) of a `size`-wide patch lands in `view` (flip, then quarter turns)."""
    x, y = point
    k, flip = view
    if flip:
        x = size - x
    for _ in range(k):
        x, y = y, size - x
    return x, y


def view_vector(vector, view):
    a, b = vector
    k, flip = view
    if flip:
        a = -a
    for _ in range(k):
        a, b = b, -a
    return a, b


@pytest.mark.parametrize("view", VIEW_SETS["dihedral"])
def test_view_of_moves_pixels_as_the_point_map_says(view):
    patch = np.zeros((1, SIZE, SIZE, 3), np.uint8)
    patch[0, 5, 21] = 255  # pixel centre (21.5, 5.5)
    [[row], [col]] = np.nonzero(view_of(patch, view)[0, :, :, 0])
    assert (col + 0.5, row + 0.5) == pytest.approx(view_point((21.5, 5.5), view))


@pytest.mark.parametrize("view", VIEW_SETS["dihedral"])
def test_maps_of_a_view_come_back_to_the_original_maps(view):
    tip, direction = (20.25, 9.75), (0.6, -0.8)
    original = [torch.from_numpy(m) for m in make_targets([tip], [direction], SIZE)]
    seen = [torch.from_numpy(m) for m in make_targets([view_point(tip, view)], [view_vector(direction, view)], SIZE)]
    heatmap, scalar = back_from_view(seen[0][None, None], seen[1][None], view)
    assert torch.allclose(heatmap[0, 0], original[0], atol=1e-5)
    assert torch.allclose(scalar[0], original[1], atol=1e-5)


def test_averaged_outputs_of_an_equivariant_network_equal_one_pass():
    """A 'network' that draws the targets of the pointer marked in its input agrees with itself in every view."""
    def network(patches):
        out = []
        for p in patches:
            (r, c), = np.argwhere(p[:, :, 0] == 255)
            tip = (c + 0.5, r + 0.5)
            h, v = make_targets([tip], [(tip[0] - SIZE / 2, tip[1] - SIZE / 2)], SIZE)
            out.append((torch.from_numpy(h)[None], torch.from_numpy(v)))
        return torch.stack([h for h, _ in out]), torch.stack([v for _, v in out])

    patch = np.zeros((2, SIZE, SIZE, 3), np.uint8)
    patch[0, 3, 25] = patch[1, 27, 6] = 255
    single = network(patch)
    heatmap, scalar = averaged_outputs(network, patch, VIEW_SETS["dihedral"])
    assert torch.allclose(heatmap, single[0], atol=1e-5) and torch.allclose(scalar, single[1], atol=1e-5)
