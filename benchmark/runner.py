"""The one-command benchmark as a Python API: method × split [× perturbation] → a scored run folder.

`predict_split` feeds a method (patch or whole-image interface) and maps its answers to original
image pixels; `score_split` scores them (going back to the source dataset for an exported perturbed
set); `run` does both and writes the run folder (DESIGN §8) atomically: predictions.json,
metrics.json, timing.json, table.md, table.csv and optionally visualize.png.
"""

from __future__ import annotations

import logging
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
from tqdm import tqdm

from pointer10k import fileio
from pointer10k.groundtruth import DatasetError, ImageRecord, first_images, load_split, split_paths
from pointer10k.protocol import SPLIT_ALIASES, canonical_split

from .geometry import Perturbation
from .method import BUILTIN_METHODS, ImageMethod, MeterBox, PatchMethod, PointerEstimate, load_method
from .patches import (
    MeterPatch, PatchPrefetcher, batched, identity_box, meter_patch, read_image, stack, to_original,
)
from .perturb import DEFAULT_PATCH_SIZE, ExportedSet, load_export, to_source
from .predictions import Prediction, save_predictions
from .timing import MethodClock, timing_record

log = logging.getLogger(__name__)

DEFAULT_BATCH_SIZE = 16
RESULTS_DIR = Path("results")


@dataclass
class Inference:
    """A method's predictions on a split (original pixels), its clock, and the patches kept for drawing."""

    predictions: list[Prediction]
    clock: MethodClock
    unit: str
    seconds: float
    kept: dict[tuple[int, int], MeterPatch] = field(default_factory=dict)


@dataclass
class RunResult:
    out_dir: Path | None
    metrics: dict
    timing: dict
    table: pd.DataFrame
    predictions: list[Prediction]


def predict_split(method: ImageMethod | PatchMethod, records: Sequence[ImageRecord], image_dir: str | Path,
                  perturbation: Perturbation = Perturbation(), batch_size: int = DEFAULT_BATCH_SIZE,
                  keep: set[tuple[int, int]] | frozenset = frozenset(), patch_size: int = DEFAULT_PATCH_SIZE,
                  progress: bool = True) -> Inference:
    """Run `method` on every meter of `records`; predictions come back in original image pixels.

    A `PatchMethod` gets batches of (perturbed) patches. An `ImageMethod` gets whole images and
    their meter boxes, or, under a perturbation, each perturbed `patch_size` patch as an image with
    the identity box (exactly as it would see an exported perturbed set). The first call is the
    warm-up and is not timed; `keep` names (image id, meter id) patches to retain for drawing.
    """
    started = time.perf_counter()
    if isinstance(method, PatchMethod):
        return _predict_patches(method, records, image_dir, perturbation, batch_size, keep, progress, started)
    if isinstance(method, ImageMethod):
        return _predict_images(method, records, image_dir, perturbation, keep, patch_size, progress, started)
    raise TypeError(f"{type(method).__name__} is neither an ImageMethod nor a PatchMethod")


def _predict_patches(method, records, image_dir, perturbation, batch_size, keep, progress, started):
    clock, predictions, kept = MethodClock(), [], {}
    n_meters = sum(len(r.meters) for r in records)
    bar = tqdm(total=n_meters, desc=f"{method.name} {perturbation.label}", unit="patch", disable=not progress)
    prefetcher = PatchPrefetcher(records, image_dir, method.input_size, perturbation)
    patches = (p for _, ps in prefetcher for p in ps)
    first = None
    for batch in batched(patches, batch_size):
        pixels = stack(batch)
        prefetcher.wait_idle()  # the timed call gets the CPU to itself: "the method alone"
        clock.start()
        answers = method.predict_patches(pixels)
        clock.stop(len(batch), warmup=first is None)
        if first is None:
            first = pixels
        for patch, estimates in zip(batch, checked_answers(method, answers, len(batch))):
            predictions += to_original(estimates, patch.affine, patch.image_id, patch.meter_id)
            if (patch.image_id, patch.meter_id) in keep:
                kept[(patch.image_id, patch.meter_id)] = patch
        bar.update(len(batch))
    bar.close()
    if first is not None and clock.items == 0:  # a single batch: time it once more, now warm
        clock.start()
        method.predict_patches(first)
        clock.stop(len(first))
    return Inference(predictions, clock, "patches", time.perf_counter() - started, kept)


def predict_image(method: ImageMethod | PatchMethod, image: np.ndarray, record: ImageRecord) -> list[Prediction]:
    """`method`'s pointers in the meters of one in-memory image, untimed, as `predict_split` finds them."""
    if isinstance(method, PatchMethod):
        patches = [meter_patch(image, record.id, m, method.input_size) for m in record.meters]
        answers = checked_answers(method, method.predict_patches(stack(patches)) if patches else [], len(patches))
        return [p for patch, estimates in zip(patches, answers)
                for p in to_original(estimates, patch.affine, record.id, patch.meter_id)]
    if isinstance(method, ImageMethod):
        return _image_predictions(method, record.id, method.predict(image, [MeterBox(m.id, m.bbox)
                                                                            for m in record.meters]))
    raise TypeError(f"{type(method).__name__} is neither an ImageMethod nor a PatchMethod")


