"""The reading pipeline of Sec. III-A: Eq. 2, ray/scale crossings, box assignment, homography recovery."""

import json
import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from benchmark.method import ImageMethod, PatchMethod, PointerEstimate
from benchmark.reading import (
    DEGENERATE_HOMOGRAPHY, FEW_KEYPOINTS, FEW_MATCHES, NO_HOMOGRAPHY, NO_POINTER, NO_TEMPLATE, REFINEMENTS,
    STAGE_AFFINE, STAGE_ECC, STAGE_EQUALIZED, STAGE_SEARCH, STAGE_TRUE, STAGE_WEAK, EccAligner, HomographyMatcher,
    HomographyResult, KeypointFit, Scale, assign_boxes, beyond_error, box_agreement, by_meter_size, eq2_value,
    fit_circle, load_templates, meter_size_frame, meter_size_labels, nearest_dial, plausible_homography,
    project_points, read_pointer, read_split, reading_error, reading_metrics, scale_crossing, default_reading_dir,
    COLUMNS, POINTER_KINDS, by_pointer_kind, pointer_kind_frame, visible_labels,
)
from benchmark.reading import ecc as ecc_module
from benchmark.reading.ecc import _affine_approximation, _without_shading
from pointer10k.groundtruth import DatasetError, load_split


def _arc_scale(values, start_deg=225.0, sweep_deg=270.0, centre=(100.0, 100.0), radius=80.0, name=""):
    """Scale points evenly spaced clockwise on screen (y down) from `start_deg`, as dial makers lay them."""
    values = np.asarray(values, dtype=np.float64)
    angles = np.deg2rad(start_deg - sweep_deg * np.linspace(0.0, 1.0, len(values)))
    pts = np.stack([centre[0] + radius * np.cos(angles), centre[1] - radius * np.sin(angles)], axis=1)
    return Scale(pts, values, name)


# --- Eq. 2 -----------------------------------------------------------------------------------------

def test_eq2_on_a_linear_straight_scale():
    scale = Scale([(0.0, 0.0), (50.0, 0.0), (100.0, 0.0)], [0.0, 5.0, 10.0])
    c = scale_crossing(scale, tip=(30.0, -1.0), direction=(0.0, -1.0), tail=(30.0, 40.0))
    assert c.segment == 0 and c.value == pytest.approx(3.0)
    c = scale_crossing(scale, tip=(77.0, -1.0), direction=(0.0, -1.0), tail=(77.0, 40.0))
    assert c.segment == 1 and c.value == pytest.approx(7.7)


def test_eq2_on_a_non_uniform_scale_interpolates_within_the_crossed_segment():
    # A square-law flow scale: equal spacing on the dial, values 0, 1, 4, 9, 16.
    scale = Scale([(0.0, 0.0), (10.0, 0.0), (20.0, 0.0), (30.0, 0.0), (40.0, 0.0)], [0.0, 1.0, 4.0, 9.0, 16.0])
    assert eq2_value(scale, 2, (25.0, 0.0)) == pytest.approx(6.5)
    c = scale_crossing(scale, tip=(32.5, -2.0), direction=(0.0, -1.0), tail=(32.5, 30.0))
    assert c.segment == 3 and c.value == pytest.approx(9.0 + 0.25 * 7.0)
    # Decreasing values (a vacuum gauge) read the same way.
    falling = Scale(scale.points, -scale.values)
    assert scale_crossing(falling, (32.5, -2.0), (0.0, -1.0), (32.5, 30.0)).value == pytest.approx(-10.75)


def test_eq2_on_an_arc_scale_read_from_the_pivot_matches_the_angle_at_the_scale_points():
    scale = _arc_scale(np.arange(0, 11) * 10.0)
    for k, point in enumerate(scale.points):
        tail = np.array([100.0, 100.0])
        c = scale_crossing(scale, tip=tail + 0.9 * (point - tail), direction=point - tail, tail=tail)
        assert c.value == pytest.approx(10.0 * k, abs=1e-9)


def test_scale_rejects_non_monotonic_or_short_scales_and_orders_unordered_labels():
    with pytest.raises(ValueError, match="monotonic"):
        Scale([(0, 0), (1, 0), (2, 0)], [0, 2, 1])
    with pytest.raises(ValueError, match="≥ 2 points"):
        Scale([(0, 0)], [0])
    s = Scale.from_unordered([(20.0, 0.0), (0.0, 0.0), (10.0, 0.0)], [2.0, 0.0, 1.0])
    np.testing.assert_array_equal(s.points[:, 0], [0.0, 10.0, 20.0])
    assert s.span == 2.0


# --- ray / scale crossing edge cases -----------------------------------------------------------------

def test_ray_through_a_scale_point_reads_that_point_exactly():
    scale = Scale([(0.0, 0.0), (10.0, 0.0), (20.0, 10.0)], [0.0, 1.0, 2.0])
    c = scale_crossing(scale, tip=(10.0, -1.0), direction=(0.0, -1.0), tail=(10.0, 20.0))
    assert c is not None and c.value == pytest.approx(1.0)
    assert c.point == pytest.approx((10.0, 0.0))


def test_ray_parallel_to_a_segment_does_not_cross_it():
    straight = Scale([(0.0, 0.0), (10.0, 0.0)], [0.0, 1.0])
    assert scale_crossing(straight, tip=(5.0, 3.0), direction=(1.0, 0.0), tail=(-5.0, 3.0)) is None
    assert scale_crossing(straight, tip=(5.0, 0.0), direction=(1.0, 0.0), tail=(-5.0, 0.0)) is None  # collinear
    # Parallel to the first segment, but it crosses the second one.
    bent = Scale([(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)], [0.0, 1.0, 2.0])
    c = scale_crossing(bent, tip=(12.0, 5.0), direction=(1.0, 0.0), tail=(0.0, 5.0))
    assert c.segment == 1 and c.value == pytest.approx(1.5)


def test_ray_outside_the_scale_is_out_of_range():
    scale = _arc_scale([0, 25, 50, 75, 100])
    pivot = np.array([100.0, 100.0])
    # Straight down, into the 90° gap of a 270° scale: no crossing, even though the line behind the
    # pointer meets the top of the scale.
    assert scale_crossing(scale, tip=pivot + (0.0, 70.0), direction=(0.0, 1.0), tail=pivot) is None
    assert scale_crossing(scale, tip=pivot + (0.0, 70.0), direction=(0.0, 1.0)) is None
    # A pointer off the dial entirely, pointing away from it.
    assert scale_crossing(scale, tip=(400.0, 400.0), direction=(1.0, 1.0)) is None


def test_ray_without_tail_reads_a_tip_that_overshoots_the_scale():
    scale = _arc_scale(np.linspace(0, 100, 11))
    pivot, target = np.array([100.0, 100.0]), scale.points[4]
    tip = pivot + 1.1 * (target - pivot)  # needle drawn past the scale points
    assert scale_crossing(scale, tip=tip, direction=target - pivot).value == pytest.approx(40.0)
    short = pivot + 0.5 * (target - pivot)  # needle that stops well inside the scale
    assert scale_crossing(scale, tip=short, direction=target - pivot).value == pytest.approx(40.0)


def test_pointer_on_several_dials_is_read_on_the_nearest():
    upper = _arc_scale([0, 1, 2, 3], centre=(100.0, 60.0), radius=40.0)
    lower = _arc_scale([0, 10, 20, 30], centre=(100.0, 200.0), radius=40.0)
    assert nearest_dial([upper, lower], (100.0, 170.0)) == 1
    assert nearest_dial([upper, lower], (80.0, 30.0)) == 0
    with pytest.raises(ValueError):
        nearest_dial([], (0.0, 0.0))


def test_a_pointer_read_on_another_dial_is_a_wrong_dial_failure_whether_it_crosses_it_or_not():
    from benchmark.reading import WRONG_DIAL, Candidate, TemplateMeter, TrueMeter, TruePointer
    from benchmark.reading.evaluation import _row

    upper = _arc_scale([0, 1, 2, 3], centre=(100.0, 60.0), radius=40.0)
    lower = _arc_scale([0, 10, 20, 30], centre=(100.0, 200.0), radius=40.0)
    t_meter = TemplateMeter(bbox=(0.0, 0.0, 200.0, 260.0), dials=(upper, lower))
    truth = TruePointer(pointer_id=1, dial=0, value=1.5, tip=(100.0, 25.0), tail=(100.0, 60.0))
    meter = TrueMeter(image_id=1, meter_id=1, bbox=t_meter.bbox, template="t", homography=np.eye(3),
                      pointers=(truth,))
    oracle = HomographyResult(np.eye(3), stage=STAGE_TRUE)
    on_lower = lower.points[2]  # crosses the lower scale at 20
    crossing = Candidate(tuple(on_lower), tuple(on_lower - np.array([100.0, 200.0])), (100.0, 200.0))
    missing = Candidate((100.0, 230.0), (0.0, 1.0), (100.0, 200.0))  # into the lower dial's gap
    for candidate in (crossing, missing):
        row = _row(meter, truth, t_meter, oracle, candidate)
        assert row["failure"] == WRONG_DIAL and row["predicted_dial"] == 1 and row["error_pct"] is None
    assert _row(meter, truth, t_meter, oracle, crossing)["predicted_value"] == pytest.approx(20.0)
    right = Candidate(tuple(upper.points[1]), tuple(upper.points[1] - np.array([100.0, 60.0])), (100.0, 60.0))
    assert _row(meter, truth, t_meter, oracle, right)["error_pct"] == pytest.approx(-50.0 / 3)


def test_the_pointer_oracle_leaves_out_a_labelled_pointer_without_length(caplog):
    from benchmark.reading import TrueMeter, TruePointer
    from benchmark.reading.evaluation import _truth_candidates

    good = TruePointer(pointer_id=1, dial=0, value=1.0, tip=(10.0, 5.0), tail=(10.0, 20.0))
    flat = TruePointer(pointer_id=2, dial=0, value=1.0, tip=(12.0, 5.0), tail=(12.0, 5.0))
    meter = TrueMeter(image_id=3, meter_id=4, bbox=(0.0, 0.0, 30.0, 30.0), template="t", homography=np.eye(3),
                      pointers=(good, flat))
    (found,) = _truth_candidates({(3, 4): meter})[(3, 4)]
    assert found.tip == good.tip and found.direction == (0.0, -15.0)
    assert "image 3, meter 4: labelled pointer 2 has its tail on its tip" in caplog.text


# --- Eq. 1 and box assignment ------------------------------------------------------------------------

def test_projected_scale_is_eq1_and_reading_is_invariant_to_the_homography():
    scale = _arc_scale(np.linspace(0, 100, 11))
    h = np.array([[0.9, 0.15, 30.0], [-0.1, 1.1, 12.0], [4e-4, -2e-4, 1.0]])
    projected = scale.project(h)
    np.testing.assert_allclose(projected.points, project_points(h, scale.points))
    pivot, tip = project_points(h, [(100.0, 100.0), scale.points[7]])
    assert scale_crossing(projected, tip, tip - pivot, pivot).value == pytest.approx(70.0, abs=1e-9)


def test_hungarian_assignment_recovers_shuffled_boxes():
    rng = np.random.default_rng(4)
    template = [(float(x), float(y), 60.0, 50.0) for x, y in rng.uniform(0, 900, size=(7, 2))]
    order = rng.permutation(7)
    shifted = [(template[j][0] + dx, template[j][1] + dy, 58.0, 53.0)
               for j, (dx, dy) in zip(order, rng.normal(0, 6, size=(7, 2)))]
    assert assign_boxes(shifted, template) == [(i, int(j)) for i, j in enumerate(order)]
    # Fewer image boxes than template boxes: each still finds its own.
    assert assign_boxes(shifted[:3], template) == [(i, int(order[i])) for i in range(3)]
    # A far-away detection is left unpaired under a distance gate.
    far = shifted[:2] + [(5000.0, 5000.0, 60.0, 50.0)]
    assert assign_boxes(far, template, max_distance=100.0) == [(0, int(order[0])), (1, int(order[1]))]
    assert assign_boxes([], template) == []


# --- homography by keypoint matching -----------------------------------------------------------------

def _dial_template(size=400, seed=0):
    """A frontal dial with numerals, ticks and a logo: enough texture for SIFT, no symmetry."""
    rng = np.random.default_rng(seed)
    img = np.full((size, size, 3), 235, np.uint8)
    c = size // 2
    cv2.circle(img, (c, c), int(0.45 * size), (40, 40, 40), 6, cv2.LINE_AA)
    for k in range(11):
        a = np.deg2rad(225 - 27 * k)
        p0 = (int(c + 0.36 * size * np.cos(a)), int(c - 0.36 * size * np.sin(a)))
        p1 = (int(c + 0.42 * size * np.cos(a)), int(c - 0.42 * size * np.sin(a)))
        cv2.line(img, p0, p1, (20, 20, 20), 3, cv2.LINE_AA)
        q = (int(c + 0.28 * size * np.cos(a)) - 12, int(c - 0.28 * size * np.sin(a)) + 8)
        cv2.putText(img, str(10 * k), q, cv2.FONT_HERSHEY_SIMPLEX, 0.6, (10, 10, 10), 2, cv2.LINE_AA)
    cv2.putText(img, "MPa", (c - 25, c + 70), cv2.FONT_HERSHEY_DUPLEX, 0.8, (30, 30, 160), 2, cv2.LINE_AA)
    cv2.putText(img, "ACME 1.6", (c - 60, c - 60), cv2.FONT_HERSHEY_COMPLEX, 0.7, (60, 60, 60), 1, cv2.LINE_AA)
    for _ in range(25):
        x, y = rng.integers(int(0.25 * size), int(0.75 * size), 2)
        cv2.circle(img, (int(x), int(y)), int(rng.integers(2, 6)), tuple(int(v) for v in rng.integers(0, 200, 3)), -1)
    return img


def _to_opencv_h(h):
    """The same homography in OpenCV's pixel-centre convention."""
    shift = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
    return np.linalg.inv(shift) @ h @ shift


@pytest.mark.parametrize("detector", ["sift", "orb", "sift+orb"])
def test_homography_is_recovered_from_a_known_synthetic_warp(detector):
    template = _dial_template()
    t_box = (20.0, 20.0, 360.0, 360.0)
    truth = np.array([[0.55, 0.12, 300.0], [-0.08, 0.6, 180.0], [2.5e-4, 1.5e-4, 1.0]])
    rng = np.random.default_rng(1)
    scene = rng.integers(0, 255, size=(720, 1000, 3), dtype=np.uint8)
    scene = cv2.GaussianBlur(scene, (0, 0), 3)  # textured clutter around the meter
    warped = cv2.warpPerspective(template, _to_opencv_h(truth), (1000, 720), flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_TRANSPARENT, dst=scene)
    corners = project_points(truth, [(20, 20), (380, 20), (380, 380), (20, 380)])
    x0, y0 = corners.min(axis=0)
    x1, y1 = corners.max(axis=0)
    result = HomographyMatcher(detector=detector).match(template, t_box, warped, (x0, y0, x1 - x0, y1 - y0))
    assert result.ok, result.reason
    scale_points = _arc_scale(np.arange(11), centre=(200.0, 200.0), radius=150.0).points
    error = np.hypot(*(project_points(result.homography, scale_points) - project_points(truth, scale_points)).T)
    assert error.max() < 1.0, error
    assert result.n_inliers >= 20


