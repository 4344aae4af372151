"""Validation during training: the suite's own AP^kp and AP^vd of a model on an un-augmented split."""

from __future__ import annotations

import logging

import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from benchmark.predictions import Prediction

from .configs import VDNConfig
from .data import MeterPatches, worker_init
from .inference import RESIDUAL_THRESHOLD, extract_peaks, peaks_to_image
from .method import InferenceVDN
from .model import VDN

log = logging.getLogger(__name__)


@torch.inference_mode()
def predict_dataset(model: VDN, dataset: MeterPatches, config: VDNConfig, batch_size: int, bf16: bool,
                    workers: int = 0, progress: bool = False) -> list[Prediction]:
    """Predictions in original image pixels for every meter patch of an un-augmented dataset.

    The network runs as the runner runs it (an eval-mode `InferenceVDN`: fp32 heads; under bf16
    autocast the heads gave a bf16 heatmap, and v2 val AP^kp fell from 0.916 to 0.865 for the same
    weights). The pixels differ for large meters: `MeterPatches` decodes a JPEG at a DCT reduction
    where the patch side is over twice the input size, the runner at full size (docs/sections/vdn.md).
    """
    network = InferenceVDN(model, torch.bfloat16 if bf16 else torch.float32)
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=workers, worker_init_fn=worker_init)
    predictions = []
    device = model.mean.device
    for batch in tqdm(loader, desc="validate", leave=False, disable=not progress):
        heatmap, scalar = network(model.preprocess(batch["image"].to(device)))
        peaks = extract_peaks(heatmap.cpu(), scalar.cpu(), config.peak_threshold, config.peak_min_distance,
                              residual_threshold=RESIDUAL_THRESHOLD, sigma=config.sigma)
        for index, affine, patch_peaks in zip(batch["index"].tolist(), batch["affine"].numpy(), peaks):
            meter = dataset.meters[index]
            for tip, direction, score in peaks_to_image(patch_peaks, config.stride, affine):
                predictions.append(Prediction(meter.image_id, tip, direction, score, meter.id))
    return predictions


def validate(model: VDN, dataset: MeterPatches, config: VDNConfig, batch_size: int, bf16: bool,
             workers: int = 0, progress: bool = False) -> dict[str, float] | None:
    """AP^kp and AP^vd of the suite's own scorer on `dataset`, or None while `benchmark.metrics` is unavailable."""
    try:
        from benchmark.metrics import evaluate
    except ImportError as e:
        log.warning("validation skipped: benchmark.metrics.evaluate is not available (%s)", e)
        return None
    predictions = predict_dataset(model, dataset, config, batch_size, bf16, workers, progress)
    if not predictions:  # nothing above the threshold yet (early epochs): AP is 0 by definition
        return {"ap_kp": 0.0, "ap_vd": 0.0, "ap_mean": 0.0}
    metrics = evaluate(list(dataset.records.values()), predictions)
    ap_kp, ap_vd = float(metrics["oks"]["AP"]), float(metrics["vds"]["AP"])
    return {"ap_kp": ap_kp, "ap_vd": ap_vd, "ap_mean": (ap_kp + ap_vd) / 2}
