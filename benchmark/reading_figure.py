"""`python -m benchmark.reading_figure RUN…`: one figure of `benchmark.read` outputs — accuracy curves and outcomes.

The reading table gives the shares within four tolerances. The figure shows the whole curve (the
share of labelled pointers read within ±x % of span, for x from 0 to `max_error`) of every run given;
per meter family of the first run, where the pointers went: read within ±5 %, read outside it,
or lost to each failure reason; for the runs whose rows give the meter size (`meter_px`, since
session 26), the share within ±5 % per meter size; and, for the runs whose rows give pointer kinds
(since session 30), the share within ±5 % per kind. It reads the run folders as data (`readings.csv`,
`reading_metrics.json`) and runs nothing.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path
from typing import BinaryIO, Mapping, Sequence

import numpy as np
import pandas as pd

from pointer10k import fileio

from .breakdown import meter_family
from .reading.evaluation import (METRICS_FILE, READING_THRESHOLDS, READINGS_FILE, by_meter_size, by_pointer_kind,
                                 meter_size_labels, within_shares)
from .reading.rectify import scale_label

NEEDED_COLUMNS = ("meter_type", "error_pct", "failure")
OUTCOME_TOLERANCE = 5.0  # % of span: the paper's first-line requirement


class ReadingRunError(ValueError):
    """A folder that is not a usable `benchmark.read` output."""


def load_run(folder: str | Path) -> tuple[pd.DataFrame, dict]:
    """(readings.csv rows, reading_metrics.json) of one `benchmark.read` output folder, checked."""
    folder = Path(folder)
    csv, metrics_path = folder / READINGS_FILE, folder / METRICS_FILE
    for path in (csv, metrics_path):
        if not path.is_file():
            raise ReadingRunError(f"{folder}: no {path.name} (a `python -m benchmark.read` output folder holds "
                                  f"{READINGS_FILE} and {METRICS_FILE})")
    try:
        rows = pd.read_csv(csv, keep_default_na=False, na_values={"error_pct": [""]})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as e:
        raise ReadingRunError(f"{csv}: not a readings table ({e})") from None
    missing = [c for c in NEEDED_COLUMNS if c not in rows.columns]
    if missing:
        raise ReadingRunError(f"{csv}: missing column(s) {', '.join(missing)}")
    error = pd.to_numeric(rows["error_pct"], errors="coerce")
    bad = rows.index[error.isna() & rows["error_pct"].notna()]
    if len(bad):
        raise ReadingRunError(f"{csv}: row {int(bad[0]) + 2}, field error_pct: {rows['error_pct'][bad[0]]!r} "
                              "is not a number")
    rows = rows.assign(error_pct=error, failure=rows["failure"].astype(str))
    try:
        metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ReadingRunError(f"{metrics_path}: not JSON ({e})") from None
    if not isinstance(metrics, dict):
        raise ReadingRunError(f"{metrics_path}: expected a JSON object")
    return rows, metrics


def run_label(metrics: Mapping, folder: Path) -> str:
    """What produced a run, in the README's words: the pointers' source, and the homography if it was the truth."""
    if metrics.get("oracle_pointers"):
        source = "true pointers"
    elif metrics.get("method"):
        source = str(metrics["method"])
    else:
        source = folder.name
    # Runs before session 28 have no rectify_scale: their frontal patches were the protocol's 1.25 × the box.
    scale = metrics.get("rectify_scale") or 1.25
    rectified = f" on rectified views ({scale_label(scale)} × box)" if metrics.get("rectify") else ""
    return source + rectified + (", true homography" if metrics.get("oracle_homography") else "")


within_curve = within_shares  # the curve counts as `reading_metrics` does, so it passes through its `within_pct`


def outcomes_by_family(rows: pd.DataFrame, tolerance: float = OUTCOME_TOLERANCE) -> pd.DataFrame:
    """Pointers per meter family (rows) and outcome (columns): within ±tolerance, outside it, each failure reason."""
    failed = rows["failure"] != ""
    within = ~failed & (rows["error_pct"].abs() <= tolerance)
    outcome = np.where(failed, "failed: " + rows["failure"],
                       np.where(within, f"within ±{tolerance:g} %", f"outside ±{tolerance:g} %"))
    families = rows["meter_type"].map(meter_family).to_numpy()
    table = pd.crosstab(families, outcome, rownames=["family"], colnames=["outcome"])
    ordered = [c for c in (f"within ±{tolerance:g} %", f"outside ±{tolerance:g} %") if c in table.columns]
    return table[ordered + sorted(c for c in table.columns if c not in ordered)]


def plot_readings(runs: Sequence[tuple[str, pd.DataFrame]], out: BinaryIO, max_error: float = 10.0) -> None:
    """A PNG into `out`. Left: the within-±x % curve of every run; middle: the first run's outcomes per family;
    right, where rows give the meter size: the share within ±5 % per meter size of every such run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    limits = np.linspace(0.0, max_error, 401)
    colours = [f"C{k % 10}" for k in range(len(runs))]  # a run's colour in every panel
    by_size = [by_meter_size(rows) for _, rows in runs]
    by_kind = [by_pointer_kind(rows) for _, rows in runs]
    sized = [k for k, parts in enumerate(by_size) if parts]  # runs whose rows give meter sizes
    kinded = [k for k, kinds in enumerate(by_kind) if kinds]  # runs whose rows give pointer kinds
    if kinded:  # four panels: two rows of two
        fig, grid = plt.subplots(2, 2, figsize=(11.0, 9.0), dpi=150)
        axes = list(grid.ravel())
        if not sized:
            axes[2].axis("off")
    else:
        widths = [1.1, 1, 0.9] if sized else [1.1, 1]
        fig, axes = plt.subplots(1, len(widths), figsize=(5.0 * sum(widths), 4.2), dpi=150,
                                 gridspec_kw={"width_ratios": widths})
    curves, bars = axes[:2]
    for (label, rows), colour in zip(runs, colours):
        curves.plot(limits, 100.0 * within_curve(rows, limits), label=label, color=colour)
    for x in READING_THRESHOLDS:
        curves.axvline(x, color="grey", lw=0.6, ls=":")
    curves.set_xlabel("|reading error| (% of span)")
    curves.set_ylabel("pointers read within (%)")
    curves.set_xlim(0, max_error)
    curves.set_ylim(0, 100.5)
    curves.grid(alpha=0.3)
    curves.legend(loc="lower right", fontsize="small")
    curves.set_title("share of labelled pointers within ±x % of span")

    label, rows = runs[0]
    table = outcomes_by_family(rows)
    share = 100.0 * table.div(table.sum(axis=1), axis=0)
    outcome_colours = {"within": "#2e7d32", "outside": "#f9a825"}
    failure_colours = iter(plt.get_cmap("Reds")(np.linspace(0.45, 0.9, max(1, len(table.columns) - 2))))
    left = np.zeros(len(share))
    for column in share.columns:
        colour = outcome_colours.get(column.split(" ")[0]) or next(failure_colours)
        bars.barh(share.index, share[column], left=left, color=colour, label=column)
        left += share[column].to_numpy()
    for y, n in enumerate(table.sum(axis=1)):
        bars.text(101, y, f"{n}", va="center", fontsize="small")
    bars.set_xlim(0, 112)
    bars.invert_yaxis()
    bars.set_xlabel("pointers of the family (%); right: how many")
    bars.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize="x-small", frameon=False)
    bars.set_title(f"outcomes per family: {label}")
    if sized:
        _plot_by_size(axes[2], [(runs[k][0], by_size[k]) for k in sized], [colours[k] for k in sized])
    if kinded:
        _plot_by_kind(axes[3], [(runs[k][0], by_kind[k]) for k in kinded], [colours[k] for k in kinded])
    fig.tight_layout()
    fig.savefig(out, format="png")
    plt.close(fig)