def _small_blurred_view(scale, seed=1, blur=2.5):
    """The test dial seen at ~`scale` × 360 px, rolled 12°, slightly tilted, defocused and noisy."""
    a = np.deg2rad(12.0)
    truth = np.array([[scale * np.cos(a), -scale * np.sin(a), 90.0], [scale * np.sin(a), scale * np.cos(a), 60.0],
                      [1e-4, -5e-5, 1.0]])
    rng = np.random.default_rng(seed)
    scene = cv2.GaussianBlur(rng.integers(0, 255, size=(240, 320, 3), dtype=np.uint8), (0, 0), 3)
    image = cv2.warpPerspective(_dial_template(), _to_opencv_h(truth), (320, 240), flags=cv2.INTER_AREA,
                                borderMode=cv2.BORDER_TRANSPARENT, dst=scene)
    image = cv2.GaussianBlur(image, (0, 0), blur)
    image = np.clip(image + rng.normal(0.0, 6.0, image.shape), 0, 255).astype(np.uint8)
    corners = project_points(truth, [(20, 20), (380, 20), (380, 380), (20, 380)])
    return image, truth, (*corners.min(axis=0), *(corners.max(axis=0) - corners.min(axis=0)))


@pytest.mark.parametrize("scale, seed, blur", [(0.22, 3, 2.5), (0.28, 1, 3.0)])
def test_ecc_recovers_a_small_blurred_meter_where_keypoints_fail(scale, seed, blur):
    template, t_box = _dial_template(), (20.0, 20.0, 360.0, 360.0)
    image, truth, box = _small_blurred_view(scale, seed, blur)
    assert 85.0 < max(box[2:]) < 120.0
    keypoints = HomographyMatcher(refine="none", equalize=None).match(template, t_box, image, box)
    assert not keypoints.ok and keypoints.stage == ""  # SIFT and ORB both give up on this view
    # Without the equalised round, which finds a sure model on one of these views.
    result = HomographyMatcher(refine="ecc", equalize=None).match(template, t_box, image, box)
    assert result.ok and result.stage == STAGE_ECC and result.correlation >= 0.6
    scale_points = _arc_scale(np.arange(11), centre=(200.0, 200.0), radius=150.0).points
    error = np.hypot(*(project_points(result.homography, scale_points) - project_points(truth, scale_points)).T)
    assert error.max() < 0.02 * max(box[2:]), error


@pytest.mark.parametrize("scale, seed, blur", [(0.22, 3, 2.5), (0.28, 1, 3.0), (0.25, 2, 2.0)])
def test_ecc_aligns_a_small_meter_under_uneven_light_only_without_its_shading(scale, seed, blur):
    """Light falling off by ±10 % across the meter: raw ECC diverges or slides off; without shading it aligns."""
    template, t_box = _dial_template(), (20.0, 20.0, 360.0, 360.0)
    image, truth, box = _small_blurred_view(scale, seed, blur)
    ramp = np.clip(0.9 + 0.2 * (np.arange(image.shape[1]) - box[0]) / box[2], 0.2, 1.6)
    shaded = np.clip(image * ramp[None, :, None], 0, 255).astype(np.uint8)
    scale_points = _arc_scale(np.arange(11), centre=(200.0, 200.0), radius=150.0).points

    def aligned(aligner):
        return [c for c, h in aligner.align(template, t_box, shaded, box, aligner.starts(t_box, box))
                if np.hypot(*(project_points(h, scale_points) - project_points(truth, scale_points)).T).max()
                < 0.02 * max(box[2:])]

    assert not aligned(EccAligner(highpass=0.0))
    assert max(aligned(EccAligner()), default=0.0) >= 0.6


@pytest.mark.parametrize("failing, aligned", [("coarsest", True), ("finest", False)])
def test_ecc_start_goes_on_past_a_diverged_coarse_level(monkeypatch, failing, aligned):
    """A coarse pyramid level that diverges hands its start on to the next level; a diverged finest level ends it."""
    template, t_box = _dial_template(), (20.0, 20.0, 360.0, 360.0)
    image, truth, box = _small_blurred_view(0.28, seed=1, blur=1.0)
    aligner = EccAligner()
    size = int(np.clip(round(1.25 * max(box[2:])), aligner.min_size, aligner.max_size))
    failing_side = {"coarsest": max(int(round(size / 4)), 8), "finest": size}[failing]  # 3 levels, halving
    real_ecc = ecc_module._ecc

    def ecc_failing_on_one_level(template_level, *args):
        if template_level.shape[0] == failing_side:
            raise cv2.error("diverged")
        return real_ecc(template_level, *args)

    monkeypatch.setattr(ecc_module, "_ecc", ecc_failing_on_one_level)
    found = aligner.align(template, t_box, image, box, aligner.starts(t_box, box))
    scale_points = _arc_scale(np.arange(11), centre=(200.0, 200.0), radius=150.0).points
    near = [c for c, h in found
            if np.hypot(*(project_points(h, scale_points) - project_points(truth, scale_points)).T).max()
            < 0.02 * max(box[2:])]
    assert bool(near) == aligned and bool(found) == aligned


def test_without_shading_removes_a_ramp_and_keeps_a_tick():
    ramp = np.tile(np.linspace(50.0, 150.0, 64, dtype=np.float32), (64, 1))
    tick = ramp.copy()
    tick[:, 31:33] += 80.0
    flat = _without_shading(ramp, 3.2)[8:-8, 8:-8]  # away from the border, where the blur pads
    assert np.abs(flat).max() < 0.05  # of a ramp that rises 100 over the patch
    assert _without_shading(tick, 3.2)[32, 31:33].min() > 50.0
    np.testing.assert_array_equal(_without_shading(tick, 0.0), tick)


def test_ecc_started_on_a_tilted_view_stays_on_it():
    """A 40°-tilted meter: ECC's affine pyramid levels must fold the start's perspective in, not drop it."""
    template, t_box = _dial_template(), (20.0, 20.0, 360.0, 360.0)
    truth = np.array([[0.5, 0.05, 150.0], [0.02, 0.38, 90.0], [0.0, -8e-4, 1.0]])
    scene = np.full((480, 640, 3), 90, np.uint8)
    image = cv2.warpPerspective(template, _to_opencv_h(truth), (640, 480), flags=cv2.INTER_AREA,
                                borderMode=cv2.BORDER_TRANSPARENT, dst=scene)
    corners = project_points(truth, [(20, 20), (380, 20), (380, 380), (20, 380)])
    box = (*corners.min(axis=0), *(corners.max(axis=0) - corners.min(axis=0)))
    (correlation, fitted), *_ = EccAligner().align(template, t_box, image, box, [truth])
    scale_points = _arc_scale(np.arange(11), centre=(200.0, 200.0), radius=150.0).points
    error = np.hypot(*(project_points(fitted, scale_points) - project_points(truth, scale_points)).T)
    # The correlation is that of the patches without their shading (`EccAligner.highpass`): 0.89 here,
    # 0.6 is the matcher's bar; the point of the test is the fit staying on the view.
    assert correlation > 0.85 and error.max() < 0.01 * max(box[2:]), error


