"""Training data: one sample per meter, cut by the suite's patch protocol, augmented, with targets made afterwards.

The paper's rotation (±90° with p = 0.5) and scale (±2 %) are an affine about the patch centre
composed with `benchmark.geometry.patch_affine`, so each patch is ONE `warp_patch` from the
original image (rotating a finished patch would need content from outside it) and its pointers
move through the very same matrix. Flips and photometric augmentation (blur, noise, contrast,
colour, JPEG) are an albumentations pipeline whose KeypointParams move tips and tails with the
pixels; a flip mirrors each direction too, as it should, since labels move with pixels.
Randomness is keyed by (seed, epoch, index), so a sample is the same whichever worker makes it,
and a resumed run sees exactly the batches an uninterrupted one would.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import albumentations as A
import cv2
import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from benchmark.geometry import apply_affine, compose_affine, patch_affine, warp_patch
from pointer10k.groundtruth import DatasetError, ImageRecord, Meter, load_split

from .targets import make_targets


@dataclass(frozen=True)
class Augmentation:
    """Augmentation parameters: the paper's rotation and scale, plus flips."""

    rotation_p: float = 0.5
    rotation_deg: float = 90.0
    scale: float = 0.02
    hflip_p: float = 0.5
    vflip_p: float = 0.2


def albumentations_pipeline(aug: Augmentation) -> A.Compose:
    """Flips, then blur, noise, contrast/brightness, colour and JPEG artefacts, as real photographs have them.

    Keypoints go in and out in albumentations' convention (integer = pixel centre): see `patch`.
    Motion blur uses centred, symmetric kernels: the default ones shift the image while the keypoints stay.
    """
    return A.Compose([
        A.HorizontalFlip(p=aug.hflip_p),
        A.VerticalFlip(p=aug.vflip_p),
        A.OneOf([A.GaussianBlur(blur_limit=(3, 5)),
                 A.MotionBlur(blur_limit=(3, 7), allow_shifted=False, direction_range=(0.0, 0.0))], p=0.3),
        A.GaussNoise(std_range=(0.01, 0.06), p=0.3),
        A.RandomBrightnessContrast(brightness_limit=0.25, contrast_limit=0.25, p=0.5),
        A.HueSaturationValue(hue_shift_limit=10, sat_shift_limit=25, val_shift_limit=15, p=0.3),
        A.ImageCompression(quality_range=(40, 95), p=0.3),
    ], keypoint_params=A.KeypointParams(format="xy", remove_invisible=False))


def augmentation_affine(rng: np.random.Generator, size: int, aug: Augmentation) -> np.ndarray:
    """A random rotation and scale about the centre of a `size`² patch (patch → patch)."""
    angle = np.deg2rad(rng.uniform(-aug.rotation_deg, aug.rotation_deg)) if rng.random() < aug.rotation_p else 0.0
    s = rng.uniform(1 - aug.scale, 1 + aug.scale)
    c, si = np.cos(angle), np.sin(angle)
    linear = s * np.array([[c, -si], [si, c]])
    centre = np.array([size / 2.0, size / 2.0])
    return np.hstack([linear, (centre - linear @ centre)[:, None]])


def read_image_for(path: Path, side: float, size: int) -> tuple[np.ndarray, float]:
    """Read `path` at the coarsest JPEG DCT reduction (1, 2, 4, 8) that still resolves a patch of `side` px
    at `size` px; returns the image and its reduction factor (original coordinate = factor × reduced)."""
    factor = 1
    if path.suffix.lower() in (".jpg", ".jpeg"):
        while factor < 8 and side / (factor * 2) >= size:
            factor *= 2
    flag = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
            8: cv2.IMREAD_REDUCED_COLOR_8}[factor]
    image = cv2.imread(str(path), flag)
    if image is None:
        raise DatasetError(f"{path}: image missing or unreadable")
    return image, float(factor)


