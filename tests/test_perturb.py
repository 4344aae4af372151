"""Perturbation geometry against hand-computed coordinates, and exported perturbed sets that score
exactly like the in-process `--perturb` run."""

import json

import cv2
import numpy as np
import pytest

from benchmark import perturb
from benchmark.geometry import Perturbation, patch_affine, warp_patch
from benchmark.method import PointerEstimate
from benchmark.metrics.oks import scoring_order
from benchmark.patches import identity_box, meter_patch, to_original, transform_meter
from benchmark.predictions import Prediction
from pointer10k.groundtruth import DatasetError, Meter, Pointer, load_coco, load_split
from runner_tiny import DarkestPixelImageMethod, DarkestPixelMethod, make_dataset

BOX = (100.0, 50.0, 200.0, 100.0)  # centre (200, 100); patch square side 1.25 · 200 = 250 px
METER = Meter(id=7, image_id=3, bbox=BOX, pointers=(Pointer(id=1, meter_id=7, tip=(250.0, 80.0), tail=(190.0, 110.0)),))


def test_tip_under_scale_matches_hand_computation():
    # s = 0.5 at 256 px: k = 0.5 · 256 / 250 = 0.512; tip → 128 + 0.512 · (250 − 200, 80 − 100).
    moved = transform_meter(METER, Perturbation("scale", 0.5).affine(BOX, 256))
    np.testing.assert_allclose(moved.pointers[0].tip, (153.6, 117.76), atol=1e-9)
    # s = 1.5: k = 1.536; the tail (190, 110) → (128 − 15.36, 128 + 15.36).
    moved = transform_meter(METER, Perturbation("scale", 1.5).affine(BOX, 256))
    np.testing.assert_allclose(moved.pointers[0].tail, (112.64, 143.36), atol=1e-9)


def _masked(perturbation):
    """(row, col) of the patch pixels a mask zeroed (the patch reaches above the image, hence the comparison)."""
    image = np.full((300, 400, 3), 200, np.uint8)
    plain = meter_patch(image, 3, METER, 250).pixels
    masked = meter_patch(image, 3, METER, 250, perturbation).pixels
    return np.argwhere((plain[..., 0] > 0) & (masked[..., 0] == 0))


def test_tip_mask_is_centred_on_the_tip_in_patch_pixels():
    # At 250 px, k = 1: the tip lands on (175, 105). mask_tip=5 → side (5·3 + 1) · 250/384 = 10.42 px,
    # so pixel centres i + 0.5 within 5.21 of 175 (cols 170…179) and of 105 (rows 100…109) are zeroed.
    zero = _masked(Perturbation("mask_tip", 5))
    assert zero[:, 0].min() == 100 and zero[:, 0].max() == 109
    assert zero[:, 1].min() == 170 and zero[:, 1].max() == 179
    assert len(zero) == 100


def test_tail_mask_is_centred_on_the_tail():
    # The tail (190, 110) → (115, 135); mask_tail=11 at 384-equivalent: side 34 · 250/384 = 22.14 px.
    zero = _masked(Perturbation("mask_tail", 11))
    centre = zero.mean(axis=0) + 0.5  # (row, col) of the masked block's centre
    np.testing.assert_allclose(centre, (135.0, 115.0), atol=0.51)
    assert zero[:, 1].max() - zero[:, 1].min() + 1 == 22


def test_shrinking_pads_with_zeros_and_enlarging_crops():
    image = np.full((600, 800, 3), 200, np.uint8)
    meter = Meter(id=1, image_id=3, bbox=(300.0, 300.0, 200.0, 100.0))  # even at s = 0.5 the view stays inside
    small = meter_patch(image, 3, meter, 256, Perturbation("scale", 0.5)).pixels
    # Content is the centred square of side 128 (pixels 64…191); the border is zero, not more context.
    assert (small[64:192, 64:192] == 200).all()
    assert (small[:64] == 0).all() and (small[192:] == 0).all() and (small[:, :64] == 0).all()
    large = meter_patch(image, 3, meter, 256, Perturbation("scale", 1.5)).pixels
    assert (large == 200).all()