def test_affine_approximation_keeps_affine_maps_and_fits_a_homography_over_the_patch():
    affine = np.array([[0.9, 0.1, 4.0], [-0.2, 1.1, 7.0], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(_affine_approximation(affine, 100, 100), affine)
    tilted = affine.copy()
    tilted[2] = (0.0, 2e-3, 1.0)
    approx = _affine_approximation(tilted, 100, 100)
    np.testing.assert_array_equal(approx[2], [0.0, 0.0, 1.0])
    grid = np.stack(np.meshgrid(np.linspace(0, 100, 11), np.linspace(0, 100, 11)), -1).reshape(-1, 2)
    gap = np.hypot(*(project_points(approx, grid) - project_points(tilted, grid)).T)
    truncated = np.hypot(*(project_points(np.vstack([tilted[:2], [0, 0, 1]]), grid) - project_points(tilted, grid)).T)
    assert gap.max() < 0.25 * truncated.max()


def test_small_meters_are_matched_against_the_template_at_their_own_resolution():
    matcher = HomographyMatcher()
    assert matcher.seen_at((0.0, 0.0, 400.0, 300.0)) is None  # 1.25 × 400 px ≥ the 384 px patch: as is
    assert matcher.seen_at((0.0, 0.0, 90.0, 60.0)) == 112  # 1.25 × 90 = 112.5 → the nearest 16 px
    assert HomographyMatcher(match_resolution=False).seen_at((0.0, 0.0, 90.0, 60.0)) is None
    template, t_box = _dial_template(), (20.0, 20.0, 360.0, 360.0)
    image, truth, box = _small_blurred_view(0.45, seed=2, blur=1.5)
    result = matcher.match(template, t_box, image, box, template_key="dial")
    assert result.ok and result.stage in ("sift", "orb")
    assert {key[-1] for key in matcher._cache} == {matcher.seen_at(box)}  # template keypoints cached per resolution
    scale_points = _arc_scale(np.arange(11), centre=(200.0, 200.0), radius=150.0).points
    error = np.hypot(*(project_points(result.homography, scale_points) - project_points(truth, scale_points)).T)
    assert error.max() < 0.02 * max(box[2:]), error


@pytest.mark.parametrize("scale, seed, blur", [(0.22, 3, 2.5), (0.28, 1, 3.0)])
def test_rotation_search_finds_the_roll_of_a_small_blurred_meter(scale, seed, blur):
    """The view is rolled 12° and a little tilted: the best-scored start is the 12° one, within 4 % of the meter
    of the truth (a box fit has no perspective)."""
    template, t_box = _dial_template(), (20.0, 20.0, 360.0, 360.0)
    image, truth, box = _small_blurred_view(scale, seed, blur)
    (correlation, best), *others = EccAligner().search(template, t_box, image, box)
    assert len(others) == 2 * 31 - 2  # every 2° within ±30°, the plate as a disc and as a square (once at 0°)
    assert correlation > max(c for c, _ in others)
    (dx, dy), = project_points(best, [(380.0, 200.0)]) - project_points(best, [(200.0, 200.0)])
    assert np.degrees(np.arctan2(dy, dx)) == pytest.approx(12.0, abs=1.0)  # the box fit shears it a little
    scale_points = _arc_scale(np.arange(11), centre=(200.0, 200.0), radius=150.0).points
    error = np.hypot(*(project_points(best, scale_points) - project_points(truth, scale_points)).T)
    assert error.max() < 0.04 * max(box[2:]), error


def test_matcher_falls_back_on_the_rotation_search_only_where_every_other_stage_fails():
    template, t_box = _dial_template(), (20.0, 20.0, 360.0, 360.0)
    image, truth, box = _small_blurred_view(0.22, seed=3, blur=2.5)
    hopeless_ecc = EccAligner(min_correlation=1.01)  # no dense result is ever accepted
    searched = HomographyMatcher(equalize=None, ecc=hopeless_ecc).match(template, t_box, image, box)
    assert searched.ok and searched.stage == STAGE_SEARCH
    assert searched.correlation >= hopeless_ecc.min_search_correlation
    failed = HomographyMatcher(equalize=None, ecc=hopeless_ecc, search=False).match(template, t_box, image, box)
    assert not failed.ok and failed.reason in (FEW_MATCHES, NO_HOMOGRAPHY, DEGENERATE_HOMOGRAPHY, FEW_KEYPOINTS)
    strict = EccAligner(min_correlation=1.01, min_search_correlation=1.01)
    assert not HomographyMatcher(equalize=None, ecc=strict).match(template, t_box, image, box).ok
    assert not HomographyMatcher(equalize=None, ecc=hopeless_ecc, refine="none").match(template, t_box, image, box).ok
    assert HomographyMatcher(equalize=None).match(template, t_box, image, box).stage == STAGE_ECC  # ECC first


def test_ecc_starts_from_the_box_to_box_map_and_its_rotations():
    t_box, i_box = (20.0, 20.0, 360.0, 360.0), (100.0, 50.0, 90.0, 90.0)
    (straight, *turned) = EccAligner(rotations=(0.0, 15.0)).starts(t_box, i_box)
    assert box_agreement(straight, t_box, i_box) == pytest.approx(1.0)
    np.testing.assert_allclose(project_points(straight, [(200.0, 200.0)]), [(145.0, 95.0)])
    assert len(turned) == 2  # the turned plate fitted into the box as a disc and as a square
    for start in turned:
        np.testing.assert_allclose(project_points(start, [(200.0, 200.0)]), [(145.0, 95.0)], atol=1e-9)
        (dx, dy), = project_points(start, [(380.0, 200.0)]) - [(145.0, 95.0)]
        assert np.degrees(np.arctan2(dy, dx)) == pytest.approx(15.0)


def test_affine_fallback_fits_the_matches_and_must_fill_the_box():
    affine = np.array([[0.21, 0.05, 40.0], [-0.03, 0.17, 25.0], [0.0, 0.0, 1.0]])  # a 75 px meter, rolled
    rng = np.random.default_rng(5)
    src = rng.uniform(20, 380, (40, 2))
    dst = project_points(affine, src) + rng.normal(0, 0.3, (40, 2))
    dst[:12] = rng.uniform(30, 110, (12, 2))  # 30 % outliers
    t_box = (20.0, 20.0, 360.0, 360.0)
    corners = project_points(affine, [(20, 20), (380, 20), (380, 380), (20, 380)])
    box = (*corners.min(axis=0), *(corners.max(axis=0) - corners.min(axis=0)))
    matcher = HomographyMatcher()
    found = matcher._affine(src, dst, lambda h: h, t_box, box)
    assert found is not None and found.n_inliers >= 28
    error = np.hypot(*(project_points(found.homography, src[12:]) - project_points(affine, src[12:])).T)
    assert error.max() < 1.0
    shifted = (box[0] + 0.3 * box[2], box[1], box[2], box[3])  # the same model, but the box is elsewhere
    assert matcher._affine(src, dst, lambda h: h, t_box, shifted) is None
    assert HomographyMatcher(affine_min_inliers=40)._affine(src, dst, lambda h: h, t_box, box) is None


@pytest.mark.parametrize("fits, stage", [
    ({"sift": "weak", "orb": "sure", "sift-eq": "none", "orb-eq": "none"}, "orb"),  # a sure model comes first
    ({"sift": "weak+affine", "orb": "weak", "sift-eq": "sure", "orb-eq": "none"}, "sift-eq"),  # equalised too
    ({"sift": "weak+affine", "orb": "weak", "sift-eq": "none", "orb-eq": "none"}, "sift" + STAGE_AFFINE),
    ({"sift": "none", "orb": "weak", "sift-eq": "affine", "orb-eq": "none"}, "orb" + STAGE_WEAK),  # plain first
    ({"sift": "none", "orb": "none", "sift-eq": "weak", "orb-eq": "affine"}, "orb-eq" + STAGE_AFFINE),
    ({"sift": "none", "orb": "none", "sift-eq": "none", "orb-eq": "weak"}, "orb-eq" + STAGE_WEAK),
    ({"sift": "none", "orb": "none", "sift-eq": "none", "orb-eq": "none"}, ""),  # else a failure (no dense stage)
])
def test_a_sure_homography_beats_the_affine_fallback_which_beats_a_weak_one(monkeypatch, fits, stage):
    reasons = {"sift": DEGENERATE_HOMOGRAPHY, "orb": NO_HOMOGRAPHY, "sift-eq": FEW_KEYPOINTS, "orb-eq": FEW_MATCHES}

    def fit_of(name, kind, h):
        ok = HomographyResult(h, n_inliers=20)
        return KeypointFit(HomographyResult(None, reasons[name], n_matches=len(name)),
                           sure=ok if kind == "sure" else None, weak=[ok] if "weak" in kind else [],
                           affine=ok if "affine" in kind else None)
    matcher = HomographyMatcher(refine="none")
    calls = iter(fits.items())

    def stub(*args):
        name, kind = next(calls)
        return fit_of(name, kind, np.diag([1.0, 1.0, 1.0]) * (1 + len(name)))
    monkeypatch.setattr(matcher, "_match", stub)
    image = np.full((64, 64, 3), 128, np.uint8)
    result = matcher.match(image, (0.0, 0.0, 64.0, 64.0), image, (0.0, 0.0, 64.0, 64.0))
    assert result.stage == stage and result.ok == bool(stage)
    assert result.ok or (result.reason == DEGENERATE_HOMOGRAPHY and result.n_matches == len("sift"))  # SIFT's


@pytest.mark.parametrize("dense_passes, stage", [(True, STAGE_ECC), (False, "sift" + STAGE_EQUALIZED + STAGE_AFFINE)])
def test_the_dense_stage_comes_before_the_equalised_rounds_fallbacks(monkeypatch, dense_passes, stage):
    plain_aside, equalised_aside = np.diag([3.0, 3.0, 1.0]), np.diag([5.0, 5.0, 1.0])
    fits = iter([KeypointFit(HomographyResult(None, DEGENERATE_HOMOGRAPHY, n_matches=30), rejected=[plain_aside]),
                 KeypointFit(HomographyResult(None, FEW_KEYPOINTS)),
                 KeypointFit(HomographyResult(None, DEGENERATE_HOMOGRAPHY), rejected=[equalised_aside],
                             affine=HomographyResult(np.diag([2.0, 2.0, 1.0]), n_inliers=20)),
                 KeypointFit(HomographyResult(None, FEW_KEYPOINTS))])
    matcher = HomographyMatcher(refine="ecc")
    monkeypatch.setattr(matcher, "_match", lambda *args: next(fits))
    runs = []

    def dense(template_image, template_box, image, image_box, starts):
        runs.append(starts)
        return HomographyResult(np.eye(3), stage=STAGE_ECC, correlation=0.9) if dense_passes else None
    monkeypatch.setattr(matcher, "_dense", dense)
    image = np.full((64, 64, 3), 128, np.uint8)
    result = matcher.match(image, (0.0, 0.0, 64.0, 64.0), image, (0.0, 0.0, 64.0, 64.0))
    assert result.stage == stage
    assert result.n_matches == (30 if dense_passes else 0)
    # One dense run, from the box and the plain round's set-aside model; the equalised round's is no start.
    assert len(runs) == 1
    assert any(np.array_equal(h, plain_aside) for h in runs[0])
    assert not any(np.array_equal(h, equalised_aside) for h in runs[0])


@pytest.mark.parametrize("refine, stage", [("ecc", STAGE_ECC), ("none", "sift" + STAGE_WEAK)])
def test_a_weak_homography_gives_way_to_the_dense_stage_where_it_passes(monkeypatch, refine, stage):
    template, t_box = _dial_template(), (20.0, 20.0, 360.0, 360.0)
    image, truth, box = _small_blurred_view(0.22, seed=3, blur=2.5)
    off = np.array([[1.0, 0.0, 0.08 * box[2]], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) @ truth  # 8 % of the box aside
    fits = iter([KeypointFit(HomographyResult(None, DEGENERATE_HOMOGRAPHY), weak=[HomographyResult(off, n_inliers=11)]),
                 KeypointFit(HomographyResult(None, FEW_KEYPOINTS))])
    matcher = HomographyMatcher(refine=refine, equalize=None)
    monkeypatch.setattr(matcher, "_match", lambda *args: next(fits))
    result = matcher.match(template, t_box, image, box)
    assert result.ok and result.stage == stage
    scale_points = _arc_scale(np.arange(11), centre=(200.0, 200.0), radius=150.0).points
    error = np.hypot(*(project_points(result.homography, scale_points) - project_points(truth, scale_points)).T)
    assert (error.max() < 0.02 * max(box[2:])) == (refine == "ecc"), error


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_hazy_low_contrast_meter_is_matched_on_contrast_equalised_patches(seed):
    template, t_box = _dial_template(), (20.0, 20.0, 360.0, 360.0)
    truth = np.array([[0.55, 0.12, 300.0], [-0.08, 0.6, 180.0], [2.5e-4, 1.5e-4, 1.0]])
    rng = np.random.default_rng(seed)
    scene = cv2.GaussianBlur(rng.integers(0, 255, size=(720, 1000, 3), dtype=np.uint8), (0, 0), 3)
    warped = cv2.warpPerspective(template, _to_opencv_h(truth), (1000, 720), flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_TRANSPARENT, dst=scene)
    # Haze over the glass: 5 % of the contrast left, on a light murk.
    hazy = np.clip(0.05 * warped + 0.95 * 190.0 + rng.normal(0.0, 1.0, warped.shape), 0, 255).astype(np.uint8)
    corners = project_points(truth, [(20, 20), (380, 20), (380, 380), (20, 380)])
    box = (*corners.min(axis=0), *(corners.max(axis=0) - corners.min(axis=0)))
    plain = HomographyMatcher(refine="none", equalize=None).match(template, t_box, hazy, box)
    assert not plain.ok
    result = HomographyMatcher(refine="none").match(template, t_box, hazy, box)
    assert result.ok and result.stage == "sift" + STAGE_EQUALIZED, result
    scale_points = _arc_scale(np.arange(11), centre=(200.0, 200.0), radius=150.0).points
    error = np.hypot(*(project_points(result.homography, scale_points) - project_points(truth, scale_points)).T)
    assert error.max() < 2.0, error
    # The template's keypoints, cached as the pipeline caches them, are kept apart per round.
    cached = HomographyMatcher(refine="none")
    for _ in range(2):
        again = cached.match(template, t_box, hazy, box, template_key="dial")
        assert again.stage == result.stage and np.array_equal(again.homography, result.homography)
    assert {key[0] for key in cached._cache} == {"sift", "orb", "sift" + STAGE_EQUALIZED}


def test_unknown_detector_is_refused():
    with pytest.raises(ValueError, match="keypoint detector 'surf'"):
        HomographyMatcher(detector="surf")
    with pytest.raises(ValueError):
        HomographyMatcher(detector="sift+")
    with pytest.raises(ValueError, match="refinement 'lucas-kanade'"):
        HomographyMatcher(refine="lucas-kanade")
    for settings in ({"equalize": 0.0}, {"equalize": True}, {"equalize_tiles": 4.0}, {"equalize_tiles": 0}):
        with pytest.raises(ValueError, match="CLAHE clip limit"):
            HomographyMatcher(**settings)


@pytest.mark.parametrize("refine", REFINEMENTS)
def test_homography_failures_are_reported_not_replaced(refine):
    template = _dial_template()
    blank = np.full((500, 500, 3), 128, np.uint8)
    result = HomographyMatcher(refine=refine).match(template, (20.0, 20.0, 360.0, 360.0), blank,
                                                    (50.0, 50.0, 300.0, 300.0))
    assert not result.ok and result.reason == FEW_KEYPOINTS and result.homography is None and result.stage == ""
    # An unrelated textured image gives matches, but no consistent model.
    noise = cv2.GaussianBlur(np.random.default_rng(3).integers(0, 255, (500, 500, 3), dtype=np.uint8), (0, 0), 1.5)
    result = HomographyMatcher(refine=refine).match(template, (20.0, 20.0, 360.0, 360.0), noise,
                                                    (50.0, 50.0, 300.0, 300.0))
    assert not result.ok and result.reason in {"few_matches", "no_homography", DEGENERATE_HOMOGRAPHY}


def test_folded_mirrored_or_collapsed_homographies_are_implausible():
    box = (0.0, 0.0, 100.0, 100.0)
    assert plausible_homography(np.eye(3), box, box)
    assert not plausible_homography(np.diag([-1.0, 1.0, 1.0]) @ np.array([[1, 0, -100], [0, 1, 0], [0, 0, 1.0]]),
                                    box, box)  # mirrored
    assert not plausible_homography(np.diag([0.05, 0.05, 1.0]), box, box)  # collapsed to a speck
    assert not plausible_homography(np.array([[1, 0, 0], [0, 1, 0], [-0.02, 0, 1.0]]), box, box)  # past the horizon


def test_full_circle_scales_wrap_the_error():
    closed = _arc_scale(np.arange(11.0), start_deg=90.0, sweep_deg=360.0)
    assert closed.closed and closed.span == 10.0
    assert reading_error(closed, 9.9, 0.1) == pytest.approx(-2.0)
    assert reading_error(closed, 0.1, 9.9) == pytest.approx(2.0)
    open_scale = _arc_scale(np.arange(11.0))
    assert not open_scale.closed and reading_error(open_scale, 9.9, 0.1) == pytest.approx(98.0)
    # A pointer off the dial, pointing away from it: a miss, which on a circle has no end to name.
    miss = read_pointer([closed], tip=(400.0, 400.0), direction=(1.0, 1.0))
    assert miss.value is None and miss.beyond == ""
    assert read_pointer([open_scale], tip=(400.0, 400.0), direction=(1.0, 1.0)).beyond in ("below", "above")


# --- templates from VIA ------------------------------------------------------------------------------

def _point(x, y, value, **extra):
    return {"shape_attributes": {"name": "point", "cx": x, "cy": y}, "region_attributes": {"value": str(value), **extra}}


def _rect(x, y, w, h):
    return {"shape_attributes": {"name": "rect", "x": x, "y": y, "width": w, "height": h}, "region_attributes": {}}


def _via2(tmp_path, regions, name="dual.png", meter_type="synth-dual-007"):
    cv2.imwrite(str(tmp_path / name), _dial_template(200))
    project = {"_via_settings": {}, "_via_attributes": {}, "_via_data_format_version": "2.0.10",
               "_via_img_metadata": {f"{name}1234": {"filename": name, "size": 1234, "regions": regions,
                                                    "file_attributes": {"meter_type": meter_type}}}}
    (tmp_path / "templates.json").write_text(json.dumps(project))
    return tmp_path / "templates.json"


def test_via2_template_groups_scale_points_by_box_and_dial(tmp_path):
    regions = [_rect(0, 0, 200, 100), _rect(10, 10, 80, 80),
               _point(30, 50, 2, dial="a"), _point(20, 60, 0, dial="a"), _point(40, 40, 4, dial="a"),
               _point(50, 60, 10, dial="b"), _point(60, 50, 20, dial="b"),
               _point(150, 50, 0.5), _point(170, 50, 1.5), _point(205, 50, 2.5)]  # just outside: still its box
    (template,) = load_templates(_via2(tmp_path, regions)).values()
    assert template.name == "synth-dual-007" and template.image().shape == (200, 200, 3)
    outer, inner = template.meters
    assert [d.name for d in inner.dials] == ["a", "b"] and len(outer.dials) == 1
    np.testing.assert_array_equal(inner.dials[0].values, [0.0, 2.0, 4.0])
    np.testing.assert_array_equal(inner.dials[0].points[0], [20.0, 60.0])
    assert outer.dials[0].span == 2.0


def test_template_skips_a_pointer_labelled_as_tip_and_tail_points_but_not_a_point_that_is_both(tmp_path):
    def keypoint(x, y, role, value=""):
        return {"shape_attributes": {"name": "point", "cx": x, "cy": y},
                "region_attributes": {"value": value, "keypoint": role, "pointer": "1"}}

    scale = [_rect(0, 0, 200, 100), _point(20, 60, 0), _point(40, 40, 4)]
    (template,) = load_templates(_via2(tmp_path, scale + [keypoint(30, 45, "tip"), keypoint(60, 80, "Tail")])).values()
    assert len(template.meters[0].dials[0].values) == 2
    with pytest.raises(DatasetError, match=r"region #3 \(point\): .*keypoint' = tip is a pointer's tip.*'value'"):
        load_templates(_via2(tmp_path, scale + [keypoint(30, 45, "tip", value="2")]))


def _via3_project():
    return {"project": {"data_format_version": "3.1.1"}, "config": {},
            "attribute": {"1": {"aname": "value", "anchor_id": "FILE1_Z0_XY1"}},
            "file": {"1": {"fid": "1", "fname": "t.jpg"}}, "view": {"1": {"fid_list": ["1"]}},
            "metadata": {"1_a": {"vid": "1", "xy": [2, 5, 5, 90, 90], "av": {}},
                         "1_b": {"vid": "1", "xy": [1, 20, 70], "av": {"1": "0"}},
                         "1_c": {"vid": "1", "xy": [1, 80, 70], "av": {"1": "100"}}}}


def test_via3_template_is_read_too(tmp_path):
    cv2.imwrite(str(tmp_path / "t.jpg"), _dial_template(100))
    (tmp_path / "v3.json").write_text(json.dumps(_via3_project()))
    (template,) = load_templates(tmp_path / "v3.json").values()
    assert template.name == "t" and template.meters[0].dials[0].span == 100.0


@pytest.mark.parametrize("regions, message", [
    ([_rect(0, 0, 50, 50), {"shape_attributes": {"name": "point", "cx": 5, "cy": 5}, "region_attributes": {}}],
     "region #1 \\(point\\): a scale point needs region attribute 'value'"),
    ([_rect(0, 0, 50, 50), _point(5, 5, 0), _point(60, 5, 1)], "region #2 .*lies in no meter box"),
    ([_rect(0, 0, 50, 50), _point(5, 5, 0), _point(10, 5, 0)],
     "meter box #0, dial '': region #1 \\(point\\) and region #2 \\(point\\) both have value 0"),
    ([_rect(0, 0, 50, 50), _point(5, 5, "high"), _point(10, 5, 0)], "field 'value' must be a finite number"),
    ([_point(5, 5, 0)], "no meter box"),
    ([_rect(0, 0, 50, 50), {"shape_attributes": {"name": "point", "cx": 5, "cy": 5}, "region_attributes": "0"}],
     "region #1: field 'region_attributes' must be an object, got a string"),
    ([_rect(0, 0, 50, 50), {"shape_attributes": {"name": "point", "cx": 5, "cy": 5}, "region_attributes": []}],
     "region #1: field 'region_attributes' must be an object, got a list"),
    ([_rect(0, 0, 50, 50), {"shape_attributes": ["point"], "region_attributes": {}}],
     "region #1: field 'shape_attributes' must be an object, got a list"),
    ([_rect(0, 0, 50, 50), {"region_attributes": {"value": "1"}}], "region #1: field 'shape_attributes' is missing"),
    ([_rect(0, 0, 50, 50), {"shape_attributes": {"name": ["point"]}, "region_attributes": {}}],
     "region #1: field 'name' must be text, got a list"),
    # Numbers beyond the float range, booleans and text Python alone reads as a number.
    ([_rect(0, 0, 50, 50), _point(10 ** 400, 5, 0), _point(10, 5, 1)],
     "region #1 \\(point\\): field 'cx' must be a finite number, got an integer of 401 digits"),
    ([_rect(10 ** 400, 0, 50, 50), _point(5, 5, 0)], "region #0 \\(rect\\): field 'x' must be a finite number"),
    ([_rect(0, 0, 50, 50), _point(5, 5, 0), {**_point(10, 5, 0), "region_attributes": {"value": 10 ** 400}}],
     "region #2 \\(point\\): field 'value' must be a finite number, got an integer of 401 digits"),
    ([_rect(0, 0, 50, 50), _point(True, 5, 0), _point(10, 5, 1)], "field 'cx' must be a finite number, got True"),
    ([_rect(0, 0, 50, 50), {**_point(5, 5, 0), "region_attributes": {"value": True}}, _point(10, 5, 2)],
     "field 'value' must be a finite number, got True"),
    ([_rect(0, 0, 50, 50), _point(5, 5, "1_0"), _point(10, 5, 20)], "field 'value' must be a finite number, got '1_0'"),
    ([_rect(0, 0, 50, 50), _point(5, 5, "\u0661"), _point(10, 5, 20)], "field 'value' must be a finite number"),
    ([_rect(0, 0, 50, 50), _point(5, 5, 0), _point(10, 5, 1), _point(20, 5, "1.0")],
     "dial '': region #2 \\(point\\) and region #3 \\(point\\) both have value 1"),
    # Dial names: text (or an integer), never a list, null or a lone surrogate turned into a name.
    ([_rect(0, 0, 50, 50), _point(5, 5, 0, dial=["a"]), _point(10, 5, 1, dial=["a"])],
     "region #1 \\(point\\): field 'dial' must be text, got a list"),
    ([_rect(0, 0, 50, 50), _point(5, 5, 0, dial=None), _point(10, 5, 1)], "field 'dial' must be text, got null"),
    ([_rect(0, 0, 50, 50), _point(5, 5, 0, dial="\udcff"), _point(10, 5, 1, dial="\udcff")],
     "region #1 \\(point\\): field 'dial': .* lone surrogate"),
    # A value or dial on another shape is a mislabelled scale point, not something to skip.
    ([{**_rect(0, 0, 50, 50), "region_attributes": {"value": "3"}}, _point(5, 5, 0), _point(10, 5, 1)],
     "region #0 \\(rect\\): region attribute 'value' belongs to a scale point \\(a point region\\)"),
    ([_rect(0, 0, 50, 50), _point(5, 5, 0), _point(10, 5, 1),
      {"shape_attributes": {"name": "circle", "cx": 20, "cy": 5, "r": 2}, "region_attributes": {"value": "2"}}],
     "region #3 \\(circle\\): region attribute 'value' belongs to a scale point"),
    # Values 1 and 3 swapped on a straight scale: in value order it runs back over itself.
    ([_rect(0, 0, 50, 50), *(_point(5 + 10 * k, 5, v) for k, v in enumerate([0, 3, 2, 1, 4]))],
     "runs back over itself .*mislabelled"),
])
def test_template_errors_name_file_image_and_region(tmp_path, regions, message):
    with pytest.raises(DatasetError, match=message):
        load_templates(_via2(tmp_path, regions))


def test_template_regions_of_other_shapes_and_blank_attributes_are_left_out(tmp_path):
    regions = [{**_rect(0, 0, 50, 50), "region_attributes": {"value": "", "dial": " "}}, _point(5, 5, 0), _point(10, 5, 1),
               {"shape_attributes": {"name": "polyline", "all_points_x": [1, 2], "all_points_y": [1, 2]},
                "region_attributes": {"value": ""}}]
    (template,) = load_templates(_via2(tmp_path, regions)).values()
    assert [d.values.tolist() for d in template.meters[0].dials] == [[0.0, 1.0]]


def _edit(path, change):
    project = json.loads(path.read_text())
    change(project)
    path.write_text(json.dumps(project))
    return path


def _entry(project):
    (entry,) = project["_via_img_metadata"].values()
    return entry


@pytest.mark.parametrize("change, message", [
    (lambda p: _entry(p).update(file_attributes=[]), "image 'dual.png': field 'file_attributes' must be an object, "
                                                      "got a list"),
    (lambda p: _entry(p).update(file_attributes=""), "field 'file_attributes' must be an object, got a string"),
    (lambda p: _entry(p).update(regions=""), "image 'dual.png': field 'regions' must be a list, got a string"),
    (lambda p: _entry(p)["file_attributes"].update(meter_type=["a"]),
     "image 'dual.png': field 'meter_type' must be text, got a list"),
    (lambda p: _entry(p)["file_attributes"].update(meter_type=None), "field 'meter_type' must be text, got null"),
    (lambda p: _entry(p)["file_attributes"].update(meter_type="x\udcff"), "field 'meter_type': .* lone surrogate"),
    # cv2.imread crashed the interpreter (SIGSEGV) on such a path.
    (lambda p: _entry(p).update(filename="dual\udcff.png"), "field 'filename': .* lone surrogate"),
    (lambda p: p.update(_via_img_metadata={}), "templates.json: the VIA project holds no images"),
    (lambda p: p.update(_via_data_format_version="9.0"), "unknown VIA version '9.0'"),
])
def test_template_project_errors_name_file_image_and_field(tmp_path, change, message):
    path = _edit(_via2(tmp_path, [_rect(0, 0, 50, 50), _point(5, 5, 0), _point(10, 5, 1)]), change)
    with pytest.raises(DatasetError, match=message):
        load_templates(path)


@pytest.mark.parametrize("image", [None, "dir"])
def test_a_template_whose_image_is_missing_is_refused_when_loaded(tmp_path, image):
    path = _via2(tmp_path, [_rect(0, 0, 50, 50), _point(5, 5, 0), _point(10, 5, 1)])
    (tmp_path / "dual.png").unlink()
    if image == "dir":
        (tmp_path / "dual.png").mkdir()
    with pytest.raises(DatasetError, match="templates.json: image 'dual.png': template image .*dual.png not found"):
        load_templates(path)


def _meta(project, key):
    return project["metadata"][key]


@pytest.mark.parametrize("change, message", [
    (lambda p: p.update(file=[]), "v3.json: field 'file' must be an object, got a list"),
    (lambda p: p.update(metadata=[]), "v3.json: field 'metadata' must be an object, got a list"),
    (lambda p: p.update(attribute={"1": "value"}), "v3.json: attribute '1': must be an object, got a string"),
    (lambda p: p["attribute"]["1"].update(aname=["value"]), "attribute '1': field 'aname' must be text, got a list"),
    (lambda p: p["file"]["1"].update(fname=5), "file '1': field 'fname' must be text, got a number"),
    (lambda p: p["file"]["1"].update(fname="t\udcff.jpg"), "file '1': field 'fname': .* lone surrogate"),
    (lambda p: p["view"]["1"].update(fid_list="1"), "view '1': field 'fid_list' must be a list, got a string"),
    (lambda p: p["view"]["1"].update(fid_list=["1", "1"]), "view '1' shows 2 files; a template view shows one"),
    (lambda p: p["view"]["1"].update(fid_list=["9"]), "view '1': file '9' is not in 'file'"),
    (lambda p: _meta(p, "1_b").update(xy=[1.5, 20, 70]), "metadata '1_b': field 'xy\\[0\\]' \\(the shape code\\) "
                                                         "must be an integer, got 1.5"),
    (lambda p: _meta(p, "1_b").update(xy=[[1], 20, 70]), "metadata '1_b': field 'xy\\[0\\]' must be a finite number"),
    (lambda p: _meta(p, "1_b").update(xy=[True, 20, 70]), "field 'xy\\[0\\]' must be a finite number, got True"),
    (lambda p: _meta(p, "1_b").update(xy=[1, 10 ** 400, 70]),
     "image 't.jpg': metadata '1_b' \\(point\\): field 'cx' must be a finite number, got an integer of 401"),
    (lambda p: _meta(p, "1_b").update(xy=[7, 20, 70, 30, 70, 25, 60]),
     "metadata '1_b' \\(polygon\\): region attribute 'value' belongs to a scale point"),
    (lambda p: _meta(p, "1_b").update(z=[1.5]), "metadata '1_b': temporal \\(video/audio\\) annotations are not"),
    (lambda p: p["project"].update(data_format_version="2.0"), "unknown VIA version '2.0'"),
])
def test_via3_template_errors_name_file_record_and_field(tmp_path, change, message):
    cv2.imwrite(str(tmp_path / "t.jpg"), _dial_template(100))
    (tmp_path / "v3.json").write_text(json.dumps(_via3_project()))
    with pytest.raises(DatasetError, match=message):
        load_templates(_edit(tmp_path / "v3.json", change))


def test_a_round_scale_with_two_values_swapped_is_refused_and_a_full_circle_is_not():
    from benchmark.reading import first_crossing

    t = np.radians(np.linspace(-135, 135, 11))
    arc = np.c_[np.cos(t), np.sin(t)] * 100
    assert first_crossing(arc) is None
    arc[[2, 8]] = arc[[8, 2]]
    with pytest.raises(ValueError, match="runs back over itself"):
        Scale(arc, np.arange(11.0))
    t = np.linspace(0, 2 * np.pi, 11)
    assert first_crossing(np.c_[np.cos(t), np.sin(t)] * 50) is None  # last point = first: touching only



def _dial_points(values, radius=60.0, sweep=270.0, centre=(100.0, 100.0)):
    """Integer clicks on a circle, one per value, evenly over `sweep` degrees clockwise from the left."""
    t = np.radians(np.linspace(-135, -135 + sweep, len(values)))
    return [(round(centre[0] + radius * np.cos(a)), round(centre[1] + radius * np.sin(a))) for a in t]


@pytest.mark.parametrize("swap", [(0, 1), (9, 10)])
def test_a_template_with_its_two_end_values_swapped_is_refused_naming_the_region(tmp_path, swap):
    """The polyline A, C, B, D, … never crosses itself, so only its turn back gives the mislabelling away."""
    values = list(range(11))
    values[swap[0]], values[swap[1]] = values[swap[1]], values[swap[0]]
    regions = [_rect(20, 20, 160, 160), *(_point(x, y, v) for (x, y), v in zip(_dial_points(range(11)), values))]
    turn = swap[0] if swap[0] == 0 else swap[1]  # where the click labelled with the turning value lies
    with pytest.raises(DatasetError, match=rf"region #{turn + 1} \(point\): in value order the scale turns back"):
        load_templates(_via2(tmp_path, regions))


def test_a_full_circle_closing_click_a_pixel_past_its_start_is_closed(tmp_path):
    clicks = _dial_points(range(11), sweep=360.0)
    for dx, dy in ((1, 0), (0, 1), (1, 1), (-1, 0), (0, -1), (-1, -1), (1, -1), (-1, 1)):
        points = np.array(clicks[:-1] + [(clicks[0][0] + dx, clicks[0][1] + dy)], dtype=float)
        assert Scale(points, np.arange(11.0)).closed


def test_a_full_circle_labelled_without_its_closing_point_is_warned(tmp_path, caplog):
    clicks = _dial_points(range(11), sweep=360.0)[:-1]  # 0 … 9, no second point on the 0
    regions = [_rect(20, 20, 160, 160), *(_point(x, y, v) for (x, y), v in zip(clicks, range(10)))]
    with caplog.at_level(logging.WARNING, logger="benchmark.reading.templates"):
        (template,) = load_templates(_via2(tmp_path, regions)).values()
    assert not template.meters[0].dials[0].closed
    assert "lie a step apart, as on a full-circle dial: label its start once more with the end value (0 … 10" in caplog.text
    caplog.clear()
    regions = [_rect(20, 20, 160, 160), *(_point(x, y, v) for (x, y), v in zip(_dial_points(range(11)), range(11)))]
    with caplog.at_level(logging.WARNING, logger="benchmark.reading.templates"):
        load_templates(_via2(tmp_path, regions))  # an open 270° scale: its ends are far apart
    assert caplog.text == ""


def _first_crossing_pair_by_pair(points):
    """first_crossing's definition, one pair of segments at a time: the reference for the vectorised one."""
    p = np.asarray(points, dtype=np.float64)
    eps = 1e-9 * max(float(np.ptp(p, axis=0).max()), 1.0) ** 2

    def cross(o, a, b):
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    for i in range(len(p) - 1):
        a, b = p[i], p[i + 1]
        for j in range(i + 1, len(p) - 1):
            c, d = p[j], p[j + 1]
            d1, d2, d3, d4 = cross(a, b, c), cross(a, b, d), cross(c, d, a), cross(c, d, b)
            if max(abs(d1), abs(d2)) <= eps:
                u = (b - a) / max(float(np.hypot(*(b - a))), 1e-12)
                lo, hi = sorted((float(u @ (c - a)), float(u @ (d - a))))
                if min(hi, float(u @ (b - a))) - max(lo, 0.0) > 1e-9 * max(float(np.hypot(*(b - a))), 1.0):
                    return i, j
            elif j > i + 1 and d1 * d2 < -eps * eps and d3 * d4 < -eps * eps:
                return i, j
    return None


def test_first_crossing_finds_the_same_first_pair_as_the_pair_by_pair_definition():
    from benchmark.reading import first_crossing

    rng = np.random.default_rng(5)
    found = set()
    for n in range(2, 40):
        t = np.radians(np.linspace(-135, 135, n))
        arc = np.c_[np.cos(t), np.sin(t)] * 100
        swapped = arc.copy()
        k, m = rng.choice(n, 2, replace=False)
        swapped[[k, m]] = swapped[[m, k]]
        line = np.c_[rng.permutation(n) % max(n // 2, 1), np.zeros(n)] * 3.0  # collinear, running back
        ticks = np.round(rng.normal(0, 20, (n, 2)))  # integer clicks: exact collinear pairs happen
        grid = rng.integers(0, 3, (n, 2)).astype(float)  # repeated points, T-junctions, collinear neighbours
        bent = np.c_[np.arange(n) * 10.0, rng.choice([0.0, 1e-12, -1e-12, 1e-6], n)]  # nearly collinear
        for points in (arc, swapped, line, ticks, grid, bent, rng.normal(0, 50, (n, 2))):
            expected = _first_crossing_pair_by_pair(points)
            assert first_crossing(points) == expected
            found.add(expected is None)
    assert found == {True, False}


# --- arc interpolation -------------------------------------------------------------------------------

def test_sparse_round_scale_chord_errs_and_arc_is_exact():
    # Four segments over 270°: Eq. 2's chord drifts from the angle between scale points.
    scale = _arc_scale([0.0, 20.0, 40.0, 60.0, 80.0])
    pivot = np.array([100.0, 100.0])
    worst = 0.0
    for value in np.linspace(1.0, 79.0, 40):
        a = np.deg2rad(225.0 - 270.0 * value / 80.0)
        tip = pivot + 70.0 * np.array([np.cos(a), -np.sin(a)])
        chord = read_pointer([scale], tip, tip - pivot, pivot)
        arc = read_pointer([scale], tip, tip - pivot, pivot, arc=True)
        assert arc.value == pytest.approx(value, abs=1e-9)
        worst = max(worst, abs(chord.value - value) / 80.0 * 100.0)
    assert 0.5 < worst < 1.0  # the paper's Eq. 2 on 67.5° chords: up to ~0.9 % of span


def test_circle_fit_and_arc_fallback_on_a_straight_scale():
    centre, radius, residual = fit_circle(_arc_scale(np.arange(5.0), centre=(10.0, -4.0), radius=33.0).points)
    np.testing.assert_allclose(centre, (10.0, -4.0), atol=1e-9)
    assert radius == pytest.approx(33.0) and residual < 1e-9
    straight = Scale([(0.0, 0.0), (10.0, 0.0), (30.0, 0.0)], [0.0, 1.0, 2.0])
    assert read_pointer([straight], (20.0, -1.0), (0.0, -1.0), (20.0, 10.0), arc=True).value == pytest.approx(1.5)


def test_a_missed_scale_says_which_end():
    scale = _arc_scale([0, 25, 50, 75, 100])
    pivot = np.array([100.0, 100.0])
    low = read_pointer([scale], pivot + (-10.0, 60.0), (-10.0, 60.0), pivot)   # just past 0, bottom left
    high = read_pointer([scale], pivot + (10.0, 60.0), (10.0, 60.0), pivot)    # just past 100, bottom right
    assert (low.value, low.beyond) == (None, "below") and (high.value, high.beyond) == (None, "above")


def test_an_answer_beyond_the_scale_is_scored_as_the_interval_past_its_end():
    scale = _arc_scale([0, 25, 50, 75, 100])
    assert beyond_error(scale, "above", 103.0) == 0.0 and beyond_error(scale, "below", -2.0) == 0.0  # pinned
    assert beyond_error(scale, "above", 99.5) == pytest.approx(0.5)     # reads as 100 where the truth is 99.5
    assert beyond_error(scale, "below", 1.0) == pytest.approx(-1.0)
    assert beyond_error(scale, "below", 103.0) == pytest.approx(-103.0)  # the wrong side is a large error


# --- the pipeline on a hand-made dataset -------------------------------------------------------------

TEMPLATE_SCALE = _arc_scale(np.arange(0, 101, 10.0), centre=(200.0, 200.0), radius=144.0)
SCENES = [  # (template → image homography, true readings)
    (np.array([[0.55, 0.12, 300.0], [-0.08, 0.6, 180.0], [2.5e-4, 1.5e-4, 1.0]]), [37.5, 81.0]),
    (np.array([[0.8, -0.1, 40.0], [0.1, 0.75, 30.0], [-1e-4, 2e-4, 1.0]]), [3.2]),
    (np.array([[0.6, 0.0, 150.0], [0.0, 0.6, 100.0], [0.0, 0.0, 1.0]]), [64.0]),
]


def _tip_tail(value):
    a = np.deg2rad(225.0 - 270.0 * value / 100.0)
    return np.array([200.0, 200.0]) + 130.0 * np.array([np.cos(a), -np.sin(a)]), np.array([200.0, 200.0])


def _write_dataset(root):
    """A DESIGN §2 test split of warped dials, with the extras.json and templates/ Pointer-Synth writes."""
    (root / "annotations").mkdir(parents=True)
    (root / "images" / "test_pointer").mkdir(parents=True)
    (root / "templates").mkdir()
    template = _dial_template()
    cv2.imwrite(str(root / "templates" / "dial-a.jpg"), template, [cv2.IMWRITE_JPEG_QUALITY, 98])
    regions = [_rect(20, 20, 360, 360)] + [_point(x, y, v, dial="0") for (x, y), v in
                                           zip(TEMPLATE_SCALE.points, TEMPLATE_SCALE.values)]
    via = {"_via_img_metadata": {"dial-a.jpg1": {"filename": "dial-a.jpg", "size": 1, "regions": regions,
                                                 "file_attributes": {"meter_type": "dial-a"}}}}
    (root / "templates" / "via_templates.json").write_text(json.dumps(via))
    rng = np.random.default_rng(7)
    images, annotations, meters, extras = [], [], [], []
    for k, (h, values) in enumerate(SCENES, start=1):
        scene = cv2.GaussianBlur(rng.integers(0, 255, size=(480, 640, 3), dtype=np.uint8), (0, 0), 3)
        scene = cv2.warpPerspective(template, _to_opencv_h(h), (640, 480), dst=scene,
                                    borderMode=cv2.BORDER_TRANSPARENT)
        corners = project_points(h, [(20, 20), (380, 20), (380, 380), (20, 380)])
        x0, y0 = corners.min(axis=0)
        x1, y1 = corners.max(axis=0)
        bbox = [float(x0), float(y0), float(x1 - x0), float(y1 - y0)]
        pointers = []
        for j, v in enumerate(values):
            tip, tail = project_points(h, _tip_tail(v))
            cv2.line(scene, tuple(int(c) for c in tail), tuple(int(c) for c in tip), (0, 0, 200), 3)
            annotations.append({"id": 10 * k + j, "image_id": k, "category_id": 1, "bbox": bbox,
                                "area": bbox[2] * bbox[3], "iscrowd": 0, "num_keypoints": 3, "meter_id": k,
                                "keypoints": [*tip, 2, *(tip + tail) / 2, 2, *tail, 2]})
            pointers.append({"reading": v, "tip": tip.tolist(), "tail": tail.tolist(), "visible": True})
        cv2.imwrite(str(root / "images" / "test_pointer" / f"{k:012d}.jpg"), scene, [cv2.IMWRITE_JPEG_QUALITY, 95])
        images.append({"id": k, "file_name": f"{k:012d}.jpg", "width": 640, "height": 480, "meter_type": "dial-a"})
        meters.append({"id": k, "image_id": k, "bbox": bbox})
        extras.append({"image_id": k, "file_name": f"raw_{k}.jpg", "width": 640, "height": 480,
                       "meters": [{"meter_type": "dial-a", "bbox": bbox, "homography": h.tolist(),
                                   "dials": [{"pointers": pointers}]}]})
    coco = {"images": images, "annotations": annotations, "meters": meters,
            "categories": [{"id": 1, "name": "meter", "keypoints": ["tip", "mid", "tail"]}]}
    (root / "annotations" / "ann_test_pointer.json").write_text(json.dumps(coco))
    (root / "extras.json").write_text(json.dumps({"format": "pointer-synth-extras", "images": extras}))
    (root / "meta.json").write_text("{}")
    return root


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return _write_dataset(tmp_path_factory.mktemp("reading"))


class FixedPointers(ImageMethod):
    """A test double that 'detects' the pointers it was built with (and a weak spurious one)."""

    name = "fixed"

    def __init__(self, answers):
        self.answers = answers

    def predict(self, image_bgr, meters):
        out = []
        for m in meters:
            for tip, direction, score in self.answers.get(m.id, []):
                out.append(PointerEstimate(tuple(tip), tuple(direction), score, m.id))
        return out


def test_both_oracles_read_every_pointer(dataset):
    rows = read_split(dataset, "test", oracle_pointers=True, oracle_homography=True, progress=False)
    assert list(rows["true_value"]) == [37.5, 81.0, 3.2, 64.0]
    assert rows["failure"].eq("").all() and rows["error_pct"].abs().max() < 0.1
    arc = read_split(dataset, "test", oracle_pointers=True, oracle_homography=True, interpolation="arc",
                     progress=False)
    assert arc["error_pct"].abs().max() < 1e-6
    m = reading_metrics(rows)
    assert m["n_pointers"] == 4 and m["n_meters"] == 3 and m["within_pct"]["0.5"] == 1.0 and m["failure_rate"] == 0


def test_keypoint_homography_reads_within_one_percent(dataset):
    rows = read_split(dataset, "test", oracle_pointers=True, progress=False)
    assert rows["failure"].eq("").all(), rows
    assert rows["error_pct"].abs().max() < 1.0


def test_read_split_restricted_to_some_meters_gives_their_rows_of_the_full_read(dataset):
    full = read_split(dataset, "test", oracle_pointers=True, oracle_homography=True, progress=False)
    chosen = {(int(i), int(m)) for i, m in full[["image_id", "meter_id"]].drop_duplicates().values[1:]}
    some = read_split(dataset, "test", oracle_pointers=True, oracle_homography=True, meters=chosen, progress=False)
    expected = full[[(i, m) in chosen for i, m in zip(full.image_id, full.meter_id)]].reset_index(drop=True)
    assert 0 < len(some) < len(full)
    pd.testing.assert_frame_equal(some, expected)


def test_method_pointers_are_paired_by_tip_and_missing_ones_reported(dataset):
    h, values = SCENES[0]
    found = []
    for v in values:
        tip, tail = project_points(h, _tip_tail(v))
        found.append((tip, tip - tail, 0.9))
    spurious = (found[0][0] + 40.0, found[0][1], 0.1)  # lowest score: dropped by the top-k rule
    broken = (found[0][0], (0.0, 0.0), 0.99)  # no direction: ignored, not a crash
    method = FixedPointers({1: [found[1], spurious, found[0], broken], 2: []})
    rows = read_split(dataset, "test", method, oracle_homography=True, progress=False)
    assert rows.loc[rows.image_id == 1, "error_pct"].abs().max() < 0.1
    assert list(rows.loc[rows.image_id != 1, "failure"]) == [NO_POINTER, NO_POINTER]
    metrics = reading_metrics(rows)
    assert metrics["failures"] == {NO_POINTER: 2} and metrics["failure_rate"] == 0.5


def test_missing_template_is_a_failure_not_a_crash(dataset):
    rows = read_split(dataset, "test", oracle_pointers=True, oracle_homography=True, templates={}, progress=False)
    assert rows["failure"].eq(NO_TEMPLATE).all()


def test_cli_writes_readings_and_metrics_and_refuses_to_overwrite(dataset, tmp_path, capsys):
    from benchmark.read import main

    out = tmp_path / "run"
    assert main(["--data", str(dataset), "--oracle-pointers", "--oracle-homography", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "oracle + true homography" in printed and "±5%" in printed
    csv = pd.read_csv(out / "readings.csv")
    assert list(csv.columns[:3]) == ["image_id", "meter_id", "pointer_id"] and len(csv) == 4
    records, _ = load_split(dataset, "test")
    longer_side = {(r.id, m.id): max(m.bbox[2], m.bbox[3]) for r in records for m in r.meters}
    assert list(csv["meter_px"]) == [round(longer_side[k], 2) for k in zip(csv["image_id"], csv["meter_id"])]
    assert "meter size" in printed
    assert list(csv["homography_stage"]) == [STAGE_TRUE] * 4
    metrics = json.loads((out / "reading_metrics.json").read_text())
    assert metrics["within_pct"]["5"] == 1.0 and metrics["oracle_homography"] is True
    assert metrics["homography_stages"] == {STAGE_TRUE: 4}
    matched = tmp_path / "matched"
    assert main(["--data", str(dataset), "--oracle-pointers", "--refine", "ecc", "--out", str(matched), "--quiet"]) == 0
    assert "homography: sift 4" in capsys.readouterr().out
    assert set(pd.read_csv(matched / "readings.csv")["homography_stage"]) == {"sift"}
    matcher = json.loads((matched / "reading_metrics.json").read_text())["matcher"]
    assert matcher["ecc"]["min_correlation"] == 0.4 and matcher["search"] is True
    unsearched = tmp_path / "unsearched"
    assert main(["--data", str(dataset), "--oracle-pointers", "--no-search", "--out", str(unsearched), "--quiet"]) == 0
    assert json.loads((unsearched / "reading_metrics.json").read_text())["matcher"]["search"] is False
    assert main(["--data", str(dataset), "--oracle-pointers", "--oracle-homography", "--out", str(out), "--quiet"]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["--data", str(dataset), "--out", str(tmp_path / "x"), "--quiet"]) == 2  # no method, no oracle


def test_truth_join_errors_name_the_file(dataset, tmp_path):
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(dataset, broken)
    extras = json.loads((broken / "extras.json").read_text())
    extras["images"][1]["meters"][0]["bbox"][0] += 5.0
    (broken / "extras.json").write_text(json.dumps(extras))
    with pytest.raises(DatasetError, match="extras.json: image 'raw_2.jpg' \\(id 2\\): meter #0: box"):
        read_split(broken, "test", oracle_pointers=True, oracle_homography=True, progress=False)


def test_box_agreement_is_one_for_the_true_view_and_low_for_a_shifted_one():
    from benchmark.reading import box_agreement

    h = np.array([[0.5, 0.0, 100.0], [0.0, 0.5, 50.0], [0.0, 0.0, 1.0]])
    t_box = (20.0, 20.0, 360.0, 360.0)
    i_box = (110.0, 60.0, 180.0, 180.0)
    assert box_agreement(h, t_box, i_box) == pytest.approx(1.0)
    shifted = np.array([[0.5, 0.0, 190.0], [0.0, 0.5, 50.0], [0.0, 0.0, 1.0]])
    assert box_agreement(shifted, t_box, i_box) < 0.5


def test_box_agreement_knows_rounded_plates_seen_in_perspective():
    """A rounded rectangular plate, tilted, has a tighter box than its sharp corners: the true view still agrees."""
    from benchmark.reading import box_agreement
    from benchmark.reading.plausibility import _iou, _plate_outlines
    from pointer10k.synth.types import rounded_rect

    t_box = (40.0, 40.0, 560.0, 560.0)
    h = np.array([[0.9, 0.25, 40.0], [-0.1, 0.8, 60.0], [0.0008, 0.0006, 1.0]])
    plate = project_points(h, rounded_rect((320.0, 320.0), (280.0, 280.0), 90.0, n=32))
    i_box = (*plate.min(axis=0), *(plate.max(axis=0) - plate.min(axis=0)))
    target = np.array([i_box[0], i_box[1], i_box[0] + i_box[2], i_box[1] + i_box[3]])
    corners_only = max(_iou(np.r_[q.min(axis=0), q.max(axis=0)], target)
                       for q in (project_points(h, o) for o in _plate_outlines(t_box)))
    assert corners_only < 0.95 < box_agreement(h, t_box, i_box)


def test_a_dataset_without_true_readings_is_refused_with_a_clear_message(dataset, tmp_path):
    import shutil

    bare = tmp_path / "bare"
    shutil.copytree(dataset, bare)
    (bare / "extras.json").unlink()
    with pytest.raises(DatasetError, match="extras.json: file not found; the reading benchmark needs"):
        read_split(bare, "test", oracle_pointers=True, oracle_homography=True, progress=False)


@pytest.mark.slow
def test_pointer_synth_extras_and_templates_read_back_with_both_oracles(tmp_path):
    """End to end on the generator's own output: its extras join the built COCO and Eq. 2 reads them."""
    from benchmark.reading import FAILURES
    from pointer10k.synth import make_synthetic

    root = make_synthetic(tmp_path / "synth", n_images=12, seed=3, types="144,127,40,235,92,108", workers=1,
                          progress=False)
    for split in ("train", "val", "test"):
        chord = read_split(root, split, oracle_pointers=True, oracle_homography=True, progress=False)
        arc = read_split(root, split, oracle_pointers=True, oracle_homography=True, interpolation="arc",
                         progress=False)
        assert len(chord) > 0 and chord["failure"].eq("").all() and arc["failure"].eq("").all()
        assert chord["error_pct"].abs().max() < 1.0   # type 144: 4 chords over 270° (see the docs)
        assert arc["error_pct"].abs().max() < 0.5
        matched = read_split(root, split, oracle_pointers=True, progress=False)
        assert set(matched["failure"]) <= {""} | set(FAILURES)


def test_unknown_robust_estimator_is_refused():
    with pytest.raises(ValueError, match="robust estimator 'lmeds'"):
        HomographyMatcher(ransac="lmeds")
    assert HomographyMatcher(ransac="ransac").match(_dial_template(), (20.0, 20.0, 360.0, 360.0), _dial_template(),
                                                    (20.0, 20.0, 360.0, 360.0)).ok


def test_read_meters_reads_a_capture_without_ground_truth(dataset):
    from benchmark.reading import Candidate, read_meters

    (template,) = load_templates(dataset / "templates").values()
    image = cv2.imread(str(dataset / "images" / "test_pointer" / "000000000001.jpg"))
    h, values = SCENES[0]
    corners = project_points(h, [(20, 20), (380, 20), (380, 380), (20, 380)])
    box = (*corners.min(axis=0), *(corners.max(axis=0) - corners.min(axis=0)))
    found = []
    for v in values:
        tip, tail = project_points(h, _tip_tail(v))
        found.append(Candidate(tuple(tip), tuple(tip - tail)))  # tip and direction only, as detectors give
    (homography, readings), = read_meters(image, [box], template, [found])
    assert homography.ok
    assert [r.value for r in readings] == pytest.approx(values, abs=0.5)
    (failed, none), = read_meters(np.full_like(image, 128), [box], template, [found])
    assert not failed.ok and none == []


def test_a_checkpoint_template_pairs_meters_box_to_box():
    from benchmark.reading import Template, TemplateMeter, template_meters_of

    scale = Scale([(0.0, 0.0), (1.0, 0.0)], [0.0, 1.0])
    checkpoint = Template("spot-7", Path("unused.jpg"), tuple(
        TemplateMeter((x, 100.0, 80.0, 80.0), (scale,)) for x in (0.0, 300.0, 600.0)))
    assert template_meters_of([(610.0, 95.0, 80.0, 80.0), (5.0, 110.0, 70.0, 70.0)], checkpoint) == [2, 0]
    single = Template("type-a", Path("unused.jpg"), (TemplateMeter((0.0, 0.0, 80.0, 80.0), (scale,)),))
    assert template_meters_of([(610.0, 95.0, 80.0, 80.0), (5.0, 110.0, 70.0, 70.0)], single) == [0, 0]


def test_default_reading_folders_keep_runs_with_other_settings_apart():
    assert default_reading_dir("oracle", "test", False, "chord") == Path("results/reading-oracle-test")
    assert default_reading_dir("oracle", "test", False, "chord", equalize=False) == \
        Path("results/reading-oracle-test-no-eq")
    assert default_reading_dir("oracle", "test", False, "chord", detector="sift") == \
        Path("results/reading-oracle-test-sift")
    assert default_reading_dir("vdn", "val", False, "arc", refine="none") == Path("results/reading-vdn-val-refine-none-arc")
    assert default_reading_dir("vdn", "test", True, "chord", detector="orb") == Path("results/reading-vdn-test-oracle-h")
    assert default_reading_dir("vdn", "test", False, "chord", rectify=True) == Path("results/reading-vdn-rect-test")
    assert default_reading_dir("vdn", "test", False, "chord", rectify=True, rectify_scale=1.1, plain_view=True) == \
        Path("results/reading-vdn-rect1.1-plain-test")
    assert default_reading_dir("vdn", "test", False, "chord", search=False) == \
        Path("results/reading-vdn-test-no-search")
    assert default_reading_dir("vdn", "test", True, "chord", search=False) == \
        Path("results/reading-vdn-test-oracle-h")  # nothing is matched: the search changes nothing
    # A label from a prediction file's `method` is data: it names no folder outside results/.
    assert default_reading_dir("pred-../../tmp/x y", "test", True, "chord") == \
        Path("results/reading-pred-------tmp-x-y-test-oracle-h")


class RedPointers(PatchMethod):
    """A test double for frontal patches: each red stroke reaching past a quarter of the patch is a pointer whose
    pivot is the patch centre, which it is only where the view was rectified."""

    name = "red-pointers"
    input_size = 256

    def __init__(self):
        self.calls = []

    def predict_patches(self, patches):
        self.calls.append(len(patches))
        out = []
        centre = np.array([self.input_size / 2.0] * 2)
        for patch in patches:
            b, g, r = (patch[..., k].astype(int) for k in range(3))
            red = ((r > 150) & (b < 100) & (g < 100)).astype(np.uint8)
            cv2.circle(red, (int(centre[0]), int(centre[1])), 12, 0, -1)  # where the strokes meet
            n, labels = cv2.connectedComponents(red)
            found = []
            for k in range(1, n):
                ys, xs = np.nonzero(labels == k)
                pts = np.c_[xs, ys] + 0.5
                far = pts[np.argmax(np.hypot(*(pts - centre).T))]
                if np.hypot(*(far - centre)) > self.input_size / 4:
                    found.append(PointerEstimate(tuple(far), tuple(far - centre), 0.9))
            out.append(found)
        return out


@pytest.mark.parametrize("patch_scale", [1.25, 1.1])
def test_the_rectified_patch_is_the_template_patch_and_maps_points_exactly(dataset, patch_scale):
    from benchmark.geometry import patch_affine, warp_patch, warp_patch_homography
    from benchmark.reading.rectify import rectified_patch_map

    template = cv2.imread(str(dataset / "templates" / "dial-a.jpg"))
    scene = cv2.imread(str(dataset / "images" / "test_pointer" / "000000000001.jpg"))
    h, _ = SCENES[0]
    box = (20.0, 20.0, 360.0, 360.0)
    m = rectified_patch_map(h, box, 128, patch_scale)
    side = patch_scale * 360.0  # the patch is the square of this side about the box centre (200, 200)
    points = np.array([[20.0, 20.0], [200.0, 200.0], [380.0, 317.5]])
    expected = (points - (200.0 - side / 2)) * 128 / side
    np.testing.assert_allclose(project_points(m, project_points(h, points)), expected, atol=1e-9)
    affine = patch_affine(box, 128, scale=1.25 / patch_scale)
    frontal = warp_patch(template, affine, 128).astype(float)
    rectified = warp_patch_homography(scene, m, 128).astype(float)
    corners = project_points(h, [(20, 20), (380, 20), (380, 380), (20, 380)])
    plain = warp_patch(scene, patch_affine((*corners.min(axis=0), *np.ptp(corners, axis=0)), 128), 128).astype(float)
    plate = np.zeros((128, 128), bool)
    cv2.circle(plate.view(np.uint8), (64, 64), 45, 1, -1)
    assert np.abs(rectified - frontal)[plate].mean() < 12 < np.abs(plain - frontal)[plate].mean()  # 8.9 and 38.1


class FixedPatchPointers(PatchMethod):
    """A test double that answers the same patch-pixel pointers for every patch."""

    name = "fixed-patch"
    input_size = 128

    def __init__(self, estimates):
        self.estimates = estimates

    def predict_patches(self, patches):
        return [list(self.estimates) for _ in patches]


def test_frontal_pointers_go_back_into_the_image_through_the_inverse_map():
    from benchmark.reading.rectify import rectified_candidates, rectified_patch_map

    h = np.array([[0.7, 0.2, 40.0], [-0.1, 0.5, 30.0], [9e-4, 6e-4, 1.0]])  # a steep perspective view
    box = (20.0, 20.0, 360.0, 360.0)
    back = np.linalg.inv(rectified_patch_map(h, box, 128))
    tip, direction = np.array([90.0, 40.0]), np.array([3.0, -4.0])
    (found,) = rectified_candidates(FixedPatchPointers([PointerEstimate(tuple(tip), tuple(direction), 0.7)]),
                                    np.zeros((480, 640, 3), np.uint8), [(h, box)])
    (c,) = found
    np.testing.assert_allclose(c.tip, project_points(back, [tip])[0], atol=1e-9)
    far = project_points(back, [tip - 80.0 * direction / 5.0])[0]  # a point far back along the pointer
    expected = (np.asarray(c.tip) - far) / np.hypot(*(np.asarray(c.tip) - far))
    np.testing.assert_allclose(np.asarray(c.direction) / np.hypot(*c.direction), expected, atol=1e-9)
    assert c.score == 0.7 and c.tail is None


def test_frontal_patch_past_the_horizon_is_black_and_no_pointer_comes_from_there():
    from benchmark.reading.rectify import _frontal_patch, rectified_candidates, rectified_patch_map

    box = (0.0, 0.0, 400.0, 400.0)  # its 1.25 × patch covers template y = -50 … 450
    image = np.full((480, 640, 3), 200, np.uint8)
    steep = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -2.6e-3, 1.0]])  # w = 0 at template y ≈ 385
    m = rectified_patch_map(steep, box, 128, 1.25)
    back = np.linalg.inv(m)
    patch = _frontal_patch(image, m, 128)
    centre_w = back[2] @ (64.0, 64.0, 1.0)
    rows = [y for y in range(128) if np.sign(back[2] @ (64.0, y + 0.5, 1.0)) != np.sign(centre_w)]
    assert rows and not patch[rows].any() and patch[64, 64].any()
    beyond = PointerEstimate((64.0, rows[0] + 0.5), (0.0, 1.0), 0.9)
    inside = PointerEstimate((64.0, 64.0), (0.0, 1.0), 0.8)
    (found,) = rectified_candidates(FixedPatchPointers([beyond, inside]), image, [(steep, box)], 1.25)
    assert [c.score for c in found] == [0.8]


@pytest.mark.parametrize("oracle_homography", [True, False])
def test_rectified_views_are_read_in_one_pass_after_the_homographies(dataset, oracle_homography):
    method = RedPointers()
    rows = read_split(dataset, "test", method, oracle_homography=oracle_homography, rectify=True, progress=False)
    assert rows["failure"].eq("").all(), rows
    assert rows["error_pct"].abs().max() < 1.0
    assert method.calls == [1, 1, 1]  # each meter's frontal view once, and no pass on the plain patches


def test_cli_reads_on_rectified_views_into_its_own_folder(dataset, tmp_path, capsys, monkeypatch):
    from benchmark.read import main

    monkeypatch.chdir(tmp_path)
    assert main(["--data", str(dataset), "--method", "test_reading:RedPointers", "--rectify", "--quiet"]) == 0
    # RedPointers says nothing of its frontal patch: it gets the patch protocol's 1.25.
    assert "test_reading:RedPointers on rectified views (1.25 × box) + keypoint homography" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "results" / "reading-test_reading-RedPointers-rect-test" /
                          "reading_metrics.json").read_text())
    assert metrics["rectify"] is True and metrics["rectify_scale"] == 1.25 and metrics["within_pct"]["1"] == 1.0
    assert main(["--data", str(dataset), "--method", "test_reading:RedPointers", "--rectify", "--rectify-scale", "1.1",
                 "--quiet"]) == 0
    metrics = json.loads((tmp_path / "results" / "reading-test_reading-RedPointers-rect1.1-test" /
                          "reading_metrics.json").read_text())
    assert metrics["rectify_scale"] == 1.1 and metrics["within_pct"]["1"] == 1.0
    assert "(1.1 × box)" in capsys.readouterr().out


def test_the_rectify_scale_reaches_the_frontal_patch_from_every_entry_point(dataset, tmp_path, monkeypatch):
    import benchmark.reading.rectify as rectify
    from benchmark.read import main
    from benchmark.read_image import main as read_image_main

    seen = []
    original = rectify.rectified_patch_map

    def spy(homography, box, size, patch_scale=1.25):
        seen.append(patch_scale)
        return original(homography, box, size, patch_scale)

    monkeypatch.setattr(rectify, "rectified_patch_map", spy)
    read_split(dataset, "test", RedPointers(), oracle_homography=True, rectify=True, rectify_scale=1.25, progress=False)
    assert seen and set(seen) == {1.25}
    seen.clear()
    assert main(["--data", str(dataset), "--method", "test_reading:RedPointers", "--rectify", "--rectify-scale", "1.3",
                 "--out", str(tmp_path / "r"), "--quiet"]) == 0
    assert seen and set(seen) == {1.3}
    seen.clear()
    records, image_dir = load_split(dataset, "test")
    box = ",".join(f"{v:.3f}" for v in records[0].meters[0].bbox)
    assert read_image_main([str(image_dir / records[0].file_name), "--templates", str(dataset / "templates"),
                            "--box", box, "--method", "test_reading:RedPointers", "--rectify",
                            "--rectify-scale", "1.2"]) == 0
    assert seen and set(seen) == {1.2}
    seen.clear()
    own = RedPointers()
    own.frontal_patch_scale = 1.4  # a method's own side, where the caller gives none
    read_split(dataset, "test", own, oracle_homography=True, rectify=True, progress=False)
    assert seen and set(seen) == {1.4}


def test_the_vdn_pools_frontal_patches_of_three_sides_and_hough_cuts_the_protocols_1_25():
    from baselines.hough.method import HoughMethod
    from baselines.vdn.method import VDNFlipMethod, VDNMethod
    from benchmark.reading.rectify import frontal_patch_scale

    assert VDNMethod.frontal_patch_scale == VDNFlipMethod.frontal_patch_scale == (1.0, 1.1, 1.25)
    assert frontal_patch_scale(HoughMethod()) == 1.25 and frontal_patch_scale(HoughMethod(), 1.1) == 1.1
    assert frontal_patch_scale(HoughMethod(), [1.1]) == 1.1  # one side given as a list (the CLI's nargs)
    assert frontal_patch_scale(HoughMethod(), [1.0, 1.25]) == (1.0, 1.25)


class CountingPatchPointers(FixedPatchPointers):
    """FixedPatchPointers that also records how many patches each call got."""

    def __init__(self, estimates):
        super().__init__(estimates)
        self.batches = []

    def predict_patches(self, patches):
        self.batches.append(len(patches))
        return super().predict_patches(patches)


CENTRE = PointerEstimate((64.0, 64.0), (0.0, -1.0), 0.7)  # the box centre on a 128 px patch of any side


def test_several_sides_are_read_in_one_call_and_their_sights_of_a_pointer_pooled():
    from benchmark.reading.rectify import rectified_candidates

    box = (20.0, 20.0, 360.0, 360.0)
    method = CountingPatchPointers([CENTRE])
    views = [(np.eye(3), box), (np.diag([0.5, 0.5, 1.0]), box)]
    found = rectified_candidates(method, np.zeros((480, 640, 3), np.uint8), views, (1.0, 1.1, 1.25))
    assert method.batches == [6]  # two views × three sides, one call
    assert [len(f) for f in found] == [1, 1]
    assert found[0][0].tip == pytest.approx((200.0, 200.0)) and found[1][0].tip == pytest.approx((100.0, 100.0))
    assert found[0][0].score == 0.7


def test_readings_on_pooled_sides_are_as_exact_as_on_one(dataset):
    method = RedPointers()
    rows = read_split(dataset, "test", method, oracle_homography=True, rectify=True, rectify_scale=(1.0, 1.25),
                      progress=False)
    assert rows["failure"].eq("").all(), rows
    assert rows["error_pct"].abs().max() < 1.0
    assert method.calls == [2, 2, 2]  # each meter's two frontal patches in one call


def test_cli_pools_several_sides_into_its_own_folder(dataset, tmp_path, capsys, monkeypatch):
    from benchmark.read import main

    monkeypatch.chdir(tmp_path)
    assert main(["--data", str(dataset), "--method", "test_reading:RedPointers", "--rectify", "--rectify-scale", "1",
                 "1.25", "--quiet"]) == 0
    assert "on rectified views (1 + 1.25 × box)" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "results" / "reading-test_reading-RedPointers-rect1.0+1.25-test" /
                          "reading_metrics.json").read_text())
    assert metrics["rectify_scale"] == [1.0, 1.25] and metrics["within_pct"]["1"] == 1.0


