"""VDNMethod (the patch interface around a trained VDN) and the fp16 export of the shipped checkpoint."""

import re
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from baselines.vdn import method as vdn_method
from baselines.vdn.checkpoint import load_model, make_checkpoint, read_checkpoint, save_checkpoint
from baselines.vdn.configs import CONFIGS, VDNConfig, get_config
from baselines.vdn.data import MeterPatches
from baselines.vdn.export import export_checkpoint, main as export_main
from baselines.vdn.inference import extract_peaks
from baselines.vdn.method import InferenceVDN, VDNMethod
from baselines.vdn.model import VDN
from baselines.vdn.targets import make_targets
from baselines.vdn.train import train_step
from benchmark.method import load_method
from vdn_tiny_dataset import make_tiny_dataset

TINY = VDNConfig("vdn_tiny", "resnet18", input_size=64, deconv_filters=16)


pytestmark = pytest.mark.usefixtures("one_thread")


def lively_model(config: VDNConfig = TINY, seed: int = 0) -> VDN:
    """A random VDN whose heads are large enough to give heatmap peaks above the threshold."""
    torch.manual_seed(seed)
    model = VDN.from_config(config)
    for head in (model.heatmap_head, model.scalar_head):
        nn.init.normal_(head.weight, std=0.3)
    nn.init.constant_(model.heatmap_head.bias, 0.3)
    return model.eval()


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(make_checkpoint(TINY, lively_model(), {"epochs": 1}), path)
    return path


@pytest.fixture(scope="module")
def patches():
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, (3, 64, 64, 3), dtype=np.uint8)


class MapsNetwork(nn.Module):
    """Stands in for a VDN: patch k (all pixels = k) gets the k-th of the given heatmap/scalar maps."""

    def __init__(self, heatmaps: torch.Tensor, scalars: torch.Tensor):
        super().__init__()
        self.heatmaps, self.scalars = heatmaps, scalars

    def preprocess(self, patches: torch.Tensor) -> torch.Tensor:
        return patches.permute(0, 3, 1, 2).float()

    def forward(self, x: torch.Tensor):
        index = x[:, 0, 0, 0].long()
        return self.heatmaps[index], self.scalars[index]


def test_builtin_name_loads_the_checkpoint_with_runner_options(checkpoint):
    method = load_method("vdn", checkpoint=checkpoint, device="cpu", batch_size=4)
    assert isinstance(method, VDNMethod)
    assert (method.name, method.input_size, method.batch_size) == ("vdn-tiny", 64, 4)
    assert method.threshold == TINY.peak_threshold and method.min_distance == TINY.peak_min_distance
    assert next(method.model.parameters()).dtype == torch.float32 and not method.model.training


def test_missing_checkpoint_says_how_to_get_one(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=r"python -m baselines\.vdn\.train .*--checkpoint"):
        VDNMethod(checkpoint=tmp_path / "none.pt")
    monkeypatch.setattr(vdn_method, "DEFAULT_CHECKPOINT", tmp_path / "weights" / "vdn_r18_256_synth.pt")
    with pytest.raises(ValueError, match="vdn_r18_256_synth.pt: no VDN checkpoint.*shipped model"):
        VDNMethod()


