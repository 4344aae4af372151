"""The reading benchmark: every labelled pointer of a split read end to end and scored against its true reading.

`read_split` gives the readings.csv rows, `reading_metrics` the numbers of reading_metrics.json and
`run_reading` writes both for one configuration (the API under `python -m benchmark.read`). The
pointers come from a method run here, from a prediction file (DESIGN §5, read as data), or from the labels.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any, Collection, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment
from tqdm import tqdm

from benchmark.method import PatchMethod
from benchmark.predictions import Prediction, PredictionFile, load_predictions
from benchmark.reading.failures import NO_POINTER, NO_TEMPLATE, OUT_OF_RANGE, WRONG_DIAL
from benchmark.reading.homography import STAGE_TRUE, HomographyMatcher, HomographyResult
from benchmark.reading.pipeline import INTERPOLATIONS, Candidate, match_meters, read_candidate, template_meters_of
from benchmark.reading.rectify import (
    check_plain_view, checked_patch_scale, frontal_patch_scale, matched_candidates, patch_sides,
)
from benchmark.reading.scale import beyond_error, reading_error
from benchmark.reading.templates import TEMPLATES_DIR, Template, TemplateMeter, load_templates
from benchmark.reading.truth import TrueMeter, TruePointer, load_truth
from pointer10k.groundtruth import DatasetError, ImageRecord, first_images, load_split
from pointer10k.protocol import canonical_split, same_split

log = logging.getLogger(__name__)


READING_THRESHOLDS = (0.5, 1.0, 3.0, 5.0)  # % of span: the acceptance check, and the paper's field figures
READINGS_FILE = "readings.csv"
METRICS_FILE = "reading_metrics.json"
COLUMNS = ("image_id", "meter_id", "pointer_id", "meter_type", "meter_px", "dial", "predicted_dial", "true_value",
           "predicted_value", "beyond", "span", "error_pct", "failure", "homography_stage",
           "pointer_role", "pointer_style", "pivot_style", "visible_fraction")
# Bounds of the meter size bins of `by_meter_size` (px, the box's longer side): how close a robot must get.
METER_SIZE_EDGES = (100, 150, 250, 400)
# Bounds of the bins of `visible_fraction` in `by_pointer_kind`: below 0.35 only the outer end of the
# pointer shows beside the scale (an inner disc or a window edge hides the rest).
VISIBLE_EDGES = (0.35, 0.7, 0.95)
# The readings.csv columns `by_pointer_kind` groups by, and the name of each group in reading_metrics.json.
POINTER_KINDS = {"pointer_role": "role", "pointer_style": "style", "pivot_style": "pivot",
                 "visible_fraction": "visible length"}


def _homographies(record: ImageRecord, image: np.ndarray | None, truth: Mapping[tuple[int, int], TrueMeter],
                  templates: Mapping[str, Template], matcher: HomographyMatcher | None,
                  template_images: dict[str, np.ndarray]) -> dict[int, tuple[TemplateMeter | None, HomographyResult]]:
    """Per meter of `record`: template meter and homography, matched, or the true one where `matcher` is None."""
    out: dict[int, tuple[TemplateMeter | None, HomographyResult]] = {}
    by_template: dict[str, list] = {}
    for meter in record.meters:
        name = truth[(record.id, meter.id)].template
        if name not in templates:
            out[meter.id] = (None, HomographyResult(None, NO_TEMPLATE))
        else:
            by_template.setdefault(name, []).append(meter)
    for name, meters in by_template.items():
        template, boxes = templates[name], [m.bbox for m in meters]
        if matcher is None:
            views = [(None, HomographyResult(None, NO_TEMPLATE)) if k is None else
                     (template.meters[k], HomographyResult(truth[(record.id, m.id)].homography, stage=STAGE_TRUE))
                     for m, k in zip(meters, template_meters_of(boxes, template))]
        else:
            if name not in template_images:
                template_images[name] = template.image()
            views = match_meters(image, boxes, template, matcher, template_images[name])
        out.update({m.id: view for m, view in zip(meters, views)})
    return out


def _pair(truths: Sequence[TruePointer], candidates: Sequence[Candidate]) -> dict[int, Candidate]:
    """The k best-scored candidates (k = number of labelled pointers) paired to them by tip distance."""
    best = sorted(candidates, key=lambda c: -c.score)[:len(truths)]
    if not best or not truths:
        return {}
    cost = np.array([[np.hypot(c.tip[0] - t.tip[0], c.tip[1] - t.tip[1]) for c in best] for t in truths])
    rows, cols = linear_sum_assignment(cost)
    return {int(r): best[c] for r, c in zip(rows, cols)}


def _meter_px(bbox: Sequence[float]) -> float:
    """The longer side of a meter box, to 0.01 px: readings.csv's 6 significant digits then hold it exactly,
    so a figure that bins the file's sizes bins them as `by_meter_size` did."""
    return round(float(max(bbox[2], bbox[3])), 2)


