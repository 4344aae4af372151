"""Leaderboard: submit → entry → build round trip, refusals with clear messages, and the rendered tables."""

from __future__ import annotations

import json
import math
import re

import cv2
import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from benchmark.geometry import paper_perturbations
from benchmark.predictions import PredictionError
from leaderboard import build as lb_build
from leaderboard import submit as lb_submit
from leaderboard.entry import ENTRY_FORMAT, ENTRY_VERSION, EntryError, load_entries, slugify, validate_entry
from leaderboard.render import GENERATED_MARKER, boards, render_html, render_markdown
from pointer10k import fileio
from pointer10k.build import CONTENT_HASH_METHOD
from pointer10k.fileio import manifest_hash
from pointer10k.protocol import CATEGORY, PROTOCOL_VERSION, SPLITS, STAT_KEYS


def _stats(ap: float) -> dict[str, float]:
    return {k: ap for k in STAT_KEYS}


def _entry(name: str, ap_vec: float, ap_kp: float, dataset: str = "synth", content_hash: str = "ab" * 32,
           split: str = "test_pointer", **extra) -> dict:
    """A well-formed entry with chosen headline numbers (the scorer is exercised by the submit tests)."""
    entry = {
        "format": ENTRY_FORMAT, "version": ENTRY_VERSION, "name": name, "slug": slugify(name), "method": "m",
        "split": split, "dataset": {"name": dataset, "source": None, "content_hash": content_hash},
        "protocol": PROTOCOL_VERSION,
        "metrics": {"oks": _stats(ap_kp), "vds": _stats(0.5), "vector": _stats(ap_vec),
                    "errors": {"angle_deg_median": 2.5, "angle_within_5deg": 0.8, "tip_px_median": 1.5},
                    "n_images": 3, "n_pointers": 4, "n_predictions": 4},
        "timing": None, "curves": None, "date": "2026-12-12", "url": None, "notes": None,
    }
    entry.update(extra)
    return validate_entry(entry)


def _write_entries(folder, entries) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for e in entries:
        (folder / f"{e['slug']}.json").write_text(json.dumps(e), encoding="utf-8")


# ------------------------------------------------------------------ names and entry files


@pytest.mark.parametrize("name, slug", [("VDN R18 256", "vdn-r18-256"), ("Hough (baseline)", "hough-baseline"),
                                        ("Zeiger-Erkennung ü", "zeiger-erkennung-u"), ("..a..", "a")])
def test_slugify_keeps_letters_digits_and_dashes(name, slug):
    assert slugify(name) == slug


@pytest.mark.parametrize("name", ["../../etc/passwd", "a/b", "a\\b", "..", "   ", "", "x\ny", "a" * 81,
                                  "Hough \u202egnp.exe", "Ho\u200bugh"])
def test_slugify_refuses_paths_and_empty_names(name):
    with pytest.raises(EntryError, match="entry name"):
        slugify(name)


@given(st.text(max_size=90))
def test_slugify_gives_a_plain_file_stem_or_refuses(name):
    try:
        slug = slugify(name)
    except EntryError:
        return
    assert re.fullmatch(r"[a-z0-9]+(-[a-z0-9]+)*", slug) and "/" not in name and "\\" not in name


def test_entry_validation_names_the_field():
    entry = _entry("A", 0.5, 0.6)
    bad = {**entry, "metrics": {**entry["metrics"], "vector": {**entry["metrics"]["vector"], "AP": "high"}}}
    with pytest.raises(EntryError, match="metrics/vector/AP"):
        validate_entry(bad, "x.json")
    with pytest.raises(EntryError, match="url"):
        validate_entry({**entry, "url": "javascript:alert(1)"})
    nan = {**entry, "metrics": {**entry["metrics"], "oks": {**entry["metrics"]["oks"], "AR": math.nan}}}
    with pytest.raises(EntryError, match="metrics/oks/AR.*finite"):
        validate_entry(nan)
    with pytest.raises(EntryError, match="slug"):
        validate_entry({**entry, "slug": "other"})
    with pytest.raises(EntryError, match="timing/patches_per_s: must be a positive number"):
        validate_entry({**entry, "timing": {"patches_per_s": "fast"}})


