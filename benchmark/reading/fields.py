"""Typed fields of the JSON files the reading benchmark loads (VIA template projects, extras.json).

Each check returns the value or raises a DatasetError naming the file, the record and the field, so that
a wrong JSON type is reported where it stands rather than failing later.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from pointer10k.groundtruth import DatasetError, json_kind, utf8_text


# A number written as text: decimal digits only (Python's float() also takes "1_0", "١" and "nan").
_DECIMAL = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")


def _typed(value: Any, kind: type, ctx: str, field: str | None = None) -> Any:
    """`value` if it is a `kind` (dict or list), else a DatasetError naming `ctx` and the field (or the record)."""
    if not isinstance(value, kind):
        expected = "an object" if kind is dict else "a list"
        subject = f"field '{field}' must" if field else "must"
        raise DatasetError(f"{ctx}: {subject} be {expected}, got {json_kind(value)}")
    return value


def _text(value: Any, ctx: str, field: str) -> str:
    """`value` if it is a string that UTF-8 can write (no lone surrogate like "\\udcff"), else a DatasetError."""
    if not isinstance(value, str):
        raise DatasetError(f"{ctx}: field '{field}' must be text, got {json_kind(value)}")
    return utf8_text(value, f"{ctx}: field '{field}'")


def _optional_text(record: dict, key: str, ctx: str) -> str | None:
    """`record[key]` as `_text` checks it, or None where the field is absent or null."""
    value = record.get(key)
    return None if value is None else _text(value, ctx, key)


def _number(value: Any, ctx: str, field: str) -> float:
    """A finite float from a JSON number or decimal text, else a DatasetError naming `ctx` and the field."""
    if isinstance(value, str) and _DECIMAL.fullmatch(value.strip()):
        number = float(value)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the float range, e.g. 10**400
            raise DatasetError(f"{ctx}: field '{field}' must be a finite number, got an integer of "
                               f"{len(str(value))} digits") from None
    else:
        number = float("nan")
    if not np.isfinite(number):
        raise DatasetError(f"{ctx}: field '{field}' must be a finite number, got {value!r}")
    return number