def test_tips_come_back_in_patch_pixels_exactly():
    # Heatmap-pixel tips of three patches; the last has no pointer.
    pointers = [[((5.3, 9.8), (1.0, -2.0))], [((3.5, 3.5), (0.0, 1.0)), ((11.2, 12.6), (-1.0, 0.0))], []]
    maps = [make_targets([t for t, _ in p], [d for _, d in p], 16) if p else
            (np.zeros((16, 16), np.float32), np.zeros((2, 16, 16), np.float32)) for p in pointers]
    network = MapsNetwork(torch.stack([torch.from_numpy(h)[None] for h, _ in maps]),
                          torch.stack([torch.from_numpy(v) for _, v in maps]))
    method = VDNMethod.from_model(network, TINY, batch_size=2, precision="fp32")
    batch = np.stack([np.full((64, 64, 3), k, np.uint8) for k in range(3)])
    answers = method.predict_patches(batch)
    assert [len(a) for a in answers] == [1, 2, 0]
    for estimates, truth in zip(answers, pointers):
        got = sorted(estimates, key=lambda e: e.tip)
        for estimate, (tip, direction) in zip(got, sorted(truth)):
            assert estimate.tip == pytest.approx((4 * tip[0], 4 * tip[1]), abs=2e-3)
            unit = np.asarray(direction) / np.hypot(*direction)
            assert np.asarray(estimate.direction) / np.hypot(*estimate.direction) == pytest.approx(unit, abs=1e-5)
            assert 0.9 < estimate.score <= 1
    assert answers[1][0].score >= answers[1][1].score
    assert method.predict_patches(np.zeros((0, 64, 64, 3), np.uint8)) == []


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_folded_network_equals_the_model_for_every_config(name):
    torch.manual_seed(0)
    model = VDN.from_config(get_config(name)).eval()
    for bn in (m for m in model.modules() if isinstance(m, nn.BatchNorm2d)):  # statistics as training leaves them
        nn.init.uniform_(bn.running_mean, -0.1, 0.1), nn.init.uniform_(bn.running_var, 0.5, 2.0)
        nn.init.uniform_(bn.weight, 0.5, 1.5), nn.init.uniform_(bn.bias, -0.1, 0.1)
    folded = InferenceVDN(model)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in folded.modules())
    x = torch.randn(2, 3, 64, 64)
    with torch.inference_mode():
        (h0, v0), (h1, v1) = model(x), folded(x)
    assert h1.shape == h0.shape == (2, 1, 16, 16) and v1.shape == v0.shape == (2, 2, 16, 16)
    assert (h1 - h0).abs().max() < 1e-4 * h0.abs().max() and (v1 - v0).abs().max() < 1e-5


def test_batching_does_not_change_the_outputs(checkpoint, patches):
    one = VDNMethod(checkpoint, batch_size=1, precision="fp32").forward(patches)
    three = VDNMethod(checkpoint, batch_size=3, precision="fp32").forward(patches)
    for a, b in zip(one, three):
        assert a.shape == b.shape and torch.allclose(a, b, atol=1e-5)


def test_bf16_outputs_match_fp32(checkpoint, patches):
    fp32 = VDNMethod(checkpoint, precision="fp32")
    bf16 = VDNMethod(checkpoint, precision="bf16")
    assert not fp32.bf16 and bf16.bf16
    (h32, v32), (h16, v16) = fp32.forward(patches), bf16.forward(patches)
    assert h16.dtype == torch.float32
    assert (h16 - h32).abs().max() < 0.05 * h32.abs().max()
    assert (v16 - v32).abs().max() < 0.05


@pytest.mark.slow
def test_fitted_model_reads_the_same_in_bf16_fp32_and_after_fp16_export(tmp_path):
    """A VDN overfitted on a few tiny-dataset patches: same pointers in fp32, bf16 and from the fp16 export."""
    root = make_tiny_dataset(tmp_path / "data", images_per_split=(4, 1, 1))
    data = MeterPatches.from_split(root, "train", 64, 16)
    batch = torch.utils.data.default_collate([data[i] for i in range(len(data))])
    torch.manual_seed(0)
    model = VDN.from_config(TINY).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=2e-3)
    # 200 steps: after 100 the fit still depended on the CPU's fp32 kernels (every tip < 4 px off on
    # the machines of sessions 1-14, one 5.3 px off on an AVX-512 EPYC); after 200 all are within 1.1 px there.
    for _ in range(200):
        train_step(model, optimizer, batch, 1.0, bf16=False)
    save_checkpoint(make_checkpoint(TINY, model, {}), tmp_path / "fitted.pt")
    export_checkpoint(tmp_path / "fitted.pt", tmp_path / "fitted16.pt")
    patches = batch["image"].numpy()
    reference = VDNMethod(tmp_path / "fitted.pt", precision="fp32").predict_patches(patches)
    # Every patch's strongest answer lies on one of its true tips (4 patch px = one heatmap px).
    for answers, (tips, _) in zip(reference, (data.patch(i)[2:] for i in range(len(data)))):
        assert answers and min(np.hypot(*(np.asarray(answers[0].tip) - tip)) for tip in tips) < 4
    for other in (VDNMethod(tmp_path / "fitted.pt", precision="bf16"), VDNMethod(tmp_path / "fitted16.pt")):
        for a, b in zip(reference, other.predict_patches(patches)):
            assert np.hypot(*(np.asarray(a[0].tip) - b[0].tip)) < 0.5
            assert abs(a[0].score - b[0].score) < 0.05
            cosine = np.dot(a[0].direction, b[0].direction) / np.hypot(*a[0].direction) / np.hypot(*b[0].direction)
            assert cosine > np.cos(np.deg2rad(2))