class MeterPatches(Dataset):
    """Meter patches of one split with their heatmap/scalar targets; items are keyed by (epoch, index)."""

    def __init__(self, records: Sequence[ImageRecord], image_dir: str | Path, input_size: int, heatmap_size: int,
                 sigma: float = 3.0, augment: bool = False, seed: int = 0,
                 augmentation: Augmentation = Augmentation()):
        self.records = {r.id: r for r in records}
        self.meters: list[Meter] = [m for r in records for m in r.meters]
        self.image_dir = Path(image_dir)
        self.input_size, self.heatmap_size, self.sigma = input_size, heatmap_size, sigma
        self.augment, self.seed, self.augmentation = augment, seed, augmentation
        self.pipeline = albumentations_pipeline(augmentation) if augment else None

    @classmethod
    def from_split(cls, root: str | Path, split: str, input_size: int, heatmap_size: int, **kwargs) -> "MeterPatches":
        """The patches of `split` under `root`; a missing image file is an error now, not an epoch later."""
        records, image_dir = load_split(root, split)
        missing = [r.file_name for r in records if not (image_dir / r.file_name).is_file()]
        if missing:
            raise DatasetError(f"{image_dir}: {len(missing)} image file(s) of {split} missing, e.g. {missing[0]} "
                               "(python -m pointer10k verify ROOT checks a dataset)")
        return cls(records, image_dir, input_size, heatmap_size, **kwargs)

    def __len__(self) -> int:
        return len(self.meters)

    def patch(self, index: int, epoch: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(patch uint8 BGR, original → patch affine, tips, tails in patch pixels) of meter `index`."""
        meter = self.meters[index]
        size = self.input_size
        affine = patch_affine(meter.bbox, size)
        rng = np.random.default_rng([self.seed, epoch, index])
        if self.augment:
            affine = compose_affine(augmentation_affine(rng, size, self.augmentation), affine)
        record = self.records[meter.image_id]
        side = size / np.sqrt(abs(np.linalg.det(affine[:, :2])))  # the patch's side in original pixels
        image, factor = read_image_for(self.image_dir / record.file_name, side, size)
        patch = warp_patch(image, compose_affine(affine, np.diag([factor, factor, 1.0])[:2]), size)
        tips = apply_affine(affine, np.array([p.tip for p in meter.pointers]).reshape(-1, 2))
        tails = apply_affine(affine, np.array([p.tail for p in meter.pointers]).reshape(-1, 2))
        if self.pipeline is not None:
            self.pipeline.set_random_seed(int(rng.integers(2 ** 31)))
            n = len(tips)
            out = self.pipeline(image=patch, keypoints=np.vstack([tips, tails]) - 0.5)  # continuous → centres
            patch = out["image"]
            moved = np.asarray(out["keypoints"], dtype=np.float64).reshape(-1, 2) + 0.5
            tips, tails = moved[:n], moved[n:]
        return patch, affine, tips, tails

    def __getitem__(self, key) -> dict[str, torch.Tensor]:
        epoch, index = key if isinstance(key, tuple) else (0, key)
        patch, affine, tips, tails = self.patch(index, epoch)
        k = self.heatmap_size / self.input_size  # continuous coordinates scale exactly
        heatmap, scalar = make_targets(tips * k, tips - tails, self.heatmap_size, self.sigma)
        return {"image": torch.from_numpy(np.ascontiguousarray(patch)), "heatmap": torch.from_numpy(heatmap)[None],
                "scalar": torch.from_numpy(scalar), "affine": torch.from_numpy(affine), "index": index}


def worker_init(_worker_id: int) -> None:
    """DataLoader workers: one OpenCV thread each, so 2 cores are not oversubscribed."""
    cv2.setNumThreads(1)


class EpochSampler(Sampler):
    """The seeded permutation of epoch `epoch`, as (epoch, index) keys, starting at position `start`."""

    def __init__(self, n: int, seed: int, epoch: int, start: int = 0, shuffle: bool = True):
        self.n, self.seed, self.epoch, self.start, self.shuffle = n, seed, epoch, start, shuffle

    def order(self) -> list[int]:
        if not self.shuffle:
            return list(range(self.n))
        g = torch.Generator().manual_seed(self.seed * 100003 + self.epoch)
        return torch.randperm(self.n, generator=g).tolist()

    def __iter__(self) -> Iterator[tuple[int, int]]:
        return iter([(self.epoch, i) for i in self.order()[self.start:]])

    def __len__(self) -> int:
        return max(self.n - self.start, 0)


class ShardedEpochSampler(EpochSampler):
    """Rank `rank`'s share of epoch `epoch`'s permutation for `world_size` DDP processes, from position `start`.

    Every `world_size`-th key of the permutation, as `DistributedSampler` deals a dataset, with the
    tail dropped so that all ranks take the same number of steps; the ranks' shares are disjoint.
    """

    def __init__(self, n: int, seed: int, epoch: int, rank: int, world_size: int, start: int = 0,
                 shuffle: bool = True):
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} is not in [0, {world_size})")
        super().__init__(n, seed, epoch, start, shuffle)
        self.rank, self.world_size = rank, world_size

    def shard(self) -> list[int]:
        return self.order()[self.rank::self.world_size][:self.n // self.world_size]

    def __iter__(self) -> Iterator[tuple[int, int]]:
        return iter([(self.epoch, i) for i in self.shard()[self.start:]])

    def __len__(self) -> int:
        return max(self.n // self.world_size - self.start, 0)