def test_the_plain_view_is_read_in_the_same_call_and_pooled_with_the_frontal_views():
    from benchmark.reading.rectify import rectified_candidates

    box = (20.0, 20.0, 360.0, 360.0)
    method = CountingPatchPointers([CENTRE])
    image = np.zeros((480, 640, 3), np.uint8)
    # The meter seen at its template's place, but its image box said to lie 100 px to the right: the plain
    # view's pointer comes back at that box's centre, too far from the frontal views' to be one pointer.
    (found,) = rectified_candidates(method, image, [(np.eye(3), box)], (1.0, 1.25), [(120.0, 20.0, 360.0, 360.0)])
    assert method.batches == [3]  # two frontal patches and the plain one, one call
    assert sorted(c.tip for c in found) == [pytest.approx((200.0, 200.0)), pytest.approx((300.0, 200.0))]
    (same,) = rectified_candidates(method, image, [(np.eye(3), box)], 1.1, [box])  # one side: pooled as well
    assert len(same) == 1 and same[0].tip == pytest.approx((200.0, 200.0))
    with pytest.raises(ValueError, match="one per view"):
        rectified_candidates(method, image, [(np.eye(3), box)], 1.1, [box, box])


def test_readings_with_the_plain_view_are_as_exact_and_go_to_their_own_folder(dataset, tmp_path, capsys, monkeypatch):
    from benchmark.read import main

    method = RedPointers()
    rows = read_split(dataset, "test", method, oracle_homography=True, rectify=True, plain_view=True, progress=False)
    assert rows["failure"].eq("").all(), rows
    assert rows["error_pct"].abs().max() < 1.0
    assert method.calls == [2, 2, 2]  # each meter's frontal patch and its own patch of the image, in one call
    with pytest.raises(ValueError, match="give --rectify too"):
        read_split(dataset, "test", method, oracle_homography=True, plain_view=True, progress=False)
    monkeypatch.chdir(tmp_path)
    assert main(["--data", str(dataset), "--method", "test_reading:RedPointers", "--rectify", "--plain-view",
                 "--quiet"]) == 0
    assert "on rectified views (1.25 × box + plain view)" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "results" / "reading-test_reading-RedPointers-rect-plain-test" /
                          "reading_metrics.json").read_text())
    assert metrics["plain_view"] is True and metrics["within_pct"]["1"] == 1.0


