"""VDN training: schedule, loss ramp, an optimisation step, checkpoints, and exact resumption."""

import csv

import pytest
import torch

from baselines.vdn.checkpoint import load_model, make_checkpoint, read_checkpoint, save_checkpoint
from baselines.vdn.configs import VDNConfig, get_config
from baselines.vdn.data import MeterPatches
from baselines.vdn.model import VDN
from baselines.vdn.train import (TrainOptions, build_parser, lr_factor, main, run_config, scalar_weight, train,
                                 train_step, vdn_loss)
from vdn_tiny_dataset import make_tiny_dataset

TINY = VDNConfig("tiny", "resnet18", input_size=64, deconv_filters=16, epochs=3, batch_size=4, val_every=2)



pytestmark = pytest.mark.usefixtures("one_thread")

@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return make_tiny_dataset(tmp_path_factory.mktemp("tiny"), images_per_split=(8, 2, 1))


def test_lr_steps_at_70_and_95_percent():
    c = get_config("vdn_r18_384")
    assert [lr_factor(c, e) for e in (0, 139, 140, 189)] == [1.0, 1.0, 0.1, 0.1]
    assert lr_factor(c, 190) == pytest.approx(0.01)


def test_scalar_loss_ramp_is_zero_in_the_first_epoch():
    c = get_config("vdn_r18_384")
    assert [scalar_weight(c, e) for e in (0, 1, 100, 199)] == [0.0, 1 / 200, 0.5, 199 / 200]
    flat = c.with_overrides(mu_ramp=False)
    assert [scalar_weight(flat, e) for e in (0, 1, 199)] == [1.0, 1.0, 1.0]
    h, v = torch.zeros(1, 1, 2, 2), torch.ones(1, 2, 2, 2)
    total, lh, lv = vdn_loss(h, v, torch.ones(1, 1, 2, 2), torch.zeros(1, 2, 2, 2), weight=0.25)
    assert (float(lh), float(lv), float(total)) == (1.0, 1.0, 1.25)


def test_one_step_lowers_the_loss_on_a_fixed_batch(root):
    torch.manual_seed(0)
    ds = MeterPatches.from_split(root, "train", 64, 16)
    batch = torch.utils.data.default_collate([ds[i] for i in range(4)])
    model = VDN("resnet18", deconv_filters=16).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    first, _, _ = train_step(model, optimizer, batch, 1.0, bf16=False)
    with torch.no_grad():
        heatmap, scalar = model(model.preprocess(batch["image"]))
        after, _, _ = vdn_loss(heatmap, scalar, batch["heatmap"], batch["scalar"], 1.0)
    assert float(after) < first


def test_checkpoint_round_trip_and_mismatch(tmp_path):
    model = VDN.from_config(TINY).eval()
    save_checkpoint(make_checkpoint(TINY, model, {"epochs": 0}), tmp_path / "m.pt")
    raw = torch.load(tmp_path / "m.pt", weights_only=True)
    assert set(raw) == {"config", "state_dict", "meta"}
    loaded, config, meta = load_model(tmp_path / "m.pt")
    assert config == TINY and meta == {"epochs": 0}
    x = torch.randn(1, 3, 64, 64)
    with torch.inference_mode():
        assert torch.equal(model(x)[0], loaded.eval()(x)[0])
    other = VDNConfig("other", "resnet18", input_size=64, deconv_filters=32)
    with pytest.raises(ValueError, match="does not fit config other"):
        load_model(tmp_path / "m.pt", other)
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="bad.pt"):
        read_checkpoint(tmp_path / "bad.pt")
    (tmp_path / "empty.pt").write_bytes(b"")
    with pytest.raises(ValueError, match="empty.pt: empty file, not a VDN checkpoint"):
        read_checkpoint(tmp_path / "empty.pt")


def options(root, out, **kw):
    return TrainOptions(data=root, out=out, precision="fp32", workers=0, checkpoint_every=0, progress=False, **kw)


