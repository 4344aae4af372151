"""VIA → COCO conversion and the full build: schema, ids, midpoint, layout, resizing, meta, hash, atomicity."""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from tooling_helpers import VIA2_EXPORT, VIA2_PROJECT, VIA3_PROJECT, write_images

from pointer10k import build as building
from pointer10k import coco, fileio, resize
from pointer10k.groundtruth import ImageRecord, Meter, Pointer, load_coco, load_split, read_json
from pointer10k.protocol import CATEGORY, SPLITS


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    return write_images(tmp_path_factory.mktemp("images"))


@pytest.fixture(scope="module")
def built(images, tmp_path_factory):
    root = tmp_path_factory.mktemp("built") / "R"
    meta = building.build([VIA2_PROJECT], images, root, seed=0, progress=False)
    return root, meta


def _all_records(root):
    return {r.id: (s, r) for s in SPLITS for r in load_split(root, s)[0]}


def test_convert_schema_ids_and_meter_ids(images):
    records, _ = coco.convert([VIA2_PROJECT], images, progress=False)
    d = coco.from_records(records)
    assert d["categories"] == [CATEGORY]
    assert [(im["id"], im["file_name"], im["width"], im["height"]) for im in d["images"]] == [
        (1, "a.jpg", 640, 480), (2, "b.png", 800, 600), (3, "wide.jpg", 2560, 1440)]
    assert [(im["meter_type"], im["hard"], im["source"]) for im in d["images"]] == [
        ("manometer", False, "real"), ("thermometer", True, "online"), ("ammeter", False, "real")]
    assert [(m["id"], m["image_id"], m["bbox"]) for m in d["meters"]] == [
        (1, 1, [40, 50, 240, 220]), (2, 1, [360, 100, 200, 200]), (3, 2, [100, 100, 400, 300]),
        (4, 3, [1000, 300, 800, 800])]
    anns = d["annotations"]
    assert [a["id"] for a in anns] == [1, 2, 3, 4, 5, 6]
    assert [a["meter_id"] for a in anns] == [1, 1, 2, 3, 3, 4]
    for a in anns:
        meter = d["meters"][a["meter_id"] - 1]
        assert a["bbox"] == meter["bbox"] and a["image_id"] == meter["image_id"]
        assert a["area"] == meter["bbox"][2] * meter["bbox"][3]
        assert (a["num_keypoints"], a["iscrowd"], a["category_id"]) == (3, 0, 1)
        assert a["keypoints"][2::3] == [2, 2, 2]
    assert anns[0]["keypoints"] == [100.5, 80.25, 2, 130.25, 125.125, 2, 160, 170, 2]
    # the file reads back through the suite's ground-truth reader
    back = load_coco(d)
    assert back == records


def test_via3_gives_the_same_coco_annotations(images):
    via2 = coco.from_records(coco.convert([VIA2_PROJECT], images, progress=False)[0])
    via3 = coco.from_records(coco.convert([VIA3_PROJECT], images, progress=False)[0])
    assert via3 == via2
    # the plain export lists the images in another order: ids follow file names, not file order
    export = coco.from_records(coco.convert([VIA2_EXPORT], images, progress=False)[0])
    assert export == via2


@settings(max_examples=200, deadline=None)
@given(st.tuples(*[st.floats(-1e4, 1e4, allow_nan=False)] * 4))
def test_midpoint_is_exact(coords):
    tx, ty, ax, ay = coords
    record = ImageRecord(id=1, file_name="x.jpg", width=10, height=10, meters=(
        Meter(id=1, image_id=1, bbox=(0.0, 0.0, 1.0, 1.0), pointers=(Pointer(1, 1, (tx, ty), (ax, ay)),)),))
    kp = coco.from_records([record])["annotations"][0]["keypoints"]
    assert kp[3] == pytest.approx((tx + ax) / 2, abs=1e-9) and kp[4] == pytest.approx((ty + ay) / 2, abs=1e-9)
    assert abs(kp[3] - (kp[0] + kp[6]) / 2) <= 1e-9 and abs(kp[4] - (kp[1] + kp[7]) / 2) <= 1e-9


