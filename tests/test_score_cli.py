"""`python -m benchmark.score`: Table I on stdout, metrics.json on disk, exit 2 with a named record on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from benchmark.metrics import evaluate
from benchmark.predictions import Prediction
from benchmark.score import main
from pointer10k import coco
from pointer10k.groundtruth import ImageRecord, Meter, Pointer
from pointer10k.protocol import STAT_KEYS

METRICS_KEYS = {"oks", "vds", "vector", "errors", "n_images", "n_pointers", "n_predictions", "protocol"}
ERROR_KEYS = {"tip_px_median", "tip_rel_median", "angle_deg_median", "angle_within_5deg", "angle_within_10deg",
              "recall_oks50", "tip_px_mean", "tip_rel_mean"}


def coco_file(path):
    """Two images, three pointers; the second image without extension keys (public Pointer-10K style)."""
    def ann(ann_id, image_id, tip, tail, bbox, **extra):
        mid = [(tip[0] + tail[0]) / 2, (tip[1] + tail[1]) / 2]
        return {"id": ann_id, "image_id": image_id, "category_id": 1, "bbox": bbox, "area": bbox[2] * bbox[3],
                "iscrowd": 0, "num_keypoints": 3, "keypoints": [*tip, 2, *mid, 2, *tail, 2], **extra}
    coco = {"images": [{"id": 1, "file_name": "000000000001.jpg", "width": 300, "height": 200},
                       {"id": 2, "file_name": "000000000002.jpg", "width": 300, "height": 200}],
            "annotations": [ann(1, 1, [40, 30], [50, 60], [10, 10, 80, 80], meter_id=1),
                            ann(2, 1, [70, 50], [50, 60], [10, 10, 80, 80], meter_id=1),
                            ann(3, 2, [200, 40], [150, 100], [100, 20, 150, 150])],
            "meters": [{"id": 1, "image_id": 1, "bbox": [10, 10, 80, 80]}],
            "categories": [{"id": 1, "name": "meter", "keypoints": ["tip", "mid", "tail"],
                            "skeleton": [[1, 2], [2, 3]]}]}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(coco))
    return path


PERFECT = [{"image_id": 1, "tip": [40, 30], "tail": [50, 60], "score": 0.9},
           {"image_id": 1, "tip": [70, 50], "direction": [20, -10], "score": 0.8},
           {"image_id": 2, "tip": [200, 40], "tail": [150, 100], "score": 0.7}]


def write(path, doc):
    path.write_text(json.dumps(doc))
    return path


def test_scores_a_file_against_a_dataset_split(tmp_path, capsys):
    coco_file(tmp_path / "data" / "annotations" / "ann_test_pointer.json")
    pred = write(tmp_path / "pred.json", {"format": "pointer10k-predictions", "version": 1, "method": "oracle",
                                          "split": "test_pointer", "predictions": PERFECT})
    out = tmp_path / "metrics.json"
    assert main(["--pred", str(pred), "--data", str(tmp_path / "data"), "--split", "test", "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].split() == list(STAT_KEYS)
    assert [line.split()[0] for line in printed[1:4]] == ["OKS", "VDS", "Vector"]
    assert printed[1].split()[1:] == ["1.000"] * 10
    assert printed[4].startswith("matched at OKS >= 0.5: tip error median 0.00 px (0.0% of sqrt(area))")
    assert printed[4].endswith("within 5 deg 100.0%, within 10 deg 100.0%; recall 1.000")
    metrics = json.loads(out.read_text())
    assert set(metrics) == METRICS_KEYS and set(metrics["errors"]) == ERROR_KEYS
    assert all(set(metrics[k]) == set(STAT_KEYS) for k in ("oks", "vds", "vector"))
    assert (metrics["n_images"], metrics["n_pointers"], metrics["n_predictions"]) == (2, 3, 3)
    assert metrics["protocol"] == "pointer10k-v1" and metrics["vector"]["AP"] == 1.0


def test_out_may_be_neither_a_folder_nor_a_file_of_the_dataset(tmp_path, capsys):
    ann = coco_file(tmp_path / "data" / "annotations" / "ann_test_pointer.json")
    other = tmp_path / "data" / "annotations" / "ann_train_pointer.json"
    other.write_bytes(ann.read_bytes())
    pred = write(tmp_path / "pred.json", PERFECT)
    folder = tmp_path / "empty"
    folder.mkdir()
    args = ["--pred", str(pred), "--data", str(tmp_path / "data"), "--split", "test"]
    assert main([*args, "--out", str(folder)]) == 2  # refused outputs exit 2, as input errors do
    assert "is a folder" in capsys.readouterr().err
    assert main([*args, "--out", str(other), "--force"]) == 2
    assert "lies inside the input folder" in capsys.readouterr().err
    assert other.read_bytes() == ann.read_bytes() and folder.is_dir()
    gt = ["--pred", str(pred), "--gt", str(ann)]  # --gt on a dataset's annotation file guards the dataset too
    assert main([*gt, "--out", str(tmp_path / "data" / "annotations" / "metrics.json")]) == 2
    assert "lies inside the input folder" in capsys.readouterr().err
    assert sorted(p.name for p in ann.parent.iterdir()) == ["ann_test_pointer.json", "ann_train_pointer.json"]
    assert main([*gt, "--out", str(tmp_path / "metrics.json")]) == 0


def test_gt_file_markdown_and_output_protection(tmp_path, capsys):
    gt = coco_file(tmp_path / "ann.json")
    pred = write(tmp_path / "pred.json", [{**PERFECT[0], "tail": [30, 0]}] + PERFECT[1:])
    out = tmp_path / "metrics.json"
    assert main(["--pred", str(pred), "--gt", str(gt), "--out", str(out), "--format", "markdown"]) == 0
    assert capsys.readouterr().out.startswith("| metric | AP | AP50 |")
    first = out.read_text()
    assert main(["--pred", str(pred), "--gt", str(gt), "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err and out.read_text() == first
    assert main(["--pred", str(write(pred, PERFECT)), "--gt", str(gt), "--out", str(out), "--force"]) == 0
    assert json.loads(out.read_text())["vds"]["AP"] == 1.0 != json.loads(first)["vds"]["AP"]


@pytest.mark.parametrize("record, words", [
    ({"image_id": 5, "tip": [1, 2], "direction": [1, 0], "score": 0.5}, "field 'image_id'"),
    ({"image_id": 1, "tip": [1, 2], "direction": [0, 0], "score": 0.5}, "field 'direction'"),
    ({"image_id": 1, "tip": [1, 2], "direction": [1, 0]}, "missing field 'score'"),
    ({"image_id": 1, "tip": [1, 2, 3], "direction": [1, 0], "score": 0.5}, "field 'tip'"),
])
def test_invalid_input_exits_2_naming_the_record(tmp_path, capsys, record, words):
    gt = coco_file(tmp_path / "ann.json")
    pred = write(tmp_path / "pred.json", PERFECT + [record])
    out = tmp_path / "metrics.json"
    assert main(["--pred", str(pred), "--gt", str(gt), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"record #3 (image_id {record['image_id']})" in err and words in err
    assert not out.exists()


def test_nan_literal_and_bad_ground_truth_exit_2(tmp_path, capsys):
    gt = coco_file(tmp_path / "ann.json")
    pred = tmp_path / "pred.json"
    pred.write_text('[{"image_id": 2, "tip": [1, 2], "direction": [Infinity, 0], "score": 0.5}]')
    assert main(["--pred", str(pred), "--gt", str(gt)]) == 2
    assert "record #0 (image_id 2): field 'direction'" in capsys.readouterr().err
    assert main(["--pred", str(write(pred, PERFECT)), "--gt", str(tmp_path / "none.json")]) == 2
    assert "none.json: file not found" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main(["--pred", str(pred), "--data", str(tmp_path), "--split", "dev"])
    assert exit_.value.code == 2 and "unknown split 'dev'" in capsys.readouterr().err
    gt.write_text(json.dumps({"images": [{"id": 1}], "annotations": []}))  # no width/height
    assert main(["--pred", str(pred), "--gt", str(gt)]) == 2
    assert f"{gt}: image 1: field 'width' must be an integer" in capsys.readouterr().err
    gt.write_text(json.dumps({"images": [{"id": 1, "width": 9, "height": 9}]}))  # no annotations at all
    assert main(["--pred", str(pred), "--gt", str(gt)]) == 2
    assert f"{gt}: not a COCO annotation file: no 'annotations' list" in capsys.readouterr().err


def test_split_mismatch_is_warned(tmp_path, caplog):
    coco_file(tmp_path / "data" / "annotations" / "ann_val_pointer.json")
    pred = write(tmp_path / "pred.json", {"format": "pointer10k-predictions", "version": 1, "split": "test",
                                          "predictions": PERFECT})
    assert main(["--pred", str(pred), "--data", str(tmp_path / "data"), "--split", "val"]) == 0
    assert "made for test_pointer but is scored against val_pointer" in caplog.text


def test_metrics_json_equals_evaluate_of_the_same_data(tmp_path):
    """Through files and JSON floats, nothing changes: the CLI's numbers are evaluate()'s, unrounded."""
    rng = np.random.default_rng(0)
    images, records = [], []
    for image_id in range(1, 41):
        side = float(rng.uniform(20, 200))
        tips = rng.uniform(0, side, (int(rng.integers(0, 4)), 2))
        pointers = tuple(Pointer(image_id * 10 + k, image_id, tuple(t), tuple(t - rng.uniform(-9, 9, 2)))
                         for k, t in enumerate(tips))
        images.append(ImageRecord(image_id, f"{image_id:012d}.jpg", 256, 256,
                                  (Meter(image_id, image_id, (0.0, 0.0, side, side), pointers),)))
        for _ in range(int(rng.integers(0, 6))):
            records.append({"image_id": image_id, "tip": rng.uniform(0, side, 2).tolist(),
                            "direction": rng.normal(size=2).tolist(), "score": float(rng.uniform())})
    gt = coco.write(coco.from_records(images), tmp_path / "ann.json")
    pred = write(tmp_path / "pred.json", records)
    assert main(["--pred", str(pred), "--gt", str(gt), "--out", str(tmp_path / "m.json")]) == 0
    in_memory = [Prediction(r["image_id"], tuple(r["tip"]), tuple(r["direction"]), r["score"]) for r in records]
    expected = evaluate(images, in_memory)
    assert json.loads((tmp_path / "m.json").read_text()) == expected


def test_module_runs_with_help():
    done = subprocess.run([sys.executable, "-m", "benchmark.score", "--help"], capture_output=True, text=True)
    assert done.returncode == 0 and "--pred" in done.stdout and "--gt" in done.stdout


def test_closed_stdout_still_writes_metrics_quietly(tmp_path):
    """`python -m benchmark.score … | head`: metrics.json is written and no traceback is printed."""
    gt = coco_file(tmp_path / "ann.json")
    pred = write(tmp_path / "pred.json", PERFECT)
    out = tmp_path / "m.json"
    command = f"{sys.executable} -m benchmark.score --pred {pred} --gt {gt} --out {out} | true"
    done = subprocess.run(["bash", "-o", "pipefail", "-c", command], capture_output=True, text=True)
    assert "Traceback" not in done.stderr and done.returncode == 0
    assert json.loads(out.read_text())["oks"]["AP"] == 1.0
