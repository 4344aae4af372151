"""One meter's pointers found on several views of it (frontal patches of several sides), pooled into one list.

A method sees a tip a little differently on each view, and one view misses a tip another finds. So the
views' pointers are taken strongest first, one lying within `SEED_RADIUS` × the meter's size of a pointer
already taken is a second sight of it and is dropped, and each pointer kept takes as its tip and direction
the score-weighted mean over the strongest pointer of each view within `AVERAGE_RADIUS` × the meter's size.
Both radii were chosen on Pointer-Synth val in session 33 (docs/sections/reading.md, "v6, session 33"):
pooling alone raised the share within ±5 % of span, the mean the share within ±1 %.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from benchmark.reading.pipeline import Candidate

SEED_RADIUS = 0.04  # × the meter's size: pointers this close on two views are one pointer
AVERAGE_RADIUS = 0.02  # × the meter's size: the sights of one pointer whose tips and directions are averaged


def _unit(direction) -> np.ndarray:
    d = np.asarray(direction, dtype=np.float64)
    return d / np.hypot(*d)


def pool_views(views: Sequence[Sequence[Candidate]], meter_size: float, seed_radius: float = SEED_RADIUS,
               average_radius: float = AVERAGE_RADIUS) -> list[Candidate]:
    """The pointers of several views of one meter (image pixels, each with a score) as one list, strongest first.

    A pointer keeps the score of its strongest sight; its tip and unit direction are the score-weighted
    means over the strongest sight on each view within `average_radius` × `meter_size` of it. Tails are
    not pooled (the views' methods give none).
    """
    if not meter_size > 0:
        raise ValueError(f"the meter's size must be > 0 to pool its views, got {meter_size!r}")
    pool = sorted((c for view in views for c in view), key=lambda c: -c.score)
    kept: list[Candidate] = []
    for c in pool:
        if all(np.hypot(c.tip[0] - k.tip[0], c.tip[1] - k.tip[1]) > seed_radius * meter_size for k in kept):
            kept.append(c)
    return [_averaged(seed, views, average_radius * meter_size) for seed in kept]


def _averaged(seed: Candidate, views: Sequence[Sequence[Candidate]], radius: float) -> Candidate:
    """`seed` with the score-weighted mean tip and direction of the strongest sight per view within `radius`."""
    sights = []
    for view in views:
        near = [c for c in view if np.hypot(c.tip[0] - seed.tip[0], c.tip[1] - seed.tip[1]) <= radius]
        if near:
            sights.append(max(near, key=lambda c: c.score))
    weights = np.array([c.score for c in sights])
    if len(sights) < 2 or not weights.sum() > 0:
        return seed
    tip = weights @ np.array([c.tip for c in sights]) / weights.sum()
    summed = weights @ np.array([_unit(c.direction) for c in sights])
    direction = _unit(summed) if np.hypot(*summed) > 0 else _unit(seed.direction)  # opposite sights: the seed's
    return Candidate((float(tip[0]), float(tip[1])), (float(direction[0]), float(direction[1])), None, seed.score)
