"""The patch affine, its OpenCV conversion and the mask geometry move pixels and points together."""

import numpy as np
import pytest

from benchmark.geometry import (
    Perturbation, apply_affine, apply_linear, compose_affine, invert_affine, mask_side, mask_square,
    patch_affine, paper_perturbations, warp_patch, warp_patch_homography,
)


def test_patch_affine_maps_box_centre_to_patch_centre_and_side_to_size():
    a = patch_affine((100.0, 50.0, 200.0, 100.0), 256)
    np.testing.assert_allclose(apply_affine(a, (200.0, 100.0)), (128.0, 128.0))
    # The square side is 1.25 * max(w, h) = 250 original px → 256 patch px.
    np.testing.assert_allclose(apply_affine(a, (200.0 + 125.0, 100.0)), (256.0, 128.0))


def test_scale_perturbation_scales_about_patch_centre():
    bbox = (0.0, 0.0, 80.0, 80.0)
    base, scaled = patch_affine(bbox, 384), patch_affine(bbox, 384, scale=1.5)
    p = apply_affine(base, (10.0, 70.0))
    np.testing.assert_allclose(apply_affine(scaled, (10.0, 70.0)), 192.0 + 1.5 * (p - 192.0))


def test_inverse_and_compose_round_trip():
    a = patch_affine((13.0, 7.0, 31.0, 57.0), 96, scale=0.75)
    pts = np.array([[0.0, 0.0], [40.0, 12.5], [3.25, 99.0]])
    np.testing.assert_allclose(apply_affine(invert_affine(a), apply_affine(a, pts)), pts, atol=1e-9)
    np.testing.assert_allclose(compose_affine(invert_affine(a), a), [[1, 0, 0], [0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(apply_linear(a, [1.0, 0.0]), [a[0, 0], 0.0])


def test_warp_patch_moves_a_pixel_with_its_centre_point():
    image = np.zeros((200, 300, 3), np.uint8)
    image[120, 210] = 255  # pixel centre at (210.5, 120.5)
    bbox = (150.5, 80.5, 100.0, 80.0)
    # Side 125 px → 1 px per px and an integer shift, so the pixel lands whole on one patch pixel.
    a = patch_affine(bbox, 125)
    patch = warp_patch(image, a, 125)
    y, x = np.argwhere(patch[..., 0] == 255)[0]
    np.testing.assert_allclose(apply_affine(a, (210.5, 120.5)), (x + 0.5, y + 0.5))


def test_warp_patch_homography_is_warp_patch_for_an_affine_and_keeps_the_pixel_centre_convention():
    rng = np.random.default_rng(3)
    image = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    a = patch_affine((30.25, 20.5, 70.0, 60.0), 96)
    affine = warp_patch(image, a, 96).astype(int)
    homography = warp_patch_homography(image, np.vstack([a, [0.0, 0.0, 1.0]]), 96).astype(int)
    assert np.abs(affine - homography).max() <= 1  # the two warps round their weights alike to ±1 level
    dot = np.zeros((40, 40, 3), np.uint8)
    dot[10, 20] = 255  # covers [20, 21) × [10, 11): its centre (20.5, 10.5) maps to (41, 21) under ×2
    up = warp_patch_homography(dot, np.diag([2.0, 2.0, 1.0]), 80)[..., 0].astype(float)
    ys, xs = np.mgrid[0:80, 0:80] + 0.5
    np.testing.assert_allclose(((up * xs).sum() / up.sum(), (up * ys).sum() / up.sum()), (41.0, 21.0), atol=1e-6)


def test_mask_square_zeroes_the_pixels_whose_centres_are_inside():
    patch = np.full((20, 20), 9, np.uint8)
    out = mask_square(patch, (10.0, 10.0), 4.0)  # covers centres 8.5 … 11.5 → pixels 8..11
    assert (out[8:12, 8:12] == 0).all() and out[7, 10] == 9 and out[12, 10] == 9
    assert (patch == 9).all(), "the source patch must not be modified"


def test_mask_side_follows_gamma_sigma_plus_one_at_384():
    assert mask_side(5, 384) == 16
    assert mask_side(5, 192) == 8


def test_perturbation_parse_and_errors():
    assert Perturbation.parse("scale=0.5") == Perturbation("scale", 0.5)
    assert Perturbation.parse(None).kind == "none"
    assert Perturbation.parse("mask_tail=11").label == "mask_tail=11"
    for bad in ("scale", "scale=abc", "blur=3", "scale=0"):
        with pytest.raises(ValueError):
            Perturbation.parse(bad)
    for bad, words in (("scale=1e9", "scale factor must lie in"), ("scale=0.01", "scale factor must lie in"),
                       ("mask_tip=1000", "mask size γ must lie in"), ("mask_tail=-1", "mask size γ must lie in")):
        with pytest.raises(ValueError, match=words):
            Perturbation.parse(bad)
    assert len(paper_perturbations()) == 13


@pytest.mark.parametrize("size", [0, -5, 2.5])
def test_a_patch_side_must_be_a_positive_integer(size):
    with pytest.raises(ValueError, match="patch size must be a positive integer"):
        patch_affine((0.0, 0.0, 10.0, 10.0), size)
    with pytest.raises(ValueError, match="patch size must be a positive integer"):
        warp_patch(np.zeros((8, 8, 3), np.uint8), np.eye(2, 3), size)
