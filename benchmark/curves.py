"""The paper's perturbation curves (Figs. 5 and 6): AP^kp and AP^vd against scale s and mask size γ.

`python -m benchmark.curves --method vdn` runs every scale factor and mask size in-process;
`--from-dir DIR` scores prediction files made on exported perturbed sets instead (DIR/<set>/ as
written by `python -m benchmark.perturb export`, each holding its `predictions.json`). Both write
`curves.csv`, `fig5_scale.png` and `fig6_mask.png`.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Sequence

import pandas as pd

from pointer10k import fileio
from pointer10k.argtypes import positive_int
from pointer10k.groundtruth import DatasetError, first_images, load_coco, load_split, split_paths
from pointer10k.protocol import canonical_split

from .allocator import keep_freed_memory
from .defaults import default_dataset_root
from .geometry import Perturbation, paper_perturbations
from .method import ImageMethod, PatchMethod, add_method_option_argument, load_method, parse_method_options
from .perturb import load_export
from .predictions import PredictionError, load_predictions, save_predictions
from .runner import DEFAULT_BATCH_SIZE, predict_split, resolve_data, score_split

log = logging.getLogger(__name__)

COLUMNS = ("perturbation", "kind", "value", "AP_kp", "AP_vd", "AP_vec", "AR_kp", "AR_vd", "AR_vec",
           "n_pointers", "n_predictions")
FIGURES = {"scale": "fig5_scale.png", "mask": "fig6_mask.png"}


def curve_row(perturbation: Perturbation, metrics: dict) -> dict:
    """One `curves.csv` row from a run's metrics."""
    return {
        "perturbation": perturbation.label, "kind": perturbation.kind, "value": perturbation.value,
        "AP_kp": metrics["oks"]["AP"], "AP_vd": metrics["vds"]["AP"], "AP_vec": metrics["vector"]["AP"],
        "AR_kp": metrics["oks"]["AR"], "AR_vd": metrics["vds"]["AR"], "AR_vec": metrics["vector"]["AR"],
        "n_pointers": metrics["n_pointers"], "n_predictions": metrics["n_predictions"],
    }


def run_curves(method: str | ImageMethod | PatchMethod = "vdn", data: str | Path | None = None, split: str = "test",
               *, checkpoint: str | Path | None = None, limit: int | None = None,
               batch_size: int = DEFAULT_BATCH_SIZE, device: str | None = None,
               perturbations: Sequence[Perturbation] | None = None, runs_dir: Path | None = None,
               progress: bool = True, method_options: dict | None = None) -> tuple[pd.DataFrame, str]:
    """Score `method` under every perturbation (default: all of the paper's); return (curves, method name).

    With `runs_dir`, each perturbation's predictions.json and metrics.json go to runs_dir/<label>/.
    """
    split = canonical_split(split)
    root = resolve_data(data, progress)
    records, image_dir = load_split(root, split)
    exported = load_export(split_paths(root, split)[0])
    if exported is not None:
        raise ValueError(f"{root} is already a perturbed set ({exported.perturbation.label}); curves perturb the "
                         "source dataset, so give that as --data")
    records = first_images(records, limit)
    model = method if isinstance(method, (ImageMethod, PatchMethod)) else load_method(
        method, method_options, checkpoint=checkpoint, device=device, batch_size=batch_size)
    name = getattr(model, "name", type(model).__name__)
    rows = []
    for perturbation in perturbations or paper_perturbations():
        inference = predict_split(model, records, image_dir, perturbation, batch_size, progress=progress)
        metrics = score_split(records, inference.predictions)
        rows.append(curve_row(perturbation, metrics))
        log.info("%s: AP^kp %.3f  AP^vd %.3f", perturbation.label, rows[-1]["AP_kp"], rows[-1]["AP_vd"])
        if runs_dir is not None:
            folder = runs_dir / _folder_name(perturbation)
            folder.mkdir(parents=True)
            save_predictions(folder / "predictions.json", inference.predictions, method=name, split=split,
                             image_ids=None if limit is None else [r.id for r in records])
            fileio.atomic_write_json(folder / "metrics.json", metrics)
    return pd.DataFrame(rows, columns=list(COLUMNS)), name