def _image_predictions(method, image_id: int, estimates) -> list[Prediction]:
    """An ImageMethod's answer for one whole image as Predictions (it names each pointer's meter)."""
    return [Prediction(image_id, tuple(map(float, e.tip)), tuple(map(float, e.direction)), float(e.score), e.meter_id)
            for e in checked_estimates(method, estimates)]


def checked_answers(method, answers, n_patches: int) -> list[list[PointerEstimate]]:
    """A PatchMethod's answer for a batch: one checked list of PointerEstimates per patch, or a ValueError."""
    if len(answers) != n_patches:
        raise ValueError(f"method {method.name}: predict_patches returned {len(answers)} lists for {n_patches} patches")
    return [checked_estimates(method, estimates) for estimates in answers]


def checked_estimates(method, estimates) -> list[PointerEstimate]:
    """A method's answer for one patch or image: a list of PointerEstimates, or a ValueError naming the method."""
    estimates = list(estimates)
    wrong = next((e for e in estimates if not isinstance(e, PointerEstimate)), None)
    if wrong is not None:
        raise ValueError(f"method {method.name}: returned a {type(wrong).__name__} ({wrong!r:.60}) where a "
                         "benchmark.method.PointerEstimate(tip, direction, score) was expected")
    return estimates


def _predict_images(method, records, image_dir, perturbation, keep, patch_size, progress, started):
    clock, predictions, kept = MethodClock(), [], {}
    perturbed = perturbation.kind != "none"
    box = identity_box(patch_size)
    warm, last = False, None  # `last`: the arguments of the latest call, to time once more if it was the only one
    for record in tqdm(records, desc=f"{method.name} {perturbation.label}", unit="image", disable=not progress):
        image = read_image(image_dir, record)
        if not perturbed:
            meters = [MeterBox(m.id, m.bbox) for m in record.meters]
            clock.start()
            estimates = method.predict(image, meters)
            clock.stop(1, warmup=not warm)
            warm, last = True, (image, meters)
            predictions += _image_predictions(method, record.id, estimates)
            for m in record.meters:
                if (record.id, m.id) in keep:
                    kept[(record.id, m.id)] = meter_patch(image, record.id, m, patch_size)
            continue
        for m in record.meters:
            patch = meter_patch(image, record.id, m, patch_size, perturbation)
            clock.start()
            estimates = method.predict(patch.pixels, [MeterBox(m.id, box)])
            clock.stop(1, warmup=not warm)
            warm, last = True, (patch.pixels, [MeterBox(m.id, box)])
            predictions += to_original(checked_estimates(method, estimates), patch.affine, record.id, m.id)
            if (record.id, m.id) in keep:
                kept[(record.id, m.id)] = patch
    if last is not None and clock.items == 0:  # a single call: time it once more, now warm
        clock.start()
        method.predict(*last)
        clock.stop(1)
    return Inference(predictions, clock, "patches" if perturbed else "images", time.perf_counter() - started, kept)


def score_split(records: Sequence[ImageRecord], predictions: Sequence[Prediction],
                exported: ExportedSet | None = None) -> dict:
    """The metrics.json content; on an exported set, scored against the source in original pixels."""
    from .metrics import evaluate

    if exported is not None:
        records, predictions = to_source(predictions, exported, image_ids=[r.id for r in records])
    return evaluate(list(records), list(predictions))


def method_slug(spec: str | ImageMethod | PatchMethod, method: ImageMethod | PatchMethod) -> str:
    """Folder-name form of a method: the built-in name, else the method's `name`."""
    if isinstance(spec, str) and spec in BUILTIN_METHODS:
        return spec
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", getattr(method, "name", type(method).__name__)).strip("-") or "method"


def default_out_dir(slug: str, split: str, perturbation: Perturbation) -> Path:
    short = next((alias for alias, full in SPLIT_ALIASES.items() if full == split), split)
    name = f"{slug}-{short}"
    if perturbation.kind != "none":
        name += f"-{perturbation.kind}_{perturbation.value:g}"
    return RESULTS_DIR / name


def resolve_data(data: str | Path | None, progress: bool = True) -> Path:
    """`data`, or the embedded default dataset (built on first use, with progress bars unless not `progress`),
    with its location logged."""
    if data is not None:
        return Path(data)
    from .defaults import ensure_default_dataset

    root = ensure_default_dataset(progress=progress)
    log.info("dataset: Pointer-Synth default at %s", root)
    return root


def run_inputs(root: Path, model: object | None) -> list[Path]:
    """What a run reads and its output must not replace: the dataset and the method's checkpoint, if it has one."""
    checkpoint = getattr(model, "checkpoint", None)
    return [root, *([Path(checkpoint)] if isinstance(checkpoint, (str, Path)) else [])]