def _row(meter: TrueMeter, truth: TruePointer, t_meter: TemplateMeter | None, homography: HomographyResult,
         candidate: Candidate | None, interpolation: str = "chord") -> dict:
    """One readings.csv row: the true reading, the pipeline's reading and its error (or failure)."""
    row = {"image_id": meter.image_id, "meter_id": meter.meter_id, "pointer_id": truth.pointer_id,
           "meter_type": meter.template, "meter_px": _meter_px(meter.bbox), "dial": truth.dial,
           "predicted_dial": None, "true_value": truth.value,
           "predicted_value": None, "beyond": "", "span": None, "error_pct": None, "failure": "",
           "homography_stage": homography.stage, "pointer_role": truth.role, "pointer_style": truth.style,
           "pivot_style": truth.pivot_style, "visible_fraction": truth.visible_fraction}
    if t_meter is None or not homography.ok:
        row["failure"] = homography.reason or NO_TEMPLATE
        return row
    if truth.dial >= len(t_meter.dials):
        raise DatasetError(f"template '{meter.template}': pointer {truth.pointer_id} belongs to dial {truth.dial}, "
                           f"the template has {len(t_meter.dials)}")
    true_scale = t_meter.dials[truth.dial]
    row["span"] = true_scale.span
    if candidate is None:
        row["failure"] = NO_POINTER
        return row
    reading = read_candidate(t_meter, homography.homography, candidate, interpolation)
    row["predicted_dial"] = reading.dial
    row["predicted_value"], row["beyond"] = reading.value, reading.beyond
    if reading.dial != truth.dial:  # another dial's value or miss says nothing of this one's reading
        row["failure"] = WRONG_DIAL
        return row
    if reading.value is None:
        if true_scale.closed:
            row["failure"] = OUT_OF_RANGE
        else:
            row["error_pct"] = beyond_error(true_scale, reading.beyond, truth.value)
        return row
    row["error_pct"] = reading_error(true_scale, reading.value, truth.value)
    return row


