"""Scores per subset (`benchmark.breakdown`, `benchmark.score --by`): each row is `evaluate` on that subset alone."""

import json

import numpy as np
import pytest

from benchmark.breakdown import breakdown, breakdown_table, meter_family
from benchmark.metrics import evaluate
from benchmark.predictions import Prediction
from benchmark.score import main
from pointer10k.groundtruth import ImageRecord, Meter, Pointer


def _images():
    """Four one-meter images of three types (one hard), one pointer each."""
    out = []
    for image_id, meter_type, hard in ((1, "synth-water-003", True), (2, "synth-water-017", False),
                                       (3, "synth-round-001", False), (4, None, False)):
        pointer = Pointer(image_id, image_id, (60.0, 40.0), (50.0, 60.0))
        meter = Meter(image_id, image_id, (10.0, 10.0, 80.0, 80.0), (pointer,))
        out.append(ImageRecord(image_id, f"{image_id}.jpg", 100, 100, (meter,), meter_type=meter_type, hard=hard))
    return out


def _predictions():
    """Image 1 exact, image 2 direction 90° off, image 3 tip far off, image 4 missed."""
    return [Prediction(1, (60.0, 40.0), (10.0, -20.0), 0.9), Prediction(2, (60.0, 40.0), (20.0, 10.0), 0.8),
            Prediction(3, (20.0, 80.0), (10.0, -20.0), 0.7)]


def test_meter_family_drops_the_type_number():
    assert meter_family("synth-water-040") == "synth-water"
    assert meter_family("YB-150") == "YB"
    assert meter_family("SF6 relay") == "SF6 relay"
    assert meter_family(None) == "(untyped)"


@pytest.mark.parametrize("by, names", [("hard", ["hard", "regular"]),
                                       ("family", ["(untyped)", "synth-round", "synth-water"]),
                                       ("meter_type", ["(untyped)", "synth-round-001", "synth-water-003",
                                                       "synth-water-017"])])
def test_each_row_is_evaluate_on_that_subset_alone(by, names):
    images, preds = _images(), _predictions()
    df = breakdown(images, preds, by)
    assert list(df.index) == [*names, "all"]
    whole = evaluate(images, preds)
    assert df.loc["all", "AP_kp"] == whole["oks"]["AP"] and df.loc["all", "AP_vd"] == whole["vds"]["AP"]
    assert df["images"].sum() == 2 * len(images)
    if by == "family":
        water = [im for im in images if im.meter_type and "water" in im.meter_type]
        sub = evaluate(water, [p for p in preds if p.image_id in {1, 2}])
        assert df.loc["synth-water", "AP_vd"] == sub["vds"]["AP"]
        assert df.loc["synth-water", "AP_kp"] == pytest.approx(1.0)
        assert df.loc["synth-water", "AP_vd"] < 0.6  # image 2's direction is 90° off
        assert df.loc["synth-round", "AP_kp"] == 0.0
        assert np.isnan(df.loc["(untyped)", "angle_median_deg"])  # nothing matched there


def test_unknown_grouping_is_refused():
    with pytest.raises(ValueError, match="unknown grouping 'colour'"):
        breakdown(_images(), _predictions(), "colour")


def test_tables_format_counts_as_integers():
    df = breakdown(_images(), _predictions(), "hard")
    text = breakdown_table(df)
    assert "hard" in text and "regular" in text and "1.000" in text
    markdown = breakdown_table(df, "markdown")
    assert markdown.splitlines()[0].startswith("| hard | images | pointers | AP_kp")
    assert "| all | 4 | 4 |" in markdown
    assert breakdown_table(df, "csv").splitlines()[0] == \
        "hard,images,pointers,AP_kp,AP_vd,AP_vec,recall_oks50,angle_median_deg"


def test_score_cli_prints_the_breakdown(tmp_path, capsys):
    ann = {"images": [{"id": 1, "file_name": "000000000001.jpg", "width": 100, "height": 100,
                       "meter_type": "synth-water-003", "hard": True},
                      {"id": 2, "file_name": "000000000002.jpg", "width": 100, "height": 100,
                       "meter_type": "synth-round-001", "hard": False}],
           "annotations": [{"id": i, "image_id": i, "category_id": 1, "bbox": [10, 10, 80, 80], "area": 6400,
                            "iscrowd": 0, "num_keypoints": 3, "keypoints": [60, 40, 2, 55, 50, 2, 50, 60, 2]}
                           for i in (1, 2)],
           "categories": [{"id": 1, "name": "meter", "keypoints": ["tip", "mid", "tail"], "skeleton": [[1, 2], [2, 3]]}]}
    gt = tmp_path / "ann.json"
    gt.write_text(json.dumps(ann))
    pred = tmp_path / "pred.json"
    pred.write_text(json.dumps([{"image_id": 1, "tip": [60, 40], "direction": [10, -20], "score": 0.9}]))
    assert main(["--pred", str(pred), "--gt", str(gt), "--by", "family"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith("synth-")}
    assert rows["synth-water"][3] == "1.000" and rows["synth-round"][3] == "0.000"
