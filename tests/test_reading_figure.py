"""The figure of reading runs: its curve agrees with reading_metrics, its outcome counts, its input checks and CLI."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark import reading_figure
from benchmark.reading.evaluation import COLUMNS, reading_metrics


def _rows(errors, failures, types):
    rows = pd.DataFrame({c: [None] * len(errors) for c in COLUMNS})
    rows["image_id"] = range(len(errors))
    rows["meter_id"] = range(len(errors))
    rows["meter_type"] = types
    rows["error_pct"] = errors
    rows["failure"] = failures
    return rows


@pytest.fixture
def rows():
    errors = [0.2, -0.5, 1.7, -4.9, 5.0, 12.0, None, None]
    failures = ["", "", "", "", "", "", "no_pointer", "degenerate_homography"]
    types = ["synth-round-001", "synth-round-002", "synth-water-010", "synth-water-010", "synth-round-001",
             "synth-dual-003", "synth-dual-003", "synth-round-002"]
    return _rows(errors, failures, types)


def _write_run(folder, rows, metrics=None):
    folder.mkdir(parents=True)
    rows.to_csv(folder / "readings.csv", index=False)
    (folder / "reading_metrics.json").write_text(json.dumps(metrics if metrics is not None else
                                                            {**reading_metrics(rows), "method": "m"}))
    return folder


def test_the_curve_passes_through_the_shares_of_reading_metrics(rows):
    metrics = reading_metrics(rows)
    limits = np.array([0.5, 1, 3, 5])
    assert reading_figure.within_curve(rows, limits) == pytest.approx([metrics["within_pct"][f"{t:g}"] for t in limits])
    assert reading_figure.within_curve(rows, np.array([0.0, 100.0])) == pytest.approx([0.0, 6 / 8])  # failures never


def test_outcomes_count_every_pointer_once_per_family(rows):
    table = reading_figure.outcomes_by_family(rows)
    assert table.loc["synth-round"].to_dict() == {"within ±5 %": 3, "outside ±5 %": 0,
                                                  "failed: degenerate_homography": 1, "failed: no_pointer": 0}
    assert table.loc["synth-dual", "outside ±5 %"] == 1 and table.loc["synth-dual", "failed: no_pointer"] == 1
    assert table.loc["synth-water", "within ±5 %"] == 2
    assert int(table.to_numpy().sum()) == len(rows)


def test_a_run_read_back_from_disk_keeps_failures_and_errors(rows, tmp_path):
    loaded, metrics = reading_figure.load_run(_write_run(tmp_path / "run", rows))
    assert list(loaded["failure"]) == list(rows["failure"])
    assert reading_figure.within_curve(loaded, np.array([5.0])) == pytest.approx([5 / 8])
    assert reading_figure.run_label(metrics, tmp_path / "run") == "m"
    assert reading_figure.run_label({"oracle_pointers": True, "oracle_homography": True}, tmp_path) == \
        "true pointers, true homography"


def test_a_folder_without_readings_is_refused_by_name(tmp_path):
    with pytest.raises(reading_figure.ReadingRunError, match=r"empty: no readings.csv"):
        reading_figure.load_run(tmp_path / "empty")


def test_a_bad_error_value_names_its_row_and_field(rows, tmp_path):
    rows = rows.astype({"error_pct": object})
    rows.loc[2, "error_pct"] = "big"
    folder = _write_run(tmp_path / "run", rows, metrics={})
    with pytest.raises(reading_figure.ReadingRunError, match=r"readings.csv: row 4, field error_pct: 'big'"):
        reading_figure.load_run(folder)


def test_the_cli_writes_a_png_and_keeps_an_existing_one_without_force(rows, tmp_path, capsys):
    a = _write_run(tmp_path / "a", rows)
    b = _write_run(tmp_path / "b", rows.assign(error_pct=rows["error_pct"] * 3))
    out = tmp_path / "fig.png"
    assert reading_figure.main([str(a), str(b), "--label", "one", "--label", "three", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    assert "one" in printed and "three" in printed and "62.50" in printed  # 5 of 8 within ±5 % for run a
    before = out.read_bytes()
    assert reading_figure.main([str(a), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err and out.read_bytes() == before
    assert reading_figure.main([str(a), "--out", str(out), "--force"]) == 0


def test_the_cli_wants_one_label_per_run(rows, tmp_path, capsys):
    a = _write_run(tmp_path / "a", rows)
    with pytest.raises(SystemExit):
        reading_figure.main([str(a), str(a), "--label", "x", "--out", str(tmp_path / "f.png")])
    assert "one per run" in capsys.readouterr().err


def test_the_size_panel_is_drawn_only_from_runs_that_give_meter_sizes(rows, tmp_path, monkeypatch):
    drawn = []
    monkeypatch.setattr(reading_figure, "_plot_by_size",
                        lambda ax, sized, colours: drawn.append([label for label, _ in sized]))
    sized = rows.assign(meter_px=[80.0, 80.0, 120.0, 120.0, 300.0, 300.0, 500.0, 500.0])
    reading_figure.plot_readings([("sized", sized), ("old", rows.drop(columns="meter_px")), ("unknown", rows)],
                                 (tmp_path / "a.png").open("wb"))
    assert drawn == [["sized"]]
    reading_figure.plot_readings([("old", rows.drop(columns="meter_px"))], (tmp_path / "b.png").open("wb"))
    assert drawn == [["sized"]]  # no run gives sizes: the two panels of before


def test_the_size_panel_widens_the_png_by_a_third_panel(rows, tmp_path, capsys):
    sized = _write_run(tmp_path / "a", rows.assign(meter_px=[80.0, 80.0, 120.0, 120.0, 300.0, 300.0, 500.0, 500.0]))
    old = _write_run(tmp_path / "b", rows.drop(columns="meter_px"))
    widths = []
    for run in (sized, old):
        out = tmp_path / f"{run.name}.png"
        assert reading_figure.main([str(run), "--out", str(out)]) == 0
        png = out.read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        widths.append(int.from_bytes(png[16:20], "big"))  # IHDR width
    assert widths == [int(5.0 * 3.0 * 150), int(5.0 * 2.1 * 150)]


def test_the_kind_panel_is_drawn_from_runs_read_back_with_pointer_kinds(rows, tmp_path, monkeypatch):
    drawn = []
    monkeypatch.setattr(reading_figure, "_plot_by_kind", lambda ax, kinded, colours: drawn.append(kinded))
    kinds = rows.assign(pointer_role=["main", "drag"] * 4, visible_fraction=[0.2, 0.9, 1.0, None] * 2)
    run = _write_run(tmp_path / "kinds", kinds)
    out = tmp_path / "k.png"
    assert reading_figure.main([str(run), str(_write_run(tmp_path / "plain", rows)), "--out", str(out)]) == 0
    [[(label, parts)]] = drawn  # only the run whose rows give kinds; the empty cells of the other are no kind
    assert list(parts) == ["role", "visible length"] and parts["role"]["drag"]["n_pointers"] == 4
    assert parts["role"]["main"]["within_pct"]["5"] == 0.75  # errors 0.2, 1.7, 5.0 and a failure
    assert int.from_bytes(out.read_bytes()[16:20], "big") == int(11.0 * 150)  # two rows of two panels


def test_a_rectified_run_is_labelled_with_its_patch_scale_and_older_runs_with_the_protocols():
    from benchmark.reading_figure import run_label

    folder = Path("results/read/x")
    assert run_label({"method": "vdn", "rectify": True, "rectify_scale": 1.1}, folder) == \
        "vdn on rectified views (1.1 × box)"
    assert run_label({"method": "vdn", "rectify": True}, folder) == "vdn on rectified views (1.25 × box)"
    assert run_label({"method": "vdn", "rectify": True, "rectify_scale": [1.0, 1.1, 1.25]}, folder) == \
        "vdn on rectified views (1 + 1.1 + 1.25 × box)"
    assert run_label({"method": "vdn", "rectify": False, "oracle_homography": True}, folder) == \
        "vdn, true homography"