def read_split(root: str | Path, split: str = "test", method=None, *, oracle_pointers: bool = False,
               oracle_homography: bool = False, matcher: HomographyMatcher | None = None,
               templates: Mapping[str, Template] | None = None, limit: int | None = None,
               batch_size: int = 16, interpolation: str = "chord", progress: bool = True,
               meters: Collection[tuple[int, int]] | None = None,
               predictions: str | Path | PredictionFile | None = None, rectify: bool = False,
               rectify_scale: float | Sequence[float] | None = None, plain_view: bool = False) -> pd.DataFrame:
    """Read every labelled pointer of `split` end to end and compare with its true reading (readings.csv rows).

    `method` (an ImageMethod or PatchMethod) detects the pointers, unless `predictions` (a prediction
    file or its path) holds them or `oracle_pointers` hands the labelled tip and tail over; a prediction
    file that covers part of the split (its `image_ids`) is read on those images only. Homographies come
    from keypoint matching unless `oracle_homography` takes the true ones. The two switches separate
    pointer errors from matching errors.
    `interpolation` is "chord" (the paper's Eq. 2 in the image) or "arc" (by angle on circular scales,
    in the template frame). `meters`, where given, restricts the reading to those (image id, meter id).
    `rectify`: `method` (a PatchMethod) detects the pointers of each meter on its frontal view, warped back
    through the meter's homography into its template's frame (`benchmark.reading.rectify`), instead of on
    the image's patch; meters without a homography are not detected at all. `rectify_scale`: the frontal
    patch's side as a multiple of the template box's longer side, or several sides whose pointers are pooled;
    the method's own `frontal_patch_scale` where None (`benchmark.reading.rectify`). `plain_view`: with
    `rectify`, each meter's own patch of the image is read too and pooled with its frontal patches.
    """
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation {interpolation!r}: expected one of {', '.join(INTERPOLATIONS)}")
    if rectify and (oracle_pointers or predictions is not None or not isinstance(method, PatchMethod)):
        raise ValueError("--rectify needs a patch method (such as vdn) to run on the rectified views, "
                         "not a prediction file, the pointer oracle or a whole-image method")
    check_plain_view(plain_view, rectify)
    if rectify:
        rectify_scale = frontal_patch_scale(method, rectify_scale)
    root = Path(root)
    records, image_dir = load_split(root, split)
    if isinstance(predictions, (str, Path)):
        predictions = load_predictions(predictions, image_ids={r.id for r in records})
    if predictions is not None:
        if predictions.split is not None and not same_split(predictions.split, split):
            log.warning("the predictions were made for %s but are read against %s", predictions.split, split)
        records = predictions.covered(records)
    records = first_images(records, limit)
    if meters is not None:
        meters = set(meters)
        records = [r for r in records if any((r.id, m.id) in meters for m in r.meters)]
    truth = load_truth(root, records)
    templates = load_templates(root / TEMPLATES_DIR) if templates is None else templates
    if not oracle_homography and matcher is None:
        matcher = HomographyMatcher()
    if oracle_pointers:
        candidates = _truth_candidates(truth)
    elif predictions is not None:
        candidates = prediction_candidates(predictions.predictions, records)
    elif rectify:
        candidates = {}  # found image by image below, once the homographies are known
    else:
        candidates = _method_candidates(method, records, image_dir, batch_size, progress)
    from benchmark.patches import read_image

    rows, template_images = [], {}
    for record in tqdm(records, desc="reading" + (" (rectified views)" if rectify else ""), unit="image",
                       disable=not progress):
        image = None if oracle_homography and not rectify else read_image(image_dir, record)
        views = _homographies(record, image, truth, templates, None if oracle_homography else matcher,
                              template_images)
        if rectify:
            candidates.update(_frontal_candidates(method, image, record, views, meters, rectify_scale, plain_view))
        for meter in record.meters:
            if meters is not None and (record.id, meter.id) not in meters:
                continue
            true_meter = truth[(record.id, meter.id)]
            t_meter, homography = views[meter.id]
            paired = _pair(true_meter.pointers, candidates.get((record.id, meter.id), []))
            for k, p in enumerate(true_meter.pointers):
                rows.append(_row(true_meter, p, t_meter, homography, paired.get(k), interpolation))
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _frontal_candidates(method, image: np.ndarray, record: ImageRecord,
                        views: Mapping[int, tuple[TemplateMeter | None, HomographyResult]],
                        meters: Collection[tuple[int, int]] | None,
                        patch_scale: float | tuple[float, ...], plain_view: bool = False
                        ) -> dict[tuple[int, int], list[Candidate]]:
    """The method's pointers on the frontal views of the meters of `record` (those in `meters`) that matched,
    with each meter's own patch of the image pooled in where `plain_view`."""
    chosen = {m.id: views[m.id] for m in record.meters if meters is None or (record.id, m.id) in meters}
    boxes = {m.id: m.bbox for m in record.meters} if plain_view else None
    return {(record.id, k): found for k, found in matched_candidates(method, image, chosen, patch_scale, boxes).items()}