def test_an_entrys_readings_are_shares_the_reading_benchmark_can_make():
    reading = {"n_pointers": 4, "within_pct": {"0.5": 0.25, "1": 0.5, "3": 0.75, "5": 0.75}, "failure_rate": 0.25,
               "median_abs_error_pct": 0.4, "interpolation": "chord", "inputs_hash": "cd" * 32,
               "by_meter_size": {"< 100 px": {"n_pointers": 1, "within_pct": {"0.5": 0, "1": 0, "3": 0, "5": 0},
                                              "failure_rate": 1.0}}}
    entry = _entry("A", 0.5, 0.6, reading=reading)
    assert boards([entry])[0].table().loc[0, "read5"] == 75.0
    assert validate_entry({**entry, "reading": {**reading, "by_pointer_kind": {"role": {
        "main": {"n_pointers": 4, "within_pct": reading["within_pct"], "failure_rate": 0.25}}}}})
    assert boards([_entry("B", 0.5, 0.6)])[0].table()["read5"].isna().all()  # not read: – on the board
    empty = {**reading, "n_pointers": 0, "within_pct": dict.fromkeys(reading["within_pct"]), "failure_rate": None,
             "median_abs_error_pct": None, "by_meter_size": {}}
    assert validate_entry({**entry, "reading": empty})  # a split without labelled pointers, as read_split gives it
    for field, bad, message in (
            ("within_pct", {**reading["within_pct"], "5": 1.5}, "reading/within_pct/5"),
            ("within_pct", {"5": 0.75}, "reading/within_pct"),
            ("within_pct", {"0.5": 0.9, "1": 0.5, "3": 0.75, "5": 0.75}, "shares fall as the tolerance grows"),
            ("within_pct", {"0.5": 0.25, "1": 0.5, "3": 0.75, "5": 0.9}, "no room for the failure rate"),
            ("failure_rate", -0.1, "reading/failure_rate"),
            ("failure_rate", None, "a share is missing"),
            ("median_abs_error_pct", math.inf, "reading/median_abs_error_pct.*finite"),
            ("failures", {"no_pointer": -5}, "reading/failures/no_pointer"),
            ("interpolation", "arc", "reading/interpolation"),
            ("inputs_hash", "x", "reading/inputs_hash"),
            ("by_meter_size", {"huge": reading["by_meter_size"]["< 100 px"]}, "reading/by_meter_size"),
            ("by_meter_size", {"< 100 px": {"n_pointers": 1, "within_pct": dict.fromkeys(reading["within_pct"], 1),
                                            "failure_rate": 1.0}},
             "by_meter_size/< 100 px/within_pct/5.*no room"),
            ("by_pointer_kind", {"colour": {"red": reading["by_meter_size"]["< 100 px"]}}, "reading/by_pointer_kind"),
            ("by_pointer_kind", {"role": {"drag": {"n_pointers": 2, "within_pct": {"0.5": 0.5, "1": 0, "3": 0, "5": 0},
                                                   "failure_rate": 0.5}}},
             "by_pointer_kind/role/drag/within_pct: shares fall")):
        with pytest.raises(EntryError, match=message):
            validate_entry({**entry, "reading": {**reading, field: bad}}, "x.json")
    with pytest.raises(EntryError, match="shares given for no pointers"):
        validate_entry({**entry, "reading": {**empty, "within_pct": reading["within_pct"]}}, "x.json")


def test_load_entries_refuses_a_file_not_named_after_its_slug(tmp_path):
    entry = _entry("Real name", 0.5, 0.5)
    (tmp_path / "fake-name.json").write_text(json.dumps(entry), encoding="utf-8")
    with pytest.raises(EntryError, match="fake-name.json: file name does not match"):
        load_entries(tmp_path)


# ------------------------------------------------------------------ rendering


def test_boards_group_by_dataset_and_split_and_rank_by_ap_vec_then_ap_kp():
    entries = [_entry("low", 0.2, 0.9), _entry("tie-b", 0.6, 0.5), _entry("tie-a", 0.6, 0.7),
               _entry("other split", 0.9, 0.9, split="val_pointer"),
               _entry("other data", 0.9, 0.9, dataset="pointer-10k", content_hash="cd" * 32)]
    found = boards(entries)
    assert [(b.dataset, b.split) for b in found] == [("pointer-10k", "test_pointer"), ("synth", "test_pointer"),
                                                     ("synth", "val_pointer")]
    test_board = found[1]
    assert [e["name"] for e in test_board.entries] == ["tie-a", "tie-b", "low"]
    assert list(test_board.table()["rank"]) == [1, 2, 3]


def test_markdown_has_one_ranked_table_per_board_with_escaped_names():
    entries = [_entry("plain ``x``", 0.4, 0.5), _entry("pipe | *star* <b>", 0.7, 0.5, url="https://example.org/x"),
               _entry("see www.evil.example ~~s~~", 0.1, 0.5)]
    text = render_markdown(entries)
    assert text.count("| # | Entry | Method | AP^vec | AP^kp | AP^vd |") == 1
    rows = [line for line in text.splitlines() if line[:4] in ("| 1 ", "| 2 ", "| 3 ")]
    assert rows[0].startswith("| 1 | [` pipe \\| *star* <b> `](https://example.org/x) | ` m ` | 0.700 | 0.500 |")
    assert rows[1].startswith("| 2 | ``` plain ``x`` ``` | ` m ` | 0.400 | 0.500 |")
    assert rows[2].startswith("| 3 | ` see www.evil.example ~~s~~ ` |")  # a code span: no link, no strikethrough
    assert all(row.count(" | ") == rows[0].count(" | ") for row in rows)  # no cell broke the table


def test_html_escapes_submitted_text_and_has_no_external_assets():
    evil = _entry("x <img src=x onerror=alert(1)>", 0.5, 0.5, method="<script>alert(1)</script>",
                  notes='"><img src=x onerror=alert(2)>')
    page = render_html([evil])
    assert "<script>alert(1)</script>" not in page and "<img src=x" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page and "&lt;img src=x onerror=alert(1)&gt;" in page
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)  # nothing fetched from elsewhere
    assert page.count("<script>") == 1 and "<style>" in page


def test_html_embeds_curves_as_inline_png_only_where_entries_have_them():
    curves = _curve_rows()
    with_curves = render_html([_entry("a", 0.5, 0.5, curves=curves), _entry("b", 0.4, 0.5)])
    without = render_html([_entry("b", 0.4, 0.5)])
    assert with_curves.count('src="data:image/png;base64,') == 1
    assert "data:image/png" not in without


