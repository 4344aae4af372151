"""Dataset statistics per split (`python -m pointer10k stats ROOT`): counts, pointer histograms, types, sizes."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from .groundtruth import DatasetError, ImageRecord, load_split, split_paths
from .protocol import SPLITS

if TYPE_CHECKING:
    import pandas as pd

# COCO area ranges (DESIGN §6): medium 32²–96², large > 96².
MEDIUM_AREA, LARGE_AREA = 32 ** 2, 96 ** 2
HISTOGRAM_BINS = ("0", "1", "2", "3", "4+")
SIDE_EDGES = (0, 32, 64, 96, 128, 192, 256, 384, 512, 768)  # px; the last bin is open-ended


def _histogram(values: Sequence[float], edges: Sequence[float] = SIDE_EDGES) -> dict[str, int]:
    """Counts per bin `[a, b)` labelled "a-b", the last one "a+"."""
    labels = [f"{a}-{b}" for a, b in zip(edges, edges[1:])] + [f"{edges[-1]}+"]
    index = np.searchsorted(np.asarray(edges[1:]), np.asarray(values, dtype=float), side="right")
    counts = np.bincount(index, minlength=len(labels)) if len(values) else np.zeros(len(labels), int)
    return {label: int(c) for label, c in zip(labels, counts)}


def _spread(values: Sequence[float]) -> dict[str, float]:
    if not values:
        return {"min": 0.0, "median": 0.0, "max": 0.0}
    a = np.asarray(values, dtype=float)
    return {"min": float(a.min()), "median": float(np.median(a)), "max": float(a.max())}


def record_stats(records: Sequence[ImageRecord]) -> dict[str, Any]:
    """Statistics of one list of image records."""
    meters = [m for r in records for m in r.meters]
    n_images, n_meters = len(records), len(meters)
    n_pointers = sum(len(m.pointers) for m in meters)
    per_meter = Counter(min(len(m.pointers), 4) for m in meters)
    areas = [m.area for m in meters]
    hard = sum(r.hard for r in records)
    return {
        "images": n_images,
        "meters": n_meters,
        "pointers": n_pointers,
        "pointers_per_image": n_pointers / n_images if n_images else 0.0,
        "pointers_per_meter": {b: per_meter.get(i, 0) for i, b in enumerate(HISTOGRAM_BINS)},
        "multi_pointer_meters": sum(len(m.pointers) >= 2 for m in meters) / n_meters if n_meters else 0.0,
        "multi_meter_images": sum(len(r.meters) >= 2 for r in records) / n_images if n_images else 0.0,
        "meter_types": len({r.meter_type for r in records if r.meter_type is not None}),
        "untyped_images": sum(r.meter_type is None for r in records),
        "types": dict(sorted(Counter(r.meter_type for r in records if r.meter_type is not None).items())),
        "sources": dict(sorted(Counter(r.source or "unknown" for r in records).items())),
        "hard_images": hard,
        "hard_share": hard / n_images if n_images else 0.0,
        "image_width": _spread([r.width for r in records]),
        "image_height": _spread([r.height for r in records]),
        "meter_side": _spread([float(np.sqrt(a)) for a in areas]),
        "meter_side_histogram": _histogram([float(np.sqrt(a)) for a in areas]),
        "image_width_histogram": _histogram([r.width for r in records], (0, 320, 480, 640, 800, 960, 1120, 1280)),
        "meter_area_ranges": {"small": sum(a < MEDIUM_AREA for a in areas),
                              "medium": sum(MEDIUM_AREA <= a <= LARGE_AREA for a in areas),
                              "large": sum(a > LARGE_AREA for a in areas)},
    }


def dataset_stats(root: str | Path) -> dict[str, dict[str, Any]]:
    """Statistics of every split present under `root` (DESIGN §2 layout) and of all of them together."""
    out: dict[str, dict[str, Any]] = {}
    everything: list[ImageRecord] = []
    for split in SPLITS:
        if split_paths(root, split)[0].is_file():
            records, _ = load_split(root, split)
            out[split] = record_stats(records)
            everything.extend(records)
    if not out:
        raise DatasetError(f"{root}: no annotation files (expected annotations/ann_<split>.json, DESIGN §2)")
    out["all"] = record_stats(everything)
    return out


def stats_table(stats: dict[str, dict[str, Any]]) -> pd.DataFrame:
    """One row per statistic, one column per split (the nested `types`/`sources` are left to the JSON)."""
    import pandas as pd  # here, not at module level: every `python -m pointer10k` command would pay for it

    rows: dict[str, dict[str, Any]] = {}
    for split, s in stats.items():
        column = {
            "images": s["images"], "meters": s["meters"], "pointers": s["pointers"],
            "pointers / image": f"{s['pointers_per_image']:.2f}",
            **{f"meters with {b} pointers": s["pointers_per_meter"][b] for b in HISTOGRAM_BINS},
            "multi-pointer meters": f"{100 * s['multi_pointer_meters']:.1f}%",
            "multi-meter images": f"{100 * s['multi_meter_images']:.1f}%",
            "meter types": s["meter_types"], "untyped images": s["untyped_images"],
            "hard images": f"{s['hard_images']} ({100 * s['hard_share']:.1f}%)",
            "sources": ", ".join(f"{k} {v}" for k, v in s["sources"].items()),
        }
        for key, label in (("image_width", "image width"), ("image_height", "image height"),
                           ("meter_side", "meter side √area")):
            v = s[key]
            column[f"{label} min/median/max"] = f"{v['min']:.0f} / {v['median']:.0f} / {v['max']:.0f}"
        r = s["meter_area_ranges"]
        column["meters small/medium/large"] = f"{r['small']} / {r['medium']} / {r['large']}"
        rows[split] = column
    return pd.DataFrame(rows)


def register(subparsers) -> None:
    p = subparsers.add_parser("stats", help="per-split statistics of a dataset",
                              description="Per split: images, meters, pointers, pointers-per-meter histogram, meter "
                                          "types, hard share, image and meter-size distributions.")
    p.add_argument("root", metavar="ROOT", help="dataset root (DESIGN §2 layout)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_run_stats)


def _run_stats(args) -> int:
    stats = dataset_stats(args.root)
    if args.json:
        print(json.dumps(stats, indent=2))
    else:
        print(stats_table(stats).to_string())
    return 0
