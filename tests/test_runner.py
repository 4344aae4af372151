"""The one-command runner end to end on a tiny generated set: built-in methods, plugins, run folders
written atomically, the embedded default dataset."""

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import numpy as np
import pytest

from benchmark import defaults, run as run_cli
from benchmark.geometry import Perturbation
from benchmark.method import ImageMethod, MeterBox, PatchMethod, PointerEstimate, parse_method_options
from benchmark.predictions import load_predictions
from benchmark.runner import default_out_dir, run
from pointer10k.groundtruth import load_split
from runner_tiny import DarkestPixelMethod, make_dataset

REPO = Path(__file__).resolve().parents[1]
RUN_FILES = {"predictions.json", "metrics.json", "timing.json", "table.md", "table.csv"}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("tiny") / "data", n_images=6)


def test_hough_end_to_end_writes_a_complete_run_folder(tiny, tmp_path):
    from benchmark.metrics import evaluate

    out = tmp_path / "hough"
    result = run("hough", tiny, "test", out=out, visualize=4, progress=False)
    assert {p.name for p in out.iterdir()} == RUN_FILES | {"visualize.png"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics == result.metrics and metrics["n_images"] == 6
    records, _ = load_split(tiny, "test")
    assert metrics["n_pointers"] == sum(len(r.pointers) for r in records)
    loaded = load_predictions(out / "predictions.json", image_ids={r.id for r in records})
    assert loaded.split == "test_pointer" and len(loaded.predictions) == metrics["n_predictions"]
    assert evaluate(records, loaded.predictions) == metrics
    # The Hough baseline reads these clean dials: most tips land within OKS 0.5.
    assert metrics["oks"]["AP50"] > 0.5
    timing = json.loads((out / "timing.json").read_text())
    assert timing["unit"] == "patches" and timing["patches_per_s"] > 0
    assert timing["timed_items"] + timing["warmup_items"] >= sum(len(r.meters) for r in records)
    assert {"numpy", "torch", "python"} <= set(timing["libraries"]) and timing["threads"]["torch"] >= 1
    table_md = (out / "table.md").read_text()
    assert all(row in table_md for row in ("OKS", "VDS", "Vector")) and f"{metrics['oks']['AP']:.3f}" in table_md
    assert (out / "table.csv").read_text().count("\n") >= 4
    assert (out / "visualize.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_vdn_end_to_end_with_a_tiny_checkpoint(tiny, tmp_path):
    pytest.importorskip("baselines.vdn.method")
    checkpoint = _tiny_vdn_checkpoint(tmp_path)
    out = tmp_path / "vdn"
    result = run("vdn", tiny, "test", checkpoint=checkpoint, out=out, batch_size=4, progress=False)
    assert {p.name for p in out.iterdir()} == RUN_FILES
    timing = json.loads((out / "timing.json").read_text())
    assert timing["model_size_mb"] > 0 and timing["batch_size"] == 4 and timing["device"].startswith("cpu")
    assert result.metrics["n_pointers"] > 0
    assert isinstance(result.metrics["oks"]["AP"], float)
    assert timing["method"] == "vdn-test-tiny"  # the checkpoint's config named the method
    assert timing["method_options"] == {}


def test_a_split_without_images_is_refused_before_anything_is_written(tiny, tmp_path, capsys):
    import shutil

    empty = tmp_path / "empty"
    shutil.copytree(tiny, empty)
    ann = empty / "annotations" / "ann_test_pointer.json"
    doc = json.loads(ann.read_text())
    ann.write_text(json.dumps({**doc, "images": [], "annotations": [], "meters": []}))
    assert run_cli.main(["--method", "hough", "--data", str(empty), "--out", str(tmp_path / "r"), "--quiet"]) == 2
    assert "split test_pointer has no images" in capsys.readouterr().err and not (tmp_path / "r").exists()


def test_a_methods_own_output_folder_may_be_neither_in_the_run_folder_nor_in_the_data(tiny, tmp_path, capsys):
    out = tmp_path / "run"
    for debug, message in ((out / "dbg", "lies in the run folder"), (tiny / "dbg", "inside the input folder")):
        assert run_cli.main(["--method", "hough", "--data", str(tiny), "--out", str(out), "--quiet",
                             "--method-option", f"debug_dir={debug}"]) == 2
        assert message in capsys.readouterr().err and not debug.exists() and not out.exists()


def test_method_options_reach_the_constructor_and_the_timing_record(tiny, tmp_path, capsys):
    checkpoint = _tiny_vdn_checkpoint(tmp_path)
    out = tmp_path / "vdn-md1"
    assert run_cli.main(["--method", "vdn", "--data", str(tiny), "--checkpoint", str(checkpoint), "--out", str(out),
                     "--method-option", "min_distance=1", "--method-option", "tta=flip", "--quiet"]) == 0
    timing = json.loads((out / "timing.json").read_text())
    assert timing["method_options"] == {"min_distance": 1, "tta": "flip"} and timing["method"] == "vdn-test-tiny+flip"
    assert run_cli.main(["--method", "hough", "--data", str(tiny), "--out", str(tmp_path / "h"),
                     "--method-option", "tta=flip", "--quiet"]) == 2
    assert "method 'hough' takes no option 'tta'" in capsys.readouterr().err
    assert run_cli.main(["--method", "hough", "--data", str(tiny), "--out", str(tmp_path / "h"),
                     "--method-option", "input_size", "--quiet"]) == 2
    assert "expected KEY=VALUE" in capsys.readouterr().err
    for method, option, message in (("vdn", "tta=[1]", "tta must be one of"),
                                    ("hough", "debug_limit=abc", "debug_limit must be a non-negative integer"),
                                    ("hough", 'params={"x": 1}', "params: HoughParams")):
        extra = ["--checkpoint", str(checkpoint)] if method == "vdn" else []
        assert run_cli.main(["--method", method, "--data", str(tiny), *extra, "--out", str(tmp_path / "t"),
                             "--method-option", option, "--quiet"]) == 2
        assert message in capsys.readouterr().err and not (tmp_path / "t").exists()
    for option in ("batch_size=4", "checkpoint=x.pt", "device=cpu"):
        assert run_cli.main(["--method", "vdn", "--data", str(tiny), "--checkpoint", str(checkpoint),
                             "--out", str(tmp_path / "b"), "--method-option", option, "--quiet"]) == 2
        flag = "--" + option.split("=")[0].replace("_", "-")
        assert f"is set by the command's {flag}; use that instead" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_method_option_values_are_json_where_they_parse():
    assert parse_method_options(["a=1", "b=0.05", "c=true", "d=flip", "e=null", "f=x=y"]) == {
        "a": 1, "b": 0.05, "c": True, "d": "flip", "e": None, "f": "x=y"}
    assert parse_method_options(None) == {}


def _tiny_vdn_checkpoint(tmp_path: Path) -> Path:
    """A randomly initialised VDN (ResNet-18, 128 px input, 64 deconv filters) in the shipped checkpoint format."""
    import torch

    from baselines.vdn.checkpoint import make_checkpoint, save_checkpoint
    from baselines.vdn.configs import get_config
    from baselines.vdn.model import VDN

    config = get_config("vdn_r18_256").with_overrides(name="vdn_test_tiny", input_size=128, deconv_filters=64)
    torch.manual_seed(0)
    path = tmp_path / "tiny_vdn.pt"
    save_checkpoint(make_checkpoint(config, VDN.from_config(config), {"note": "random init for tests"}), path)
    return path


class RecordingImageMethod(ImageMethod):
    """A whole-image plugin that records what it is given and answers the meter centre, pointing right."""

    name = "recording-image"

    def __init__(self):
        self.calls = []

    def predict(self, image_bgr, meters):
        self.calls.append((type(image_bgr), image_bgr.dtype, image_bgr.shape, list(meters)))
        return [PointerEstimate(tip=(m.bbox[0] + m.bbox[2] / 2, m.bbox[1] + m.bbox[3] / 2), direction=(1.0, 0.0),
                                score=0.5, meter_id=m.id) for m in meters]


def test_methods_receive_pixels_and_boxes_only(tiny, tmp_path):
    image_method = RecordingImageMethod()
    result = run(image_method, tiny, "test", out=tmp_path / "img", progress=False)
    records, _ = load_split(tiny, "test")
    assert len(image_method.calls) == len(records)
    for kind, dtype, shape, meters in image_method.calls:
        assert kind is np.ndarray and dtype == np.uint8 and shape[2] == 3
        assert all(type(m) is MeterBox and set(vars(m)) == {"id", "bbox"} for m in meters)
    assert result.timing["unit"] == "images"
    patch_method = DarkestPixelMethod(96)
    run(patch_method, tiny, "test", perturb="mask_tip=5", out=tmp_path / "patch", batch_size=3, progress=False)
    assert all(len(s) == 4 and s[1:] == (96, 96, 3) and s[0] <= 3 for s in patch_method.seen_shapes)


def test_image_method_under_a_perturbation_reads_the_perturbed_patch(tiny, tmp_path):
    image_method = RecordingImageMethod()
    result = run(image_method, tiny, "test", perturb="scale=0.75", out=tmp_path / "img", progress=False)
    assert result.timing["unit"] == "patches"
    assert all(shape == (256, 256, 3) and len(meters) == 1 for _, _, shape, meters in image_method.calls)


def test_plugin_from_examples_through_the_cli(tiny, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(REPO)
    monkeypatch.syspath_prepend(str(REPO))  # what `python -m` does for the repo root
    out = tmp_path / "plugin"
    code = run_cli.main(["--method", "examples.radial_ray:RadialRayMethod", "--data", str(tiny), "--split", "test",
                         "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0
    assert "Table I" in printed and "Table II" in printed and "OKS" in printed and "VDS" in printed
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["n_predictions"] > 0
    # The radial-ray example reads single needles on clean dials well.
    assert metrics["vds"]["AP50"] > 0.5


def test_existing_run_folder_needs_force(tiny, tmp_path, capsys):
    out = tmp_path / "again"
    args = ["--method", "hough", "--data", str(tiny), "--out", str(out), "--limit", "2", "--quiet"]
    assert run_cli.main(args) == 0
    stamp = (out / "metrics.json").stat().st_mtime_ns
    assert run_cli.main(args) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "metrics.json").stat().st_mtime_ns == stamp
    assert run_cli.main(args + ["--force"]) == 0


def test_a_limited_run_names_its_images_so_that_score_sees_it(tiny, tmp_path, capsys):
    """Scored again, a --limit run's predictions give the run's own numbers (the board refuses them:
    test_leaderboard)."""
    from benchmark import score as score_cli

    out = tmp_path / "two"
    assert run_cli.main(["--method", "hough", "--data", str(tiny), "--out", str(out), "--limit", "2", "--quiet"]) == 0
    loaded = load_predictions(out / "predictions.json")
    records, _ = load_split(tiny, "test")
    assert loaded.image_ids == tuple(r.id for r in records[:2]) and len(records) > 2
    assert score_cli.main(["--pred", str(out / "predictions.json"), "--data", str(tiny),
                           "--out", str(tmp_path / "again.json")]) == 0
    again, metrics = (json.loads((p).read_text()) for p in (tmp_path / "again.json", out / "metrics.json"))
    assert again == metrics and metrics["n_images"] == 2
    full = run("hough", tiny, "test", out=tmp_path / "full", progress=False)
    assert load_predictions(full.out_dir / "predictions.json").image_ids is None


def test_bad_inputs_exit_2_with_a_message(tiny, tmp_path, capsys):
    assert run_cli.main(["--method", "hough", "--data", str(tmp_path / "missing"), "--quiet"]) == 2
    assert "ann_test_pointer.json" in capsys.readouterr().err
    assert run_cli.main(["--method", "nope.module:Thing", "--data", str(tiny), "--quiet"]) == 2
    assert "nope.module" in capsys.readouterr().err
    assert run_cli.main(["--method", "hough", "--data", str(tiny), "--perturb", "blur=3", "--quiet"]) == 2
    assert "blur" in capsys.readouterr().err


def test_a_truncated_image_is_an_error_naming_it(tiny, tmp_path, capsys):
    """OpenCV pads a truncated JPEG grey and only warns, naming no file; the run stops and names it."""
    data = tmp_path / "data"
    shutil.copytree(tiny, data)
    victim = sorted((data / "images" / "test_pointer").iterdir())[0]
    victim.write_bytes(victim.read_bytes()[:len(victim.read_bytes()) // 2])
    out = tmp_path / "run"
    assert run_cli.main(["--method", "hough", "--data", str(data), "--out", str(out), "--quiet"]) == 2
    assert f"{victim.name}: unreadable image" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("limit", ["0", "-1"])
def test_a_limit_below_one_is_a_usage_error(limit, tiny, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        run_cli.main(["--method", "hough", "--data", str(tiny), "--out", str(tmp_path / "run"), "--limit", limit])
    assert exit_.value.code == 2 and "must be at least 1" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
    with pytest.raises(ValueError, match="limit must be at least 1"):
        run("hough", tiny, "test", limit=int(limit), write=False, progress=False)


@pytest.mark.parametrize("perturb", ["mask_tip=inf", "scale=nan", "scale=inf"])
def test_a_perturbation_value_must_be_finite(perturb, tiny, tmp_path, capsys):
    out = tmp_path / "run"
    assert run_cli.main(["--method", "hough", "--data", str(tiny), "--out", str(out), "--perturb", perturb]) == 2
    assert "must be a finite number" in capsys.readouterr().err and not out.exists()


def test_an_output_that_cannot_be_created_fails_before_the_inference(tiny, tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    method = DarkestPixelMethod()
    with pytest.raises(ValueError, match="is a file, not a folder"):
        run(method, tiny, "test", out=blocker / "sub", progress=False)
    assert method.seen_shapes == []
    assert run_cli.main(["--method", "hough", "--data", str(tiny), "--out", str(blocker / "sub"), "--quiet"]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    with pytest.raises(ValueError, match="is or contains the input"):
        run(method, tiny, "test", out=tiny, force=True, progress=False)
    assert (tiny / "annotations").is_dir()


class OneCallImageMethod(ImageMethod):
    name = "one-call"

    def predict(self, image, meters):
        return [PointerEstimate(tip=(1.0, 1.0), direction=(0.0, -1.0), score=0.5, meter_id=m.id) for m in meters]


def test_a_whole_image_method_on_one_image_still_gets_a_rate(tiny, tmp_path):
    result = run(OneCallImageMethod(), tiny, "test", limit=1, write=False, progress=False)
    assert result.timing["timed_items"] == 1 and result.timing["images_per_s"] > 0


class TupleMethod(PatchMethod):
    name = "tuples"
    input_size = 64

    def predict_patches(self, patches):
        return [[((1.0, 2.0), (0.0, -1.0), 0.5)] for _ in patches]


def test_a_method_answering_tuples_is_told_what_to_return(tiny):
    with pytest.raises(ValueError, match="method tuples: returned a tuple .*PointerEstimate"):
        run(TupleMethod(), tiny, "test", write=False, progress=False)


def test_perturb_none_is_an_unperturbed_run_for_submit(tiny, tmp_path, capsys):
    args = ["--method", "hough", "--data", str(tiny), "--out", str(tmp_path / "run"), "--quiet", "--perturb", "none",
            "--submit", "hough-none", "--entries", str(tmp_path / "entries")]
    run_cli.main(args)
    assert "needs a full, unperturbed run" not in capsys.readouterr().err


class FailingMethod(PatchMethod):
    name = "failing"
    input_size = 64

    def __init__(self):
        self.calls = 0

    def predict_patches(self, patches):
        self.calls += 1
        if self.calls == 2:
            raise RuntimeError("died in the middle of the run")
        return [[] for _ in patches]


def test_a_failed_run_leaves_nothing_behind(tiny, tmp_path):
    out = tmp_path / "runs" / "failed"
    with pytest.raises(RuntimeError):
        run(FailingMethod(), tiny, "test", out=out, batch_size=1, progress=False)
    assert not out.exists()
    assert not out.parent.exists() or not list(out.parent.iterdir()), "no temporary folder may remain"


SLOW_PLUGIN = textwrap.dedent('''
    import os, time
    from benchmark.method import PatchMethod

    class SlowMethod(PatchMethod):
        name = "slow"
        input_size = 64

        def predict_patches(self, patches):
            open(os.environ["SLOW_MARKER"], "w").close()
            time.sleep(120)
            return [[] for _ in patches]
''')


def test_a_killed_run_leaves_no_metrics_json(tiny, tmp_path):
    (tmp_path / "slow_plugin.py").write_text(SLOW_PLUGIN)
    marker, out = tmp_path / "started", tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}", "SLOW_MARKER": str(marker)}
    proc = subprocess.Popen([sys.executable, "-m", "benchmark.run", "--method", "slow_plugin:SlowMethod",
                             "--data", str(tiny), "--out", str(out), "--quiet"], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not marker.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert marker.exists(), "the slow plugin never started"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not (out / "metrics.json").exists()
    assert not out.exists()


def test_default_out_dir_names_method_split_and_perturbation():
    assert default_out_dir("vdn", "test_pointer", Perturbation()) == Path("results/vdn-test")
    assert default_out_dir("hough", "val_pointer", Perturbation("scale", 0.5)) == Path("results/hough-val-scale_0.5")
    assert default_out_dir("vdn", "test_pointer", Perturbation("mask_tail", 11)) == Path("results/vdn-test-mask_tail_11")


def test_default_dataset_is_built_once_into_the_cache(tiny, tmp_path, monkeypatch):
    import shutil

    calls = []

    def fake_make_synthetic(out_root, n_images=5440, seed=0, workers=None, force=False, progress=True, version=8):
        calls.append((Path(out_root).parent, n_images, seed, progress, version))
        assert not (root_path / "meta.json").exists(), "the dataset must appear only when complete"
        shutil.copytree(tiny, out_root, dirs_exist_ok=True)
        return Path(out_root)

    root_path = tmp_path / "cache" / defaults.DEFAULT_DATASET_NAME
    monkeypatch.setenv(defaults.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setitem(sys.modules, "pointer10k.synth", types.SimpleNamespace(make_synthetic=fake_make_synthetic))
    root = defaults.ensure_default_dataset(progress=False)  # as `benchmark.run --quiet` asks: no bars
    assert root == tmp_path / "cache" / defaults.DEFAULT_DATASET_NAME and defaults.is_complete(root)
    assert calls == [(root.parent, 5440, 0, False, 6)]  # generator 6's rendering: the benchmark's set
    assert defaults.ensure_default_dataset() == root and len(calls) == 1
    result = run(DarkestPixelMethod(64), None, "test", write=False, progress=False)
    assert result.timing["data"] == str(root) and len(calls) == 1


class NaNMethod(PatchMethod):
    name = "nan"
    input_size = 64

    def predict_patches(self, patches):
        return [[PointerEstimate(tip=(float("nan"), 1.0), direction=(1.0, 0.0), score=0.5)] for _ in patches]


def test_invalid_method_output_is_rejected_before_scoring(tiny, tmp_path):
    from benchmark.predictions import PredictionError

    out = tmp_path / "nan"
    with pytest.raises(PredictionError, match="tip"):
        run(NaNMethod(), tiny, "test", out=out, progress=False)
    assert not out.exists()


@pytest.mark.parametrize("argv", [["--help"]])
def test_every_cli_has_help(argv, capsys):
    from benchmark import curves, perturb

    for main in (run_cli.main, curves.main, perturb.main, lambda a: perturb.main(["export", *a])):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 0
    assert "--perturb" in capsys.readouterr().out


def test_a_run_may_not_write_over_the_methods_checkpoint(tmp_path):
    """The checkpoint is an input like the dataset: --out on it (or on its folder) is refused even with --force."""
    from benchmark.runner import run_inputs
    from pointer10k import fileio

    class WithCheckpoint:
        checkpoint = tmp_path / "weights" / "m.pt"

    WithCheckpoint.checkpoint.parent.mkdir()
    WithCheckpoint.checkpoint.write_bytes(b"weights")
    inputs = run_inputs(tmp_path / "data", WithCheckpoint())
    assert inputs == [tmp_path / "data", WithCheckpoint.checkpoint]
    for out in (WithCheckpoint.checkpoint, WithCheckpoint.checkpoint.parent):
        with pytest.raises(fileio.OutputHoldsInputError):
            fileio.check_output_path(out, force=True, inputs=inputs)
    assert run_inputs(tmp_path / "data", object()) == [tmp_path / "data"]


def test_a_checkpoint_for_a_method_without_one_is_an_error_not_ignored(tmp_path):
    from benchmark.method import load_method

    with pytest.raises(ValueError, match="method 'hough' takes no checkpoint"):
        load_method("hough", checkpoint=tmp_path / "m.pt")
    assert load_method("hough", checkpoint=None, batch_size=4) is not None