def _truth_candidates(truth: Mapping[tuple[int, int], TrueMeter]) -> dict[tuple[int, int], list[Candidate]]:
    """The oracle: every labelled pointer as a candidate, tail included; one whose tail is its tip has no
    direction to read, so it is left out (a `no_pointer` row) with a warning instead of stopping the run."""
    out: dict[tuple[int, int], list[Candidate]] = {}
    for key, m in truth.items():
        for p in m.pointers:
            direction = (p.tip[0] - p.tail[0], p.tip[1] - p.tail[1])
            if direction == (0.0, 0.0):
                log.warning("image %d, meter %d: labelled pointer %d has its tail on its tip: not read",
                            key[0], key[1], p.pointer_id)
                continue
            out.setdefault(key, []).append(Candidate(p.tip, direction, p.tail))
    return out


def _method_candidates(method, records: Sequence[ImageRecord], image_dir: Path, batch_size: int,
                       progress: bool) -> dict[tuple[int, int], list[Candidate]]:
    """The method's pointers per (image id, meter id), in original pixels, via the runner's patch protocol."""
    if method is None:
        raise ValueError("a method is needed to detect pointers (or use the pointer oracle)")
    from benchmark.runner import predict_split

    inference = predict_split(method, records, image_dir, batch_size=batch_size, progress=progress)
    return prediction_candidates(inference.predictions, records)


def prediction_candidates(predictions: Sequence[Prediction], records: Sequence[ImageRecord]
                          ) -> dict[tuple[int, int], list[Candidate]]:
    """Predicted pointers per (image id, meter id) of `records`; one without a meter id goes to the smallest box
    holding its tip, and one without a usable (finite) tip, direction or score is left out with a warning."""
    boxes = {r.id: r.meters for r in records}
    out: dict[tuple[int, int], list[Candidate]] = {}
    for p in predictions:
        if p.image_id not in boxes:
            continue
        if not (np.isfinite([*p.tip, *p.direction, p.score]).all() and np.hypot(*p.direction) > 0):
            log.warning("image %d: a pointer without a usable tip, direction or score is ignored", p.image_id)
            continue
        meter_id = p.meter_id
        if meter_id is None:  # a whole-image method that did not say: the smallest box holding the tip
            inside = [m for m in boxes[p.image_id] if m.bbox[0] <= p.tip[0] <= m.bbox[0] + m.bbox[2]
                      and m.bbox[1] <= p.tip[1] <= m.bbox[1] + m.bbox[3]]
            if not inside:
                continue
            meter_id = min(inside, key=lambda m: m.area).id
        out.setdefault((p.image_id, meter_id), []).append(Candidate(p.tip, p.direction, p.tail, p.score))
    return out


def within_shares(rows: pd.DataFrame, limits: Sequence[float]) -> np.ndarray:
    """Share of all labelled pointers read within ±limit % of span, per limit; a failure is never within."""
    error = pd.to_numeric(rows["error_pct"], errors="coerce").abs().fillna(np.inf).to_numpy()
    if not len(error):
        return np.zeros(len(limits))
    return (error[None, :] <= np.asarray(limits, dtype=float)[:, None]).mean(axis=1)


def meter_size_labels(edges: Sequence[float] = METER_SIZE_EDGES) -> list[str]:
    """Names of the meter size bins: "< 100 px", "100–150 px", …, "≥ 400 px"."""
    return [f"< {edges[0]:g} px", *(f"{a:g}–{b:g} px" for a, b in zip(edges, edges[1:])), f"≥ {edges[-1]:g} px"]


def _part_metrics(part: pd.DataFrame) -> dict:
    """Count, shares within ±0.5/1/3/5 % of span and failure rate of some rows, as `reading_metrics` counts them."""
    return {"n_pointers": int(len(part)),
            "within_pct": {f"{t:g}": float(v) for t, v in
                           zip(READING_THRESHOLDS, within_shares(part, READING_THRESHOLDS))},
            "failure_rate": float((part["failure"].fillna("") != "").mean())}


def _binned(values: pd.Series, edges: Sequence[float], labels: Sequence[str]) -> dict[str, np.ndarray]:
    """Masks of the rows whose number falls in each bin (left-closed) of `edges`, for the bins that hold any."""
    number = pd.to_numeric(values, errors="coerce").to_numpy(dtype=float)
    bins = np.where(np.isnan(number), -1, np.searchsorted(np.asarray(edges, dtype=float), number, side="right"))
    return {label: bins == k for k, label in enumerate(labels) if (bins == k).any()}


