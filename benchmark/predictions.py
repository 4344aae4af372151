"""The prediction format of DESIGN §5: load, validate, save."""

from __future__ import annotations

from dataclasses import dataclass

Point = tuple[float, float]


@dataclass(frozen=True)
class Prediction:
    """One predicted pointer in original image pixels; `direction` is tail → tip, any non-zero length."""

    image_id: int
    tip: Point
    direction: Point
    score: float
    meter_id: int | None = None
