"""The prediction format of DESIGN §5: load, validate, save.

Validation runs in two steps: the shipped JSON Schema (`prediction_schema.json`) checks the
shape, then the semantic checks JSON Schema cannot express (finite numbers, a non-zero
direction, a known image id). Every problem is reported with the record index, the field and
the image id, and nothing is returned from a file that fails.
"""

from __future__ import annotations

import json
import logging
import math
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Collection, Iterable, Sequence

import jsonschema

from pointer10k.fileio import atomic_write_json
from pointer10k.groundtruth import ImageRecord, read_json
from pointer10k.protocol import CATEGORY_ID, MAX_DETS, PREDICTION_FORMAT, PREDICTION_VERSION, SPLIT_ALIASES

log = logging.getLogger(__name__)

Point = tuple[float, float]
SCHEMA_PATH = Path(__file__).with_name("prediction_schema.json")
_MAX_LISTED_ERRORS = 5


class PredictionError(ValueError):
    """A prediction file or record that does not follow DESIGN §5; the message names the record."""


@dataclass(frozen=True)
class Prediction:
    """One predicted pointer in original image pixels; `direction` is tail → tip, any non-zero length.
    `tail` is kept where a file gave one (the reading benchmark casts its ray from there); scoring uses
    only the tip and the direction."""

    image_id: int
    tip: Point
    direction: Point
    score: float
    meter_id: int | None = None
    tail: Point | None = None


@dataclass(frozen=True)
class PredictionFile:
    """A validated prediction file: the method and split it names (None for a bare list) and its records."""

    method: str | None
    split: str | None
    predictions: list[Prediction]
    image_ids: tuple[int, ...] | None = None  # the images it covers, where it names them (a --limit run)

    def covered(self, images: Sequence[ImageRecord]) -> list[ImageRecord]:
        """The ground-truth images these predictions were made for: those of `image_ids`, else all."""
        if self.image_ids is None:
            return list(images)
        chosen = set(self.image_ids)
        return [im for im in images if im.id in chosen]


@lru_cache(maxsize=1)
def prediction_schema() -> dict[str, Any]:
    """The shipped JSON Schema of the prediction format (both the wrapped object and the bare list)."""
    with open(SCHEMA_PATH, encoding="utf-8") as f:
        return json.load(f)


@lru_cache(maxsize=4)
def _validator(form: str) -> jsonschema.Draft202012Validator:
    """A validator for one part ('wrapped', 'bare' or 'record') of the schema, so error paths stay plain."""
    schema = prediction_schema()
    return jsonschema.Draft202012Validator({"$ref": f"#/$defs/{form}", "$defs": schema["$defs"]})


def load_predictions(source: str | Path | Any, image_ids: Collection[int] | None = None,
                     name: str | None = None) -> PredictionFile:
    """Load and validate predictions from a path or an already-parsed JSON object (`name`: what the
    messages call it, e.g. the file it was parsed from).

    `image_ids`, when given, is the set of ground-truth image ids; a record naming another id is
    an error. Raises PredictionError naming the file, record index, field and image id.
    """
    if isinstance(source, (str, Path)):
        name, doc = name or str(source), read_json(Path(source), PredictionError)
    else:
        name, doc = name or "<predictions>", source

    form, records = _validate(doc, name, image_ids)
    predictions = [_prediction(r) for r in records]
    _warn_over_max_dets(name, predictions)
    method = doc.get("method") if form == "wrapped" else None
    split = doc.get("split") if form == "wrapped" else None
    covered = doc.get("image_ids") if form == "wrapped" else None
    return PredictionFile(method=method, split=SPLIT_ALIASES.get(split, split), predictions=predictions,
                          image_ids=None if covered is None else tuple(covered))


def save_predictions(path: str | Path, predictions: Iterable[Prediction], method: str, split: str,
                     force: bool = False, image_ids: Iterable[int] | None = None) -> Path:
    """Validate `predictions` and write them atomically as the wrapped object of DESIGN §5.

    `image_ids` names the images a run over part of the split (`--limit`) covered, so that scoring the
    file later uses those images only and the leaderboard can refuse it.
    """
    doc = {
        "format": PREDICTION_FORMAT,
        "version": PREDICTION_VERSION,
        "method": method,
        "split": SPLIT_ALIASES.get(split, split),
        **({} if image_ids is None else {"image_ids": sorted(int(i) for i in image_ids)}),
        "predictions": [_record(p) for p in predictions],
    }
    _validate(doc, str(path), None)
    return atomic_write_json(path, doc, force=force)


