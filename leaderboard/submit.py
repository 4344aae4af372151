"""`python -m leaderboard.submit`: validate and score a prediction JSON, and record it as a leaderboard entry.

The suite's own scorer computes every number; the submission only supplies predictions (and,
optionally, the runner's `timing.json` and `curves.csv`). With `read`, the suite also reads the
submission's pointers end to end (`benchmark.read --pred`: keypoint homography, Eq. 2) on a split whose
true readings are known, and the entry records those reading metrics. The dataset is identified by the content
hash in its `meta.json`, and all entries of one dataset name must share that hash.
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import json
import logging
import math
import sys
from pathlib import Path
from typing import Any, Mapping

import pandas as pd

from pointer10k.fileio import OutputRaceError, atomic_write_json, manifest_hash, refuse_inputs_inside
from pointer10k.groundtruth import DatasetError, load_split, parse_json
from pointer10k.protocol import PROTOCOL_VERSION, canonical_split

from .entry import (
    ENTRIES_DIR, ENTRY_FORMAT, ENTRY_SCHEMA, ENTRY_VERSION, MAX_NOTES_LENGTH, DatasetIdentity, EntryError,
    check_curve_grid, check_curve_row, check_curves_match, check_text, check_timing_matches, check_timing_numbers,
    check_url, dataset_identity, entry_path, load_entries, slugify, validate_entry, verify_content_hash,
)

log = logging.getLogger(__name__)

CURVE_REQUIRED_COLUMNS = ("kind", "value", "AP_kp", "AP_vd", "n_pointers")
TIMING_DROPPED = ("data",)  # the runner's local dataset path: the entry names the dataset by its hash instead


def new_entry_path(name: str, entries_dir: str | Path = ENTRIES_DIR, replace: bool = False) -> Path:
    """Where entry `name` goes; EntryError for a bad name, or one already taken unless `replace`.
    Cheap, so that `benchmark.run --submit` can check it before the run."""
    out = entry_path(slugify(name), entries_dir)
    if out.exists() and not replace:
        raise EntryError(f"{out}: an entry named {name!r} already exists; pass --replace to overwrite it")
    return out


def submit(predictions: str | Path | Any, name: str, data_root: str | Path | None = None,
           split: str = "test", *, url: str | None = None, notes: str | None = None,
           timing: str | Path | Mapping | None = None, curves: str | Path | pd.DataFrame | None = None,
           expected_hash: str | None = None, verify_hash: bool = True, replace: bool = False,
           entries_dir: str | Path = ENTRIES_DIR, date: dt.date | None = None, read: bool = False,
           progress: bool = True) -> Path:
    """Score `predictions` (a path or loaded JSON) on `split` of `data_root` and write the entry; return its path.

    `read`: also read every labelled pointer end to end from the predicted pointers (the reading
    benchmark's default matcher and Eq. 2; it needs the dataset's extras.json and templates/, which
    Pointer-Synth writes) and record the reading metrics under `reading`.
    Raises EntryError (bad name, url, timing, curves, dataset hash, existing entry, a dataset without
    true readings) or the scorer's PredictionError (a malformed prediction, named by record).
    """
    from benchmark.metrics import evaluate
    from benchmark.predictions import PredictionError, load_predictions

    out = new_entry_path(name, entries_dir, replace)
    slug = out.stem
    split = canonical_split(split)
    url, notes = _check_url(url), _check_notes(notes)
    timing_fields = read_timing(timing) if timing is not None else None
    curve_rows = read_curves(curves) if curves is not None else None
    root = Path(data_root) if data_root is not None else _default_root()
    inputs = [root, *([predictions] if isinstance(predictions, (str, Path)) else [])]
    refuse_inputs_inside(out, inputs)  # an entries folder inside the dataset, say
    dataset = dataset_identity(root)
    if verify_hash:
        verify_content_hash(root, dataset)
    if expected_hash is not None and expected_hash != dataset.content_hash:
        raise EntryError(f"{root / 'meta.json'}: dataset content hash {dataset.content_hash} does not match "
                         f"the expected {expected_hash}")
    reading_hash = manifest_hash(root, reading_inputs(root)) if read else None
    _check_same_dataset(dataset, entries_dir, slug, reading_hash)

    try:
        images, _ = load_split(root, split)
    except DatasetError as e:
        raise EntryError(str(e)) from None
    raw, doc = None, predictions
    if isinstance(predictions, (str, Path)):  # read once: the hash recorded is of the bytes scored
        if not Path(predictions).is_file():
            raise EntryError(f"{predictions}: prediction file not found")
        raw = Path(predictions).read_bytes()
        doc = parse_json(raw, str(predictions), PredictionError)
    loaded = load_predictions(doc, image_ids={im.id for im in images}, name=str(predictions))
    method = str(loaded.method or "")
    max_method = ENTRY_SCHEMA["properties"]["method"]["maxLength"]
    if len(method) > max_method:
        raise EntryError(f"{predictions}: field method: longer than {max_method} characters")
    check_text(method, f"{predictions}: field method")
    if loaded.split and loaded.split != split:
        raise EntryError(f"{predictions}: field split: predictions are for {loaded.split!r}, not {split!r}")
    if loaded.image_ids is not None and len(loaded.image_ids) < len(images):  # ids are unique (validated)
        raise EntryError(f"{predictions}: field image_ids: the predictions cover {len(loaded.image_ids)} of "
                         f"the {len(images)} images of {split} (a --limit run cannot be an entry)")
    if timing_fields is not None:
        check_timing_matches(timing_fields, split, len(images), str(timing))
    metrics = evaluate(images, loaded.predictions)
    if curve_rows is not None:
        check_curves_match(curve_rows, metrics["n_pointers"], str(curves))

    reading = read_entry(root, split, loaded, reading_hash, progress) if read else None

    entry = {
        "format": ENTRY_FORMAT, "version": ENTRY_VERSION,
        "name": name, "slug": slug, "method": method, "split": split,
        "dataset": dataset.as_dict(), "protocol": PROTOCOL_VERSION, "metrics": metrics,
        "timing": timing_fields,
        "curves": curve_rows,
        "date": (date or dt.datetime.now(dt.timezone.utc).date()).isoformat(),
        "url": url, "notes": notes,
    }
    if reading is not None:
        entry["reading"] = reading
    if raw is not None:
        entry["predictions_sha256"] = hashlib.sha256(raw).hexdigest()
    validate_entry(entry, str(out))
    _write_entry(out, entry, replace, inputs)
    log.info("wrote %s", out)
    return out


def reading_inputs(root: str | Path) -> list[str]:
    """The files the reading benchmark reads besides the split (extras.json and templates/), relative to
    `root`; EntryError where a dataset lacks them, so that `--read` is refused before minutes of work."""
    from benchmark.reading.templates import TEMPLATES_DIR
    from benchmark.reading.truth import EXTRAS_FILE

    root = Path(root)
    templates = sorted(p for p in (root / TEMPLATES_DIR).rglob("*") if p.is_file())
    missing = [str(root / name) for name, ok in ((EXTRAS_FILE, (root / EXTRAS_FILE).is_file()),
                                                 (TEMPLATES_DIR + "/", bool(templates))) if not ok]
    if missing:
        raise EntryError(f"--read: {' and '.join(missing)} not found; reading needs the true readings and the "
                         "meter templates that `python -m pointer10k make-synthetic` writes")
    return [EXTRAS_FILE, *(p.relative_to(root).as_posix() for p in templates)]


def read_entry(root: Path, split: str, predictions, inputs_hash: str, progress: bool = True) -> dict[str, Any]:
    """The entry's `reading`: the predicted pointers read end to end on `split`, as `python -m benchmark.read
    --pred` reads them (the default matcher, Eq. 2 on the chord), with the matcher's parameters and
    `inputs_hash`, the `manifest_hash` of `reading_inputs` (the dataset's content hash covers neither)."""
    from benchmark.reading.evaluation import read_split, reading_metrics
    from benchmark.reading.homography import HomographyMatcher

    matcher = HomographyMatcher()
    try:
        rows = read_split(root, split, predictions=predictions, matcher=matcher, progress=progress)
    except DatasetError as e:
        raise EntryError(f"--read: {e}") from None
    return {**reading_metrics(rows), "matcher": matcher.parameters(), "interpolation": "chord",
            "inputs_hash": inputs_hash}


def _write_entry(out: Path, entry: Mapping[str, Any], replace: bool, inputs: list) -> None:
    """Write the entry atomically; without `replace` also exclusively, so that a racing submit of the same
    slug never has its entry overwritten (`fileio.atomic_write_bytes`)."""
    try:
        atomic_write_json(out, entry, force=replace, indent=1, inputs=inputs)
    except OutputRaceError:
        raise EntryError(f"{out}: an entry named {entry['name']!r} was written meanwhile by another submit; "
                         "pass --replace to overwrite it") from None


def submit_run(run_dir: str | Path, name: str, data_root: str | Path | None = None, split: str = "test",
               **options) -> Path:
    """Submit a runner output folder: its `predictions.json`, plus `timing.json` and `curves.csv` if present."""
    run_dir = Path(run_dir)
    timing, curves = run_dir / "timing.json", run_dir / "curves.csv"
    options.setdefault("timing", timing if timing.is_file() else None)
    options.setdefault("curves", curves if curves.is_file() else None)
    return submit(run_dir / "predictions.json", name, data_root, split, **options)


def read_timing(source: str | Path | Mapping) -> dict[str, Any]:
    """The runner's `timing.json` as a flat object of scalars (nested keys joined by dots)."""
    where = str(source) if not isinstance(source, Mapping) else "<timing>"
    if isinstance(source, Mapping):
        timing = source
    else:
        try:
            timing = json.loads(Path(source).read_text(encoding="utf-8-sig"))
        except FileNotFoundError:
            raise EntryError(f"{where}: file not found") from None
        except IsADirectoryError:
            raise EntryError(f"{where}: is a folder; give the runner's timing.json") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise EntryError(f"{where}: malformed JSON: {e}") from None
    if not isinstance(timing, Mapping):
        raise EntryError(f"{where}: expected a JSON object")
    flat: dict[str, Any] = {}
    _flatten({k: v for k, v in timing.items() if k not in TIMING_DROPPED}, "", flat, where)
    check_timing_numbers(flat, where)
    return flat


def read_curves(source: str | Path | pd.DataFrame) -> list[dict[str, Any]]:
    """Rows of the runner's `curves.csv` (one per perturbation: kind, value, metrics) as JSON-ready dicts."""
    where = str(source) if not isinstance(source, pd.DataFrame) else "<curves>"
    if isinstance(source, pd.DataFrame):
        df = source
    else:
        try:
            df = pd.read_csv(source)
        except FileNotFoundError:
            raise EntryError(f"{where}: file not found") from None
        except IsADirectoryError:
            raise EntryError(f"{where}: is a folder; give the runner's curves.csv") from None
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as e:
            raise EntryError(f"{where}: not a CSV table: {e}") from None
    missing = [c for c in CURVE_REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise EntryError(f"{where}: missing column(s) {', '.join(missing)}")
    rows = []
    for i, record in enumerate(df.to_dict(orient="records")):
        row: dict[str, Any] = {}
        for key, value in record.items():
            if isinstance(value, float) and math.isnan(value):
                value = None
            elif hasattr(value, "item"):
                value = value.item()  # numpy scalar → Python
            if isinstance(value, float) and not math.isfinite(value):
                raise EntryError(f"{where}: row {i}, column {key}: {value} is not a finite number")
            row[str(key)] = value
        check_curve_row(row, f"{where}: row {i}")
        for column in CURVE_REQUIRED_COLUMNS:
            if row[column] is None:
                raise EntryError(f"{where}: row {i}, column {column}: empty")
        rows.append(row)
    if not rows:
        raise EntryError(f"{where}: no rows: a curves table holds one row per perturbation")
    seen: dict[tuple[Any, Any], int] = {}
    for i, row in enumerate(rows):
        first = seen.setdefault((row["kind"], row["value"]), i)
        if first != i:
            raise EntryError(f"{where}: rows {first} and {i} are both {row['kind']} = {row['value']}")
    check_curve_grid(rows, where)
    return rows


def _flatten(obj: Mapping, prefix: str, out: dict[str, Any], where: str) -> None:
    for key, value in obj.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            _flatten(value, f"{name}.", out, where)
        elif value is None or isinstance(value, (str, bool, int, float)):
            if isinstance(value, float) and not math.isfinite(value):
                raise EntryError(f"{where}: field {name}: {value} is not a finite number")
            out[name] = value
        else:
            raise EntryError(f"{where}: field {name}: expected a number, text or an object")


def _check_same_dataset(dataset: DatasetIdentity, entries_dir: str | Path, slug: str,
                        reading_hash: str | None = None) -> None:
    """Refuse a dataset whose hash differs from the one the board's entries of that dataset name were scored on,
    and, with `reading_hash`, true readings and templates other than those the board's readings were made with."""
    if not Path(entries_dir).is_dir():
        return
    for other in load_entries(entries_dir):
        if other["slug"] == slug or other["dataset"]["name"] != dataset.name:
            continue
        if other["dataset"]["content_hash"] != dataset.content_hash:
            raise EntryError(
                f"dataset {dataset.name!r}: content hash {dataset.content_hash} does not match "
                f"{other['dataset']['content_hash']}, the hash entry {other['name']!r} was scored on; "
                "scores on different data cannot share a table (rebuild the dataset with the same seed)")
        theirs = (other.get("reading") or {}).get("inputs_hash")
        if reading_hash is not None and theirs is not None and theirs != reading_hash:
            raise EntryError(
                f"dataset {dataset.name!r}: its true readings and templates hash to {reading_hash}, but entry "
                f"{other['name']!r} was read with {theirs}; readings on different truths cannot share a table")


def _check_url(url: str | None) -> str | None:
    return None if url is None else check_url(url, "--url")


def _check_notes(notes: str | None) -> str | None:
    if notes is not None and len(notes) > MAX_NOTES_LENGTH:
        raise EntryError(f"--notes: longer than {MAX_NOTES_LENGTH} characters")
    if notes is not None:
        check_text(notes, "--notes", allow="\n\t")
    return notes


def _percent(share: float | None) -> str:
    return "–" if share is None else f"{100 * share:.2f} %"  # None: a split without labelled pointers


def _default_root() -> Path:
    """The runner's embedded default dataset (built on first use), so both score the same data."""
    from benchmark.runner import resolve_data

    return resolve_data(None)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m leaderboard.submit",
                                description="Validate and score a prediction JSON with the suite's scorer and "
                                            "record it as leaderboard/entries/<slug>.json.")
    p.add_argument("--pred", required=True, type=Path, help="prediction JSON (DESIGN §5)")
    p.add_argument("--name", required=True, help="entry name shown on the board (no path separators)")
    p.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth dataset)")
    p.add_argument("--split", default="test", help="split to score on (default: test)")
    p.add_argument("--url", help="http(s) link to the method's paper or code")
    p.add_argument("--notes", help="one line of notes shown with the entry")
    p.add_argument("--timing", type=Path, help="the runner's timing.json (fps and model size)")
    p.add_argument("--curves", type=Path, help="the runner's curves.csv (perturbation curves)")
    p.add_argument("--dataset-hash", help="refuse unless the dataset's meta.json content hash equals this")
    p.add_argument("--no-verify-hash", dest="verify_hash", action="store_false",
                   help="trust meta.json's content hash instead of recomputing it from the files")
    p.add_argument("--entries", type=Path, default=ENTRIES_DIR, help="entries folder (default: %(default)s)")
    p.add_argument("--replace", action="store_true", help="overwrite an existing entry of the same name")
    p.add_argument("--read", action="store_true",
                   help="also read the pointers end to end (benchmark.read --pred; needs the dataset's "
                        "extras.json and templates/, which Pointer-Synth writes) and record the readings")
    p.add_argument("--quiet", action="store_true", help="no progress bar while reading")
    return p


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    args = build_parser().parse_args(argv)
    try:
        out = submit(args.pred, args.name, args.data, args.split, url=args.url, notes=args.notes,
                     timing=args.timing, curves=args.curves, expected_hash=args.dataset_hash,
                     verify_hash=args.verify_hash, replace=args.replace, entries_dir=args.entries,
                     read=args.read, progress=not args.quiet)
    except (ValueError, FileExistsError) as e:  # EntryError, the scorer's PredictionError, a bad split
        print(f"error: {e}", file=sys.stderr)
        return 2
    entry = json.loads(out.read_text(encoding="utf-8"))
    m = entry["metrics"]
    print(f"{out}: AP^vec {m['vector']['AP']:.3f}  AP^kp {m['oks']['AP']:.3f}  AP^vd {m['vds']['AP']:.3f}"
          + (f"  read within ±5 % {_percent(entry['reading']['within_pct']['5'])}" if "reading" in entry else ""))
    print("rebuild the board with: python -m leaderboard.build")
    return 0


if __name__ == "__main__":
    sys.exit(main())