def curves_from_dir(directory: str | Path, predictions: str = "predictions.json",
                    split: str = "test") -> tuple[pd.DataFrame, str]:
    """Curves from the sets of `split` exported under `directory`, each with its prediction file inside.

    Each perturbation must come from one set only, and a prediction file that names its split must
    name `split`: two sets of one perturbation, or predictions for another split, are errors.
    """
    directory = Path(directory)
    split = canonical_split(split)
    ann_name = split_paths(".", split)[0].name
    rows, names, where = [], set(), {}
    for ann in sorted(directory.glob(f"*/annotations/{ann_name}")):
        exported = load_export(ann)
        if exported is None:
            continue
        root = ann.parent.parent
        label = exported.perturbation.label
        if label in where:
            raise DatasetError(f"{root}: perturbation {label} again (already in {where[label]}); "
                               "keep one exported set per perturbation")
        where[label] = root
        pred_path = root / predictions
        if not pred_path.is_file():
            raise DatasetError(f"{pred_path}: no prediction file for the exported set {root}")
        records = load_coco(ann)
        loaded = load_predictions(pred_path, image_ids={r.id for r in records})
        records = loaded.covered(records)
        if loaded.split is not None and loaded.split != split:
            raise DatasetError(f"{pred_path}: field split: predictions for {loaded.split!r}, the set is {split!r}")
        names.add(loaded.method or "submission")
        metrics = score_split(records, loaded.predictions, exported)
        rows.append(curve_row(exported.perturbation, metrics))
    if not rows:
        others = sorted({a.name for a in directory.glob("*/annotations/ann_*.json")} - {ann_name})
        found = f" (found only {', '.join(others)}; choose its --split)" if others else ""
        raise DatasetError(f"{directory}: no exported perturbed sets of split {split!r} found "
                           f"(expected DIR/<set>/annotations/{ann_name}){found}")
    order = {p.label: k for k, p in enumerate(paper_perturbations())}
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    df = df.sort_values(by="perturbation", key=lambda s: s.map(lambda v: order.get(v, len(order)))).reset_index(drop=True)
    return df, " / ".join(sorted(names))


def plot_scale(df: pd.DataFrame, path: Path, method: str) -> None:
    """Fig. 5: AP^kp and AP^vd against the scale factor s."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = df[df.kind == "scale"].sort_values("value")
    fig, ax = plt.subplots(figsize=(5.0, 3.6), dpi=150)
    ax.plot(rows.value, rows.AP_kp, "o-", label=r"AP$^{kp}$ (OKS)")
    ax.plot(rows.value, rows.AP_vd, "s-", label=r"AP$^{vd}$ (VDS)")
    ax.plot(rows.value, rows.AP_vec, "^--", color="grey", label=r"AP$^{vec}$ (OKS × VDS)")
    ax.set_xlabel("scale factor $s$")
    ax.set_ylabel("AP")
    ax.set_xticks(list(rows.value))
    ax.set_ylim(0.0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    ax.set_title(f"{method}: input scaling")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_masks(df: pd.DataFrame, path: Path, method: str) -> None:
    """Fig. 6: AP^kp and AP^vd against mask size γ, (a) masks on the tip, (b) on the tail."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    reference = df[(df.kind == "scale") & (df.value == 1.0)]
    fig, axes = plt.subplots(1, 2, figsize=(8.4, 3.6), dpi=150, sharey=True)
    for ax, kind, title in zip(axes, ("mask_tip", "mask_tail"), ("(a) mask centred on the tip",
                                                                   "(b) mask centred on the tail")):
        rows = df[df.kind == kind].sort_values("value")
        ax.plot(rows.value, rows.AP_kp, "o-", label=r"AP$^{kp}$ (OKS)")
        ax.plot(rows.value, rows.AP_vd, "s-", label=r"AP$^{vd}$ (VDS)")
        if len(reference):
            ax.axhline(reference.AP_kp.iloc[0], color="C0", ls=":", lw=1, label=r"AP$^{kp}$ unmasked")
            ax.axhline(reference.AP_vd.iloc[0], color="C1", ls=":", lw=1, label=r"AP$^{vd}$ unmasked")
        ax.set_xlabel(r"mask size $\gamma$ (side $\gamma\sigma + 1$ px at 384 px, $\sigma = 3$)")
        ax.set_xticks(list(rows.value))
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("AP")
    axes[0].set_ylim(0.0, 1.02)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize="small", frameon=False)
    fig.suptitle(f"{method}: masked inputs")
    fig.tight_layout(rect=(0, 0.07, 1, 1))  # room below the axes for the shared legend
    fig.savefig(path)
    plt.close(fig)


