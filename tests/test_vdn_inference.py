"""Peak extraction and the mapping of tips back to original image coordinates."""

import numpy as np
import pytest
import torch

from baselines.vdn.inference import Peak, extract_peaks, peaks_to_image, residual_peaks
from baselines.vdn.targets import make_targets
from benchmark.geometry import apply_affine, apply_linear, patch_affine


def maps(tips, directions, size=64):
    h, v = make_targets(tips, directions, size)
    return torch.from_numpy(h)[None, None], torch.from_numpy(v)[None]


def test_subpixel_peak_is_exact_for_a_gaussian():
    heatmap, scalar = maps([(10.3, 20.7)], [(0.0, -1.0)])
    [[peak]] = extract_peaks(heatmap, scalar)
    assert (peak.x, peak.y) == pytest.approx((10.3, 20.7), abs=1e-4)
    assert peak.score == pytest.approx(np.exp(-(0.2 ** 2 + 0.2 ** 2) / 18), abs=1e-5)
    assert (peak.alpha, peak.beta) == pytest.approx((0.0, -1.0))


def test_tip_maps_back_to_the_original_image_exactly():
    bbox = (130.0, 47.0, 210.0, 180.0)
    tip, tail = np.array([251.37, 118.62]), np.array([228.0, 160.5])
    affine = patch_affine(bbox, 256)
    tip_patch = apply_affine(affine, tip)
    direction_patch = apply_linear(affine, tip - tail)
    heatmap, scalar = maps([tip_patch / 4], [direction_patch])
    [peaks] = extract_peaks(heatmap, scalar)
    [(got_tip, got_direction, score)] = peaks_to_image(peaks, 4, affine)
    assert got_tip == pytest.approx(tuple(tip), abs=1e-3)
    d = np.asarray(got_direction) / np.hypot(*got_direction)
    assert d == pytest.approx((tip - tail) / np.hypot(*(tip - tail)), abs=1e-5)
    assert 0.9 < score <= 1


def test_nms_keeps_peaks_three_pixels_apart_and_drops_weak_ones():
    h = torch.zeros(1, 1, 32, 32)
    v = torch.zeros(1, 2, 32, 32)
    v[:, 0] = 1.0
    h[0, 0, 10, 10], h[0, 0, 10, 12] = 0.9, 0.8  # 2 px apart: one survives
    h[0, 0, 20, 10], h[0, 0, 20, 14] = 0.7, 0.6  # 4 px apart: both survive
    h[0, 0, 5, 25] = 0.05  # below threshold
    [peaks] = extract_peaks(h, v, threshold=0.1, min_distance=3)
    assert [(int(p.x), int(p.y)) for p in peaks] == [(10, 10), (10, 20), (14, 20)]
    assert [p.score for p in peaks] == pytest.approx([0.9, 0.7, 0.6])


def test_peaks_are_per_patch_in_a_batch():
    h1, v1 = maps([(8.5, 8.5), (40.5, 30.5)], [(1.0, 0.0), (0.0, 1.0)])
    h2, v2 = maps([(20.5, 50.5)], [(-1.0, 0.0)])
    result = extract_peaks(torch.cat([h1, h2]), torch.cat([v1, v2]))
    assert [len(r) for r in result] == [2, 1]
    assert (result[1][0].x, result[1][0].y, result[1][0].alpha) == pytest.approx((20.5, 50.5, -1.0))


def test_peak_without_direction_is_dropped():
    assert peaks_to_image([Peak(1.0, 1.0, 0.9, 0.0, 0.0)], 4, patch_affine((0, 0, 10, 10), 16)) == []


def test_peak_readout_is_the_scalar_map_at_the_peak_pixel():
    h = torch.zeros(1, 1, 32, 32)
    v = torch.zeros(1, 2, 32, 32)
    h[0, 0, 10, 10], h[0, 0, 10, 11] = 1.0, 0.5
    v[0, 0, 10, 10], v[0, 1, 10, 11] = 1.0, 1.0
    [[peak]] = extract_peaks(h, v, threshold=0.4, direction="peak")
    assert (peak.alpha, peak.beta) == (1.0, 0.0)
    with pytest.raises(ValueError, match="direction read-out"):
        extract_peaks(h, v, direction="mean")


def test_disk_readout_of_an_isolated_pointer_is_the_disk_mean():
    h = torch.zeros(1, 1, 32, 32)
    v = torch.zeros(1, 2, 32, 32)
    h[0, 0, 10, 10] = 1.0  # peak at (10.5, 10.5)
    v[0, 0, 10, 10], v[0, 1, 10, 13], v[0, 0, 10, 20] = 1.0, 29.0, -50.0  # (20.5, 10.5) is 10 px away: outside
    [[peak]] = extract_peaks(h, v, threshold=0.4, sigma=1.0)  # disk radius 3σ = 3 px
    disk_pixels = sum(1 for i in range(32) for j in range(32) if (i + 0.5 - 10.5) ** 2 + (j + 0.5 - 10.5) ** 2 <= 9)
    assert disk_pixels == 29
    assert (peak.alpha, peak.beta) == pytest.approx((1.0 / 29, 1.0))