def test_build_writes_both_outputs_and_refuses_foreign_files(tmp_path):
    entries = tmp_path / "entries"
    _write_entries(entries, [_entry("A", 0.5, 0.5), _entry("B", 0.6, 0.5)])
    readme, site = tmp_path / "README.md", tmp_path / "site" / "index.html"
    assert lb_build.main(["--entries", str(entries), "--readme", str(readme), "--site", str(site)]) == 0
    assert GENERATED_MARKER in readme.read_text() and GENERATED_MARKER in site.read_text()
    assert lb_build.stale_outputs(entries, readme, site) == []
    _write_entries(entries, [_entry("C", 0.9, 0.5)])
    assert lb_build.stale_outputs(entries, readme, site) == [readme, site]
    assert lb_build.main(["--entries", str(entries), "--readme", str(readme), "--site", str(site)]) == 0
    assert "| 1 | ` C ` |" in readme.read_text()
    site.write_bytes(b"\xa0\xff binary")
    assert lb_build.main(["--entries", str(entries), "--readme", str(readme), "--site", str(site), "--check"]) == 1

    readme.write_text("my own notes\n")
    with pytest.raises(EntryError, match="not generated by the leaderboard build"):
        lb_build.build(entries, readme, site)
    assert readme.read_text() == "my own notes\n"
    lb_build.build(entries, readme, site, force=True)
    assert GENERATED_MARKER in readme.read_text()


def test_build_reports_a_broken_entry_by_file(tmp_path, capsys):
    entries = tmp_path / "entries"
    entries.mkdir()
    (entries / "broken.json").write_text("{not json", encoding="utf-8")
    code = lb_build.main(["--entries", str(entries), "--readme", str(tmp_path / "r.md"),
                          "--site", str(tmp_path / "i.html")])
    assert code == 2 and "broken.json: malformed JSON" in capsys.readouterr().err
    assert not (tmp_path / "r.md").exists()


def test_committed_outputs_are_up_to_date():
    assert lb_build.stale_outputs() == [], "run python -m leaderboard.build and commit the outputs"


# ------------------------------------------------------------------ submit → entry → build

# (image id, meter box, pointers as (tip, tail)) of the tiny test split; one meter has two pointers.
TINY_METERS = [
    (1, (20.0, 20.0, 120.0, 120.0), [((120.0, 60.0), (80.0, 80.0))]),
    (2, (30.0, 10.0, 100.0, 100.0), [((60.0, 30.0), (80.0, 60.0)), ((110.0, 70.0), (80.0, 60.0))]),
    (3, (10.0, 30.0, 130.0, 110.0), [((40.0, 110.0), (75.0, 85.0))]),
]


def _tiny_dataset(root, name="tiny-synth"):
    """A three-image test split drawn with OpenCV (dial, pointer lines) plus a meta.json as pointer10k.build writes it."""
    images, annotations, meters = [], [], []
    (root / "annotations").mkdir(parents=True)
    for split in SPLITS:
        (root / "images" / split).mkdir(parents=True)
    for image_id, box, pointers in TINY_METERS:
        canvas = np.full((160, 160, 3), 90, np.uint8)
        x, y, w, h = box
        cv2.circle(canvas, (int(x + w / 2), int(y + h / 2)), int(min(w, h) / 2), (240, 240, 240), -1)
        for tip, tail in pointers:
            cv2.line(canvas, tuple(int(v) for v in tail), tuple(int(v) for v in tip), (20, 20, 20), 3)
        cv2.imwrite(str(root / "images" / "test_pointer" / f"{image_id:012d}.jpg"), canvas)
        images.append({"id": image_id, "file_name": f"{image_id:012d}.jpg", "width": 160, "height": 160})
        meters.append({"id": image_id, "image_id": image_id, "bbox": list(box)})
        for tip, tail in pointers:
            mid = [(tip[0] + tail[0]) / 2, (tip[1] + tail[1]) / 2]
            annotations.append({"id": len(annotations) + 1, "image_id": image_id, "category_id": 1,
                                "keypoints": [*tip, 2, *mid, 2, *tail, 2], "num_keypoints": 3, "bbox": list(box),
                                "area": w * h, "iscrowd": 0, "meter_id": image_id})
    for split in SPLITS:
        coco = {"images": images if split == "test_pointer" else [], "categories": [CATEGORY],
                "annotations": annotations if split == "test_pointer" else [],
                "meters": meters if split == "test_pointer" else []}
        (root / "annotations" / f"ann_{split}.json").write_text(json.dumps(coco), encoding="utf-8")
    files = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
    meta = {"name": name, "content_hash": manifest_hash(root, files), "content_hash_method": CONTENT_HASH_METHOD}
    (root / "meta.json").write_text(json.dumps(meta), encoding="utf-8")
    return root


def _predictions(shift: float = 0.0, split: str = "test_pointer", method: str = "oracle") -> dict:
    """The ground truth as predictions, every tip moved right by `shift` pixels."""
    records = [{"image_id": image_id, "tip": [tip[0] + shift, tip[1]],
                "direction": [tip[0] - tail[0], tip[1] - tail[1]], "score": 0.9}
               for image_id, _, pointers in TINY_METERS for tip, tail in pointers]
    return {"format": "pointer10k-predictions", "version": 1, "method": method, "split": split,
            "predictions": records}