def by_meter_size(rows: pd.DataFrame, edges: Sequence[float] = METER_SIZE_EDGES) -> dict[str, dict]:
    """Per meter size bin (the box's longer side in px) that holds pointers: their count, shares within
    ±0.5/1/3/5 % of span and failure rate, counted as `reading_metrics` counts them."""
    if "meter_px" not in rows:
        return {}
    return {label: _part_metrics(rows[mask])
            for label, mask in _binned(rows["meter_px"], edges, meter_size_labels(edges)).items()}


def visible_labels(edges: Sequence[float] = VISIBLE_EDGES) -> list[str]:
    """Names of the visible-length bins: "< 35 %", "35–70 %", "70–95 %", "≥ 95 %"."""
    pct = [f"{100 * e:g}" for e in edges]
    return [f"< {pct[0]} %", *(f"{a}–{b} %" for a, b in zip(pct, pct[1:])), f"≥ {pct[-1]} %"]


def by_pointer_kind(rows: pd.DataFrame) -> dict[str, dict[str, dict]]:
    """Per kind of pointer, as `by_meter_size` per size: by role (main, drag, max), style, the pivot style
    of its dial, and the share of its length that shows (`VISIBLE_EDGES`). Only the kinds readings.csv
    knows (the extras describe them: Pointer-Synth's do) and only values that some pointer has."""
    out = {}
    for column, name in POINTER_KINDS.items():
        if column not in rows:
            continue
        values = rows[column].replace("", None)  # a readings.csv read back with keep_default_na=False
        if values.isna().all():
            continue
        if column == "visible_fraction":
            masks = _binned(values, VISIBLE_EDGES, visible_labels())
        else:
            masks = {str(v): (values == v).to_numpy() for v in sorted(values.dropna().unique(), key=str)}
        out[name] = {label: _part_metrics(rows[mask]) for label, mask in masks.items()}
    return out


def _parts_frame(parts: Mapping[str, Mapping[str, Any]], index: pd.Index) -> pd.DataFrame:
    return pd.DataFrame([{"pointers": part["n_pointers"],
                          **{f"±{k}%": 100.0 * v for k, v in part["within_pct"].items()},
                          "failed %": 100.0 * part["failure_rate"]} for part in parts.values()], index=index)


def meter_size_frame(metrics: Mapping[str, Any]) -> pd.DataFrame:
    """The `by_meter_size` part of reading_metrics.json as a table for people (shares in %)."""
    parts = metrics.get("by_meter_size", {})
    return _parts_frame(parts, pd.Index(list(parts), name="meter size"))


def pointer_kind_frame(metrics: Mapping[str, Any]) -> pd.DataFrame:
    """The `by_pointer_kind` part of reading_metrics.json as one table for people (shares in %), indexed by
    (kind, value); empty where the extras describe no pointer kinds."""
    kinds = metrics.get("by_pointer_kind", {})
    parts = {(kind, value): part for kind, values in kinds.items() for value, part in values.items()}
    return _parts_frame(parts, pd.MultiIndex.from_tuples(list(parts), names=["pointers by", "kind"]) if parts else
                        pd.Index([], name="pointers by"))