def _plot_by_size(ax, sized: Sequence[tuple[str, dict]], colours: Sequence[str],
                  tolerance: float = OUTCOME_TOLERANCE) -> None:
    """The share within ±tolerance per meter size bin, one line per run in its colour (`colours`, one per run
    of `sized`); grey, the pointers per bin of the first run given sizes."""
    bins = [b for b in meter_size_labels() if any(b in parts for _, parts in sized)]
    x = np.arange(len(bins))
    for (label, parts), colour in zip(sized, colours):
        ax.plot(x, [100.0 * parts[b]["within_pct"][f"{tolerance:g}"] if b in parts else np.nan for b in bins],
                marker="o", label=label, color=colour)
    for k, b in enumerate(bins):
        if b in sized[0][1]:
            ax.text(k, 1.5, f"{sized[0][1][b]['n_pointers']}", ha="center", fontsize="x-small", color="grey")
    ax.set_xticks(x, [b.replace(" px", "") for b in bins], fontsize="small")
    ax.set_xlabel("meter size (px, longer side of its box); grey: pointers")
    ax.set_ylabel(f"pointers read within ±{tolerance:g} % (%)")
    ax.set_ylim(0, 100.5)
    ax.grid(alpha=0.3)
    ax.set_title(f"within ±{tolerance:g} % by meter size")