def check_predictions(predictions: Sequence[Prediction], image_ids: Collection[int],
                      name: str = "predictions") -> None:
    """The checks of a prediction file on predictions made in memory (a method run, not a file): every
    image among `image_ids`, tip, direction and score finite, the direction non-zero; PredictionError
    naming each bad record otherwise, so that nothing invalid is scored by any path."""
    problems = _semantic_problems([_record(p) for p in predictions], image_ids)
    if problems:
        raise PredictionError(_summary(name, problems))


def _validate(doc: Any, name: str, image_ids: Collection[int] | None) -> tuple[str, list[Any]]:
    """The form ('wrapped' or 'bare') and the records of a valid document; PredictionError otherwise."""
    if isinstance(doc, list):
        form, records = "bare", doc
    elif isinstance(doc, dict):
        form, records = "wrapped", doc.get("predictions")
    else:
        raise PredictionError(f"{name}: expected a JSON object with 'predictions' or a list of records, "
                              f"got {type(doc).__name__}")
    problems = _schema_problems(doc, form) or _semantic_problems(records, image_ids)
    if not problems and form == "wrapped" and "image_ids" in doc:
        problems = _coverage_problems(doc["image_ids"], records, image_ids)
    if problems:
        raise PredictionError(_summary(name, problems))
    return form, records


def _record(p: Prediction) -> dict[str, Any]:
    record = {"image_id": int(p.image_id), "tip": [float(p.tip[0]), float(p.tip[1])],
              "direction": [float(p.direction[0]), float(p.direction[1])], "score": float(p.score)}
    if p.meter_id is not None:
        record["meter_id"] = int(p.meter_id)
    return record


def _prediction(r: dict[str, Any]) -> Prediction:
    tip = (float(r["tip"][0]), float(r["tip"][1]))
    tail = None
    if "direction" in r:
        direction = (float(r["direction"][0]), float(r["direction"][1]))
    else:
        tail = (float(r["tail"][0]), float(r["tail"][1]))
        direction = (tip[0] - tail[0], tip[1] - tail[1])
    meter_id = r.get("meter_id")
    return Prediction(image_id=int(r["image_id"]), tip=tip, direction=direction, score=float(r["score"]),
                      meter_id=None if meter_id is None else int(meter_id), tail=tail)


def _schema_problems(doc: Any, form: str) -> list[str]:
    """Schema errors in words. The wrapper is validated once, and each record through a cache by shape.

    The record schema constrains only keys, JSON types and array lengths, so records of one shape
    (see `_shape`) share one verdict; jsonschema then runs once per shape instead of once per
    record (about 100 µs each), and again with full detail only for the records that fail.
    """
    if form == "wrapped":
        records = doc.get("predictions")
        head = {**doc, "predictions": []} if isinstance(records, list) else doc
        problems = _unique(_file_problem(err) for err in _sorted(_validator("wrapped").iter_errors(head)))
        if problems or not isinstance(records, list):
            return problems
    else:
        records = doc
    validator, verdicts, problems = _validator("record"), {}, []
    for k, record in enumerate(records):
        shape = _shape(record)
        if shape not in verdicts:
            verdicts[shape] = validator.is_valid(record)
        if not verdicts[shape]:
            problems += _unique(_record_problem(err, k, record) for err in _sorted(validator.iter_errors(record)))
    return problems


def _shape(value: Any) -> tuple:
    """What the record schema can see of a JSON value: its JSON type (integral or not, for numbers), keys and items."""
    kind = type(value)
    if kind is float:
        return ("float", value.is_integer())
    if kind is list:
        return ("list", *map(_shape, value))
    if kind is dict:
        return ("dict", *sorted((str(k), _shape(v)) for k, v in value.items()))
    if kind in (int, bool, str, type(None)):
        return (kind.__name__,)
    return (kind.__name__, id(value))  # not a JSON value: never shared


def _sorted(errors: Iterable[jsonschema.ValidationError]) -> list[jsonschema.ValidationError]:
    return sorted(errors, key=lambda e: tuple(map(str, e.absolute_path)))


def _file_problem(err: jsonschema.ValidationError) -> str:
    path = list(err.absolute_path)
    if err.validator == "required":
        return _missing(err)
    return f"field {path[0]!r}: {err.message}" if path else err.message


def _record_problem(err: jsonschema.ValidationError, index: int, record: Any) -> str:
    """A record's schema error in words: where (record, image id, field) and what is wrong."""
    path = list(err.absolute_path)
    where = _where(index, record)
    if not path:
        if err.validator == "required":
            return f"{where}: {_missing(err)}"
        if err.validator == "oneOf" and isinstance(record, dict):
            if "direction" in record and "tail" in record:
                return f"{where}: fields 'direction' and 'tail' both given; give one of them"
            return f"{where}: missing field 'direction' (or 'tail')"
        return f"{where}: {err.message}"
    element = f" element {path[1]}" if len(path) > 1 else ""
    return f"{where}: field {path[0]!r}{element}: {err.message}"