def test_read_image_pools_the_plain_view_of_each_matched_box(dataset):
    from benchmark.read_image import choose_template, read_photo

    records, image_dir = load_split(dataset, "test")
    first = records[0]
    image = cv2.imread(str(image_dir / first.file_name))
    template = choose_template(load_templates(dataset / "templates"), None, dataset / "templates")
    blank = (500.0, 380.0, 90.0, 90.0)  # noise only: no homography, so no view of it is read at all
    method = RedPointers()
    failed, meter = read_photo(image, template, [blank, first.meters[0].bbox], method, pointers=2, rectify=True,
                               plain_view=True)
    assert method.calls == [2] and meter.homography.ok and failed.pointers == ()
    assert sorted(r.value for _, r in meter.pointers) == pytest.approx([37.5, 81.0], abs=1.0)
    with pytest.raises(ValueError, match="give --rectify too"):
        read_photo(image, template, [first.meters[0].bbox], method, plain_view=True)


@pytest.mark.parametrize("scale", [0, -1.0, float("nan"), float("inf"), "1.1", True])
def test_a_bad_rectify_scale_is_refused_before_any_reading(dataset, scale):
    method = RedPointers()
    with pytest.raises(ValueError, match="finite number > 0"):
        read_split(dataset, "test", method, oracle_homography=True, rectify=True, rectify_scale=scale, progress=False)
    method.frontal_patch_scale = scale  # a plugin's own side is checked the same way
    with pytest.raises(ValueError, match="finite number > 0"):
        read_split(dataset, "test", method, oracle_homography=True, rectify=True, progress=False)
    assert method.calls == []