def _plot_by_kind(ax, kinded: Sequence[tuple[str, dict]], colours: Sequence[str],
                  tolerance: float = OUTCOME_TOLERANCE) -> None:
    """The share within ±tolerance per pointer kind (role, style, pivot, visible length), one marker per run in
    its colour (`colours`, one per run of `kinded`); grey, the pointers of each kind in the first run that
    gives kinds."""
    rows = list(dict.fromkeys((kind, value) for _, kinds in kinded for kind, values in kinds.items()
                              for value in values))
    y = np.arange(len(rows))
    for (label, kinds), colour in zip(kinded, colours):
        ax.plot([100.0 * kinds[k][v]["within_pct"][f"{tolerance:g}"] if v in kinds.get(k, {}) else np.nan
                 for k, v in rows], y, marker="o", ls="none", label=label, color=colour)
    first = kinded[0][1]
    for k, (kind, value) in enumerate(rows):
        if value in first.get(kind, {}):
            ax.text(101, k, f"{first[kind][value]['n_pointers']}", va="center", fontsize="x-small", color="grey")
    ax.set_yticks(y, [f"{kind}: {value}" for kind, value in rows], fontsize="small")
    ax.invert_yaxis()
    ax.set_xlim(0, 110)
    ax.set_xlabel(f"pointers read within ±{tolerance:g} % (%), colours as in the curves; grey: pointers")
    ax.grid(alpha=0.3)
    ax.set_title(f"within ±{tolerance:g} % by pointer kind")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m benchmark.reading_figure",
        description="Plot `benchmark.read` outputs: the share of pointers read within ±x %% of span for every run "
                    "folder given, the first run's outcomes per meter family, and, for runs whose rows give the "
                    "meter size, the share within ±5 %% per meter size, into one PNG.")
    parser.add_argument("runs", nargs="+", type=Path, help="output folders of python -m benchmark.read")
    parser.add_argument("--label", action="append", default=[],
                        help="a curve's legend label, once per run in order (default: from reading_metrics.json)")
    parser.add_argument("--max-error", type=float, default=10.0,
                        help="right end of the x axis, %% of span (default 10)")
    parser.add_argument("--out", type=Path, default=Path("results") / "readings.png", help="PNG to write")
    parser.add_argument("--force", action="store_true", help="replace an existing output file")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.label and len(args.label) != len(args.runs):
        parser.error(f"--label was given {len(args.label)} time(s) for {len(args.runs)} run(s): "
                     "give one per run or none")
    if not args.max_error > 0:
        parser.error(f"--max-error must be > 0, got {args.max_error:g}")
    try:
        fileio.check_output_path(args.out, force=args.force, inputs=args.runs)
        loaded = [load_run(folder) for folder in args.runs]
        labels = args.label or [run_label(metrics, folder) for (_, metrics), folder in zip(loaded, args.runs)]
        runs = [(label, rows) for label, (rows, _) in zip(labels, loaded)]
        png = io.BytesIO()
        plot_readings(runs, png, args.max_error)
        fileio.atomic_write_bytes(args.out, png.getvalue(), force=args.force, inputs=args.runs)
    except (ReadingRunError, FileExistsError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    tolerances = np.array(READING_THRESHOLDS)
    shares = pd.DataFrame([100.0 * within_curve(rows, tolerances) for _, rows in runs],
                          index=pd.Index(labels, name="reading"), columns=[f"±{x:g}%" for x in tolerances])
    print(shares.to_string(float_format=lambda v: f"{v:.2f}"))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