def test_identity_box_reproduces_the_patch_exactly():
    for size in (96, 250, 256, 384):
        np.testing.assert_array_equal(patch_affine(identity_box(size), size), [[1, 0, 0], [0, 1, 0]])
    rng = np.random.default_rng(0)
    patch = rng.integers(0, 256, (256, 256, 3), dtype=np.uint8)
    np.testing.assert_array_equal(warp_patch(patch, patch_affine(identity_box(256), 256), 256), patch)


def test_back_mapping_inverts_the_patch_affine():
    a = Perturbation("scale", 0.75).affine(BOX, 256)
    tip, tail = np.array([250.0, 80.0]), np.array([190.0, 110.0])
    moved = transform_meter(METER, a).pointers[0]
    est = PointerEstimate(tip=moved.tip, direction=np.subtract(moved.tip, moved.tail), score=0.9)
    (pred,) = to_original([est], a, image_id=3, meter_id=7)
    np.testing.assert_allclose(pred.tip, tip, atol=1e-9)
    np.testing.assert_allclose(pred.direction, tip - tail, atol=1e-9)
    assert (pred.image_id, pred.meter_id, pred.score) == (3, 7, 0.9)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("tiny") / "data", n_images=5)


def test_export_writes_png_patches_with_patch_and_source_ground_truth(tiny, tmp_path):
    out = perturb.export(tiny, "test", "mask_tip=5", tmp_path / "exp", size=96, progress=False)
    records, image_dir = load_split(out, "test")
    source, source_dir = load_split(tiny, "test")
    assert len(records) == sum(len(r.meters) for r in source)
    exported = perturb.load_export(out / "annotations" / "ann_test_pointer.json")
    assert exported.perturbation == Perturbation("mask_tip", 5) and exported.patch_size == 96
    assert exported.source_records == source
    image = cv2.imread(str(source_dir / source[0].file_name))
    for record in records:
        assert record.file_name.endswith(".png") and len(record.meters) == 1
        assert record.meters[0].bbox == identity_box(96)
        origin = exported.origins[record.id]
        src_meter = next(m for r in source if r.id == origin.source_image_id for m in r.meters
                         if m.id == origin.source_meter_id)
        expected = transform_meter(src_meter, origin.affine)
        assert [p.tip for p in record.meters[0].pointers] == pytest.approx([p.tip for p in expected.pointers])
        if origin.source_image_id == source[0].id:
            want = meter_patch(image, source[0].id, src_meter, 96, exported.perturbation).pixels
            np.testing.assert_array_equal(cv2.imread(str(image_dir / record.file_name)), want)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["kind"] == perturb.EXPORT_KIND and meta["perturbation"] == "mask_tip=5"


def test_to_source_maps_patch_predictions_to_source_pixels(tiny, tmp_path):
    out = perturb.export(tiny, "test", "scale=1.25", tmp_path / "exp", size=96, progress=False)
    exported = perturb.load_export(out / "annotations" / "ann_test_pointer.json")
    records, _ = load_split(out, "test")
    preds = [Prediction(r.id, p.tip, p.direction, 1.0, r.meters[0].id) for r in records for p in r.pointers]
    gt, mapped = perturb.to_source(preds, exported)
    truth = {p.id: p for r in gt for p in r.pointers}
    assert len(mapped) == len(truth)
    for pred, rec in zip(mapped, [r for r in records for _ in r.pointers]):
        origin = exported.origins[rec.id]
        assert pred.image_id == origin.source_image_id and pred.meter_id == origin.source_meter_id
    src_tips = sorted(p.tip for p in truth.values())
    np.testing.assert_allclose(sorted(p.tip for p in mapped), src_tips, atol=1e-9)
    # A partial set keeps only the source meters its patches show.
    gt_part, _ = perturb.to_source([], exported, image_ids=[records[0].id])
    assert sum(len(r.meters) for r in gt_part) == 1
    doc = json.loads((out / "annotations" / "ann_test_pointer.json").read_text())
    doc["perturbed_patches"]["patches"][0]["source_meter_id"] = 999
    with pytest.raises(DatasetError, match=r"patches\[0\] .*'source_meter_id' 999 name no meter"):
        perturb.load_export(doc)