def test_build_layout_names_and_resizing(built):
    root, meta = built
    for s in SPLITS:
        assert (root / "annotations" / f"ann_{s}.json").is_file()
        assert (root / "images" / s).is_dir()
    records = _all_records(root)
    assert sorted(records) == [1, 2, 3]
    for split_name, r in records.values():
        assert r.file_name == f"{r.id:012d}.jpg"
        path = root / "images" / split_name / r.file_name
        image = cv2.imread(str(path))
        assert (image.shape[1], image.shape[0]) == (r.width, r.height)
        for m in r.meters:
            for p in m.pointers:
                assert p.meter_id == m.id
    _, wide = records[3]
    assert (wide.width, wide.height) == (1280, 720)
    (meter,) = wide.meters
    assert meter.bbox == (500, 150, 400, 400)
    assert [(p.tip, p.tail) for p in meter.pointers] == [((600.25, 200.25), (700, 350))]
    ann = read_json(root / "annotations" / f"ann_{records[3][0]}.json")
    kp = next(a["keypoints"] for a in ann["annotations"] if a["image_id"] == 3)
    assert kp[3:5] == [650.125, 275.125]
    _, b = records[2]
    assert (b.width, b.height) == (800, 600)  # smaller than 1280: untouched (PNG re-encoded as JPEG)
    assert meta["resized_images"] == 1 and meta["reencoded_images"] == 2


def test_small_jpeg_is_copied_and_sources_untouched(built, images):
    root, _ = built
    split_name, _ = _all_records(root)[1]
    assert (root / "images" / split_name / "000000000001.jpg").read_bytes() == (images / "a.jpg").read_bytes()
    assert sorted(p.name for p in images.iterdir()) == sorted(["a.jpg", "b.png", "wide.jpg", "nested.jpg"])


def test_meta_fields_and_content_hash(built, images, tmp_path):
    root, meta = built
    on_disk = read_json(root / "meta.json")
    assert on_disk == meta
    assert meta["sources"]["via"] == [{"path": str(VIA2_PROJECT), "sha256": fileio.sha256_file(VIA2_PROJECT)}]
    assert meta["seed"] == 0 and meta["tool_version"]
    assert sum(c["images"] for c in meta["counts"].values()) == 3
    assert meta["source_files"] == {"1": "a.jpg", "2": "b.png", "3": "wide.jpg"}
    rel = [str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and p.name != "meta.json"]
    assert meta["content_hash"] == fileio.manifest_hash(root, rel)
    again = building.build([VIA2_PROJECT], images, tmp_path / "again", seed=0, progress=False)
    assert again["content_hash"] == meta["content_hash"]


def test_existing_output_refused_without_force_and_replaced_with_it(built, images, tmp_path):
    out = tmp_path / "R"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(fileio.OutputExistsError, match="--force"):
        building.build([VIA2_PROJECT], images, out, progress=False)
    assert (out / "keep.txt").read_text() == "mine"
    building.build([VIA2_PROJECT], images, out, force=True, progress=False)
    assert not (out / "keep.txt").exists() and (out / "meta.json").is_file()


def test_output_holding_the_inputs_is_refused(tmp_path):
    inputs = write_images(tmp_path / "R" / "images")
    with pytest.raises(ValueError, match="contains the input"):
        building.build([VIA2_PROJECT], inputs, tmp_path / "R", force=True, progress=False)
    assert (inputs / "a.jpg").is_file()


def test_failure_mid_build_leaves_no_output(images, tmp_path, monkeypatch):
    calls = []
    real = resize.export_image

    def failing(info, dst, *args):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError("disk full")
        return real(info, dst, *args)

    monkeypatch.setattr(resize, "export_image", failing)
    out = tmp_path / "deep" / "R"
    with pytest.raises(OSError, match="disk full"):
        building.build([VIA2_PROJECT], images, out, progress=False, workers=1)
    assert len(calls) >= 2
    assert not out.exists() and not (tmp_path / "deep").exists()
    assert os.listdir(tmp_path) == []


def test_atomic_write_json_refuses_and_leaves_no_temp(tmp_path):
    path = fileio.atomic_write_json(tmp_path / "a.json", {"x": 1})
    with pytest.raises(fileio.OutputExistsError):
        fileio.atomic_write_json(path, {"x": 2})
    with pytest.raises(ValueError):
        fileio.atomic_write_json(path, {"x": float("nan")}, force=True)
    assert json.loads(path.read_text()) == {"x": 1}
    assert [p.name for p in Path(tmp_path).iterdir()] == ["a.json"]


def test_atomic_outputs_get_the_permissions_open_and_mkdir_would_give(tmp_path):
    old = os.umask(0o022)
    try:
        path = fileio.atomic_write_text(tmp_path / "a.txt", "x")
        with fileio.atomic_output_dir(tmp_path / "out") as tmp:
            (tmp / "f").write_text("y")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o755