def test_disk_readout_separates_overlapping_pointers_the_peak_pixel_mixes():
    """Tips 7 px apart, directions 120° apart: the target near each tip is their mean, the disk fit undoes it."""
    directions = [(1.0, 0.0), (np.cos(2.1), np.sin(2.1))]
    heatmap, scalar = maps([(20.3, 30.6), (27.1, 28.4)], directions)
    peaks = extract_peaks(heatmap, scalar, direction="peak")[0]
    mixed = np.degrees(np.arctan2(peaks[0].beta, peaks[0].alpha))
    assert abs(mixed) > 20  # the peak pixel lies in both disks
    peaks = extract_peaks(heatmap, scalar)[0]
    got = sorted([(p.x, p.alpha, p.beta) for p in peaks])
    assert [(a, b) for _, a, b in got] == [pytest.approx(d, abs=1e-4) for d in directions]


def test_direction_read_about_a_peak_at_the_map_border():
    heatmap, scalar = maps([(0.6, 63.4)], [(1.0, -1.0)])
    [[peak]] = extract_peaks(heatmap, scalar)
    assert (peak.alpha, peak.beta) == pytest.approx((2 ** -0.5, -(2 ** -0.5)), abs=1e-6)


def test_residual_pass_finds_the_tip_merged_into_a_neighbours_peak():
    """Tips 2.5 px apart make one NMS peak; what it leaves unexplained is the second tip, ranked below it."""
    directions = [(0.0, -1.0), (np.sin(0.1), -np.cos(0.1))]  # a drag pointer a few degrees off the main one
    heatmap, scalar = maps([(30.3, 20.6), (32.7, 21.3)], directions)
    [alone] = extract_peaks(heatmap, scalar)
    assert len(alone) == 1
    [both] = extract_peaks(heatmap, scalar, residual_threshold=0.1, sigma=3.0)
    assert len(both) == 2
    first, second = both
    assert first == alone[0] and second.score < first.score  # the first pass's answer is left as it was
    assert np.hypot(first.x - 30.3, first.y - 20.6) < 0.1
    # at a pixel centre, pushed off the neighbour by the overlap: still nearer its own tip than the first peak is
    assert np.hypot(second.x - 32.7, second.y - 21.3) < 2.0 < np.hypot(first.x - 32.7, first.y - 21.3)


def test_residual_pass_adds_nothing_to_isolated_gaussians():
    heatmap, scalar = maps([(10.3, 20.7), (40.6, 35.2)], [(0.0, -1.0), (1.0, 0.0)])
    plain = extract_peaks(heatmap, scalar)
    assert extract_peaks(heatmap, scalar, residual_threshold=0.05, sigma=3.0) == plain


def test_residual_tips_of_a_blob_wider_than_sigma_are_few_and_rank_below_the_peaks():
    """A σ = 4 blob (wider than the σ = 3 it is explained with) leaves a ring of residual, not a crowd of tips."""
    yy, xx = np.mgrid[0:64, 0:64] + 0.5
    wide = torch.from_numpy(np.exp(-((xx - 30.2) ** 2 + (yy - 30.7) ** 2) / 32).astype(np.float32))
    weak = torch.from_numpy(0.3 * np.exp(-((xx - 50.4) ** 2 + (yy - 10.6) ** 2) / 18).astype(np.float32))
    heatmap = (wide + weak)[None, None]
    scalar = torch.zeros(1, 2, 64, 64)
    scalar[:, 0] = 1.0
    [peaks] = extract_peaks(heatmap, scalar, residual_threshold=0.1, sigma=3.0)
    first, extra = peaks[:2], peaks[2:]
    assert [round(p.score, 1) for p in first] == [1.0, 0.3]
    assert 0 < len(extra) <= 4  # the residual's maxima, at least min_distance apart
    assert all(p.score < first[-1].score for p in extra)


def test_residual_pass_keeps_the_peak_readout_and_the_peak_cap():
    directions = [(0.0, -1.0), (np.sin(0.1), -np.cos(0.1))]
    heatmap, scalar = maps([(30.3, 20.6), (32.7, 21.3)], directions)
    [peaks] = extract_peaks(heatmap, scalar, residual_threshold=0.1, sigma=3.0, direction="peak")
    assert len(peaks) == 2
    second = peaks[1]
    assert (second.alpha, second.beta) == pytest.approx(tuple(scalar[0, :, int(second.y), int(second.x)].tolist()))
    [capped] = extract_peaks(heatmap, scalar, max_peaks=1, residual_threshold=0.1, sigma=3.0)
    assert len(capped) == 1


def test_residual_peaks_of_no_peaks_is_empty():
    assert residual_peaks(np.ones((8, 8)), np.zeros((0, 3)), 3.0, 0.1) == []


def test_joint_score_ranks_a_doubtful_direction_below_a_sure_one():
    """The default score multiplies the heatmap value by the (α, β) length (capped at 1) and re-sorts."""
    h = torch.zeros(1, 1, 32, 32)
    v = torch.zeros(1, 2, 32, 32)
    h[0, 0, 8, 8], h[0, 0, 24, 24] = 0.9, 0.6
    v[0, 0, :16, :16] = 0.5     # the stronger peak's direction is half a unit long: a blend or a doubt
    v[0, 1, 16:, 16:] = -1.5    # a length above 1 counts as 1
    [heat] = extract_peaks(h, v, threshold=0.1, direction="peak", score="heatmap")
    [joint] = extract_peaks(h, v, threshold=0.1, direction="peak")
    assert [(int(p.x), p.score) for p in heat] == [(8, pytest.approx(0.9)), (24, pytest.approx(0.6))]
    assert [(int(p.x), p.score) for p in joint] == [(24, pytest.approx(0.6)), (8, pytest.approx(0.45))]
    assert [(p.alpha, p.beta) for p in joint] == [(0.0, -1.5), (0.5, 0.0)]
    with pytest.raises(ValueError, match="score rule"):
        extract_peaks(h, v, score="mean")