def test_export_refuses_existing_output_and_reexport(tiny, tmp_path):
    out = perturb.export(tiny, "test", "scale=0.5", tmp_path / "exp", size=64, progress=False)
    assert perturb.main(["export", "--kind", "scale", "--value", "0.5", "--data", str(tiny),
                         "--out", str(out), "--size", "64", "--quiet"]) == 2
    assert perturb.main(["export", "--kind", "scale", "--value", "0.5", "--data", str(out),
                         "--out", str(tmp_path / "again"), "--size", "64", "--quiet"]) == 2
    assert not (tmp_path / "again").exists()


@pytest.mark.parametrize("argv, words", [
    (["--kind", "scale"], "--value is required"),
    (["--kind", "none", "--value", "2"], "meaningless with --kind none"),
])
def test_export_value_must_go_with_its_kind(argv, words, tiny, tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        perturb.main(["export", *argv, "--data", str(tiny), "--out", str(tmp_path / "x")])
    assert stop.value.code == 2 and words in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_exported_set_scores_like_the_in_process_perturbed_run(tiny, tmp_path):
    from benchmark.runner import run

    for label in ("scale=0.75", "mask_tail=11"):
        inproc = run(DarkestPixelMethod(96), tiny, "test", perturb=label, out=tmp_path / f"in-{label}", progress=False)
        exp = perturb.export(tiny, "test", label, tmp_path / f"exp-{label}", size=96, progress=False)
        on_export = run(DarkestPixelMethod(96), exp, "test", out=tmp_path / f"ex-{label}", progress=False)
        assert on_export.metrics == inproc.metrics
        from benchmark import score

        assert score.main(["--pred", str(tmp_path / f"ex-{label}" / "predictions.json"), "--data", str(exp),
                           "--split", "test", "--out", str(tmp_path / f"score-{label}.json")]) == 0
        assert json.loads((tmp_path / f"score-{label}.json").read_text()) == inproc.metrics


def test_image_methods_score_alike_in_process_and_on_an_exported_set(tiny, tmp_path):
    from benchmark.runner import run

    inproc = run(DarkestPixelImageMethod(), tiny, "test", perturb="mask_tip=9", write=False, progress=False)
    exp = perturb.export(tiny, "test", "mask_tip=9", tmp_path / "exp", progress=False)  # default size 256
    on_export = run(DarkestPixelImageMethod(), exp, "test", write=False, progress=False)
    assert on_export.metrics == inproc.metrics and inproc.metrics["n_predictions"] > 0


def test_the_source_block_keeps_the_order_that_breaks_exact_ties():
    """An exported set's source ground truth lists each image's pointers in the order of the original file,
    even where two meters' pointers interleave there, so that the scorer breaks exact ties as in-process."""
    boxes = {1: [0, 0, 100, 100], 2: [200, 0, 100, 100]}
    file = {"images": [{"id": 1, "width": 400, "height": 400}],
            "meters": [{"id": k, "image_id": 1, "bbox": b} for k, b in boxes.items()],
            "annotations": [{"id": k, "image_id": 1, "meter_id": meter, "bbox": boxes[meter],
                             "keypoints": [250, 40 + k, 2, 250, 70, 2, 250, 80, 2]}
                            for k, meter in ((9, 2), (4, 1), (7, 2))]}
    records = load_coco(file)
    again = load_coco(perturb.records_to_coco(records))
    assert [p.id for _, p in scoring_order(again[0])] == [p.id for _, p in scoring_order(records[0])] == [9, 4, 7]
