"""VDNEnsembleMethod: several VDNs on every patch, each at its own input size, their pointers pooled."""

import numpy as np
import pytest
import torch

from baselines.vdn import ensemble
from baselines.vdn.checkpoint import load_model, make_checkpoint, save_checkpoint
from baselines.vdn.configs import VDNConfig
from baselines.vdn.ensemble import VDNEnsembleMethod
from baselines.vdn.method import VDNMethod
from baselines.vdn.targets import make_targets
from benchmark.method import load_method
from test_vdn_method import TINY, MapsNetwork, lively_model

pytestmark = pytest.mark.usefixtures("one_thread")

TINY_128 = VDNConfig("vdn_tiny_128", "resnet18", input_size=128, deconv_filters=16)


def maps_member(config: VDNConfig, pointers_per_patch) -> VDNMethod:
    """A member whose patch k (all pixels = k) has the given (heatmap-pixel tip, direction) pointers."""
    side = config.input_size // 4
    maps = [make_targets([t for t, _ in p], [d for _, d in p], side) if p else
            (np.zeros((side, side), np.float32), np.zeros((2, side, side), np.float32)) for p in pointers_per_patch]
    network = MapsNetwork(torch.stack([torch.from_numpy(h)[None] for h, _ in maps]),
                          torch.stack([torch.from_numpy(v) for _, v in maps]))
    return VDNMethod.from_model(network, config, precision="fp32")


def constant_patches(side: int, count: int) -> np.ndarray:
    return np.stack([np.full((side, side, 3), k, np.uint8) for k in range(count)])


def test_a_smaller_members_tips_are_scaled_to_the_ensembles_patch_exactly():
    small = maps_member(TINY, [[((5.3, 9.8), (1.0, -2.0))], []])    # 64 px input, stride 4
    large = maps_member(TINY_128, [[], []])
    method = VDNEnsembleMethod.from_members([small, large])
    assert method.input_size == 128 and method.name == "vdn-tiny+vdn-tiny-128"
    answers = method.predict_patches(constant_patches(128, 2))
    assert [len(a) for a in answers] == [1, 0]
    assert answers[0][0].tip == pytest.approx((2 * 4 * 5.3, 2 * 4 * 9.8), abs=4e-3)
    unit = np.array([1.0, -2.0]) / np.sqrt(5)
    assert np.asarray(answers[0][0].direction) / np.hypot(*answers[0][0].direction) == pytest.approx(unit, abs=1e-5)


def test_members_sights_of_one_pointer_are_merged_and_distinct_pointers_kept():
    # Both members see the pointer near (40, 40) of the 128 px patch, about a pixel apart; only the
    # large member sees the one near (100, 20).
    small = maps_member(TINY, [[((5.0, 5.0), (0.0, 1.0))]])                       # (40, 40) in the patch
    large = maps_member(TINY_128, [[((10.25, 10.0), (0.0, 1.0)), ((25.0, 5.0), (1.0, 0.0))]])  # (41, 40), (100, 20)
    answers = VDNEnsembleMethod.from_members([small, large]).predict_patches(constant_patches(128, 1))[0]
    assert len(answers) == 2
    merged = min(answers, key=lambda e: e.tip[0])
    assert 40.0 < merged.tip[0] < 41.0 and merged.tip[1] == pytest.approx(40.0, abs=0.05)
    assert max(answers, key=lambda e: e.tip[0]).tip == pytest.approx((100.0, 20.0), abs=0.05)
    assert answers[0].score >= answers[1].score


def test_loaded_by_name_with_checkpoints_each_member_at_its_own_size(tmp_path):
    for name, config, seed in (("a.pt", TINY, 0), ("b.pt", TINY_128, 1)):
        save_checkpoint(make_checkpoint(config, lively_model(config, seed), {}), tmp_path / name)
    method = load_method("vdn-ensemble", {"checkpoints": [str(tmp_path / "a.pt"), str(tmp_path / "b.pt")],
                                          "precision": "fp32"})
    assert [m.input_size for m in method.members] == [64, 128]
    assert method.model_size_mb() == pytest.approx(sum(m.model_size_mb() for m in method.members))
    patches = np.random.default_rng(3).integers(0, 256, (2, 128, 128, 3), dtype=np.uint8)
    pooled = method.predict_patches(patches)
    assert len(pooled) == 2 and all(len(p) > 0 for p in pooled)
    large_alone = method.members[1].predict_patches(patches)
    # The strongest pointer of a patch is a seed of the pool: its score is the best of both members'.
    for got, large in zip(pooled, large_alone):
        assert got[0].score >= large[0].score - 1e-6
    assert method.predict_patches(np.zeros((0, 128, 128, 3), np.uint8)) == []


def test_bad_members_and_inputs_are_refused(tmp_path):
    save_checkpoint(make_checkpoint(TINY, lively_model(), {}), tmp_path / "a.pt")
    a = str(tmp_path / "a.pt")
    with pytest.raises(ValueError, match="checkpoints="):
        VDNEnsembleMethod(checkpoint=a)
    for bad in (a, [a], [a, a], [a, 3], []):
        with pytest.raises(ValueError, match="checkpoints must"):
            VDNEnsembleMethod(checkpoints=bad)
    with pytest.raises(ValueError, match="no VDN checkpoint"):
        VDNEnsembleMethod(checkpoints=[a, str(tmp_path / "missing.pt")])
    with pytest.raises(ValueError, match="two or more members"):
        VDNEnsembleMethod.from_members([maps_member(TINY, [[]])])
    pair = VDNEnsembleMethod.from_members([maps_member(TINY, [[]]), maps_member(TINY_128, [[]])])
    with pytest.raises(ValueError, match="N × S × S × 3"):
        pair.predict_patches(np.zeros((1, 64, 32, 3), np.uint8))


def test_the_shipped_members_are_the_256_and_384_px_networks():
    configs = [load_model(path)[1] for path in ensemble.DEFAULT_MEMBERS]
    assert [(c.name, c.input_size) for c in configs] == [("vdn_r18_256", 256), ("vdn_r18_384", 384)]