def test_read_image_refuses_a_rectify_scale_without_rectify(dataset, capsys):
    from benchmark.read_image import main as read_image_main

    photo = dataset / "images" / "test_pointer" / "000000000001.jpg"
    with pytest.raises(SystemExit) as exited:
        read_image_main([str(photo), "--templates", str(dataset / "templates"), "--rectify-scale", "1.25"])
    assert exited.value.code == 2 and "give --rectify too" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--rectify-scale", "1.25"], "give --rectify too"),
    (["--plain-view"], "give --rectify too"),
    (["--rectify", "--rectify-scale", "0"], "must be a finite number > 0"),
    (["--rectify", "--rectify-scale", "1.1", "1.1"], "distinct sides"),
])
def test_cli_refuses_a_rectify_scale_without_rectify_or_not_positive(dataset, tmp_path, capsys, argv, message):
    from benchmark.read import main

    with pytest.raises(SystemExit) as exited:
        main(["--data", str(dataset), "--method", "test_reading:RedPointers", "--out", str(tmp_path / "r"), *argv])
    assert exited.value.code == 2 and message in capsys.readouterr().err and not (tmp_path / "r").exists()


def test_rectified_views_are_detected_for_the_chosen_meters_only(dataset):
    method = RedPointers()
    rows = read_split(dataset, "test", method, oracle_homography=True, rectify=True, meters={(2, 2)}, progress=False)
    assert method.calls == [1] and list(rows["image_id"]) == [2]


