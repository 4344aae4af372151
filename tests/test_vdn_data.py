"""VDN training data: patches through the patch protocol, augmentation that moves labels with pixels, seeding."""

import cv2
import numpy as np
import pytest
import torch

from baselines.vdn.data import Augmentation, EpochSampler, MeterPatches, read_image_for
from baselines.vdn.targets import make_targets
from benchmark.geometry import apply_affine, patch_affine, warp_patch
from vdn_tiny_dataset import make_tiny_dataset


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return make_tiny_dataset(tmp_path_factory.mktemp("tiny"))


def dark_at(patch, point):
    x, y = int(np.floor(point[0])), int(np.floor(point[1]))
    return patch[y - 1:y + 2, x - 1:x + 2].min() < 110


def test_unaugmented_sample_is_the_protocol_patch(root):
    ds = MeterPatches.from_split(root, "train", 64, 16)
    patch, affine, tips, tails = ds.patch(0)
    meter = ds.meters[0]
    record = ds.records[meter.image_id]
    image = cv2.imread(str(ds.image_dir / record.file_name))
    assert np.allclose(affine, patch_affine(meter.bbox, 64))
    assert np.array_equal(patch, warp_patch(image, affine, 64))
    assert np.allclose(tips, apply_affine(affine, [p.tip for p in meter.pointers]))
    sample = ds[0]
    assert sample["image"].dtype == torch.uint8 and sample["image"].shape == (64, 64, 3)
    assert sample["heatmap"].shape == (1, 16, 16) and sample["scalar"].shape == (2, 16, 16)


def test_augmented_pointers_stay_on_their_pixels(root):
    ds = MeterPatches.from_split(root, "train", 96, 24, augment=True, seed=3)
    checked = 0
    for epoch in range(4):
        for i in range(len(ds)):
            patch, _, tips, tails = ds.patch(i, epoch)
            for tip, tail in zip(tips, tails):
                mid = (tip + tail) / 2
                if 2 <= mid.min() and mid.max() < 94:
                    assert dark_at(patch, mid), (epoch, i, mid)
                    checked += 1
    assert checked > 20


def test_flip_mirrors_tips_and_directions(root):
    plain = MeterPatches.from_split(root, "train", 64, 16)
    flip = Augmentation(rotation_p=0.0, scale=0.0, hflip_p=1.0, vflip_p=0.0)
    flipped = MeterPatches.from_split(root, "train", 64, 16, augment=True, augmentation=flip)
    _, _, tips, tails = plain.patch(1)
    patch, _, ftips, ftails = flipped.patch(1)
    assert np.allclose(ftips[:, 0], 64 - tips[:, 0], atol=1e-4) and np.allclose(ftips[:, 1], tips[:, 1], atol=1e-4)
    d, fd = tips - tails, ftips - ftails
    assert np.allclose(fd, d * [-1, 1], atol=1e-4)
    # Targets are made after augmentation, from the flipped labels.
    expected_h, expected_v = make_targets(ftips / 4, fd, 16)
    sample = flipped[1]
    assert np.allclose(sample["heatmap"][0].numpy(), expected_h) and np.allclose(sample["scalar"].numpy(), expected_v)
    assert not np.allclose(plain[1]["scalar"].numpy(), expected_v)


def test_samples_are_keyed_by_seed_epoch_and_index(root):
    ds = MeterPatches.from_split(root, "train", 64, 16, augment=True, seed=1)
    a, b, c = ds[(2, 3)], ds[(2, 3)], ds[(3, 3)]
    assert torch.equal(a["image"], b["image"]) and torch.equal(a["heatmap"], b["heatmap"])
    assert not torch.equal(a["image"], c["image"])


def test_epoch_sampler_resumes_mid_epoch():
    full = list(EpochSampler(20, seed=5, epoch=2))
    assert sorted(i for _, i in full) == list(range(20)) and all(e == 2 for e, _ in full)
    assert list(EpochSampler(20, seed=5, epoch=2, start=12)) == full[12:]
    assert full != list(EpochSampler(20, seed=5, epoch=3))


def test_reduced_jpeg_read_matches_full_resolution(tmp_path):
    yy, xx = np.mgrid[0:800, 0:800]
    image = np.stack([(xx * 0.3) % 255, (yy * 0.3) % 255, np.full_like(xx, 128)], -1).astype(np.uint8)
    cv2.circle(image, (400, 400), 200, (0, 0, 0), 12)
    path = tmp_path / "big.jpg"
    cv2.imwrite(str(path), image, [cv2.IMWRITE_JPEG_QUALITY, 95])
    affine = patch_affine((50.0, 50.0, 700.0, 700.0), 64)
    reduced, factor = read_image_for(path, 875.0, 64)
    assert factor == 8 and reduced.shape[0] == 100
    fast = warp_patch(reduced, affine @ np.diag([factor, factor, 1.0]), 64)
    full = warp_patch(cv2.imread(str(path)), affine, 64)
    assert np.abs(fast.astype(int) - full.astype(int)).mean() < 6
