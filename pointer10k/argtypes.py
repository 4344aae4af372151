"""argparse value types shared by the suite's commands, so that a bad number is a usage error, not a silent run."""

from __future__ import annotations

import argparse
from typing import Callable


def int_at_least(minimum: int, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer ≥ `minimum` (and ≤ `maximum` where given)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum}, got {value}")
        return value
    # argparse names the type in its messages
    parse.__name__ = f"integer ≥ {minimum}" if maximum is None else f"integer in {minimum}…{maximum}"
    return parse


positive_int = int_at_least(1)  # image counts, limits, sizes, workers


def positive_float(text: str) -> float:
    """A finite number > 0 (learning rates)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


positive_float.__name__ = "finite number > 0"


def id_list(text: str) -> list[int]:
    """Comma-separated integer ids ≥ 0, each once (`--ids 12,340,5`)."""
    try:
        ids = [int(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integer ids, got {text!r}") from None
    if any(i < 0 for i in ids):
        raise argparse.ArgumentTypeError(f"ids are ≥ 0, got {text!r}")
    if len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"an id is given twice in {text!r}")
    return ids


id_list.__name__ = "comma-separated ids"