def test_rectified_views_need_a_patch_method(dataset, tmp_path, capsys):
    from benchmark.read import main

    for source in ({"oracle_pointers": True}, {"predictions": _true_predictions(dataset, tmp_path / "p.json")}):
        with pytest.raises(ValueError, match="patch method"):
            read_split(dataset, "test", rectify=True, oracle_homography=True, progress=False, **source)
    with pytest.raises(ValueError, match="patch method"):
        read_split(dataset, "test", FixedPointers({}), rectify=True, oracle_homography=True, progress=False)
    assert main(["--data", str(dataset), "--oracle-pointers", "--rectify", "--out", str(tmp_path / "r"),
                 "--quiet"]) == 2
    assert "--rectify" in capsys.readouterr().err and not (tmp_path / "r").exists()


def _pointer0(meter):
    return meter["dials"][0]["pointers"][0]


@pytest.mark.parametrize("change, message", [
    (lambda m: m.pop("homography"), "field 'homography' is missing"),
    (lambda m: m.update(homography=[[1, 0], [0, 1]]), "field 'homography' must be a 3 × 3 matrix"),
    (lambda m: m.update(homography=[[1, 0, 0], [0, 1], [0, 0, 1]]), "field 'homography' must be a 3 × 3 matrix"),
    (lambda m: m.update(homography="eye"), "field 'homography' must be a 3 × 3 matrix"),
    (lambda m: m["homography"][0].__setitem__(1, "NaN"), "field 'homography\\[0\\]\\[1\\]' must be a finite number"),
    (lambda m: m["homography"][0].__setitem__(1, 10 ** 400), "field 'homography\\[0\\]\\[1\\]' must be a finite "
                                                             "number, got an integer of 401 digits"),
    (lambda m: m["homography"][0].__setitem__(0, True), "field 'homography\\[0\\]\\[0\\]' must be a finite number, "
                                                        "got True"),
    (lambda m: m.update(homography=[[1, 0, 0], [2, 0, 0], [0, 0, 1]]), "field 'homography' must be invertible"),
    (lambda m: m["homography"][2].__setitem__(2, 0), "field 'homography' must be invertible with h33 ≠ 0"),
    (lambda m: m.update(bbox=[1, 2, 3]), "field 'bbox' must be a list of 4 numbers, got a list of 3"),
    (lambda m: m.update(bbox="abcd"), "field 'bbox' must be a list of 4 numbers, got a string"),
    (lambda m: m["bbox"].__setitem__(0, 10 ** 400), "field 'bbox\\[0\\]' must be a finite number"),
    (lambda m: m.update(meter_type=["dial-a"]), "field 'meter_type' must be text, got a list"),
    (lambda m: m.update(meter_type="dial-a\udcff"), "field 'meter_type': .* lone surrogate"),
    (lambda m: m.pop("meter_type"), "field 'meter_type' is missing"),
    (lambda m: m.update(dials={"0": m["dials"][0]}), "field 'dials' must be a list, got an object"),
    (lambda m: m.update(dials=[None]), "dial 0: must be an object, got null"),
    (lambda m: m["dials"][0].update(pointers={}), "dial 0: field 'pointers' must be a list, got an object"),
    (lambda m: m["dials"][0]["pointers"].append("tip"), "dial 0: pointer #2: must be an object, got a string"),
    (lambda m: _pointer0(m).update(reading="NaN"), "dial 0: pointer #0: field 'reading' must be a finite"),
    (lambda m: _pointer0(m).update(reading=True), "dial 0: pointer #0: field 'reading' must be a finite number, "
                                                  "got True"),
    (lambda m: _pointer0(m).update(reading=10 ** 400), "field 'reading' must be a finite number, got an integer"),
    (lambda m: _pointer0(m).pop("reading"), "dial 0: pointer #0: field 'reading' is missing"),
    (lambda m: _pointer0(m).update(visible="false"), "dial 0: pointer #0: field 'visible' must be true or false, "
                                                     "got 'false'"),
    (lambda m: _pointer0(m).update(tip=["NaN", 0]), "dial 0: pointer #0: field 'tip\\[0\\]' must be a finite"),
    (lambda m: _pointer0(m).update(tip=[1]), "dial 0: pointer #0: field 'tip' must be a list of 2 numbers"),
    (lambda m: _pointer0(m).update(role=2), "dial 0: pointer #0: field 'role' must be text, got a number"),
    (lambda m: _pointer0(m).update(style=["needle"]), "dial 0: pointer #0: field 'style' must be text, got a list"),
    (lambda m: m["dials"][0].update(pivot_style=True), "dial 0: field 'pivot_style' must be text, got a boolean"),
    (lambda m: _pointer0(m).update(tail_true=[1]), "dial 0: pointer #0: field 'tail_true' must be a list of 2"),
])
def test_malformed_extras_are_errors_naming_image_meter_and_field(dataset, tmp_path, change, message):
    from benchmark.reading import load_truth

    root = tmp_path / "copy"
    shutil.copytree(dataset / "annotations", root / "annotations")
    extras = json.loads((dataset / "extras.json").read_text())
    change(extras["images"][0]["meters"][0])
    (root / "extras.json").write_text(json.dumps(extras))
    records, _ = load_split(root, "test")
    with pytest.raises(DatasetError, match=f"extras.json: image .*meter #0.*{message}"):
        load_truth(root, records)


@pytest.mark.parametrize("change, message", [
    (lambda e, _: e.update(width=0), "fields 'width' and 'height' must be positive"),
    (lambda e, _: e.update(width=10 ** 400), "field 'width' must be a finite number, got an integer of 401 digits"),
    (lambda e, _: e.update(height=True), "field 'height' must be a finite number, got True"),
    (lambda e, _: e.update(meters=5), "field 'meters' must be a list, got a number"),
    (lambda e, _: e.update(meters={}), "field 'meters' must be a list, got an object"),
    (lambda e, _: e["meters"].__setitem__(0, "dial-a"), "meter #0: must be an object, got a string"),
    (lambda e, _: e.update(image_id=e["image_id"] + 0.5), "image entry #0: field 'image_id' must be an integer, "
                                                          "got 1.5"),
    (lambda e, _: e.update(image_id=True), "image entry #0: field 'image_id' must be a finite number, got True"),
    (lambda e, _: e.update(image_id=10 ** 400), "image entry #0: field 'image_id' must be a finite number"),
    (lambda _, images: images.append("raw_9.jpg"), "image entry #3: must be an object, got a string"),
    (lambda e, images: images.append(dict(e)), "image entries #0 and #3 both have image_id 1"),
])
def test_malformed_extras_images_are_errors_naming_the_image_and_field(dataset, tmp_path, change, message):
    from benchmark.reading import load_truth

    root = tmp_path / "copy"
    shutil.copytree(dataset / "annotations", root / "annotations")
    extras = json.loads((dataset / "extras.json").read_text())
    records, _ = load_split(root, "test")
    entry = next(e for e in extras["images"] if e.get("image_id") == records[0].id)
    change(entry, extras["images"])
    (root / "extras.json").write_text(json.dumps(extras))
    with pytest.raises(DatasetError, match=f"extras.json: (image .*)?{message}"):
        load_truth(root, records)


@pytest.mark.parametrize("sources, message", [
    ({"one": "raw_1.jpg"}, "meta.json: source_files: field 'image id' must be a finite number, got 'one'"),
    ({"1": ["raw_1.jpg"]}, "meta.json: source_files: image 1: field 'file name' must be text, got a list"),
    ([], "meta.json: field 'source_files' must be an object"),
])
def test_extras_joined_through_meta_json_name_its_bad_fields(dataset, tmp_path, sources, message):
    from benchmark.reading import load_truth

    root = tmp_path / "copy"
    shutil.copytree(dataset / "annotations", root / "annotations")
    extras = json.loads((dataset / "extras.json").read_text())
    for e in extras["images"]:
        del e["image_id"]
    (root / "extras.json").write_text(json.dumps(extras))
    (root / "meta.json").write_text(json.dumps({"source_files": sources}))
    records, _ = load_split(root, "test")
    with pytest.raises(DatasetError, match=message):
        load_truth(root, records)


def test_read_refuses_an_output_that_is_a_file(dataset, tmp_path, capsys):
    from benchmark import read

    blocker = tmp_path / "afile"
    blocker.write_text("mine")
    argv = ["--oracle-pointers", "--oracle-homography", "--data", str(dataset), "--out", str(blocker), "--quiet"]
    for force in ([], ["--force"]):
        assert read.main([*argv, *force]) == 2
        assert "is a file, and this output is a folder" in capsys.readouterr().err and blocker.read_text() == "mine"


def _true_predictions(dataset, path, method="true-vectors", drop_image=None):
    """A prediction file holding every labelled pointer's tip and tail → tip direction (DESIGN §5)."""
    from benchmark.predictions import Prediction, save_predictions

    records, _ = load_split(dataset, "test")
    found = [Prediction(r.id, p.tip, (p.tip[0] - p.tail[0], p.tip[1] - p.tail[1]), 0.9, m.id)
             for r in records if r.id != drop_image for m in r.meters for p in m.pointers]
    return save_predictions(path, found, method, "test", force=True)


def test_a_prediction_file_is_read_like_the_method_that_made_it(dataset, tmp_path):
    pred = _true_predictions(dataset, tmp_path / "pred.json", drop_image=2)
    answers = {}
    for p in json.loads(pred.read_text())["predictions"]:
        answers.setdefault(p["meter_id"], []).append((p["tip"], p["direction"], p["score"]))
    from_file = read_split(dataset, "test", predictions=pred, oracle_homography=True, progress=False)
    from_method = read_split(dataset, "test", FixedPointers(answers), oracle_homography=True, progress=False)
    pd.testing.assert_frame_equal(from_file, from_method)
    assert from_file.loc[from_file.image_id != 2, "error_pct"].abs().max() < 0.1
    assert list(from_file.loc[from_file.image_id == 2, "failure"]) == [NO_POINTER]


def test_a_prediction_file_with_tails_is_read_from_its_tails_as_the_pointer_oracle_is(dataset, tmp_path, monkeypatch):
    import benchmark.reading.evaluation as evaluation

    records, _ = load_split(dataset, "test")
    with_tails = [{"image_id": r.id, "meter_id": m.id, "tip": list(p.tip), "tail": list(p.tail), "score": 0.9}
                  for r in records for m in r.meters for p in m.pointers]
    pred = tmp_path / "tails.json"
    pred.write_text(json.dumps({"format": "pointer10k-predictions", "version": 1, "method": "tails",
                                "split": "test_pointer", "predictions": with_tails}))
    from_file = read_split(dataset, "test", predictions=pred, oracle_homography=True, progress=False)
    oracle = read_split(dataset, "test", oracle_pointers=True, oracle_homography=True, progress=False)
    pd.testing.assert_frame_equal(from_file, oracle)
    seen = []
    original = evaluation.read_candidate
    monkeypatch.setattr(evaluation, "read_candidate", lambda *a, **k: seen.append(a[2].tail) or original(*a, **k))
    read_split(dataset, "test", predictions=pred, oracle_homography=True, progress=False, limit=1)
    assert seen and all(t is not None for t in seen)  # the ray starts at the tail the file gave


def test_a_prediction_file_warns_only_when_made_for_another_split(dataset, tmp_path, caplog):
    pred = _true_predictions(dataset, tmp_path / "pred.json")  # saved as test_pointer
    with caplog.at_level(logging.WARNING, logger="benchmark.reading.evaluation"):
        read_split(dataset, "test", predictions=pred, oracle_homography=True, progress=False, limit=1)
    assert "were made for" not in caplog.text
    doc = json.loads(pred.read_text())
    doc["split"] = "val"
    other = tmp_path / "val.json"
    other.write_text(json.dumps(doc))
    with caplog.at_level(logging.WARNING, logger="benchmark.reading.evaluation"):
        read_split(dataset, "test", predictions=other, oracle_homography=True, progress=False, limit=1)
    assert "were made for val_pointer but are read against test" in caplog.text