def test_flip_tta_method_averages_a_pass_on_the_mirrored_patches(checkpoint, patches):
    """`vdn-tta` gives the peaks of the mean of the plain maps and the un-mirrored maps of mirrored patches."""
    method = load_method("vdn-tta", checkpoint=checkpoint, batch_size=2)
    assert method.name == "vdn-tiny+flip" and method.views == ((0, False), (0, True))
    plain = VDNMethod(checkpoint, batch_size=2)
    heatmap, scalar = plain.forward(patches)
    mirrored_h, mirrored_s = plain.forward(np.ascontiguousarray(patches[:, :, ::-1]))
    mirrored_h, mirrored_s = mirrored_h.flip(3), mirrored_s.flip(3) * torch.tensor([-1.0, 1.0])[:, None, None]
    peaks = plain.peaks((heatmap + mirrored_h) / 2, (scalar + mirrored_s) / 2)
    expected = [[(p.x * 4, p.y * 4) for p in patch] for patch in peaks]
    got = [[e.tip for e in patch] for patch in method.predict_patches(patches)]
    assert sum(map(len, expected)) > 0
    assert [[pytest.approx(t, abs=1e-4) for t in patch] for patch in expected] == got
    with pytest.raises(ValueError, match="tta"):
        VDNMethod(checkpoint, tta="rot45")
    with pytest.raises(ValueError, match="tta=none is the plain VDN: use --method vdn"):
        load_method("vdn-tta", {"tta": "none"}, checkpoint=checkpoint)


def test_direction_option_selects_the_readout(checkpoint, patches):
    """`direction="peak"` reads (α, β) at the peak pixel, the paper's way; the default fits the disks."""
    heatmap, scalar = VDNMethod(checkpoint).forward(patches)
    for direction in ("peak", "disk"):
        method = VDNMethod(checkpoint, direction=direction)
        peaks = extract_peaks(heatmap, scalar, method.threshold, method.min_distance, direction=direction,
                              residual_threshold=method.residual_threshold, sigma=TINY.sigma)
        got = [[e.direction for e in patch] for patch in method.predict_patches(patches)]
        assert got == [[pytest.approx((p.alpha, p.beta), abs=1e-6) for p in patch] for patch in peaks]
    with pytest.raises(ValueError, match="direction"):
        VDNMethod(checkpoint, direction="mean")


def test_score_option_selects_the_ranking(checkpoint, patches):
    """`score="heatmap"` reports the heatmap peak values; the default "joint" scales each by its (α, β)
    length, capped at 1, so it never exceeds the heatmap score of the same pointer."""
    heat = VDNMethod(checkpoint, score="heatmap").predict_patches(patches)
    joint = VDNMethod(checkpoint).predict_patches(patches)
    assert sum(e.score for p in joint for e in p) < sum(e.score for p in heat for e in p)
    for h_patch, j_patch in zip(heat, joint):
        by_tip = {e.tip: e for e in h_patch}
        assert sorted(by_tip) == sorted(e.tip for e in j_patch)
        for e in j_patch:
            assert e.score == pytest.approx(by_tip[e.tip].score * min(1.0, float(np.hypot(*e.direction))), rel=1e-6)
        assert [e.score for e in j_patch] == sorted((e.score for e in j_patch), reverse=True)
    with pytest.raises(ValueError, match="score"):
        VDNMethod(checkpoint, score="tip")


def test_auto_precision_follows_the_cpu(checkpoint, monkeypatch):
    from baselines.vdn import precision
    for flag in (True, False):
        monkeypatch.setattr(precision, "_has_bf16_flag", lambda: flag)
        assert VDNMethod(checkpoint, precision="auto").bf16 is flag


def test_bad_options_and_inputs_are_refused(checkpoint, patches):
    with pytest.raises(ValueError, match="precision"):
        VDNMethod(checkpoint, precision="fp8")
    with pytest.raises(ValueError, match="batch_size"):
        VDNMethod(checkpoint, batch_size=0)
    method = VDNMethod(checkpoint, precision="fp32")
    with pytest.raises(ValueError, match="uint8"):
        method.predict_patches(patches.astype(np.float32))
    with pytest.raises(ValueError, match="N × S × S × 3"):
        method.predict_patches(patches[:, :, :32])
    with pytest.raises(ValueError, match="multiple of 32"):
        method.predict_patches(patches[:, :40, :40])


