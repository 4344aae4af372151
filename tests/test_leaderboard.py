"""Leaderboard: submit → entry → build round trip, refusals with clear messages, and the rendered tables."""

from __future__ import annotations

import json
import math
import re

import pytest

from leaderboard import build as lb_build
from leaderboard.entry import ENTRY_FORMAT, ENTRY_VERSION, EntryError, load_entries, slugify, validate_entry
from leaderboard.render import GENERATED_MARKER, boards, render_html, render_markdown
from pointer10k.protocol import PROTOCOL_VERSION, STAT_KEYS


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


@pytest.mark.parametrize("name", ["../../etc/passwd", "a/b", "a\\b", "..", "   ", "", "x\ny", "a" * 81])
def test_slugify_refuses_paths_and_empty_names(name):
    with pytest.raises(EntryError, match="entry name"):
        slugify(name)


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
    entries = [_entry("plain", 0.4, 0.5), _entry("pipe | *star* <b>", 0.7, 0.5, url="https://example.org/x")]
    text = render_markdown(entries)
    assert text.count("| # | Entry | Method | AP^vec | AP^kp | AP^vd |") == 1
    rows = [line for line in text.splitlines() if line.startswith("| 1 ") or line.startswith("| 2 ")]
    assert rows[0].startswith("| 1 | [pipe \\| \\*star\\* &lt;b&gt;](https://example.org/x) | m | 0.700 | 0.500 |")
    assert rows[1].startswith("| 2 | plain | m | 0.400 | 0.500 |")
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
    curves = [{"kind": k, "value": v, "oks_AP": 0.5 + 0.1 * i, "vds_AP": 0.4}
              for k, vals in (("scale", (0.5, 1.0, 1.5)), ("mask_tip", (3, 5)), ("mask_tail", (9, 11)))
              for i, v in enumerate(vals)]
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
    assert "| 1 | C |" in readme.read_text()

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
