"""Heatmap and scalar-map targets against hand-computed values (σ = 1 for readable numbers)."""

import math

import numpy as np
import pytest

from baselines.vdn.targets import make_targets


def test_single_pointer_heatmap_and_disk():
    heatmap, scalar = make_targets([(2.5, 2.5)], [(3.0, 4.0)], 8, sigma=1.0)
    assert heatmap[2, 2] == pytest.approx(1.0)
    assert heatmap[2, 3] == pytest.approx(math.exp(-0.5))  # row y=2, column x=3: distance 1
    assert heatmap[4, 4] == pytest.approx(math.exp(-4.0), rel=1e-5)  # distance² 8
    # Disk of radius 3σ = 3: (x=5, y=2) is at distance 3 (inside), (x=5, y=3) at √10 (outside).
    assert scalar[:, 2, 5] == pytest.approx([0.6, 0.8])
    assert scalar[:, 3, 5] == pytest.approx([0.0, 0.0])
    assert scalar[:, 2, 2] == pytest.approx([0.6, 0.8])
    assert (np.hypot(scalar[0], scalar[1]) > 0).sum() == 27  # the 29 lattice points within radius 3, less 2 cut off
    _, centred = make_targets([(4.5, 4.5)], [(0.0, -2.0)], 10, sigma=1.0)
    assert (centred[1] == -1).sum() == 29 and not centred[0].any()


def test_overlapping_pointers_with_opposite_signs_average_to_zero():
    heatmap, scalar = make_targets([(2.5, 2.5), (4.5, 2.5)], [(1.0, 0.0), (-1.0, 0.0)], 8, sigma=1.0)
    assert heatmap[2, 3] == pytest.approx(math.exp(-0.5))  # max, not sum, of the two Gaussians
    assert heatmap[2, 2] == pytest.approx(1.0)
    assert scalar[:, 2, 3] == pytest.approx([0.0, 0.0])  # covered by both: (1 + -1) / 2
    assert scalar[:, 2, 0] == pytest.approx([1.0, 0.0])  # distance 2 / 4: first pointer only
    assert scalar[:, 2, 7] == pytest.approx([-1.0, 0.0])  # distance 5 / 3: second pointer only


def test_overlap_averages_each_component_over_all_covering_pointers():
    r = 1 / math.sqrt(2)
    _, scalar = make_targets([(3.5, 3.5), (4.5, 3.5)], [(1.0, 1.0), (1.0, -1.0)], 8, sigma=1.0)
    # The paper's Eq. 9 would count only positive β (giving β = r); the fix averages r and -r to 0.
    assert scalar[:, 3, 4] == pytest.approx([r, 0.0])


def test_zero_direction_is_rejected():
    with pytest.raises(ValueError, match="zero direction"):
        make_targets([(1.0, 1.0)], [(0.0, 0.0)], 4)


def test_no_pointers_gives_zero_maps():
    heatmap, scalar = make_targets(np.zeros((0, 2)), np.zeros((0, 2)), 4)
    assert heatmap.shape == (4, 4) and scalar.shape == (2, 4, 4)
    assert not heatmap.any() and not scalar.any()
