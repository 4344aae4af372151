"""The perturbation curves: every paper perturbation in-process, the same curves from exported sets."""

import json
import shutil

import pandas as pd
import pytest

from benchmark import curves, perturb
from benchmark.geometry import Perturbation, paper_perturbations
from benchmark.runner import run
from pointer10k.groundtruth import DatasetError
from runner_tiny import DarkestPixelMethod, make_dataset


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("tiny") / "data", n_images=4)


def test_curves_cover_every_paper_perturbation_and_write_both_figures(tiny, tmp_path):
    df, name = curves.run_curves(DarkestPixelMethod(96), tiny, "test", runs_dir=tmp_path / "runs", progress=False)
    assert name == "darkest-pixel"
    assert list(df.perturbation) == [p.label for p in paper_perturbations()]
    assert set(df.columns) == set(curves.COLUMNS)
    assert ((df.AP_kp >= 0) & (df.AP_kp <= 1) & (df.AP_vd >= 0) & (df.AP_vd <= 1)).all()
    plain = run(DarkestPixelMethod(96), tiny, "test", write=False, progress=False).metrics
    row = df[df.perturbation == "scale=1"].iloc[0]
    assert row.AP_kp == plain["oks"]["AP"] and row.AP_vd == plain["vds"]["AP"]
    assert (tmp_path / "runs" / "mask_tail_15" / "metrics.json").is_file()
    curves.write_curves(df, name, tmp_path)
    back = pd.read_csv(tmp_path / "curves.csv")
    assert len(back) == 13 and back.AP_kp.tolist() == pytest.approx(df.AP_kp.tolist(), abs=1e-6)
    for figure in curves.FIGURES.values():
        assert (tmp_path / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (tmp_path / figure).stat().st_size > 10_000


def test_curves_from_exported_sets_equal_the_in_process_curves(tiny, tmp_path):
    chosen = [Perturbation("scale", 0.5), Perturbation("mask_tip", 7)]
    expected, _ = curves.run_curves(DarkestPixelMethod(96), tiny, "test", perturbations=chosen, progress=False)
    sets = tmp_path / "sets"
    for p in chosen:
        folder = sets / f"{p.kind}_{p.value:g}"
        perturb.export(tiny, "test", p, folder, size=96, progress=False)
        result = run(DarkestPixelMethod(96), folder, "test", out=tmp_path / "runs" / folder.name, progress=False)
        shutil.copy(result.out_dir / "predictions.json", folder / "predictions.json")
    got, name = curves.curves_from_dir(sets)
    assert name == "darkest-pixel"
    pd.testing.assert_frame_equal(got, expected)
    with pytest.raises(ValueError, match="already a perturbed set .*give that as --data"):
        curves.run_curves(DarkestPixelMethod(96), sets / "scale_0.5", "test", perturbations=chosen, progress=False)


@pytest.fixture()
def exported_set(tiny, tmp_path):
    """One exported scale=0.5 set of the tiny test split, with DarkestPixelMethod's predictions inside."""
    folder = tmp_path / "sets" / "scale_0.5"
    perturb.export(tiny, "test", Perturbation("scale", 0.5), folder, size=96, progress=False)
    result = run(DarkestPixelMethod(96), folder, "test", out=tmp_path / "run", progress=False)
    shutil.copy(result.out_dir / "predictions.json", folder / "predictions.json")
    return folder


def test_curves_from_dir_refuses_a_perturbation_twice(exported_set):
    shutil.copytree(exported_set, exported_set.parent / "scale_0.5_again")
    with pytest.raises(DatasetError, match="scale=0.5 again .*scale_0.5"):
        curves.curves_from_dir(exported_set.parent)


def test_curves_from_dir_scores_only_the_chosen_split(exported_set):
    with pytest.raises(DatasetError, match="split 'val_pointer'.*found only ann_test_pointer.json; choose its --split"):
        curves.curves_from_dir(exported_set.parent, split="val")
    doc = json.loads((exported_set / "predictions.json").read_text())
    (exported_set / "predictions.json").write_text(json.dumps({**doc, "split": "val"}))
    with pytest.raises(DatasetError, match="field split: predictions for 'val_pointer', the set is 'test_pointer'"):
        curves.curves_from_dir(exported_set.parent)


@pytest.mark.parametrize("option", [["--limit", "1"], ["--method-option", "threshold=0.2"], ["--batch-size", "4"],
                                    ["--checkpoint", "w.pt"], ["--data", "."], ["--device", "cpu"]])
def test_curves_cli_refuses_inference_options_with_from_dir(exported_set, tmp_path, option, capsys):
    with pytest.raises(SystemExit) as stop:
        curves.main(["--from-dir", str(exported_set.parent), *option, "--out", str(tmp_path / "o"), "--quiet"])
    assert stop.value.code == 2 and f"{option[0]} would be ignored" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_curves_cli_refuses_predictions_without_from_dir(tmp_path, capsys):
    with pytest.raises(SystemExit):
        curves.main(["--method", "hough", "--predictions", "p.json", "--out", str(tmp_path / "o")])
    assert "--predictions names the prediction file inside each set of --from-dir" in capsys.readouterr().err


def test_curves_cli_writes_the_csv_and_figures(tiny, tmp_path, capsys):
    out = tmp_path / "out"
    code = curves.main(["--method", "hough", "--data", str(tiny), "--limit", "2", "--out", str(out), "--quiet"])
    assert code == 0
    assert {p.name for p in out.iterdir()} >= {"curves.csv", "fig5_scale.png", "fig6_mask.png", "runs"}
    assert "mask_tail=15" in capsys.readouterr().out
    assert curves.main(["--method", "hough", "--data", str(tiny), "--out", str(out), "--quiet"]) == 2
    assert curves.main(["--from-dir", str(tmp_path / "nothing"), "--out", str(tmp_path / "o2"), "--quiet"]) == 2
    assert not (tmp_path / "o2").exists()


def test_curves_cli_refuses_an_output_that_is_a_file(tiny, tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("mine")
    for force in ([], ["--force"]):
        assert curves.main(["--method", "hough", "--data", str(tiny), "--limit", "1", "--out", str(blocker), "--quiet",
                            *force]) == 2
        assert "is a file, and this output is a folder" in capsys.readouterr().err and blocker.read_text() == "mine"
