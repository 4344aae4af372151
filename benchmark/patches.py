"""Split → meter patches (DESIGN §7) → batches, and method answers back to original image pixels.

Patches are made with `benchmark.geometry` only. Ground truth is used here for one thing, placing
the mask of a mask perturbation; a method receives nothing but the patch pixels.
"""

from __future__ import annotations

from collections import deque
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import cv2
import numpy as np

from pointer10k.groundtruth import DatasetError, ImageRecord, Meter
from pointer10k.protocol import PATCH_SCALE
from pointer10k.resize import check_decodes

from .geometry import Perturbation, apply_affine, apply_linear, invert_affine, warp_patch
from .method import PointerEstimate
from .predictions import Prediction


@dataclass(frozen=True)
class MeterPatch:
    """One meter's patch as a method sees it, and the affine (original → patch) that made it."""

    image_id: int
    meter_id: int
    affine: np.ndarray
    pixels: np.ndarray


def read_image(image_dir: str | Path, record: ImageRecord) -> np.ndarray:
    """The BGR pixels of `record`; raise DatasetError naming the file if it is missing, truncated or mis-sized
    (OpenCV only warns of a truncated JPEG, without naming it, and pads it grey)."""
    path = Path(image_dir) / record.file_name
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError(f"{path}: image {record.id}: file missing or not a readable image")
    check_decodes(path)
    if image.shape[:2] != (record.height, record.width):
        raise DatasetError(f"{path}: image {record.id}: pixels are {image.shape[1]}×{image.shape[0]}, "
                           f"annotation says width {record.width}, height {record.height}")
    return image


def meter_patch(image: np.ndarray, image_id: int, meter: Meter, size: int,
                perturbation: Perturbation = Perturbation()) -> MeterPatch:
    """The (perturbed) `size`×`size` patch of `meter`: warp by the patch affine, zero-pad a shrunk
    patch (s < 1), then mask the tips or tails if asked."""
    affine = perturbation.affine(meter.bbox, size)
    tips = apply_affine(affine, np.array([p.tip for p in meter.pointers]).reshape(-1, 2))
    tails = apply_affine(affine, np.array([p.tail for p in meter.pointers]).reshape(-1, 2))
    pixels = perturbation.apply(warp_patch(image, affine, size), tips, tails)
    return MeterPatch(image_id=image_id, meter_id=meter.id, affine=affine, pixels=pixels)


def image_patches(image_dir: str | Path, record: ImageRecord, size: int,
                  perturbation: Perturbation = Perturbation()) -> list[MeterPatch]:
    image = read_image(image_dir, record)
    return [meter_patch(image, record.id, m, size, perturbation) for m in record.meters]


class PatchPrefetcher:
    """(record, its patches) in the order of `records`, decoded and warped up to `prefetch` images ahead in threads.

    `wait_idle()` blocks until no decoding is under way, so that a timed method call has the CPU to
    itself: on this 2-core machine the decode threads otherwise ran during the timed calls and took
    their share of the cores (the runner's rate came out lower than with every patch decoded first).
    """

    def __init__(self, records: Sequence[ImageRecord], image_dir: str | Path, size: int,
                 perturbation: Perturbation = Perturbation(), workers: int = 2, prefetch: int = 8):
        self.records, self.image_dir, self.size, self.perturbation = records, image_dir, size, perturbation
        self.workers, self.prefetch = max(1, workers), max(1, prefetch)
        self._pending: deque = deque()

    def __iter__(self) -> Iterator[tuple[ImageRecord, list[MeterPatch]]]:
        with ThreadPoolExecutor(max_workers=self.workers) as pool:
            def submit(record: ImageRecord) -> None:
                self._pending.append((record, pool.submit(image_patches, self.image_dir, record, self.size,
                                                          self.perturbation)))

            items = iter(self.records)
            for record in items:
                submit(record)
                if len(self._pending) >= self.prefetch:
                    break
            while self._pending:
                record, future = self._pending.popleft()
                next_record = next(items, None)
                if next_record is not None:
                    submit(next_record)
                yield record, future.result()

    def wait_idle(self) -> None:
        """Return once every image submitted so far is decoded (or failed: its error surfaces when iterated)."""
        wait([future for _, future in list(self._pending)])


def iter_image_patches(records: Sequence[ImageRecord], image_dir: str | Path, size: int,
                       perturbation: Perturbation = Perturbation(), workers: int = 2,
                       prefetch: int = 8) -> Iterator[tuple[ImageRecord, list[MeterPatch]]]:
    """(record, its patches) in the order of `records`; decoding and warping run ahead in threads."""
    return iter(PatchPrefetcher(records, image_dir, size, perturbation, workers, prefetch))


def batched(patches: Iterable[MeterPatch], batch_size: int) -> Iterator[list[MeterPatch]]:
    """Group patches into lists of at most `batch_size`."""
    if batch_size < 1:
        raise ValueError(f"batch size must be at least 1, got {batch_size}")
    batch: list[MeterPatch] = []
    for patch in patches:
        batch.append(patch)
        if len(batch) == batch_size:
            yield batch
            batch = []
    if batch:
        yield batch


def stack(batch: Sequence[MeterPatch]) -> np.ndarray:
    """The N × S × S × 3 uint8 array a `PatchMethod` receives."""
    return np.ascontiguousarray(np.stack([p.pixels for p in batch]), dtype=np.uint8)


def to_original(estimates: Iterable[PointerEstimate], affine: np.ndarray, image_id: int,
                meter_id: int | None = None) -> list[Prediction]:
    """Map pointer estimates made in patch pixels back to the original image through the inverse affine."""
    inverse = invert_affine(affine)
    out = []
    for e in estimates:
        tip = apply_affine(inverse, e.tip)
        direction = apply_linear(inverse, e.direction)
        out.append(Prediction(image_id=image_id, tip=(float(tip[0]), float(tip[1])),
                              direction=(float(direction[0]), float(direction[1])), score=float(e.score),
                              meter_id=meter_id if meter_id is not None else e.meter_id))
    return out


def identity_box(size: int) -> tuple[float, float, float, float]:
    """The meter box whose patch, by the patch protocol, is the whole `size`×`size` image unchanged.

    Exported perturbed patches carry this box, so that running the patch protocol on them again
    hands a method exactly the pixels the in-process perturbed run hands it.
    """
    w = size / PATCH_SCALE
    x = size / 2.0 - w / 2.0
    return (x, x, w, w)


def transform_meter(meter: Meter, affine: np.ndarray, bbox=None) -> Meter:
    """`meter` with its pointers mapped through `affine` (and its box replaced by `bbox` if given)."""
    pointers = tuple(
        replace(p, tip=tuple(map(float, apply_affine(affine, p.tip))),
                tail=tuple(map(float, apply_affine(affine, p.tail))))
        for p in meter.pointers)
    if bbox is None:
        corners = apply_affine(affine, [meter.bbox[:2], (meter.bbox[0] + meter.bbox[2], meter.bbox[1] + meter.bbox[3])])
        bbox = (float(corners[0, 0]), float(corners[0, 1]),
                float(corners[1, 0] - corners[0, 0]), float(corners[1, 1] - corners[0, 1]))
    return Meter(id=meter.id, image_id=meter.image_id, bbox=tuple(bbox), pointers=pointers)