def test_resumed_run_ends_where_an_uninterrupted_one_does(root, tmp_path):
    straight = train(TINY, options(root, tmp_path / "straight"))
    # Killed after 1 step (mid-epoch), then after 3 more (across an epoch end), then run to the end.
    split = tmp_path / "split"
    train(TINY, options(root, split, stop_after_steps=1))
    train(TINY, options(root, split, resume=True, stop_after_steps=3))
    train(TINY, options(root, split, resume=True))
    a, b = read_checkpoint(straight / "last.pt"), read_checkpoint(split / "last.pt")
    assert a["train"]["epoch"] == b["train"]["epoch"] == 3
    for k, v in a["state_dict"].items():
        assert torch.equal(v, b["state_dict"][k]), k
    assert a["train"]["optimizer"]["state"][0]["exp_avg"].equal(b["train"]["optimizer"]["state"][0]["exp_avg"])
    rows_a = list(csv.DictReader(open(straight / "log.csv")))
    rows_b = list(csv.DictReader(open(split / "log.csv")))
    assert [r["loss"] for r in rows_a] == [r["loss"] for r in rows_b] and len(rows_a) == 3
    assert (straight / "curves.png").stat().st_size > 0 and (straight / "best.pt").is_file()


def test_existing_run_is_not_overwritten_and_resume_needs_a_run(root, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "log.csv").write_text("x")
    with pytest.raises(ValueError, match="--force"):
        train(TINY, options(root, out))
    with pytest.raises(ValueError, match="nothing to resume"):
        train(TINY, options(root, tmp_path / "empty", resume=True))