def run(method: str | ImageMethod | PatchMethod = "vdn", data: str | Path | None = None, split: str = "test", *,
        checkpoint: str | Path | None = None, perturb: str | Perturbation | None = None, limit: int | None = None,
        batch_size: int = DEFAULT_BATCH_SIZE, device: str | None = None, out: str | Path | None = None,
        visualize: int = 0, force: bool = False, progress: bool = True, seed: int = 0,
        write: bool = True, method_options: dict | None = None) -> RunResult:
    """Score `method` on `split` of `data` (default: the embedded Pointer-Synth) and write the run folder."""
    from .metrics import save_metrics
    from .tables import metrics_table, table_csv, table_markdown

    perturbation = perturb if isinstance(perturb, Perturbation) else Perturbation.parse(perturb)
    split = canonical_split(split)
    root = resolve_data(data, progress)
    records, image_dir = load_split(root, split)
    exported = load_export(split_paths(root, split)[0])
    if exported is not None and perturbation.kind != "none":
        raise ValueError(f"{root} is already a perturbed set ({exported.perturbation.label}); run it without --perturb")
    if not records:
        raise DatasetError(f"{root}: split {split} has no images: nothing to run or score")
    records = first_images(records, limit)
    model = method if isinstance(method, (ImageMethod, PatchMethod)) else load_method(
        method, method_options, checkpoint=checkpoint, device=device, batch_size=batch_size)
    if exported is not None and isinstance(model, PatchMethod) and model.input_size != exported.patch_size:
        log.warning("method input size %d differs from the exported patch size %d: the patches are resized, "
                    "so the numbers will differ from the in-process run", model.input_size, exported.patch_size)
    out_dir, inputs = None, run_inputs(root, model)
    if write:
        out_dir = Path(out) if out is not None else default_out_dir(method_slug(method, model), split, perturbation)
        fileio.check_output_path(out_dir, force, inputs=inputs, folder=True)  # before the inference, not after it
    for extra in model.side_outputs():  # a method's own folder may neither land in the run folder nor in the data
        here = Path(extra).resolve()
        if out_dir is not None and out_dir.resolve() in (here, *here.parents):
            raise ValueError(f"{extra}: the method's own output folder lies in the run folder {out_dir}; "
                             "choose one outside it")
        fileio.check_output_path(extra, inputs=inputs)

    keep = _pick_samples(records, visualize, seed)
    patch_size = exported.patch_size if exported is not None else DEFAULT_PATCH_SIZE
    inference = predict_split(model, records, image_dir, perturbation, batch_size, keep, patch_size, progress)
    timing = timing_record(model, inference.clock, inference.unit, batch_size, len(records), inference.seconds)
    timing.update(perturbation=perturbation.label, data=str(root), split=split, method_options=method_options or {})
    name = getattr(model, "name", type(model).__name__)
    if not write:
        metrics = score_split(records, inference.predictions, exported)
        return RunResult(None, metrics, timing, metrics_table(metrics), inference.predictions)

    with fileio.atomic_output_dir(out_dir, force=force, inputs=inputs) as tmp:
        tmp = Path(tmp)
        # Saving validates the predictions (DESIGN §5), so nothing invalid is ever scored.
        save_predictions(tmp / "predictions.json", inference.predictions, method=name, split=split,
                         image_ids=None if limit is None else [r.id for r in records])
        metrics = score_split(records, inference.predictions, exported)
        table = metrics_table(metrics)
        fileio.atomic_write_json(tmp / "timing.json", timing)
        fileio.atomic_write_text(tmp / "table.md", table_markdown(table))
        fileio.atomic_write_text(tmp / "table.csv", table_csv(table))
        if visualize:
            from .visualize import draw_grid

            draw_grid(records, inference, tmp / "visualize.png")
        save_metrics(tmp / "metrics.json", metrics)  # last: its presence means a complete run
    log.debug("wrote %s", out_dir)
    return RunResult(out_dir, metrics, timing, table, inference.predictions)


def _pick_samples(records: Sequence[ImageRecord], k: int, seed: int) -> set[tuple[int, int]]:
    """K (image id, meter id) pairs drawn at random (seeded) for the Fig. 7-style grid."""
    pairs = [(r.id, m.id) for r in records for m in r.meters]
    if k <= 0 or not pairs:
        return set()
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(pairs), size=min(k, len(pairs)), replace=False)
    return {pairs[i] for i in sorted(chosen)}


def table_two_line(metrics: dict, timing: dict) -> str:
    """One Table II row: AP^kp, AP^vd, rate, size, plus how the rate was measured."""
    rate = timing.get(f"{timing['unit']}_per_s")
    size = timing.get("model_size_mb")
    rate_text = f"{rate:.1f} {timing['unit']}/s" if rate else "n/a"
    size_text = f"{size:.1f} MiB" if size is not None else "n/a"
    return (f"Table II  {timing['method']}: AP^kp {metrics['oks']['AP']:.3f}  AP^vd {metrics['vds']['AP']:.3f}  "
            f"AP^vec {metrics['vector']['AP']:.3f}  rate {rate_text}  size {size_text}  "
            f"(batch {timing['batch_size']}, {timing['device']}, {timing['threads']['torch']} torch threads)")