def test_cli_reads_a_prediction_file_and_refuses_a_bad_one_or_two_sources(dataset, tmp_path, capsys):
    from benchmark.read import main

    pred = _true_predictions(dataset, tmp_path / "pred.json")
    out = tmp_path / "run"
    assert main(["--data", str(dataset), "--pred", str(pred), "--oracle-homography", "--out", str(out), "--quiet"]) == 0
    assert "pred-true-vectors + true homography" in capsys.readouterr().out
    metrics = json.loads((out / "reading_metrics.json").read_text())
    assert metrics["within_pct"]["0.5"] == 1.0 and metrics["predictions"] == str(pred)
    assert metrics["method"] == "pred-true-vectors"
    doc = json.loads(pred.read_text())
    doc["predictions"][1]["image_id"] = 99
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main(["--data", str(dataset), "--pred", str(bad), "--oracle-homography", "--out", str(tmp_path / "b"),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.json" in err and "99" in err and not (tmp_path / "b").exists()
    assert main(["--data", str(dataset), "--pred", str(pred), "--method", "hough", "--out", str(tmp_path / "c"),
                 "--quiet"]) == 2
    assert "--method and --pred" in capsys.readouterr().err


def test_by_meter_size_bins_by_the_longer_side_and_counts_as_reading_metrics_does():
    rows = pd.DataFrame({c: [None] * 7 for c in COLUMNS}).assign(
        image_id=range(7), meter_id=range(7), meter_px=[60.0, 99.9, 100.0, 149.0, 400.0, 1200.0, None],
        error_pct=[0.2, 7.0, 4.0, None, 0.4, -2.0, 0.1], failure=["", "", "", NO_POINTER, "", "", ""])
    parts = by_meter_size(rows)
    assert list(parts) == ["< 100 px", "100–150 px", "≥ 400 px"]  # empty bins and unknown sizes are left out
    assert parts["< 100 px"] == {"n_pointers": 2, "within_pct": {"0.5": 0.5, "1": 0.5, "3": 0.5, "5": 0.5},
                                 "failure_rate": 0.0}
    assert parts["100–150 px"]["within_pct"]["5"] == 0.5 and parts["100–150 px"]["failure_rate"] == 0.5
    assert parts["≥ 400 px"]["within_pct"] == {"0.5": 0.5, "1": 0.5, "3": 1.0, "5": 1.0}
    assert meter_size_labels((50, 200)) == ["< 50 px", "50–200 px", "≥ 200 px"]
    one_bin = rows.assign(meter_px=120.0)  # every pointer in one bin: its numbers are the overall ones
    overall = reading_metrics(one_bin)
    assert by_meter_size(one_bin) == {"100–150 px": {"n_pointers": 7, "within_pct": overall["within_pct"],
                                                     "failure_rate": overall["failure_rate"]}}
    assert by_meter_size(rows.drop(columns="meter_px")) == {}
    table = meter_size_frame({"by_meter_size": parts})
    assert list(table.index) == list(parts) and table.loc["100–150 px", "failed %"] == 50.0


def test_by_pointer_kind_groups_as_by_meter_size_bins_and_leaves_out_what_is_unknown():
    rows = pd.DataFrame({c: [None] * 6 for c in COLUMNS}).assign(
        image_id=range(6), meter_id=range(6), error_pct=[0.2, 7.0, 4.0, None, 0.4, -2.0],
        failure=["", "", "", NO_POINTER, "", ""], pointer_role=["main", "drag", "main", "main", None, "max"],
        visible_fraction=[0.1, 0.35, 0.69, 1.0, None, 0.95])
    kinds = by_pointer_kind(rows)
    assert list(kinds) == ["role", "visible length"]  # style and pivot style: unknown for every pointer
    assert list(kinds["role"]) == ["drag", "main", "max"]
    assert kinds["role"]["main"] == {"n_pointers": 3, "within_pct": {"0.5": 1 / 3, "1": 1 / 3, "3": 1 / 3, "5": 2 / 3},
                                     "failure_rate": 1 / 3}
    assert {k: v["n_pointers"] for k, v in kinds["visible length"].items()} == \
        {"< 35 %": 1, "35–70 %": 2, "≥ 95 %": 2}  # bins are closed on the left; the unknown one is left out
    one_kind = rows.assign(pointer_style="needle")
    overall = reading_metrics(one_kind)
    assert overall["by_pointer_kind"]["style"] == {"needle": {"n_pointers": 6, "within_pct": overall["within_pct"],
                                                              "failure_rate": overall["failure_rate"]}}
    table = pointer_kind_frame(overall)
    assert table.loc[("style", "needle"), "pointers"] == 6 and table.loc[("role", "drag"), "±5%"] == 0.0
    assert visible_labels((0.5,)) == ["< 50 %", "≥ 50 %"]
    assert by_pointer_kind(rows.drop(columns=list(POINTER_KINDS))) == {}
    assert len(pointer_kind_frame({"by_pointer_kind": {}})) == 0


def test_pointer_kinds_of_the_extras_reach_readings_csv_and_the_metrics(dataset, tmp_path, capsys):
    from benchmark.read import main

    root = tmp_path / "kinds"
    shutil.copytree(dataset, root)
    extras = json.loads((root / "extras.json").read_text())
    for entry in extras["images"]:
        for dial in entry["meters"][0]["dials"]:
            dial["pivot_style"] = "hidden"
            for j, p in enumerate(dial["pointers"]):
                tip, tail = np.array(p["tip"]), np.array(p["tail"])
                p.update(role="main" if j == 0 else "drag", style="needle",
                         tail_true=(tip + 4 * (tail - tip)).tolist())  # a quarter of the pointer shows
    (root / "extras.json").write_text(json.dumps(extras))
    out = tmp_path / "run"
    assert main(["--data", str(root), "--oracle-pointers", "--oracle-homography", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "pointers by" in printed and "< 35 %" in printed
    csv = pd.read_csv(out / "readings.csv")
    assert list(csv["pointer_role"]) == ["main", "drag", "main", "main"] and set(csv["pivot_style"]) == {"hidden"}
    assert np.allclose(csv["visible_fraction"], 0.25)
    kinds = json.loads((out / "reading_metrics.json").read_text())["by_pointer_kind"]
    assert kinds["role"]["drag"]["n_pointers"] == 1 and kinds["visible length"]["< 35 %"]["within_pct"]["0.5"] == 1.0
    plain = read_split(dataset, "test", oracle_pointers=True, oracle_homography=True, progress=False)
    assert plain["pointer_role"].isna().all() and reading_metrics(plain)["by_pointer_kind"] == {}


def _hashed_copy(dataset, root):
    """`dataset` copied to `root` with the meta.json pointer10k.build writes (name and re-checkable content hash)."""
    import shutil

    from pointer10k.build import CONTENT_HASH_METHOD
    from pointer10k.fileio import manifest_hash

    shutil.copytree(dataset, root)
    files = sorted(p.relative_to(root).as_posix() for p in (root / "annotations").glob("*.json"))
    files += sorted(p.relative_to(root).as_posix() for p in (root / "images").rglob("*.jpg"))
    (root / "meta.json").write_text(json.dumps({"name": "reading-test", "content_hash": manifest_hash(root, files),
                                                "content_hash_method": CONTENT_HASH_METHOD}))
    return root


def test_a_leaderboard_entry_read_with_its_predictions_records_the_reading_benchmark(dataset, tmp_path, capsys):
    from leaderboard import submit
    from leaderboard.build import main as build_main
    from pointer10k.fileio import manifest_hash

    root = _hashed_copy(dataset, tmp_path / "data")
    pred = _true_predictions(root, tmp_path / "pred.json", drop_image=2)
    entries = tmp_path / "entries"
    assert submit.main(["--pred", str(pred), "--name", "True vectors", "--data", str(root), "--entries",
                        str(entries), "--read", "--quiet"]) == 0
    assert "read within ±5 % 75.00 %" in capsys.readouterr().out  # 3 of 4: image 2's pointer has no prediction
    entry = json.loads((entries / "true-vectors.json").read_text())
    expected = reading_metrics(read_split(root, "test", predictions=pred, matcher=HomographyMatcher(), progress=False))
    assert entry["reading"]["within_pct"] == expected["within_pct"] and entry["reading"]["within_pct"]["5"] == 0.75
    assert entry["reading"]["failures"] == {NO_POINTER: 1} and entry["reading"]["interpolation"] == "chord"
    assert entry["reading"]["matcher"] == HomographyMatcher().parameters()
    assert entry["reading"]["inputs_hash"] == manifest_hash(root, submit.reading_inputs(root))
    assert submit.reading_inputs(root)[:2] == ["extras.json", "templates/dial-a.jpg"]
    submit.submit(pred, "Not read", root, entries_dir=entries, progress=False)
    assert "reading" not in json.loads((entries / "not-read.json").read_text())
    board, page = tmp_path / "board.md", tmp_path / "index.html"
    assert build_main(["--entries", str(entries), "--readme", str(board), "--site", str(page)]) == 0
    lines = board.read_text().splitlines()
    header = next(line for line in lines if "read ±5 % (%)" in line).split("|")
    cell = {name: line.split("|")[header.index(" read ±5 % (%) ")].strip()
            for line in lines for name in ("True vectors", "Not read") if name in line}
    assert cell == {"True vectors": "75.0", "Not read": "–"}
    changed = root / "extras.json"
    changed.write_text(changed.read_text() + "\n")  # other true readings: the board's readings no longer hold
    with pytest.raises(ValueError, match="readings on different truths cannot share a table"):
        submit.submit(pred, "Other truths", root, entries_dir=entries, read=True, progress=False)


def test_submit_read_refuses_a_dataset_without_true_readings_before_writing(dataset, tmp_path, capsys):
    from leaderboard import submit

    root = _hashed_copy(dataset, tmp_path / "data")
    (root / "extras.json").unlink()
    pred = _true_predictions(root, tmp_path / "pred.json")
    entries = tmp_path / "entries"
    assert submit.main(["--pred", str(pred), "--name", "x", "--data", str(root), "--entries", str(entries),
                        "--read", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--read" in err and "extras.json" in err and not (entries / "x.json").exists()


def test_a_single_photo_is_read_with_no_ground_truth(dataset):
    from benchmark.read_image import choose_template, read_photo

    records, image_dir = load_split(dataset, "test")
    first = records[0]  # two pointers at 37.5 and 81 on one dial
    image = cv2.imread(str(image_dir / first.file_name))
    answers = {0: [(p.tip, (p.tip[0] - p.tail[0], p.tip[1] - p.tail[1]), 0.9 - 0.1 * k)
                   for k, p in enumerate(first.meters[0].pointers)]}
    template = choose_template(load_templates(dataset / "templates"), None, dataset / "templates")
    box = first.meters[0].bbox
    (meter,) = read_photo(image, template, [box], FixedPointers(answers), pointers=2)
    assert meter.homography.ok and meter.homography.stage == "sift"
    assert [r.value for _, r in meter.pointers] == pytest.approx([37.5, 81.0], abs=0.1)
    (one,) = read_photo(image, template, [box], FixedPointers(answers))  # default: one pointer per dial
    assert len(one.pointers) == 1 and one.pointers[0][0].score == 0.9
    with pytest.raises(ValueError, match="no template 'other'.*dial-a"):
        choose_template({"dial-a": template}, "other", dataset / "templates")
    with pytest.raises(ValueError, match="2 templates.*--template"):
        choose_template({"dial-a": template, "dial-b": template}, None, dataset / "templates")


def test_a_single_photo_is_read_on_its_rectified_views_by_a_patch_method_only(dataset):
    from benchmark.read_image import choose_template, read_photo

    records, image_dir = load_split(dataset, "test")
    first = records[0]
    image = cv2.imread(str(image_dir / first.file_name))
    template = choose_template(load_templates(dataset / "templates"), None, dataset / "templates")
    blank = (500.0, 380.0, 90.0, 90.0)  # noise only: no homography, so nothing to rectify or detect
    method = RedPointers()
    failed, meter = read_photo(image, template, [blank, first.meters[0].bbox], method, pointers=2, rectify=True)
    assert method.calls == [1] and meter.homography.ok and not failed.homography.ok and failed.pointers == ()
    assert sorted(r.value for _, r in meter.pointers) == pytest.approx([37.5, 81.0], abs=1.0)
    with pytest.raises(ValueError, match="patch method"):
        read_photo(image, template, [first.meters[0].bbox], FixedPointers({}), rectify=True)


def test_several_boxes_keep_their_own_pointers_and_a_bad_score_is_dropped(dataset):
    from benchmark.read_image import choose_template, read_photo

    records, image_dir = load_split(dataset, "test")
    first = records[0]
    image = cv2.imread(str(image_dir / first.file_name))
    tips = [(p.tip, (p.tip[0] - p.tail[0], p.tip[1] - p.tail[1])) for p in first.meters[0].pointers]
    calls = []

    class Counted(FixedPointers):
        def predict(self, image_bgr, meters):
            calls.append(len(meters))
            return super().predict(image_bgr, meters)

    answers = {0: [(*tips[0], 0.9), (*tips[1], float("nan"))], 1: [(*tips[1], 0.8)]}
    template = choose_template(load_templates(dataset / "templates"), None, dataset / "templates")
    blank = (5.0, 5.0, 60.0, 60.0)  # noise in a corner: no meter there
    meter, empty = read_photo(image, template, [first.meters[0].bbox, blank], Counted(answers), pointers=2)
    assert calls == [2]  # one call for the photo's two boxes: no second, timing call
    assert [r.value for _, r in meter.pointers] == pytest.approx([37.5], abs=0.1)  # the NaN-scored one is dropped
    assert not empty.homography.ok and empty.homography.reason and empty.pointers == ()


def test_read_image_cli_writes_json_and_a_drawing_and_refuses_bad_input(dataset, tmp_path, capsys, monkeypatch):
    import benchmark.read_image as read_image

    records, image_dir = load_split(dataset, "test")
    first = records[0]
    photo = image_dir / first.file_name
    answers = {0: [(p.tip, (p.tip[0] - p.tail[0], p.tip[1] - p.tail[1]), 0.9) for p in first.meters[0].pointers]}
    monkeypatch.setattr(read_image, "load_method", lambda *a, **k: FixedPointers(answers))
    box = ",".join(f"{v:.3f}" for v in first.meters[0].bbox)
    out, png = tmp_path / "readings.json", tmp_path / "drawn.png"
    argv = [str(photo), "--templates", str(dataset / "templates"), "--box", box, "--pointers", "2",
            "--json", str(out), "--draw", str(png)]
    assert read_image.main(argv) == 0
    printed = capsys.readouterr().out
    assert "meter 0 [" in printed and "template 'dial-a', homography sift" in printed and "pointer 1: 80.9" in printed
    written = json.loads(out.read_text())
    assert written["template"] == "dial-a" and written["meters"][0]["homography_stage"] == "sift"
    assert [p["value"] for p in written["meters"][0]["pointers"]] == pytest.approx([37.5, 81.0], abs=0.1)
    assert cv2.imread(str(png)).shape == cv2.imread(str(photo)).shape
    before = out.read_bytes()
    monkeypatch.setattr(read_image, "load_method", lambda *a, **k: pytest.fail("the work ran before the checks"))
    assert read_image.main(argv) == 2 and "exists" in capsys.readouterr().err and out.read_bytes() == before
    same = [str(photo), "--templates", str(dataset / "templates"), "--json", str(out), "--draw", str(out), "--force"]
    assert read_image.main(same) == 2 and "both name" in capsys.readouterr().err
    template_file = dataset / "templates" / "via_templates.json"
    kept = template_file.read_bytes()
    assert read_image.main([str(photo), "--templates", str(dataset / "templates"), "--json", str(template_file),
                            "--force"]) == 2
    capsys.readouterr()
    assert template_file.read_bytes() == kept  # an input is never an output, even with --force
    for bad, message in ((["--box", "1,2,3"], "X,Y,W,H"), (["--box", "0,0,-5,5"], "W, H > 0")):
        with pytest.raises(SystemExit):
            read_image.main([str(photo), "--templates", str(dataset / "templates"), *bad])
        assert message in capsys.readouterr().err
    assert read_image.main([str(tmp_path / "none.jpg"), "--templates", str(dataset / "templates")]) == 2
    assert "none.jpg: file missing or not a readable image" in capsys.readouterr().err
    assert read_image.main([str(photo), "--templates", str(dataset / "templates"), "--template", "x"]) == 2
    assert "no template 'x'" in capsys.readouterr().err


@pytest.mark.parametrize("stage, unsure", [("search", True), ("sift-weak", True), ("sift", False), ("ecc", False),
                                           ("sift+ecc", False)])
def test_read_image_says_where_no_keypoint_model_was_sure(stage, unsure):
    """The rotation search and weak models also give views of meters of another type: a reader is told."""
    from benchmark.read_image import UNSURE_VIEW, MeterReading, readings_text
    from benchmark.reading.homography import HomographyResult
    from benchmark.reading.templates import Template

    reading = MeterReading((0.0, 0.0, 50.0, 50.0), 0, HomographyResult(np.eye(3), stage=stage), ())
    text = readings_text([reading], Template("dial-a", Path("dial-a.png"), ()))
    assert f"homography {stage}" in text and (UNSURE_VIEW in text) is unsure