def test_cli_help_and_error_exit(root, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    assert main(["--config", "vdn_r18_256", "--data", str(root), "--out", str(tmp_path / "x"), "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err


def test_command_line_overrides_reach_the_config():
    args = build_parser().parse_args(["--config", "vdn_r18_256", "--data", "d", "--lr", "3e-4", "--epochs", "18"])
    config = run_config(args)
    assert (config.lr, config.epochs, config.batch_size) == (3e-4, 18, get_config("vdn_r18_256").batch_size)
    assert run_config(build_parser().parse_args(["--config", "vdn_r18_256", "--data", "d"])) == get_config("vdn_r18_256")
    flat = run_config(build_parser().parse_args(["--config", "vdn_r18_256", "--data", "d", "--no-scalar-ramp"]))
    assert (flat.mu_ramp, get_config("vdn_r18_256").mu_ramp) == (False, True)


def test_init_from_starts_with_the_checkpoint_weights_and_records_them(root, tmp_path):
    source = VDN.from_config(TINY)
    with torch.no_grad():
        for p in source.parameters():
            p.add_(0.5)  # far from any fresh initialisation
    save_checkpoint(make_checkpoint(TINY, source, {"epochs": 7, "data_hash": "abc"}), tmp_path / "init.pt")
    once = TINY.with_overrides(epochs=1, val_every=1)
    out = train(once, options(root, tmp_path / "ft", init_from=tmp_path / "init.pt", stop_after_steps=1))
    started = read_checkpoint(out / "last.pt")
    for k, v in source.state_dict().items():  # one Adam step (lr 1e-3) away from the source, not a fresh init
        if v.is_floating_point() and "running" not in k:
            assert (started["state_dict"][k] - v).abs().max() < 0.01, k
    assert started["meta"]["init_from"]["epochs"] == 7 and started["meta"]["init_from"]["data_hash"] == "abc"
    resumed = train(once, options(root, tmp_path / "ft", resume=True))
    assert read_checkpoint(resumed / "best.pt")["meta"]["init_from"]["epochs"] == 7  # kept across --resume
    wider = TINY.with_overrides(deconv_filters=32)
    with pytest.raises(ValueError, match="deconv_filters differ"):
        train(wider, options(root, tmp_path / "bad", init_from=tmp_path / "init.pt"))


def test_resume_from_a_last_pt_with_a_broken_training_state_names_it(root, tmp_path):
    out = tmp_path / "run"
    train(TINY, options(root, out, stop_after_steps=1))
    ckpt = read_checkpoint(out / "last.pt")
    del ckpt["train"]["optimizer"]
    save_checkpoint(ckpt, out / "last.pt")
    with pytest.raises(ValueError, match=r"last.pt: malformed training state \(KeyError"):
        train(TINY, options(root, out, resume=True))


def test_resume_refuses_another_precision_or_dataset(root, tmp_path):
    out = tmp_path / "run"
    train(TINY, options(root, out, stop_after_steps=1))
    with pytest.raises(ValueError, match="trained in fp32, this one would in bf16"):
        train(TINY, TrainOptions(data=root, out=out, precision="bf16", workers=0, checkpoint_every=0, progress=False,
                                 resume=True))
    other = make_tiny_dataset(tmp_path / "other", images_per_split=(8, 2, 1), seed=5)
    with pytest.raises(ValueError, match="resume it on the same dataset"):
        train(TINY, options(other, out, resume=True))


def test_force_removes_the_old_runs_files_before_training(root, tmp_path):
    out = tmp_path / "run"
    train(TINY, options(root, out))
    assert (out / "best.pt").is_file()
    short = VDNConfig("tiny", "resnet18", input_size=64, deconv_filters=16, epochs=3, batch_size=4, val_every=3)
    train(short, options(root, out, force=True, stop_after_steps=2))  # killed before its first validation
    assert not (out / "best.pt").exists(), "the old run's best.pt survived --force"
    assert read_checkpoint(out / "last.pt")["config"]["val_every"] == 3


def test_force_keeps_the_old_run_when_an_input_is_bad(root, tmp_path):
    """--force deletes the old run only once every input has loaded: a bad --init-from or batch size leaves it."""
    out = tmp_path / "run"
    train(TINY, options(root, out))
    before = sorted(p.name for p in out.iterdir())
    (tmp_path / "text.pt").write_text("not a checkpoint")
    with pytest.raises(ValueError, match="text.pt"):
        train(TINY, options(root, out, force=True, init_from=tmp_path / "text.pt"))
    huge = VDNConfig("tiny", "resnet18", input_size=64, deconv_filters=16, epochs=1, batch_size=10_000)
    with pytest.raises(ValueError, match="fewer than one batch"):
        train(huge, options(root, out, force=True))
    assert sorted(p.name for p in out.iterdir()) == before and "best.pt" in before


@pytest.mark.parametrize("argv, message", [
    (["--epochs", "0"], "--epochs: must be at least 1"),
    (["--batch-size", "0"], "--batch-size: must be at least 1"),
    (["--lr", "0"], "--lr: must be a finite number > 0"),
    (["--lr", "nan"], "--lr: must be a finite number > 0"),
    (["--val-every", "0"], "--val-every: must be at least 1"),
    (["--threads", "-1"], "--threads: must be at least 1"),
    (["--workers", "-1"], "--workers: must be at least 0"),
])
def test_impossible_settings_are_usage_errors_naming_the_flag(argv, message, root, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--config", "vdn_r18_256", "--data", str(root), "--out", str(tmp_path / "x"), *argv])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_a_missing_training_image_is_an_error_before_the_run_folder_exists(root, tmp_path, capsys):
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(root, broken)
    victim = sorted((broken / "images" / "train_pointer").iterdir())[0]
    victim.unlink()
    assert main(["--config", "vdn_r18_256", "--data", str(broken), "--out", str(tmp_path / "run")]) == 2
    assert f"1 image file(s) of train_pointer missing, e.g. {victim.name}" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_bad_out_pretrained_and_checkpoint_files_are_errors_naming_them(root, tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    base = ["--config", "vdn_r18_256", "--data", str(root)]
    assert main([*base, "--out", str(blocker)]) == 2
    assert "is a file; --out must be a run folder" in capsys.readouterr().err
    text = tmp_path / "text.pt"
    text.write_text("not a torch file")
    assert main([*base, "--out", str(tmp_path / "p"), "--pretrained", str(text)]) == 2
    err = capsys.readouterr().err
    assert f"{text}: not a loadable state dict: the file is damaged or was not written by torch.save" in err
    assert "weights_only" not in err.replace("(files load with weights_only=True)", "")
    (tmp_path / "empty.pt").write_bytes(b"")
    assert main([*base, "--out", str(tmp_path / "e"), "--pretrained", str(tmp_path / "empty.pt")]) == 2
    assert "empty.pt: empty file, not a state dict" in capsys.readouterr().err
    torch.save(torch.zeros(3), tmp_path / "tensor.pt")
    assert main([*base, "--out", str(tmp_path / "q"), "--pretrained", str(tmp_path / "tensor.pt")]) == 2
    assert "not an ImageNet state dict" in capsys.readouterr().err
    good = make_checkpoint(TINY, VDN.from_config(TINY), {})
    for name, bad in [("cfgstr.pt", {**good, "config": "tiny"}),
                      ("sdfloat.pt", {**good, "state_dict": {"w": 1.0}}),
                      ("cfgbb.pt", {**good, "config": {**good["config"], "backbone": "vgg"}})]:
        save_checkpoint(bad, tmp_path / name)
        with pytest.raises(ValueError, match=name):
            load_model(tmp_path / name)