def _where(index: int, record: Any) -> str:
    image_id = record.get("image_id") if isinstance(record, dict) else None
    return f"record #{index} (image_id {image_id})"


def _missing(err: jsonschema.ValidationError) -> str:
    """'missing field(s) …' naming every required field absent from the object (jsonschema raises one error each)."""
    present = err.instance if isinstance(err.instance, dict) else {}
    missing = [f for f in err.validator_value if f not in present] or list(err.validator_value)
    return f"missing field{'s' if len(missing) > 1 else ''} {', '.join(map(repr, missing))}"


def _unique(problems: Iterable[str]) -> list[str]:
    """The problems in order, each once."""
    return list(dict.fromkeys(problems))


def _finite(value: float) -> bool:
    """A number that is a finite float; an integer literal too large for a float counts as not finite."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _semantic_problems(records: list[dict[str, Any]], image_ids: Collection[int] | None) -> list[str]:
    """What the schema cannot check: unknown image ids, another category than the pointers', NaN/inf, a zero
    direction."""
    known = None if image_ids is None else set(image_ids)
    problems = []
    for k, r in enumerate(records):
        where = _where(k, r)
        if known is not None and r["image_id"] not in known:
            problems.append(f"{where}: field 'image_id': {r['image_id']} is not an image of the ground truth")
        if r.get("category_id", CATEGORY_ID) != CATEGORY_ID:
            problems.append(f"{where}: field 'category_id': {r['category_id']} is not the pointer category "
                            f"{CATEGORY_ID}")
        finite = True
        for field in ("tip", "direction", "tail", "score"):
            value = r.get(field)
            numbers = value if isinstance(value, list) else [] if value is None else [value]
            if not all(_finite(v) for v in numbers):
                shown = str(value) if len(str(value)) <= 60 else str(value)[:57] + "…"
                problems.append(f"{where}: field {field!r}: {shown} is not finite (NaN, inf or beyond float range)")
                finite = False
        if not finite:
            continue
        if "direction" in r and float(r["direction"][0]) == 0 and float(r["direction"][1]) == 0:
            problems.append(f"{where}: field 'direction': zero vector has no direction")
        if "tail" in r:  # as the scorer computes it: in floats, where 2**53 + 1 and 2**53 are one number
            delta = [float(t) - float(q) for t, q in zip(r["tip"], r["tail"])]
            if not all(map(math.isfinite, delta)):
                problems.append(f"{where}: field 'tail': tip − tail overflows, so the direction is not finite")
            elif delta[0] == 0 and delta[1] == 0:
                problems.append(f"{where}: field 'tail': equals the tip (as floating-point numbers), "
                                "so the pointer has no direction")
    return problems


def _coverage_problems(covered: list[int], records: list[dict[str, Any]],
                       image_ids: Collection[int] | None) -> list[str]:
    """The wrapper's `image_ids`: each once, each an image of the ground truth, every record among them."""
    problems = []
    counts = Counter(covered)
    repeated = sorted(i for i, n in counts.items() if n > 1)
    if repeated:
        problems.append(f"field 'image_ids': {repeated[0]} is listed {counts[repeated[0]]} times")
    unknown = [] if image_ids is None else sorted(set(covered) - set(image_ids))
    if unknown:
        problems.append(f"field 'image_ids': {unknown[0]} is not an image of the ground truth"
                        + (f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else ""))
    chosen = set(covered)
    for k, r in enumerate(records):
        if r["image_id"] not in chosen:
            problems.append(f"{_where(k, r)}: field 'image_id': not among the file's 'image_ids'")
    return problems


def _summary(name: str, problems: list[str]) -> str:
    listed = "\n  ".join(problems[:_MAX_LISTED_ERRORS])
    more = len(problems) - _MAX_LISTED_ERRORS
    tail = f"\n  … and {more} more" if more > 0 else ""
    return f"{name}: {len(problems)} problem(s) in the predictions; nothing was scored:\n  {listed}{tail}"


def _warn_over_max_dets(name: str, predictions: list[Prediction]) -> None:
    counts = Counter(p.image_id for p in predictions)
    over = sorted(i for i, n in counts.items() if n > MAX_DETS)
    if over:
        log.warning("%s: %d image(s) have more than %d predictions (e.g. image_id %d with %d); only the top %d "
                    "by score count (COCO maxDets)", name, len(over), MAX_DETS, over[0], counts[over[0]],
                    MAX_DETS)