def test_an_output_folder_written_meanwhile_by_another_process_is_kept_without_force(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(fileio.OutputRaceError, match="written meanwhile"):
        with fileio.atomic_output_dir(out) as tmp:
            (tmp / "mine.txt").write_text("new")
            out.mkdir()
            (out / "theirs.txt").write_text("other")
    assert [p.name for p in out.iterdir()] == ["theirs.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # the temporary folder is gone
    with fileio.atomic_output_dir(out, force=True) as tmp:
        (tmp / "mine.txt").write_text("new")
    assert [p.name for p in out.iterdir()] == ["mine.txt"]


def test_force_never_replaces_a_file_with_an_output_folder(tmp_path):
    """`--out notes.txt --force` to a command that writes a folder: the file stays, at the start and at the end."""
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    with pytest.raises(fileio.OutputPathError, match="is a file, and this output is a folder"):
        with fileio.atomic_output_dir(notes, force=True):
            pass
    out = tmp_path / "out"
    with pytest.raises(fileio.OutputPathError, match="is a file, and this output is a folder"):
        with fileio.atomic_output_dir(out, force=True) as tmp:
            (tmp / "mine.txt").write_text("new")
            out.write_text("theirs")
    assert notes.read_text() == "mine" and out.read_text() == "theirs"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "out"]
    fileio.check_output_path(notes, force=True)  # a file output may replace a file


def test_force_never_replaces_the_current_folder_or_one_above_it(tmp_path, monkeypatch):
    here = tmp_path / "work" / "here"
    here.mkdir(parents=True)
    (here / "precious.txt").write_text("mine")
    monkeypatch.chdir(here)
    for out in (".", "..", str(here)):
        with pytest.raises(fileio.OutputPathError, match="is the current folder, one above it"):
            fileio.check_output_path(out, force=True)
    assert (here / "precious.txt").read_text() == "mine"
    (here / "old-run").mkdir()
    (here / "old-run" / "metrics.json").write_text("{}")
    fileio.check_output_path("old-run", force=True)  # an earlier output below the current folder: replaceable


def test_an_output_where_no_file_can_be_made_is_refused_before_any_work(tmp_path, monkeypatch):
    """Permission bits pass on /proc and read-only mounts; the check tries to make a folder there."""
    def refuse(*args, **kwargs):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(fileio.tempfile, "mkdtemp", refuse)
    with pytest.raises(fileio.OutputPathError, match=r"out: cannot be created: .* does not take new files \(Read-only"):
        fileio.check_output_path(tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


def test_pycocotools_reads_the_built_annotations(built):
    import contextlib
    import io

    from pycocotools.coco import COCO

    root, _ = built
    total = 0
    for s in SPLITS:
        with contextlib.redirect_stdout(io.StringIO()):
            api = COCO(str(root / "annotations" / f"ann_{s}.json"))
        assert api.getCatIds(catNms=["meter"]) == [1]
        for image_id in api.getImgIds():
            for ann in api.loadAnns(api.getAnnIds(imgIds=[image_id])):
                assert ann["image_id"] == image_id and len(ann["keypoints"]) == 9
                total += 1
    assert total == 6


def test_verify_detects_a_changed_file(images, tmp_path, capsys):
    from pointer10k.cli import main

    root = tmp_path / "R"
    building.build([VIA2_PROJECT], images, root, progress=False)
    assert building.verify(root)[0]
    assert main(["verify", str(root)]) == 0
    victim = next((root / "images").rglob("*.jpg"))
    victim.write_bytes(victim.read_bytes() + b"\0")
    ok, recorded, actual = building.verify(root)
    assert not ok and recorded != actual
    assert main(["verify", str(root)]) == 1
    printed = capsys.readouterr().out
    assert "MISMATCH" in printed and "an annotation file or an image's content changed" in printed
    split = victim.parent.name
    victim.rename(victim.with_name("stray.jpg"))
    assert main(["verify", str(root)]) == 1
    printed = capsys.readouterr().out
    assert f"images/{split}: 1 missing: {victim.name}" in printed
    assert f"images/{split}: 1 not in the annotations: stray.jpg" in printed


def test_thread_map_keeps_order_and_stops_soon_after_a_failure():
    import time

    from pointer10k.parallel import thread_map

    assert thread_map(lambda x: x * x, range(50), 4, "squares", progress=False) == [x * x for x in range(50)]
    calls = []

    def work(x):
        calls.append(x)
        time.sleep(0.01)
        if x == 3:
            raise RuntimeError("boom")
        return x

    with pytest.raises(RuntimeError, match="boom"):
        thread_map(work, range(200), 2, "work", progress=False)
    assert len(calls) < 20
