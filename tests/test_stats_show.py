"""`stats` and `show`: numbers that match the built fixture dataset, and ground truth drawn where it is."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from tooling_helpers import VIA2_PROJECT, write_images

from pointer10k import build as building
from pointer10k import show, stats
from pointer10k.cli import main
from pointer10k.groundtruth import Meter, Pointer, load_split
from pointer10k.protocol import SPLITS


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    images = write_images(tmp_path_factory.mktemp("images"))
    out = tmp_path_factory.mktemp("built") / "R"
    building.build([VIA2_PROJECT], images, out, seed=0, progress=False)
    return out


def test_stats_count_what_was_built(root):
    s = stats.dataset_stats(root)
    assert set(s) == {*SPLITS, "all"}
    total = s["all"]
    assert (total["images"], total["meters"], total["pointers"]) == (3, 4, 6)
    assert total["pointers_per_meter"] == {"0": 0, "1": 2, "2": 2, "3": 0, "4+": 0}
    assert total["multi_pointer_meters"] == 0.5 and total["multi_meter_images"] == pytest.approx(1 / 3)
    assert total["types"] == {"ammeter": 1, "manometer": 1, "thermometer": 1}
    assert total["image_width"] == {"min": 640.0, "median": 800.0, "max": 1280.0}  # the 2560 px image is 1280 now
    assert sum(total["meter_area_ranges"].values()) == 4
    assert total["meter_side_histogram"]["192-256"] == 2 and sum(total["meter_side_histogram"].values()) == 4
    assert total["image_width_histogram"]["1280+"] == 1
    for split in SPLITS:
        records, _ = load_split(root, split)
        assert s[split]["images"] == len(records)
        assert s[split]["hard_images"] == sum(r.hard for r in records)
    table = stats.stats_table(s)
    assert list(table.columns) == [*SPLITS, "all"] and table.loc["pointers", "all"] == 6


def test_stats_cli_table_and_json(root, capsys):
    assert main(["stats", str(root), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["all"]["pointers"] == 6
    assert main(["stats", str(root)]) == 0
    assert "pointers / image" in capsys.readouterr().out


def test_stats_of_a_folder_without_annotations_is_an_error(tmp_path, capsys):
    assert main(["stats", str(tmp_path)]) == 2
    assert "no annotation files" in capsys.readouterr().err


def test_draw_ground_truth_marks_box_arrow_and_tip():
    image = np.zeros((200, 300, 3), np.uint8)
    meter = Meter(id=1, image_id=1, bbox=(20.0, 30.0, 200.0, 150.0),
                  pointers=(Pointer(1, 1, tip=(180.5, 60.5), tail=(60.5, 150.5)),))
    out = show.draw_ground_truth(image, [meter], thickness=1)
    assert image.max() == 0  # the input is not modified
    assert tuple(out[60, 180]) == show.TIP_COLOR
    assert tuple(out[105, 120]) != (0, 0, 0)  # on the tail → tip segment
    for y, x in ((100, 20), (30, 100)):  # the box edges pass through these pixel centres (anti-aliased)
        assert np.abs(out[y, x].astype(int) - show.BOX_COLOR).max() < 30
    assert out[5:25, 5:15].max() == 0


def test_show_writes_a_contact_sheet_and_refuses_to_overwrite(root, tmp_path, capsys):
    out = tmp_path / "grid.png"
    assert main(["show", str(root), "--split", "train", "--n", "16", "--cell", "200", "--out", str(out)]) == 0
    sheet = cv2.imread(str(out))
    n = len(load_split(root, "train")[0])
    assert sheet.shape[1] % 200 == 0 and sheet.shape[0] * sheet.shape[1] >= n * 200 * 200
    assert (sheet == show.TIP_COLOR).all(axis=2).any()
    assert main(["show", str(root), "--split", "train", "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err


def test_show_plain_draws_no_labels_and_keeps_the_images_pixels(root, tmp_path):
    records, image_dir = load_split(root, "train")
    labelled = show.contact_sheet(records[:1], image_dir, cell=200)
    plain = show.contact_sheet(records[:1], image_dir, cell=200, labels=False)
    image = cv2.imread(str(image_dir / records[0].file_name))
    k = 200 / max(image.shape[:2])
    w, h = max(1, round(image.shape[1] * k)), max(1, round(image.shape[0] * k))
    x, y = (200 - w) // 2, (200 - h) // 2
    np.testing.assert_array_equal(plain[y:y + h, x:x + w][:200 - show.CAPTION_HEIGHT - y],
                                  cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)[:200 - show.CAPTION_HEIGHT - y])
    assert (labelled == show.TIP_COLOR).all(axis=2).any() and not np.array_equal(labelled, plain)
    out = tmp_path / "plain.png"
    assert main(["show", str(root), "--split", "train", "--n", "2", "--plain", "--out", str(out)]) == 0
    assert cv2.imread(str(out)).shape[0] > 0


def test_show_never_writes_into_the_dataset_it_reads(root, capsys):
    image = next((root / "images" / "train_pointer").iterdir())
    before = image.read_bytes()
    assert main(["show", str(root), "--split", "train", "--out", str(image), "--force"]) == 2
    assert "lies inside the input folder" in capsys.readouterr().err
    assert image.read_bytes() == before


def test_sample_is_deterministic_and_sorted(root):
    records, _ = load_split(root, "train")
    many = records * 10
    a, b = show.sample(many, 5, seed=1), show.sample(many, 5, seed=1)
    assert a == b and len(a) == 5


def test_show_writes_jpeg_by_extension_and_refuses_unknown_formats(root, tmp_path, capsys):
    out = tmp_path / "grid.jpg"
    assert main(["show", str(root), "--split", "train", "--n", "4", "--cell", "120", "--out", str(out)]) == 0
    assert out.read_bytes()[:2] == b"\xff\xd8"  # a JPEG, not a PNG under a .jpg name
    assert main(["show", str(root), "--split", "train", "--out", str(tmp_path / "grid.gif")]) == 2
    assert "PNG or JPEG" in capsys.readouterr().err and not (tmp_path / "grid.gif").exists()


def test_show_ids_draws_those_images_in_that_order_and_names_an_id_it_lacks(root, tmp_path, capsys):
    everything = [r for split in SPLITS for r in load_split(root, split)[0]]
    assert len(everything) >= 2
    ids = [everything[-1].id, everything[0].id]
    assert [r.id for r in show.pick(everything, ids, "all")] == ids
    records, image_dir = load_split(root, "train")
    out = tmp_path / "one.png"
    assert main(["show", str(root), "--split", "train", "--ids", str(records[0].id), "--cell", "100",
                 "--out", str(out)]) == 0
    assert "1 images of train" in capsys.readouterr().out
    np.testing.assert_array_equal(cv2.imread(str(out)), show.contact_sheet(records[:1], image_dir, cell=100))
    absent = max(r.id for r in everything) + 1000
    assert main(["show", str(root), "--split", "train", "--ids", f"{records[0].id},{absent}",
                 "--out", str(tmp_path / "bad.png")]) == 2
    err = capsys.readouterr().err
    assert f"no image with id {absent}" in err and not (tmp_path / "bad.png").exists()
    with pytest.raises(SystemExit):
        main(["show", str(root), "--ids", "3,3", "--out", str(tmp_path / "twice.png")])
    assert "twice" in capsys.readouterr().err