@pytest.fixture
def tiny(tmp_path):
    return _tiny_dataset(tmp_path / "data")


def _write(path, obj):
    path.write_text(json.dumps(obj), encoding="utf-8")
    return path


def test_submit_scores_writes_an_entry_and_build_ranks_it(tiny, tmp_path, capsys):
    entries = tmp_path / "entries"
    pred = _write(tmp_path / "good.json", _predictions())
    timing = _write(tmp_path / "timing.json", {"unit": "patches", "patches_per_s": 42.0, "model_size_mb": 1.5,
                                               "perturbation": "none", "split": "test_pointer", "n_images": 3,
                                               "data": "/somewhere/local", "threads": {"torch": 2}})
    curves = tmp_path / "curves.csv"
    pd.DataFrame(_curve_rows(n_pointers=4)).to_csv(curves, index=False)
    code = lb_submit.main(["--pred", str(pred), "--name", "Oracle One", "--data", str(tiny), "--entries", str(entries),
                           "--timing", str(timing), "--curves", str(curves), "--url", "https://example.org/o"])
    assert code == 0, capsys.readouterr().err
    assert "AP^vec 1.000" in capsys.readouterr().out
    entry = json.loads((entries / "oracle-one.json").read_text())
    meta = json.loads((tiny / "meta.json").read_text())
    assert entry["dataset"] == {"name": "tiny-synth", "source": None, "content_hash": meta["content_hash"]}
    assert entry["metrics"]["vector"]["AP"] == pytest.approx(1.0) and entry["metrics"]["n_pointers"] == 4
    assert entry["method"] == "oracle" and entry["split"] == "test_pointer" and entry["protocol"] == PROTOCOL_VERSION
    assert entry["timing"]["patches_per_s"] == 42.0 and entry["timing"]["threads.torch"] == 2
    assert "data" not in entry["timing"]  # a local path says nothing about the result
    assert [(r["kind"], r["value"]) for r in entry["curves"]] == [(p.kind, p.value) for p in paper_perturbations()]
    assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", entry["date"]) and len(entry["predictions_sha256"]) == 64

    # a worse submission: every tip 8 px off, which lowers AP^kp and so AP^vec, but not AP^vd
    lb_submit.submit(_predictions(shift=8.0), "Shifted", tiny, "test", entries_dir=entries)
    shifted = json.loads((entries / "shifted.json").read_text())["metrics"]
    assert shifted["oks"]["AP"] < 1.0 and shifted["vector"]["AP"] < 1.0 and shifted["vds"]["AP"] == pytest.approx(1.0)

    readme, site = tmp_path / "README.md", tmp_path / "index.html"
    lb_build.build(entries, readme, site)
    text = readme.read_text()
    assert text.index("| 1 | [` Oracle One `](https://example.org/o) | ` oracle ` | 1.000 | 1.000 | 1.000 |") \
        < text.index("| 2 | ` Shifted ` | ` oracle ` |")
    assert "## ` tiny-synth · test_pointer `" in text and meta["content_hash"] in text
    page = site.read_text()
    assert page.count('<tr data-slug="') == 2 and page.count("data:image/png;base64,") == 1


def test_an_existing_name_needs_replace(tiny, tmp_path):
    entries = tmp_path / "entries"
    lb_submit.submit(_predictions(), "Same", tiny, entries_dir=entries)
    with pytest.raises(EntryError, match="already exists; pass --replace"):
        lb_submit.submit(_predictions(shift=8.0), "same", tiny, entries_dir=entries)  # same slug
    assert json.loads((entries / "same.json").read_text())["metrics"]["oks"]["AP"] == pytest.approx(1.0)
    lb_submit.submit(_predictions(shift=8.0), "Same", tiny, entries_dir=entries, replace=True)
    assert json.loads((entries / "same.json").read_text())["metrics"]["oks"]["AP"] < 1.0


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["predictions"][1].update(image_id=99), r"record.*1.*image_id.*99|99.*record.*1"),
    (lambda d: d["predictions"][0].update(direction=[0.0, 0.0]), r"record.*0.*direction|direction.*record.*0"),
    (lambda d: d["predictions"][2].pop("score"), r"record.*2.*score|score.*record.*2"),
    (lambda d: d["predictions"][0].update(tip=[1.0]), r"record.*0.*tip|tip.*record.*0"),
])
def test_malformed_predictions_are_rejected_naming_the_record(tiny, tmp_path, capsys, mutate, message):
    doc = _predictions()
    mutate(doc)
    pred = _write(tmp_path / "bad.json", doc)
    entries = tmp_path / "entries"
    with pytest.raises(PredictionError, match=message):
        lb_submit.submit(pred, "Bad", tiny, entries_dir=entries)
    code = lb_submit.main(["--pred", str(pred), "--name", "Bad", "--data", str(tiny), "--entries", str(entries)])
    assert code == 2 and re.search(message, capsys.readouterr().err)
    assert not entries.exists() or not any(entries.iterdir())