def write_curves(df: pd.DataFrame, method: str, out: Path) -> None:
    """curves.csv and both figures into folder `out` (an existing, fresh folder)."""
    fileio.atomic_write_text(out / "curves.csv", df.to_csv(index=False, float_format="%.6f"))
    plot_scale(df, out / FIGURES["scale"], method)
    plot_masks(df, out / FIGURES["mask"], method)


def _folder_name(p: Perturbation) -> str:
    return f"{p.kind}_{p.value:g}" if p.kind != "none" else "none"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m benchmark.curves",
        description="Regenerate the paper's perturbation curves (Figs. 5 and 6): curves.csv, fig5_scale.png, "
                    "fig6_mask.png.")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--method", default="vdn",
                        help="vdn, vdn-tta (flip test-time augmentation), vdn-ensemble (the 256 and 384 px "
                             "VDNs pooled), hough or package.module:ClassName (default vdn)")
    source.add_argument("--from-dir", type=Path,
                        help="score predictions made on exported perturbed sets: DIR/<set>/ from "
                             "`benchmark.perturb export`, each with its prediction file")
    parser.add_argument("--predictions",
                        help="with --from-dir: the prediction file's path inside each set (default predictions.json)")
    parser.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="test", help="train, val or test (default test)")
    parser.add_argument("--checkpoint", type=Path, help="model weights (vdn)")
    add_method_option_argument(parser)
    parser.add_argument("--limit", type=positive_int, help="only the first N images of the split")
    parser.add_argument("--batch-size", type=positive_int,
                        help=f"patches per forward pass (default {DEFAULT_BATCH_SIZE})")
    parser.add_argument("--device", help="cpu or cuda")
    parser.add_argument("--out", type=Path, help="output folder (default results/curves-<method>)")
    parser.add_argument("--force", action="store_true", help="replace an existing output folder")
    parser.add_argument("--quiet", action="store_true", help="no progress bars or log lines")
    return parser


INFERENCE_OPTIONS = ("data", "checkpoint", "method_option", "limit", "batch_size", "device")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.from_dir:
        given = [name for name in INFERENCE_OPTIONS if getattr(args, name)]
        if given:
            parser.error(f"--from-dir scores prediction files that already exist; "
                         f"{', '.join('--' + n.replace('_', '-') for n in given)} would be ignored")
    elif args.predictions:
        parser.error("--predictions names the prediction file inside each set of --from-dir")
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="%(message)s")
    keep_freed_memory()  # every method timed under the same allocator (benchmark.allocator)
    slug = "from-dir" if args.from_dir else args.method.replace(":", "-").replace(".", "-")
    out = args.out or Path("results") / f"curves-{slug}"
    try:
        data = None if args.from_dir else args.data or default_dataset_root()
        inputs = [p for p in (data, args.from_dir, args.checkpoint) if p is not None]
        with fileio.atomic_output_dir(out, force=args.force, inputs=inputs) as tmp:
            if args.from_dir:
                df, name = curves_from_dir(args.from_dir, args.predictions or "predictions.json", args.split)
            else:
                df, name = run_curves(args.method, args.data, args.split, checkpoint=args.checkpoint,
                                      limit=args.limit, batch_size=args.batch_size or DEFAULT_BATCH_SIZE,
                                      device=args.device,
                                      runs_dir=Path(tmp) / "runs", progress=not args.quiet,
                                      method_options=parse_method_options(args.method_option))
            write_curves(df, name, Path(tmp))
    except (DatasetError, PredictionError, ValueError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(df.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"wrote {out / 'curves.csv'}, {out / FIGURES['scale']}, {out / FIGURES['mask']}")
    return 0


if __name__ == "__main__":
    with fileio.sigterm_as_interrupt():  # `kill` cleans up the temporary output as Ctrl-C does
        raise SystemExit(main())
