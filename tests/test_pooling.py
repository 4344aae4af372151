"""Pooling one meter's pointers found on several views (benchmark.reading.pooling)."""

import numpy as np
import pytest

from benchmark.reading.pipeline import Candidate
from benchmark.reading.pooling import pool_views


def test_sights_of_one_pointer_become_one_with_the_score_weighted_mean_tip_and_direction():
    a = Candidate((100.0, 50.0), (0.0, -2.0), None, 0.9)  # directions of any length: averaged as unit vectors
    b = Candidate((101.0, 50.0), (1.0, -1.0), None, 0.3)
    (pooled,) = pool_views([[a], [b]], meter_size=200.0)
    assert pooled.score == 0.9 and pooled.tail is None
    assert pooled.tip == pytest.approx((100.25, 50.0))
    mean = 0.9 * np.array([0.0, -1.0]) + 0.3 * np.array([1.0, -1.0]) / np.sqrt(2)
    assert pooled.direction == pytest.approx(tuple(mean / np.hypot(*mean)))


def test_a_second_sight_beyond_the_average_radius_is_dropped_not_averaged():
    a = Candidate((100.0, 50.0), (0.0, -1.0), None, 0.9)
    b = Candidate((106.0, 50.0), (0.0, -1.0), None, 0.5)  # 0.03 × 200 px: within 0.04, beyond 0.02
    assert pool_views([[a], [b]], meter_size=200.0) == [a]


def test_distinct_pointers_stay_apart_strongest_first_whichever_view_found_them():
    main = Candidate((100.0, 50.0), (0.0, -1.0), None, 0.6)
    drag = Candidate((150.0, 60.0), (1.0, -1.0), None, 0.8)
    weak = Candidate((20.0, 170.0), (-1.0, 1.0), None, 0.1)
    pooled = pool_views([[main, weak], [drag]], meter_size=200.0)
    assert pooled == [drag, main, weak]


def test_one_view_keeps_its_pointers_apart_from_duplicates_within_the_seed_radius():
    a = Candidate((100.0, 50.0), (0.0, -1.0), None, 0.9)
    near = Candidate((103.0, 50.0), (0.0, -1.0), None, 0.4)  # 0.015 × 200 px: the same pointer
    far = Candidate((140.0, 50.0), (0.0, -1.0), None, 0.2)
    assert pool_views([[a, near, far]], meter_size=200.0) == [a, far]


def test_opposite_sights_keep_the_strongest_direction():
    a = Candidate((100.0, 50.0), (0.0, -1.0), None, 0.5)
    b = Candidate((100.0, 50.0), (0.0, 1.0), None, 0.5)
    (pooled,) = pool_views([[a], [b]], meter_size=200.0)
    assert pooled.direction == pytest.approx((0.0, -1.0)) and np.isfinite(pooled.direction).all()


def test_no_views_or_no_pointers_pool_to_nothing_and_a_size_must_be_positive():
    assert pool_views([], meter_size=100.0) == [] and pool_views([[], []], meter_size=100.0) == []
    with pytest.raises(ValueError, match="size must be > 0"):
        pool_views([[Candidate((0.0, 0.0), (1.0, 0.0))]], meter_size=0.0)