def test_a_prediction_file_that_is_not_json_is_named(tiny, tmp_path):
    pred = tmp_path / "broken.json"
    pred.write_bytes(b'{"predictions": [')
    with pytest.raises(PredictionError, match="broken.json: malformed JSON"):
        lb_submit.submit(pred, "Broken", tiny, entries_dir=tmp_path / "entries")
    doc = _predictions()
    with pytest.raises(PredictionError, match=r"^.*bad.json: 1 problem"):
        bad = _write(tmp_path / "bad.json", {**doc, "predictions": [{**doc["predictions"][0], "image_id": 99}]})
        lb_submit.submit(bad, "Bad", tiny, entries_dir=tmp_path / "entries")


def test_nan_in_a_prediction_file_is_rejected(tiny, tmp_path):
    pred = tmp_path / "nan.json"
    pred.write_text(json.dumps(_predictions()).replace('"score": 0.9', '"score": NaN', 1), encoding="utf-8")
    with pytest.raises(PredictionError, match="record"):
        lb_submit.submit(pred, "NaN", tiny, entries_dir=tmp_path / "entries")


def test_a_changed_dataset_is_refused(tiny, tmp_path):
    ann = tiny / "annotations" / "ann_test_pointer.json"
    ann.write_text(ann.read_text().replace('"width": 160', '"width": 161', 1), encoding="utf-8")
    with pytest.raises(EntryError, match="does not match .* in meta.json: the dataset changed"):
        lb_submit.submit(_predictions(), "A", tiny, entries_dir=tmp_path / "entries")


def test_a_dataset_hash_differing_from_the_boards_is_refused(tmp_path):
    entries = tmp_path / "entries"
    first = _tiny_dataset(tmp_path / "one")
    lb_submit.submit(_predictions(), "First", first, entries_dir=entries)
    second = _tiny_dataset(tmp_path / "two")
    (second / "images" / "test_pointer" / "000000000001.jpg").write_bytes(b"other bytes")
    meta = json.loads((second / "meta.json").read_text())
    files = sorted(p.relative_to(second).as_posix() for p in second.rglob("*") if p.is_file() and p.name != "meta.json")
    meta["content_hash"] = manifest_hash(second, files)
    _write(second / "meta.json", meta)
    with pytest.raises(EntryError, match="tiny-synth.*does not match.*'First' was scored on"):
        lb_submit.submit(_predictions(), "Second", second, entries_dir=entries)
    with pytest.raises(EntryError, match="does not match the expected"):
        lb_submit.submit(_predictions(), "Third", first, entries_dir=entries, expected_hash="0" * 64)
    assert sorted(p.name for p in entries.iterdir()) == ["first.json"]


def test_other_refusals_name_the_problem(tiny, tmp_path):
    entries = tmp_path / "entries"
    with pytest.raises(EntryError, match="path separators"):
        lb_submit.submit(_predictions(), "../escape", tiny, entries_dir=entries)
    with pytest.raises(EntryError, match="predictions are for 'val_pointer'"):
        lb_submit.submit(_predictions(split="val_pointer"), "Val", tiny, entries_dir=entries)
    with pytest.raises(EntryError, match="--url"):
        lb_submit.submit(_predictions(), "Url", tiny, entries_dir=entries, url="javascript:alert(1)")
    with pytest.raises(EntryError, match="perturbation.*'scale=0.5'"):
        lb_submit.submit(_predictions(), "P", tiny, entries_dir=entries, timing={"perturbation": "scale=0.5"})
    with pytest.raises(EntryError, match="n_images.*2 images.*3"):
        lb_submit.submit(_predictions(), "L", tiny, entries_dir=entries, timing={"n_images": 2})
    with pytest.raises(EntryError, match="timing.*model_size_mb: must be a positive number"):
        lb_submit.submit(_predictions(), "S", tiny, entries_dir=entries, timing={"model_size_mb": -1})
    with pytest.raises(EntryError, match="meta.json: not found"):
        lb_submit.submit(_predictions(), "M", tmp_path / "nowhere", entries_dir=entries)
    assert not entries.exists() or not any(entries.iterdir())


@pytest.mark.parametrize("url", [
    "https://a.example/)[CLICK](javascript:alert(1))",  # would close the Markdown link and open another
    "https://a.example/|**cell**|9.999|",  # would add table cells
    "https://a.example/\n",  # would break the row
    "https://a.example/'onmouseover",
])
def test_a_url_that_could_break_the_markdown_is_refused_on_submit_and_on_load(tiny, tmp_path, url):
    entries = tmp_path / "entries"
    with pytest.raises(EntryError, match="--url .*percent-encode"):
        lb_submit.submit(_predictions(), "Url", tiny, entries_dir=entries, url=url)
    assert not entries.exists() or not any(entries.iterdir())
    with pytest.raises(EntryError, match="field url"):
        validate_entry({**_entry("x", 0.5, 0.5), "url": url})
    assert lb_submit.submit(_predictions(), "Ok", tiny, entries_dir=entries, url="https://a.example/p%28q%29?x=1#y")


def test_dataset_hash_and_protocol_must_be_plain_tokens():
    with pytest.raises(EntryError, match="content_hash"):
        validate_entry(_entry("x", 0.5, 0.5, content_hash="deadbeef`\n<img src=x onerror=alert(1)>"))
    with pytest.raises(EntryError, match="protocol"):
        validate_entry({**_entry("x", 0.5, 0.5), "protocol": "v1` <b>"})


