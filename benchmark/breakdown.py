"""Scores per subset of the test images: hard (held-out) types against the rest, per meter family or type.

The paper reports one number per split; a user choosing a method for a site wants to know where it
fails. Each subset is scored by the same `evaluate`, on its own images and their predictions only, so a
row is exactly what `benchmark.score` would print for a split made of those images.
"""

from __future__ import annotations

import re
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from pointer10k.groundtruth import ImageRecord

from .metrics import evaluate
from .predictions import Prediction
from .tables import markdown_cells

_TYPE_NUMBER = re.compile(r"-\d+$")
UNTYPED = "(untyped)"


def meter_family(meter_type: str | None) -> str:
    """A meter type's family: its name without a trailing `-NNN` number (`synth-water-040` → `synth-water`)."""
    return UNTYPED if not meter_type else _TYPE_NUMBER.sub("", meter_type)


GROUPINGS: dict[str, Callable[[ImageRecord], str]] = {
    "hard": lambda im: "hard" if im.hard else "regular",
    "family": lambda im: meter_family(im.meter_type),
    "meter_type": lambda im: im.meter_type or UNTYPED,
}


def breakdown(images: Sequence[ImageRecord], predictions: Sequence[Prediction], by: str,
              overall: Mapping[str, Any] | None = None) -> pd.DataFrame:
    """One row per subset (sorted by name) plus `all`: images, pointers, AP^kp/vd/vec, recall, median angle.

    `overall`: the `evaluate` result for all of `images`, when the caller has it already (the `all` row).
    """
    if by not in GROUPINGS:
        raise ValueError(f"unknown grouping {by!r}: expected one of {', '.join(GROUPINGS)}")
    key = GROUPINGS[by]
    groups: dict[str, list[ImageRecord]] = {}
    for im in images:
        groups.setdefault(key(im), []).append(im)
    by_image: dict[int, list[Prediction]] = {}
    for p in predictions:
        by_image.setdefault(p.image_id, []).append(p)
    rows = {name: _row(evaluate(groups[name], [p for im in groups[name] for p in by_image.get(im.id, [])]))
            for name in sorted(groups)}
    rows["all"] = _row(evaluate(images, predictions) if overall is None else overall)
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis(by)


def _row(m: Mapping[str, Any]) -> dict[str, float]:
    errors = m["errors"]
    undefined = float("nan")
    return {"images": m["n_images"], "pointers": m["n_pointers"], "AP_kp": m["oks"]["AP"], "AP_vd": m["vds"]["AP"],
            "AP_vec": m["vector"]["AP"],
            "recall_oks50": undefined if errors["recall_oks50"] is None else errors["recall_oks50"],
            "angle_median_deg": undefined if errors["angle_deg_median"] is None else errors["angle_deg_median"]}


_FORMATS = {"images": "{:d}", "pointers": "{:d}", "angle_median_deg": "{:.1f}"}


def breakdown_table(df: pd.DataFrame, style: str = "text") -> str:
    """The breakdown as text, markdown or csv: counts as integers, scores to three decimals, angles to one."""
    if style == "csv":
        return df.to_csv(float_format="%.3f", lineterminator="\n")
    cells = df.apply(lambda col: col.map(_FORMATS.get(col.name, "{:.3f}").format))
    if style == "markdown":
        return markdown_cells(cells)
    return cells.to_string() + "\n"