def test_model_size_is_table_two_megabytes():
    config = get_config("vdn_r18_256")
    method = VDNMethod.from_model(VDN.from_config(config), config)
    # The paper's Table II gives 59 MB for the ResNet-18 VDN: fp32 parameters and BN statistics in MiB.
    assert method.model_size_mb() == pytest.approx(59, abs=0.5)


def test_fp16_export_round_trip_keeps_predictions(checkpoint, patches, tmp_path):
    out = tmp_path / "shipped.pt"
    export_checkpoint(checkpoint, out)
    raw = torch.load(out, weights_only=True)
    assert set(raw) == {"config", "state_dict", "meta"} and raw["meta"]["weights_dtype"] == "float16"
    state = raw["state_dict"]
    assert state["deconv.0.weight"].dtype == torch.float16 and state["heatmap_head.bias"].dtype == torch.float16
    assert state["backbone.bn1.running_var"].dtype == torch.float32
    assert state["backbone.bn1.num_batches_tracked"].dtype == torch.int64
    model, config, _ = load_model(out)
    assert config == TINY and all(p.dtype == torch.float32 for p in model.parameters())
    before = VDNMethod(checkpoint, precision="fp32")
    after = VDNMethod(out, precision="fp32")
    (h0, v0), (h1, v1) = before.forward(patches), after.forward(patches)
    # Pointers of a trained model survive the export: test_fitted_model_reads_the_same_… (slow).
    assert (h1 - h0).abs().max() < 0.01 * h0.abs().max() and (v1 - v0).abs().max() < 0.01


def test_export_of_a_training_run_is_small_and_drops_training_state(tmp_path):
    config = get_config("vdn_r18_256")
    model = VDN.from_config(config)
    source = tmp_path / "last.pt"
    save_checkpoint(make_checkpoint(config, model, {"epochs": 12}, train={"epoch": 12, "step": 0}), source)
    out = tmp_path / "weights" / "vdn_r18_256_synth.pt"
    assert export_main(["--checkpoint", str(source), "--out", str(out)]) == 0
    assert out.stat().st_size <= 35e6 < source.stat().st_size
    assert "train" not in read_checkpoint(out) and read_checkpoint(out)["meta"]["epochs"] == 12