def test_a_hash_that_cannot_be_rechecked_is_refused_unless_trusted(tiny, tmp_path):
    entries = tmp_path / "entries"
    meta = json.loads((tiny / "meta.json").read_text())
    del meta["content_hash_method"]
    _write(tiny / "meta.json", meta)
    with pytest.raises(EntryError, match="content_hash_method.*--no-verify-hash"):
        lb_submit.submit(_predictions(), "A", tiny, entries_dir=entries)
    assert lb_submit.submit(_predictions(), "A", tiny, entries_dir=entries, verify_hash=False).is_file()
    meta["content_hash"] = "not a hex digest"
    _write(tiny / "meta.json", meta)
    with pytest.raises(EntryError, match="'content_hash' is missing or not a hex digest"):
        lb_submit.submit(_predictions(), "B", tiny, entries_dir=entries, verify_hash=False)


def _curve_rows(n_pointers: int = 4) -> list[dict]:
    """A valid curves table: one row per paper perturbation, as `benchmark.curves` writes it."""
    return [{"perturbation": p.label, "kind": p.kind, "value": p.value, "AP_kp": 0.5, "AP_vd": 0.4, "AP_vec": 0.3,
             "n_pointers": n_pointers} for p in paper_perturbations()]


@pytest.mark.parametrize("row, message", [
    ({"kind": "$\\undefinedmacro{$"}, "row 0: field kind"),
    ({"AP_kp": "high"}, "row 0: field AP_kp"),
    ({"AP_vd": 1.5}, "row 0: field AP_vd"),
    ({"n_pointers": None}, "row 0, column n_pointers: empty"),
])
def test_curves_rows_of_unknown_kinds_or_bad_aps_are_refused(tiny, tmp_path, row, message):
    curves = tmp_path / "curves.csv"
    rows = _curve_rows()
    rows[0].update(row)
    pd.DataFrame(rows).to_csv(curves, index=False)
    with pytest.raises(EntryError, match=f"curves.csv: {message}"):
        lb_submit.submit(_predictions(), "C", tiny, entries_dir=tmp_path / "entries", curves=curves)


@pytest.mark.parametrize("change, message", [
    (lambda rows: rows[1:], "missing scale=0.5 "),
    (lambda rows: rows + [{**rows[0], "perturbation": "scale=0.6", "value": 0.6}],
     "not a paper perturbation: scale=0.6"),
    (lambda rows: [{k: v for k, v in r.items() if k != "n_pointers"} for r in rows], "missing column.*n_pointers"),
])
def test_curves_tables_must_hold_exactly_the_paper_perturbations(tiny, tmp_path, change, message):
    curves = tmp_path / "curves.csv"
    pd.DataFrame(change(_curve_rows())).to_csv(curves, index=False)
    with pytest.raises(EntryError, match=message):
        lb_submit.submit(_predictions(), "C", tiny, entries_dir=tmp_path / "entries", curves=curves)


def test_a_timing_split_that_is_no_split_names_the_field(tiny, tmp_path):
    with pytest.raises(EntryError, match="field split: unknown split 'bogus'"):
        lb_submit.submit(_predictions(), "T", tiny, entries_dir=tmp_path / "entries", timing={"split": "bogus"})


def test_build_refuses_an_output_path_that_is_a_folder_before_writing_either(tmp_path, capsys):
    entries = tmp_path / "entries"
    _write_entries(entries, [_entry("a", 0.5, 0.5)])
    readme, site = tmp_path / "README.md", tmp_path / "site"
    site.mkdir()
    assert lb_build.main(["--entries", str(entries), "--readme", str(readme), "--site", str(site)]) == 2
    assert "is a folder" in capsys.readouterr().err and not readme.exists()


def test_method_text_is_stored_as_data_only(tiny, tmp_path):
    entries = tmp_path / "entries"
    lb_submit.submit(_predictions(method="../../etc/passwd; rm -rf /"), "Plain name", tiny, entries_dir=entries)
    assert [p.name for p in entries.iterdir()] == ["plain-name.json"]
    assert json.loads((entries / "plain-name.json").read_text())["method"] == "../../etc/passwd; rm -rf /"