def reading_metrics(rows: pd.DataFrame) -> dict:
    """reading_metrics.json: median |error| (% of span), shares within ±0.5/1/3/5 %, failure rate and reasons.

    Shares count every labelled pointer (a failure is never within); a meter is within when all its
    pointers are. The median is over the pointers that were read.
    """
    error = pd.to_numeric(rows["error_pct"], errors="coerce").abs()
    failed = rows["failure"].fillna("") != ""
    stage = rows["homography_stage"].fillna("") if "homography_stage" in rows else pd.Series("", index=rows.index)
    meters = rows.assign(abs_error=error.fillna(np.inf)).groupby(["image_id", "meter_id"])["abs_error"].max()
    share = lambda mask: float(mask.mean()) if len(mask) else None  # noqa: E731
    return {
        "n_pointers": int(len(rows)),
        "n_meters": int(len(meters)),
        "median_abs_error_pct": float(error.median()) if error.notna().any() else None,
        "mean_abs_error_pct": float(error.mean()) if error.notna().any() else None,
        "within_pct": {f"{t:g}": float(s) if len(rows) else None
                       for t, s in zip(READING_THRESHOLDS, within_shares(rows, READING_THRESHOLDS))},
        "meters_within_pct": {f"{t:g}": share(meters <= t) for t in READING_THRESHOLDS},
        "failure_rate": share(failed),
        "failures": {str(k): int(v) for k, v in rows.loc[failed, "failure"].value_counts().sort_index().items()},
        "wrong_dial": int(((rows["predicted_dial"].notna()) & (rows["predicted_dial"] != rows["dial"])).sum()),
        "homography_stages": {str(k): int(v) for k, v in
                              rows.loc[stage != "", "homography_stage"].value_counts().sort_index().items()},
        "by_meter_size": by_meter_size(rows),
        "by_pointer_kind": by_pointer_kind(rows),
    }


def metrics_frame(metrics: Mapping[str, Any], label: str) -> pd.DataFrame:
    """One table row for people: pointers, median |error|, shares within ±0.5/1/3/5 % of span, failure rate."""
    def pct(v):
        return None if v is None else 100.0 * v

    row = {"pointers": metrics["n_pointers"], "median |err| %": metrics["median_abs_error_pct"],
           **{f"±{k}%": pct(v) for k, v in metrics["within_pct"].items()},
           "meters ±0.5%": pct(metrics["meters_within_pct"]["0.5"]), "failed %": pct(metrics["failure_rate"])}
    return pd.DataFrame([row], index=pd.Index([label], name="reading"))


def default_reading_dir(label: str, split: str, oracle_homography: bool, interpolation: str,
                        detector: str = "sift+orb", refine: str = "ecc", equalize: bool = True,
                        rectify: bool = False, rectify_scale: float | Sequence[float] | None = None,
                        search: bool = True, plain_view: bool = False) -> Path:
    """`results/reading-<method>[-rect[<scale>][-plain]]-<split>[-oracle-h][-<detector>][-refine-<refine>][-no-eq]
    [-no-search][-arc]`:
    every setting that changes the numbers names the folder, so that runs with other settings never overwrite
    each other (`-rect1.25`: rectified views at a patch scale given, not the method's own; `-rect1.0+1.25`:
    two sides given, pooled; `-plain`: the plain view pooled in)."""
    label = re.sub(r"[^A-Za-z0-9_+-]", "-", label)  # a label from a prediction file is data
    given = "" if rectify_scale is None else "+".join(repr(s) for s in patch_sides(checked_patch_scale(rectify_scale)))
    rect = "-rect" + given + ("-plain" if plain_view else "") if rectify else ""
    name = f"reading-{label}{rect}-{split}"
    if oracle_homography:
        name += "-oracle-h"
    else:
        name += ("" if detector == "sift+orb" else "-" + detector.replace("+", "-")) + \
            ("" if refine == "ecc" else "-refine-" + refine.replace("+", "-")) + ("" if equalize else "-no-eq") + \
            ("" if search else "-no-search")
    return Path("results") / (name + ("-arc" if interpolation == "arc" else ""))