def test_export_refuses_to_overwrite(checkpoint, tmp_path, capsys):
    out = tmp_path / "x.pt"
    out.write_bytes(b"keep")
    assert export_main(["--checkpoint", str(checkpoint), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err and out.read_bytes() == b"keep"
    assert export_main(["--checkpoint", str(checkpoint), "--out", str(out), "--force"]) == 0
    with pytest.raises(SystemExit) as e:
        export_main(["--help"])
    assert e.value.code == 0


@pytest.mark.parametrize("option, message", [
    ({"threshold": [1]}, "threshold must be a finite number"),
    ({"threshold": True}, "threshold must be a finite number"),
    ({"threshold": float("nan")}, "threshold must be a finite number"),
    ({"residual_threshold": {}}, "residual_threshold must be a finite number"),
    ({"min_distance": 0}, "min_distance must be an integer ≥ 1"),
    ({"min_distance": 1.5}, "min_distance must be an integer ≥ 1"),
    ({"batch_size": True}, "batch_size must be a positive integer"),
    ({"device": "bogus"}, "device 'bogus'"),
])
def test_method_options_of_the_wrong_type_or_range_are_refused_by_name(option, message):
    with pytest.raises(ValueError, match=message):
        VDNMethod.from_model(VDN.from_config(TINY), TINY, **option)


def test_export_refuses_a_checkpoint_whose_weights_do_not_fit_and_a_folder_as_out(tmp_path):
    other = VDNConfig("vdn_tiny", "resnet18", input_size=64, deconv_filters=32)
    save_checkpoint(make_checkpoint(TINY, VDN.from_config(other), {}), tmp_path / "wrong.pt")
    with pytest.raises(ValueError, match="does not fit config"):
        export_checkpoint(tmp_path / "wrong.pt", tmp_path / "out.pt")
    assert not (tmp_path / "out.pt").exists()
    save_checkpoint(make_checkpoint(TINY, VDN.from_config(TINY), {}), tmp_path / "good.pt")
    (tmp_path / "folder").mkdir()
    assert export_main(["--checkpoint", str(tmp_path / "good.pt"), "--out", str(tmp_path / "folder"), "--force"]) == 2


def test_export_of_several_checkpoints_averages_their_weights(tmp_path):
    first, second = tmp_path / "stage1.pt", tmp_path / "stage2.pt"
    later = VDNConfig("vdn_tiny", "resnet18", input_size=64, deconv_filters=16, epochs=3, lr=1e-4)
    save_checkpoint(make_checkpoint(TINY, lively_model(seed=0), {"epochs": 1}), first)
    save_checkpoint(make_checkpoint(later, lively_model(seed=1), {"epochs": 3}), second)
    out = tmp_path / "soup.pt"
    assert export_main(["--checkpoint", str(first), str(second), "--out", str(out)]) == 0
    soup, a, b = (read_checkpoint(p)["state_dict"] for p in (out, first, second))
    mean = (a["deconv.0.weight"] + b["deconv.0.weight"]) / 2
    assert torch.allclose(soup["deconv.0.weight"].float(), mean, atol=1e-3)
    assert not torch.allclose(mean, a["deconv.0.weight"], atol=1e-3)
    assert torch.allclose(soup["backbone.bn1.running_mean"], (a["backbone.bn1.running_mean"] + b["backbone.bn1.running_mean"]) / 2)
    meta = read_checkpoint(out)["meta"]
    assert meta["averaged_from"] == [str(first), str(second)] and meta["epochs"] == 3
    assert read_checkpoint(out)["config"] == later.to_dict()


def test_averaging_refuses_checkpoints_of_other_configs_by_name(tmp_path):
    save_checkpoint(make_checkpoint(TINY, lively_model(), {}), tmp_path / "tiny.pt")
    other = VDNConfig("vdn_other", "resnet18", input_size=64, deconv_filters=16)
    save_checkpoint(make_checkpoint(other, VDN.from_config(other), {}), tmp_path / "other.pt")
    with pytest.raises(ValueError, match=r"other\.pt: config 'vdn_other' differs from 'vdn_tiny'"):
        export_checkpoint([tmp_path / "other.pt", tmp_path / "tiny.pt"], tmp_path / "out.pt")
    wider = VDNConfig("vdn_tiny", "resnet18", input_size=64, deconv_filters=32)
    save_checkpoint(make_checkpoint(wider, VDN.from_config(wider), {}), tmp_path / "wider.pt")
    with pytest.raises(ValueError, match="wider.pt does not fit config vdn_tiny"):
        export_checkpoint([tmp_path / "wider.pt", tmp_path / "tiny.pt"], tmp_path / "out.pt")
    assert not (tmp_path / "out.pt").exists()


class _Payload:
    """An object a pickle would rebuild by calling `Path.touch`: what an untrusted checkpoint could run."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_a_checkpoint_holding_code_is_refused_without_running_it_or_advising_to(tmp_path):
    marker, evil = tmp_path / "ran", tmp_path / "evil.pt"
    torch.save({"config": {}, "state_dict": {}, "meta": {}, "payload": _Payload(marker)}, evil)
    with pytest.raises(ValueError, match="evil.pt: not a loadable VDN checkpoint: it holds objects") as info:
        read_checkpoint(evil)
    assert not marker.exists() and "weights_only=False" not in str(info.value)


def test_damaged_and_non_finite_checkpoints_are_refused_naming_why(tmp_path):
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(ValueError, match="damaged.pt: not a loadable VDN checkpoint: the file is damaged") as info:
        read_checkpoint(damaged)
    assert "weights_only=False" not in str(info.value)
    ckpt = make_checkpoint(TINY, VDN.from_config(TINY), {})
    name = next(k for k, v in ckpt["state_dict"].items() if v.is_floating_point())
    ckpt["state_dict"][name] = torch.full_like(ckpt["state_dict"][name], float("nan"))
    torch.save(ckpt, tmp_path / "nan.pt")
    with pytest.raises(ValueError, match=rf"nan.pt: field state_dict: '{re.escape(name)}' holds NaN or infinite"):
        read_checkpoint(tmp_path / "nan.pt")