def test_benchmark_run_submit_shortcut(tiny, tmp_path, capsys):
    from benchmark import run as benchmark_run

    entries = tmp_path / "entries"
    out = tmp_path / "run"
    code = benchmark_run.main(["--method", "examples.radial_ray:RadialRayMethod", "--data", str(tiny),
                               "--out", str(out), "--quiet", "--submit", "Radial ray", "--entries", str(entries)])
    assert code == 0, capsys.readouterr().err
    entry = json.loads((entries / "radial-ray.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    assert entry["metrics"] == metrics  # the entry is rescored from predictions.json, with the same result
    assert entry["timing"]["patches_per_s"] > 0 and entry["method"] == "radial-ray"
    for name, message in (("Radial ray", "already exists"), ("a/b", "path separators")):  # refused before the run
        again = tmp_path / f"run-{len(message)}"
        assert benchmark_run.main(["--method", "examples.radial_ray:RadialRayMethod", "--data", str(tiny), "--out",
                                   str(again), "--quiet", "--submit", name, "--entries", str(entries)]) == 2
        assert message in capsys.readouterr().err and not again.exists()
    assert benchmark_run.main(["--method", "hough", "--data", str(tiny), "--quiet", "--submit-read"]) == 2
    assert "--submit-read goes with --submit" in capsys.readouterr().err
    read = ["--method", "examples.radial_ray:RadialRayMethod", "--data", str(tiny), "--out", str(tmp_path / "read"),
            "--quiet", "--submit", "Read", "--submit-read", "--entries", str(entries)]
    assert benchmark_run.main(read) == 2  # the tiny set has no true readings (extras.json)
    assert "--read" in capsys.readouterr().err and not (entries / "read.json").exists()


def test_build_refuses_a_missing_entries_folder_and_one_path_for_both_outputs(tmp_path):
    """A mistyped --entries would otherwise write an empty board over the real one."""
    with pytest.raises(EntryError, match="no such entries folder"):
        lb_build.build(tmp_path / "nonexistent", tmp_path / "README.md", tmp_path / "index.html")
    (tmp_path / "entries").mkdir()
    with pytest.raises(EntryError, match="two different paths"):
        lb_build.build(tmp_path / "entries", tmp_path / "board", tmp_path / "board")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["entries"]
    assert lb_build.main(["--check", "--entries", str(tmp_path / "nonexistent")]) == 2  # not "out of date"
    (tmp_path / "entries" / "x.json").mkdir()
    with pytest.raises(EntryError, match="x.json: not a file"):
        lb_build.build(tmp_path / "entries", tmp_path / "README.md", tmp_path / "index.html")


def test_predictions_of_part_of_the_split_are_refused(tiny, tmp_path):
    part = {**_predictions(), "image_ids": [TINY_METERS[0][0]]}
    part["predictions"] = [r for r in part["predictions"] if r["image_id"] == TINY_METERS[0][0]]
    with pytest.raises(EntryError, match="field image_ids: the predictions cover 1 of the 3 images.*a --limit run"):
        lb_submit.submit(part, "Part", tiny, entries_dir=tmp_path / "entries")
    assert not (tmp_path / "entries").exists()


def test_an_entry_file_with_part_of_the_curves_is_refused_on_build():
    with pytest.raises(EntryError, match="field curves: missing mask_tail=15"):
        _entry("a", 0.5, 0.5, curves=_curve_rows()[:-1])


@pytest.mark.parametrize("rows, message", [
    ([], "no rows"),
    (_curve_rows()[:1] * 2, "rows 0 and 1 are both scale = 0.5"),
])
def test_curves_tables_without_rows_or_with_a_repeated_perturbation_are_refused(tiny, tmp_path, rows, message):
    curves = tmp_path / "curves.csv"
    pd.DataFrame(rows, columns=list(_curve_rows()[0])).to_csv(curves, index=False)
    with pytest.raises(EntryError, match=message):
        lb_submit.submit(_predictions(), "C", tiny, entries_dir=tmp_path / "entries", curves=curves)


@pytest.mark.parametrize("change, message", [
    ({"name": "Hough \u202egnp.exe", "slug": "hough-gnp-exe"}, "field name: .*U\\+202E \\(RIGHT-TO-LEFT OVERRIDE\\)"),
    ({"name": "Pla\u200bin", "slug": "plain"}, "field name: .*U\\+200B"),
    ({"name": "a/b", "slug": "a-b"}, "field name: .*path separators"),
    ({"method": "m\x00x"}, "field method: .*U\\+0000"),
    ({"notes": "red \x1b[31m"}, "field notes: .*U\\+001B"),
    ({"dataset": {"name": "d\n# heading", "source": None, "content_hash": "ab" * 32}}, "field dataset/name"),
    ({"dataset": {"name": "d" * 101, "source": None, "content_hash": "ab" * 32}}, "field dataset/name"),
    ({"date": "2026-13-45"}, "field date: '2026-13-45' is not a calendar date"),
])
def test_hand_edited_entries_with_invisible_characters_or_bad_dates_are_refused_by_file(tmp_path, change, message):
    """An RTL override reordered the rendered row, a zero-width space faked a name, NUL and ESC reached both outputs."""
    entry = {**_entry("Plain", 0.5, 0.5), **change}
    entries = tmp_path / "entries"
    entries.mkdir()
    (entries / "x.json").write_text(json.dumps(entry), encoding="utf-8")
    with pytest.raises(EntryError, match=f"x.json: {message}"):
        load_entries(entries)


@pytest.mark.parametrize("path, value, message", [
    (("vector", "AP"), 5.0, "metrics/vector/AP: 5.0 is not in \\[0, 1\\]"),
    (("oks", "AR"), -0.5, "metrics/oks/AR: -0.5 is not in"),
    (("errors", "angle_within_5deg"), 80.0, "metrics/errors/angle_within_5deg: 80.0 is not a share"),
    (("errors", "tip_px_median"), -1.0, "metrics/errors/tip_px_median: -1.0 is not a non-negative"),
])
def test_hand_edited_metrics_the_scorer_cannot_make_are_refused(path, value, message):
    """A hand-edited AP^vec of 5 topped the board."""
    entry = _entry("A", 0.5, 0.5)
    entry["metrics"][path[0]][path[1]] = value
    with pytest.raises(EntryError, match=f"x.json: field {message}"):
        validate_entry(entry, "x.json")
    entry["metrics"][path[0]][path[1]] = -1.0 if path[0] != "errors" else None  # COCO's "no such pointers"
    validate_entry(entry, "x.json")


def test_submitted_method_and_notes_are_checked_naming_their_source(tiny, tmp_path):
    entries = tmp_path / "entries"
    pred = _write(tmp_path / "p.json", _predictions(method="m" * 201))
    with pytest.raises(EntryError, match="p.json: field method: longer than 200"):  # not the entry file
        lb_submit.submit(pred, "A", tiny, entries_dir=entries)
    pred = _write(tmp_path / "p.json", _predictions(method="ab\u202ecd"))
    with pytest.raises(EntryError, match="p.json: field method: .*U\\+202E"):
        lb_submit.submit(pred, "A", tiny, entries_dir=entries)
    with pytest.raises(EntryError, match="--notes: .*U\\+001B"):
        lb_submit.submit(_predictions(), "A", tiny, entries_dir=entries, notes="\x1b[31mred")
    assert not entries.exists() or not any(entries.iterdir())


def test_a_submit_racing_another_of_the_same_name_does_not_overwrite_it(tiny, tmp_path, monkeypatch):
    """Two submits of one new name both passed the existence check, and the later rename replaced the first entry."""
    entries = tmp_path / "entries"
    real_write = lb_submit._write_entry

    def other_submit_first(out, entry, replace, inputs):
        real_write(out, {**entry, "notes": "the other submit"}, replace, inputs)
        monkeypatch.setattr(fileio, "check_output_path", lambda *a, **k: None)  # it passed before the other wrote
        real_write(out, entry, replace, inputs)

    monkeypatch.setattr(lb_submit, "_write_entry", other_submit_first)
    with pytest.raises(EntryError, match="written meanwhile by another submit; pass --replace"):
        lb_submit.submit(_predictions(), "Same", tiny, entries_dir=entries)
    assert json.loads((entries / "same.json").read_text())["notes"] == "the other submit"
    assert sorted(p.name for p in entries.iterdir()) == ["same.json"]  # no temporary file left


def test_build_refuses_two_spellings_of_one_output_path(tmp_path):
    """`--readme d/board --site d/sub/../board` wrote the page over the table and reported both."""
    entries = tmp_path / "entries"
    _write_entries(entries, [_entry("a", 0.5, 0.5)])
    (tmp_path / "sub").mkdir()
    with pytest.raises(EntryError, match="two different paths"):
        lb_build.build(entries, tmp_path / "board", tmp_path / "sub" / ".." / "board")
    assert not (tmp_path / "board").exists()


# ------------------------------------------------------------------ cross-checks on the files (session 37)


def test_build_refuses_hand_placed_entries_that_submit_would_refuse(tmp_path):
    """load_entries (and so leaderboard.build) runs submit's cross-checks on the files, not only the schema."""
    good = _entry("A", 0.5, 0.5)
    cases = [
        ([good, _entry("B", 0.5, 0.5, content_hash="cd" * 32)], "b.json: field dataset/content_hash: cdcd.* differs "
                                                                  "from abab.* of a.json"),
        ([{**_entry("P", 0.5, 0.5), "timing": {"perturbation": "scale=0.5"}}], "p.json: timing: field perturbation"),
        ([{**_entry("L", 0.5, 0.5), "timing": {"n_images": 2}}], "l.json: timing: field n_images: the run read 2"),
        ([{**_entry("S", 0.5, 0.5), "timing": {"split": "val"}}], "s.json: timing: field split"),
    ]
    for k, (entries, message) in enumerate(cases):
        folder = tmp_path / f"e{k}"
        _write_entries(folder, entries)
        with pytest.raises(EntryError, match=message):
            load_entries(folder)
    rows = _curve_rows(n_pointers=5)
    with pytest.raises(EntryError, match="c.json: curves: row 0 .*scored on 5 pointers, the split has 4"):
        validate_entry({**good, "name": "C", "slug": "c", "curves": rows}, "c.json")


def test_a_dataset_name_in_a_board_heading_is_a_code_span():
    text = render_markdown([_entry("A", 0.5, 0.5, dataset="see https://evil.example/login")])
    assert "## ` see https://evil.example/login · test_pointer `" in text


@pytest.mark.parametrize("blank", ["\u3164", "\u115f", "\u2800", "\uffa0"])
def test_letters_that_render_blank_are_refused_in_names(blank):
    with pytest.raises(EntryError, match=f"U\\+{ord(blank):04X}"):
        _entry(f"Hough{blank}baseline", 0.5, 0.5)


@pytest.mark.parametrize("path, value, message", [
    (("errors", "angle_deg_median"), 720.0, "metrics/errors/angle_deg_median: 720.0 is not an angle in \\[0, 180\\]"),
    (("vector", "AP50"), 0.1, "metrics/vector/AP: 0.5 is above its AP50 0.1"),
    (("oks", "AR50"), 0.2, "metrics/oks/AR: 0.5 is above its AR50 0.2"),
])
def test_hand_edited_metrics_that_contradict_each_other_are_refused(path, value, message):
    entry = _entry("A", 0.5, 0.5)
    entry["metrics"][path[0]][path[1]] = value
    with pytest.raises(EntryError, match=f"x.json: field {message}"):
        validate_entry(entry, "x.json")