def run_reading(method: str | None = None, data: str | Path | None = None, split: str = "test", *,
                oracle_pointers: bool = False, oracle_homography: bool = False, out: str | Path | None = None,
                checkpoint: str | Path | None = None, device: str | None = None, batch_size: int = 16,
                detector: str = "sift+orb", refine: str = "ecc", equalize: bool = True,
                interpolation: str = "chord", limit: int | None = None, force: bool = False, progress: bool = True,
                method_options: dict | None = None, predictions: str | Path | None = None,
                rectify: bool = False, rectify_scale: float | Sequence[float] | None = None,
                search: bool = True, plain_view: bool = False) -> tuple[pd.DataFrame, dict, Path]:
    """The reading benchmark of one configuration: rows and metrics, written to `out` atomically.

    The pointers come from `method`, from the prediction file `predictions`, or, with `oracle_pointers`,
    from the labels: exactly one of the three. `equalize`: the matcher's round of keypoints on
    contrast-equalised patches (`HomographyMatcher.equalize`, on by default); `search`: its last resort, the
    rotation search (`HomographyMatcher.search`, on by default). `rectify`: the method runs
    on each meter's frontal view (`read_split`), a patch of `rectify_scale` × the template box, or patches of
    several sides pooled (None: the method's own `frontal_patch_scale`), with each meter's own patch of the
    image pooled in where `plain_view`. The metrics' `rectify_scale` is the side, or the list of sides.
    """
    from benchmark.method import load_method
    from benchmark.runner import resolve_data, run_inputs
    from pointer10k import fileio

    split = canonical_split(split)
    sources = [name for name, given in (("--method", bool(method)), ("--pred", predictions is not None),
                                        ("--oracle-pointers", oracle_pointers)) if given]
    if len(sources) != 1:
        raise ValueError("give one source of pointers: --method, --pred or --oracle-pointers" +
                         (f" (got {' and '.join(sources)})" if sources else ""))
    if rectify and not method:
        raise ValueError("--rectify runs a method on the rectified views: "
                         "give --method, not --pred or --oracle-pointers")
    root = resolve_data(data, progress)
    records, _ = load_split(root, split)
    loaded = None if predictions is None else load_predictions(predictions, image_ids={r.id for r in records})
    if oracle_pointers:
        label = "oracle"
    elif loaded is not None:
        label = "pred-" + (loaded.method or Path(predictions).stem)
    else:
        label = str(method)
    short = split.replace("_pointer", "")
    model = None if oracle_pointers or loaded is not None else load_method(
        method, method_options, checkpoint=checkpoint, device=device, batch_size=batch_size)
    used_scale = frontal_patch_scale(model, rectify_scale) if rectify else None  # checked before any reading
    out_dir = Path(out) if out is not None else default_reading_dir(label, short, oracle_homography, interpolation,
                                                                  detector, refine, equalize, rectify, rectify_scale,
                                                                  search, plain_view)
    inputs = run_inputs(root, model) + ([] if predictions is None else [Path(predictions)])
    fileio.check_output_path(out_dir, force, inputs=inputs, folder=True)  # before the readings, not after them
    matcher = None if oracle_homography else HomographyMatcher(
        detector=detector, refine=refine, search=search, **({} if equalize else {"equalize": None}))
    rows = read_split(root, split, model, oracle_pointers=oracle_pointers, oracle_homography=oracle_homography,
                      matcher=matcher, limit=limit, batch_size=batch_size, interpolation=interpolation,
                      progress=progress, predictions=loaded, rectify=rectify, rectify_scale=used_scale,
                      plain_view=plain_view)
    metrics = {
        **reading_metrics(rows),
        "method": label, "split": split, "data": str(root),
        "predictions": None if predictions is None else str(predictions),
        "method_options": method_options or {},
        "oracle_pointers": oracle_pointers, "oracle_homography": oracle_homography, "rectify": rectify,
        "rectify_scale": used_scale, "plain_view": plain_view,
        "matcher": None if matcher is None else matcher.parameters(),
        "interpolation": interpolation,
        "reading": ("Eq. 2 on the chord between consecutive scale points, in image pixels (Sec. III-A)"
                    if interpolation == "chord" else
                    "by angle between consecutive scale points on the fitted scale circle, in the template frame "
                    "(Eq. 2 on the chord where the points are not concyclic)"),
    }
    with fileio.atomic_output_dir(out_dir, force=force, inputs=inputs) as tmp:
        rows.to_csv(Path(tmp) / READINGS_FILE, index=False, float_format="%.6g")
        fileio.atomic_write_json(Path(tmp) / METRICS_FILE, metrics, indent=2)
    log.info("wrote %s", out_dir)
    return rows, metrics, out_dir
