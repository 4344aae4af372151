"""Leaderboard entries: one JSON file per accepted result, checked on write and on read.

An entry is data only. Nothing in a submission is executed, and its name becomes a file name
only through `slugify`, which refuses path separators and keeps `[a-z0-9-]`.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import re
import unicodedata
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import jsonschema

from benchmark.geometry import paper_perturbations
from benchmark.reading.evaluation import POINTER_KINDS, READING_THRESHOLDS, meter_size_labels
from pointer10k.fileio import manifest_hash
from pointer10k.groundtruth import DatasetError, read_json
from pointer10k.protocol import SPLITS, STAT_KEYS, canonical_split

ENTRY_FORMAT = "pointer10k-leaderboard-entry"
ENTRY_VERSION = 1
ENTRIES_DIR = Path(__file__).resolve().parent / "entries"
MAX_NAME_LENGTH = 80
MAX_NOTES_LENGTH = 2000
METRIC_FAMILIES = ("oks", "vds", "vector")
# Characters an entry's url may hold: RFC 3986's unreserved and reserved ones except those that end or break
# a Markdown link or table cell ( ( ) [ ] ' | ); others must be percent-encoded. A url goes into the
# README and the page as it is, so nothing else may reach them.
URL_PATTERN = r"^https?://[A-Za-z0-9._~:/?#@!$&*+,;=%-]+$"
CONTENT_HASH_PATTERN = "^[0-9a-f]{8,128}$"  # hex digests only: the hash is printed verbatim in both outputs
PROTOCOL_PATTERN = "^[0-9A-Za-z._-]{1,40}$"
CURVE_KINDS = ("scale", "mask_tip", "mask_tail")  # benchmark.curves' perturbation kinds
MAX_DATASET_NAME_LENGTH = 100
# Unicode categories no submitted text may hold: control characters (NUL, ESC, …), format characters
# (the bidirectional overrides and isolates U+202A–U+202E / U+2066–U+2069 that reorder a rendered row, zero-width
# spaces and joiners that make two names look alike), line and paragraph separators, and lone surrogates.
FORBIDDEN_TEXT_CATEGORIES = ("Cc", "Cf", "Cs", "Zl", "Zp")
# Letters (category Lo/So) that render blank: a name with one would pass for another without it.
INVISIBLE_LETTERS = frozenset("\u115f\u1160\u3164\uffa0\u2800")

_number = {"type": "number"}
READING_THRESHOLD_KEYS = tuple(f"{t:g}" for t in READING_THRESHOLDS)  # as reading_metrics.json names them
_stats = {"type": "object", "required": list(STAT_KEYS),
          "properties": {k: _number for k in STAT_KEYS}}
_scalar = {"type": ["number", "string", "boolean", "null"]}
_share_or_null = {"type": ["number", "null"], "minimum": 0, "maximum": 1}
_shares = {"type": "object", "required": list(READING_THRESHOLD_KEYS), "additionalProperties": False,
           "properties": {k: _share_or_null for k in READING_THRESHOLD_KEYS}}
_counts = {"type": "object", "additionalProperties": {"type": "integer", "minimum": 0}}
# A subset of the readings (a meter size bin, a pointer kind): its count, shares and failure rate.
_reading_part = {"type": "object", "required": ["n_pointers", "within_pct", "failure_rate"],
                 "additionalProperties": False,
                 "properties": {"n_pointers": {"type": "integer", "minimum": 1}, "within_pct": _shares,
                                "failure_rate": _share_or_null}}

ENTRY_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["format", "version", "name", "slug", "method", "split", "dataset", "protocol",
                 "metrics", "timing", "curves", "date", "url", "notes"],
    "additionalProperties": False,
    "properties": {
        "format": {"const": ENTRY_FORMAT},
        "version": {"const": ENTRY_VERSION},
        "name": {"type": "string", "minLength": 1, "maxLength": MAX_NAME_LENGTH},
        "slug": {"type": "string", "pattern": "^[a-z0-9]+(-[a-z0-9]+)*$"},
        "method": {"type": "string", "maxLength": 200},
        "split": {"enum": list(SPLITS)},
        "dataset": {
            "type": "object", "required": ["name", "content_hash"], "additionalProperties": False,
            "properties": {"name": {"type": "string", "minLength": 1, "maxLength": MAX_DATASET_NAME_LENGTH},
                           "source": {"type": ["string", "null"]},
                           "content_hash": {"type": "string", "pattern": CONTENT_HASH_PATTERN}},
        },
        "protocol": {"type": "string", "pattern": PROTOCOL_PATTERN},
        "metrics": {
            "type": "object", "required": [*METRIC_FAMILIES, "errors", "n_images", "n_pointers", "n_predictions"],
            "properties": {
                **{f: _stats for f in METRIC_FAMILIES},
                "errors": {"type": "object", "additionalProperties": {"type": ["number", "null"]}},
                "n_images": {"type": "integer", "minimum": 0},
                "n_pointers": {"type": "integer", "minimum": 0},
                "n_predictions": {"type": "integer", "minimum": 0},
            },
        },
        "timing": {"type": ["object", "null"], "additionalProperties": _scalar},
        "curves": {
            "type": ["array", "null"],
            "items": {"type": "object", "required": ["kind", "value"],
                      "properties": {"kind": {"type": "string"}, "value": _number},
                      "additionalProperties": _scalar},
        },
        "date": {"type": "string", "pattern": r"^\d{4}-\d{2}-\d{2}$"},
        "url": {"type": ["string", "null"], "pattern": URL_PATTERN},
        "notes": {"type": ["string", "null"], "maxLength": MAX_NOTES_LENGTH},
        "predictions_sha256": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
        "reading": {  # optional: `submit --read`, the reading benchmark's reading_metrics.json numbers
            "type": "object",
            "required": ["n_pointers", "within_pct", "failure_rate", "median_abs_error_pct", "interpolation",
                         "inputs_hash"],
            "properties": {
                "n_pointers": {"type": "integer", "minimum": 0},
                "n_meters": {"type": "integer", "minimum": 0},
                "within_pct": _shares,
                "meters_within_pct": _shares,
                "failure_rate": _share_or_null,
                "median_abs_error_pct": {"type": ["number", "null"], "minimum": 0},
                "mean_abs_error_pct": {"type": ["number", "null"], "minimum": 0},
                "failures": _counts,
                "wrong_dial": {"type": "integer", "minimum": 0},
                "homography_stages": _counts,
                "by_meter_size": {"type": "object", "propertyNames": {"enum": meter_size_labels()},
                                  "additionalProperties": _reading_part},
                "by_pointer_kind": {"type": "object", "propertyNames": {"enum": list(POINTER_KINDS.values())},
                                    "additionalProperties": {
                                        "type": "object", "propertyNames": {"maxLength": 40},
                                        "additionalProperties": _reading_part}},
                "matcher": {"type": "object"},
                "interpolation": {"const": "chord"},  # what the board's column says it shows
                "inputs_hash": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
            },
        },
    },
}


class EntryError(ValueError):
    """A submission or entry that cannot be accepted; the message names the file and field."""


@dataclass(frozen=True)
class DatasetIdentity:
    """Which dataset a score belongs to: its name, where it came from, and its content hash."""

    name: str
    source: str | None
    content_hash: str

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "source": self.source, "content_hash": self.content_hash}


def slugify(name: str) -> str:
    """File-safe slug of an entry name (`"VDN R18 / 256"` is refused; `"VDN R18 256"` → `vdn-r18-256`).

    Path separators are refused outright rather than folded away, so a name never looks like a path.
    """
    if not isinstance(name, str) or not name.strip():
        raise EntryError("entry name: must be a non-empty string")
    if len(name) > MAX_NAME_LENGTH:
        raise EntryError(f"entry name {name!r}: longer than {MAX_NAME_LENGTH} characters")
    if "/" in name or "\\" in name:
        raise EntryError(f"entry name {name!r}: path separators are not allowed")
    check_text(name, f"entry name {name!r}")
    ascii_name = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode("ascii")
    slug = re.sub(r"[^a-z0-9]+", "-", ascii_name.lower()).strip("-")
    if not slug:
        raise EntryError(f"entry name {name!r}: needs at least one ASCII letter or digit (the entry's file "
                         "name is the name's ASCII slug)")
    return slug


def dataset_identity(root: str | Path) -> DatasetIdentity:
    """Name, source and content hash of the dataset at `root`, read from its `meta.json`."""
    path = Path(root) / "meta.json"
    if not path.is_file():
        raise EntryError(f"{path}: not found; the leaderboard records the dataset's content hash from meta.json")
    try:
        meta = read_json(path)
    except DatasetError as e:
        raise EntryError(str(e)) from None
    if not isinstance(meta, Mapping):
        raise EntryError(f"{path}: expected a JSON object")
    if "perturbation" in meta:  # benchmark.perturb's export meta
        raise EntryError(f"{path}: an exported perturbed set; entries are scored on the source dataset "
                         "(perturbation results go into an entry's --curves)")
    content_hash = meta.get("content_hash")
    if not isinstance(content_hash, str) or not re.fullmatch(CONTENT_HASH_PATTERN, content_hash):
        raise EntryError(f"{path}: field 'content_hash' is missing or not a hex digest")
    name = meta.get("name") or meta.get("dataset") or Path(root).resolve().name
    if not isinstance(name, str) or len(name) > MAX_DATASET_NAME_LENGTH:
        raise EntryError(f"{path}: field 'name': must be text of at most {MAX_DATASET_NAME_LENGTH} characters, "
                         f"got {str(name)[:60]!r}")
    check_text(name, f"{path}: field 'name'")
    source = meta.get("source")
    if not isinstance(source, str):
        source = None
    return DatasetIdentity(name=str(name), source=source, content_hash=content_hash)


def verify_content_hash(root: str | Path, identity: DatasetIdentity) -> None:
    """Recompute the content hash of the files at `root` (pointer10k.build's method) and refuse a mismatch.

    A meta.json that does not say its hash was made that way is refused too: a hash nobody can
    recompute would let any files stand for the dataset (`--no-verify-hash` trusts it instead).
    """
    from pointer10k.build import CONTENT_HASH_METHOD

    root = Path(root)
    meta = read_json(root / "meta.json")
    if meta.get("content_hash_method") != CONTENT_HASH_METHOD:
        raise EntryError(f"{root / 'meta.json'}: field 'content_hash_method' does not name pointer10k.build's "
                         "method, so the hash cannot be re-checked; rebuild the dataset with `python -m pointer10k "
                         "build`, or pass --no-verify-hash to trust meta.json")
    files = sorted((root / "annotations").glob("*.json"))
    files += [p for split in SPLITS for p in sorted((root / "images" / split).glob("*.jpg"))]
    actual = manifest_hash(root, [p.relative_to(root).as_posix() for p in files])
    if actual != identity.content_hash:
        raise EntryError(f"{root}: the files' content hash {actual} does not match {identity.content_hash} in "
                         "meta.json: the dataset changed after it was built; rebuild it")


def validate_entry(entry: Any, where: str = "<entry>") -> dict[str, Any]:
    """Check an entry against ENTRY_SCHEMA and the finite-number rule; return it unchanged."""
    try:
        jsonschema.validate(entry, ENTRY_SCHEMA)
    except jsonschema.ValidationError as e:
        field = "/".join(str(p) for p in e.absolute_path) or "(top level)"
        raise EntryError(f"{where}: field {field}: {e.message}") from None
    for field, value in _numbers(entry):
        if not math.isfinite(value):
            raise EntryError(f"{where}: field {field}: {value} is not a finite number")
    check_timing_numbers(entry["timing"] or {}, where, "timing/")
    if entry["url"] is not None:
        check_url(entry["url"], f"{where}: field url")
    for i, row in enumerate(entry["curves"] or []):
        check_curve_row(row, f"{where}: field curves/{i}")
    if entry["curves"]:
        check_curve_grid(entry["curves"], f"{where}: field curves")
    check_metric_ranges(entry["metrics"], where)
    if entry["timing"]:
        check_timing_matches(entry["timing"], entry["split"], entry["metrics"]["n_images"], f"{where}: timing")
    if entry["curves"]:
        check_curves_match(entry["curves"], entry["metrics"]["n_pointers"], f"{where}: curves")
    if "reading" in entry:
        check_reading(entry["reading"], where)
    try:
        dt.date.fromisoformat(entry["date"])
    except ValueError:
        raise EntryError(f"{where}: field date: {entry['date']!r} is not a calendar date (YYYY-MM-DD)") from None
    for field, text, allow in (("method", entry["method"], ""), ("notes", entry["notes"], "\n\t"),
                               ("dataset/name", entry["dataset"]["name"], ""),
                               ("dataset/source", entry["dataset"].get("source"), "")):
        if text is not None:
            check_text(text, f"{where}: field {field}", allow)
    try:
        slug = slugify(entry["name"])
    except EntryError as e:
        raise EntryError(f"{where}: field name: {e}") from None
    if entry["slug"] != slug:
        raise EntryError(f"{where}: field slug: {entry['slug']!r} is not the slug of name {entry['name']!r}")
    return entry


def check_text(text: str, where: str, allow: str = "") -> str:
    """Text shown on the board may hold no control, format or separator characters (FORBIDDEN_TEXT_CATEGORIES)
    but those in `allow`: an RTL override would reorder the rendered row, a zero-width space fake another name."""
    for i, c in enumerate(text):
        if c not in allow and (unicodedata.category(c) in FORBIDDEN_TEXT_CATEGORIES or c in INVISIBLE_LETTERS):
            label = unicodedata.name(c, "control character")
            raise EntryError(f"{where}: character {i} is U+{ord(c):04X} ({label}); control and invisible "
                             "formatting characters are not allowed")
    return text


def check_timing_matches(timing: Mapping[str, Any], split: str, n_images: int, where: str) -> None:
    """A board entry is a full, unperturbed split: refuse timing from a `--perturb` or `--limit` run."""
    perturbation = timing.get("perturbation", "none")
    if perturbation != "none":
        raise EntryError(f"{where}: field perturbation: the run used {perturbation!r}; entries are scored on the "
                         "unperturbed split (perturbation results belong in --curves)")
    if timing.get("split") is not None:
        try:
            timing_split = canonical_split(str(timing["split"]))
        except ValueError as e:
            raise EntryError(f"{where}: field split: {e}") from None
        if timing_split != split:
            raise EntryError(f"{where}: field split: timing of {timing['split']!r}, entry for {split!r}")
    if timing.get("n_images") is not None and timing["n_images"] != n_images:
        raise EntryError(f"{where}: field n_images: the run read {timing['n_images']} images but {split} has "
                         f"{n_images} (a --limit run cannot be an entry)")


def check_curves_match(rows: list[dict[str, Any]], n_pointers: int, where: str) -> None:
    """Curves belong to the entry's split: refuse curves made on a different number of pointers (e.g. --limit)."""
    for i, row in enumerate(rows):
        if row.get("n_pointers") is not None and row["n_pointers"] != n_pointers:
            raise EntryError(f"{where}: row {i} ({row.get('perturbation', row['kind'])}): scored on "
                             f"{row['n_pointers']} pointers, the split has {n_pointers}")


def check_one_dataset_per_name(entries: Sequence[tuple[Path, Mapping[str, Any]]]) -> None:
    """Entries of one dataset name share one content hash, and one hash of true readings and templates where they
    were read: scores on different data cannot share a table (the rule `submit` applies, applied to the files)."""
    first: dict[tuple[str, str], tuple[str, Path]] = {}
    for path, entry in entries:
        name = entry["dataset"]["name"]
        for field, value in (("dataset/content_hash", entry["dataset"]["content_hash"]),
                             ("reading/inputs_hash", (entry.get("reading") or {}).get("inputs_hash"))):
            if value is None:
                continue
            hash_, where = first.setdefault((name, field), (value, path))
            if hash_ != value:
                raise EntryError(f"{path}: field {field}: {value} differs from {hash_} of {where.name}, an entry of the "
                                 f"same dataset {name!r}; scores on different data cannot share a table")


def check_url(url: str, where: str) -> str:
    """An http(s) url of URL_PATTERN's characters only (matched whole: a trailing newline is not allowed either)."""
    if not isinstance(url, str) or not re.fullmatch(URL_PATTERN, url):
        raise EntryError(f"{where} {url!r}: must be an http(s) address of letters, digits and "
                         "-._~:/?#@!$&*+,;=% only (percent-encode anything else, e.g. ( as %28)")
    return url


# (stat, the stat it can never exceed): the mean over thresholds .50:.95, or the stricter .75, is at most .50's.
BOUNDED_BY_OKS50 = (("AP", "AP50"), ("AP75", "AP50"), ("AR", "AR50"), ("AR75", "AR50"))


def check_metric_ranges(metrics: Mapping[str, Any], where: str) -> None:
    """The scorer's numbers, as it can make them: APs and ARs in [0, 1] or -1 (COCO's "no such pointers"),
    errors non-negative, shares (`angle_within_*`, `recall_*`) at most 1. A hand-edited AP of 5 would top the board."""
    for family in METRIC_FAMILIES:
        for stat, value in metrics[family].items():
            if isinstance(value, (int, float)) and not isinstance(value, bool) and value != -1 \
                    and not 0.0 <= value <= 1.0:
                raise EntryError(f"{where}: field metrics/{family}/{stat}: {value!r} is not in [0, 1] (or -1)")
        for stat, loose in BOUNDED_BY_OKS50:
            value, bound = metrics[family].get(stat), metrics[family].get(loose)
            if isinstance(value, (int, float)) and isinstance(bound, (int, float)) and -1 not in (value, bound) \
                    and value > bound + 1e-9:
                raise EntryError(f"{where}: field metrics/{family}/{stat}: {value!r} is above its {loose} {bound!r}, "
                                 "which the scorer cannot give")
    for key, value in metrics["errors"].items():
        if value is None:
            continue
        share = key.startswith(("angle_within_", "recall_"))
        angle = key.startswith("angle_deg")  # an included angle: at most 180°
        if value < 0 or (share and value > 1) or (angle and value > 180):
            kind = "a share in [0, 1]" if share else "an angle in [0, 180]" if angle else "a non-negative number"
            raise EntryError(f"{where}: field metrics/errors/{key}: {value!r} is not {kind}")


def check_reading(reading: Mapping[str, Any], where: str) -> None:
    """Readings as the reading benchmark makes them: shares that do not fall as the tolerance grows and leave
    room for the failures, per size bin too, and no shares at all where there were no pointers."""
    parts = [("reading", reading), *((f"reading/by_meter_size/{k}", v)
                                     for k, v in reading.get("by_meter_size", {}).items()),
             *((f"reading/by_pointer_kind/{kind}/{k}", v)
               for kind, values in reading.get("by_pointer_kind", {}).items() for k, v in values.items())]
    for field, part in parts:
        shares = [part["within_pct"][k] for k in READING_THRESHOLD_KEYS]
        if part["n_pointers"] == 0:
            if any(v is not None for v in [*shares, part["failure_rate"]]):
                raise EntryError(f"{where}: field {field}: shares given for no pointers")
            continue
        if any(v is None for v in [*shares, part["failure_rate"]]):
            raise EntryError(f"{where}: field {field}: a share is missing (null) for {part['n_pointers']} pointers")
        if any(a > b for a, b in zip(shares, shares[1:])):
            raise EntryError(f"{where}: field {field}/within_pct: shares fall as the tolerance grows: {shares}")
        if shares[-1] > 1.0 - part["failure_rate"] + 1e-9:
            raise EntryError(f"{where}: field {field}/within_pct/{READING_THRESHOLD_KEYS[-1]}: "
                             f"{shares[-1]} leaves no room for the failure rate {part['failure_rate']}")


def check_curve_row(row: Mapping[str, Any], where: str) -> None:
    """A curves row: one of the suite's perturbation kinds, a number for its value, APs in [0, 1] or absent."""
    if row.get("kind") not in CURVE_KINDS:
        raise EntryError(f"{where}: field kind: {row.get('kind')!r} is not one of {', '.join(CURVE_KINDS)}")
    if isinstance(row.get("value"), bool) or not isinstance(row.get("value"), (int, float)):
        raise EntryError(f"{where}: field value: {row.get('value')!r} is not a number")
    for key, value in row.items():
        if key.startswith(("AP_", "AR_")) and value is not None and (
                isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0):
            raise EntryError(f"{where}: field {key}: {value!r} is not a number in [0, 1]")


def check_curve_grid(rows: list[dict[str, Any]], where: str) -> None:
    """Curves on the board are compared point by point: a table holds every perturbation of the paper, no other."""
    grid = {(p.kind, float(p.value)): p.label for p in paper_perturbations()}
    given = {(row["kind"], float(row["value"])) for row in rows}
    missing = [label for key, label in grid.items() if key not in given]
    extra = sorted(f"{kind}={value:g}" for kind, value in given - grid.keys())
    if missing or extra:
        problems = ([f"missing {', '.join(missing)}"] if missing else []) + \
                   ([f"not a paper perturbation: {', '.join(extra)}"] if extra else [])
        raise EntryError(f"{where}: {'; '.join(problems)} (make it with `python -m benchmark.curves`, "
                         "which runs all of Figs. 5 and 6)")


def check_timing_numbers(timing: Mapping[str, Any], where: str, prefix: str = "") -> None:
    """The rate (`<unit>_per_s`) and `model_size_mb` the board shows must be positive numbers or absent."""
    unit = timing.get("unit", "patches")
    if not isinstance(unit, str) or not re.fullmatch(r"[a-z]+", unit):
        raise EntryError(f"{where}: field {prefix}unit: must be a lower-case word such as 'patches', got {unit!r}")
    for key in (f"{unit}_per_s", "model_size_mb"):
        value = timing.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0):
            raise EntryError(f"{where}: field {prefix}{key}: must be a positive number or null, got {value!r}")


def entry_path(slug: str, entries_dir: str | Path = ENTRIES_DIR) -> Path:
    return Path(entries_dir) / f"{slug}.json"


def load_entries(entries_dir: str | Path = ENTRIES_DIR) -> list[dict[str, Any]]:
    """All entries of `entries_dir`, validated, in file-name order; each file must be named after its slug."""
    entries, paths = [], []
    for path in sorted(Path(entries_dir).glob("*.json")):
        if not path.is_file():
            raise EntryError(f"{path}: not a file; the entries folder holds one JSON file per entry")
        try:
            entry = json.loads(path.read_text(encoding="utf-8-sig"))
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise EntryError(f"{path}: malformed JSON: {e}") from None
        validate_entry(entry, str(path))
        if path.stem != entry["slug"]:
            raise EntryError(f"{path}: file name does not match the entry's slug {entry['slug']!r}")
        entries.append(entry)
        paths.append(path)
    check_one_dataset_per_name(list(zip(paths, entries)))
    return entries


def _numbers(obj: Any, prefix: str = ""):
    """(field path, value) of every float in a JSON object, for the NaN/inf check schemas cannot make."""
    if isinstance(obj, float):
        yield prefix, obj
    elif isinstance(obj, Mapping):
        for k, v in obj.items():
            yield from _numbers(v, f"{prefix}/{k}" if prefix else str(k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numbers(v, f"{prefix}/{i}")
