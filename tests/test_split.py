"""Split properties on a few thousand generated records: 7:2:1, grouping, held-out hard types, 40 ± 2 %."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pointer10k import split as splitting
from pointer10k.groundtruth import DatasetError, ImageRecord, Meter, Pointer, load_coco, read_json
from pointer10k.protocol import SPLITS

TRAIN, VAL, TEST = SPLITS


def _records(n_types=150, n_untyped=300, hard_every=7, seed=0):
    """Types of varied size (1–60 images), every `hard_every`-th flagged hard, plus untyped images."""
    rng = np.random.default_rng(seed)
    records, next_id = [], 1
    kinds = [(f"type{t:03d}", t % hard_every == 0) for t in range(n_types) for _ in range(int(rng.integers(1, 61)))]
    kinds += [(None, False)] * n_untyped
    for meter_type, hard in kinds:
        meter = Meter(id=next_id, image_id=next_id, bbox=(0.0, 0.0, 10.0, 10.0),
                      pointers=(Pointer(next_id, next_id, (5.0, 2.0), (5.0, 5.0)),))
        records.append(ImageRecord(id=next_id, file_name=f"{next_id}.jpg", width=20, height=20, meters=(meter,),
                                   meter_type=meter_type, hard=hard))
        next_id += 1
    return records


RECORDS = _records()


def _types(records):
    return {r.meter_type for r in records if r.meter_type is not None}


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_ratios_grouping_and_hard_share(seed):
    result = splitting.split(RECORDS, seed=seed)
    n = len(RECORDS)
    sizes = {s: len(result.splits[s]) for s in SPLITS}
    assert sum(sizes.values()) == n
    assert sorted(r.id for s in SPLITS for r in result.splits[s]) == sorted(r.id for r in RECORDS)
    assert sizes[TRAIN] / n == pytest.approx(0.7, abs=0.02)
    assert sizes[VAL] / n == pytest.approx(0.2, abs=0.02)
    assert sizes[TEST] / n == pytest.approx(0.1, abs=0.02)
    # grouped by type: no type in two splits
    train, val, test = (_types(result.splits[s]) for s in SPLITS)
    assert not (train & val or train & test or val & test)
    # hard types only in test, 40 ± 2 % of it, and the flag says exactly that
    hard = set(result.hard_types)
    assert hard and hard <= test and not hard & (train | val)
    assert result.hard_share == pytest.approx(0.4, abs=0.02)
    for s in SPLITS:
        for r in result.splits[s]:
            assert r.hard == (r.meter_type in hard)
    # candidates were the types flagged hard
    flagged = {r.meter_type for r in RECORDS if r.hard}
    assert hard <= flagged


def test_same_seed_same_split_other_seed_other_split():
    ids = lambda res: {s: [r.id for r in res.splits[s]] for s in SPLITS}  # noqa: E731
    assert ids(splitting.split(RECORDS, seed=3)) == ids(splitting.split(RECORDS, seed=3))
    assert ids(splitting.split(RECORDS, seed=3)) != ids(splitting.split(RECORDS, seed=4))


def test_unflagged_dataset_draws_hard_types_from_all_types():
    records = [replace(r, hard=False) for r in _records(seed=1)]
    result = splitting.split(records, seed=0)
    assert result.hard_share == pytest.approx(0.4, abs=0.02)
    assert set(result.hard_types) <= _types(result.splits[TEST])


def test_explicit_hard_types_are_the_candidates():
    candidates = [f"type{t:03d}" for t in range(1, 150, 3)]
    result = splitting.split(RECORDS, seed=0, hard_types=candidates)
    assert set(result.hard_types) <= set(candidates)
    assert result.hard_share == pytest.approx(0.4, abs=0.02)
    with pytest.raises(DatasetError, match="unknown meter type.*nonexistent"):
        splitting.split(RECORDS, hard_types=["type001", "nonexistent"])


def test_untyped_images_are_their_own_groups_and_never_hard():
    records = _records(n_types=0, n_untyped=1000)
    result = splitting.split(records, seed=0)
    assert result.hard_types == () and result.hard_share == 0.0
    assert [len(result.splits[s]) for s in SPLITS] == [700, 200, 100]


def test_tiny_dataset_keeps_every_split_non_empty():
    records = [ImageRecord(id=i, file_name=f"{i}.jpg", width=10, height=10, meters=(), meter_type=t, hard=t == "c")
               for i, t in enumerate("abc", start=1)]
    result = splitting.split(records, seed=0)
    assert all(result.splits[s] for s in SPLITS)
    assert [r.meter_type for r in result.splits[TEST]] == ["c"]


def test_too_few_types_for_three_splits_say_which_split_is_empty(caplog):
    records = [ImageRecord(id=i, file_name=f"{i}.jpg", width=10, height=10, meters=(), meter_type=t, hard=False)
               for i, t in enumerate("aabb", start=1)]
    result = splitting.split(records, seed=0)
    empty = [s for s in SPLITS if not result.splits[s]]
    assert empty and f"{empty[0]} " in caplog.text and "2 type(s) cannot fill all three" in caplog.text


def _typed(sizes: dict[str, tuple[int, bool]]) -> list[ImageRecord]:
    """`count` images of each named type, flagged hard or not."""
    kinds = [(t, hard) for t, (count, hard) in sizes.items() for _ in range(count)]
    return [ImageRecord(id=i, file_name=f"{i}.jpg", width=10, height=10, meters=(), meter_type=t, hard=hard)
            for i, (t, hard) in enumerate(kinds, start=1)]


@pytest.mark.parametrize("hard_fraction", [0.01, 0.02])
def test_a_hard_fraction_within_the_tolerance_keeps_test_near_its_share(hard_fraction):
    records = _typed({f"t{j:02d}": (5, False) for j in range(60)})
    result = splitting.split(records, seed=0, hard_fraction=hard_fraction)
    sizes = {s: len(result.splits[s]) for s in SPLITS}
    assert 0 < sizes[TEST] <= splitting.MAX_TEST_SHARE * len(records)
    assert sizes[TRAIN] > 2 * sizes[VAL] > 0


def test_hard_types_too_big_for_test_make_it_alone_and_leave_train_and_val_their_images(caplog):
    records = _typed({"big": (100, True), **{f"t{j:02d}": (5, False) for j in range(20)}})
    result = splitting.split(records, seed=0)
    assert {r.meter_type for r in result.splits[TEST]} == {"big"}
    assert len(result.splits[TRAIN]) + len(result.splits[VAL]) == 100 and result.splits[VAL]
    assert "not 7:2:1" in caplog.text


def test_hard_types_too_few_for_the_hard_share_leave_test_its_share_with_a_warning(caplog):
    """Two hard types of 20 images among 100: 40 % of test would make test 5 % of the images; 7:2:1 comes first."""
    records = _typed({f"t{j:03d}": (20, j < 2) for j in range(100)})
    result = splitting.split(records, seed=0)
    n = len(records)
    assert len(result.splits[TEST]) / n == pytest.approx(0.1, abs=0.02)
    assert set(result.hard_types) == {"t000", "t001"} and result.hard_share < 0.38
    assert "hold only 40 of 2000 images, too few for 40% of a test split of 10%" in caplog.text
    assert "too coarse" not in caplog.text


def test_write_split_writes_three_coco_files_and_a_summary(tmp_path):
    result = splitting.split(RECORDS[:400], seed=0)
    splitting.write_split(result, tmp_path / "out")
    for s in SPLITS:
        assert [r.id for r in load_coco(tmp_path / "out" / f"ann_{s}.json")] == [r.id for r in result.splits[s]]
    summary = read_json(tmp_path / "out" / "split.json")
    assert summary["counts"][TEST]["images"] == len(result.splits[TEST])
    assert summary["hard_types"] == list(result.hard_types)


@settings(max_examples=8, deadline=None)
@given(n_types=st.integers(30, 300), n_untyped=st.integers(0, 400), hard_every=st.integers(2, 15),
       seed=st.integers(0, 2**31 - 1))
@example(n_types=30, n_untyped=35, hard_every=6, seed=427)  # coarse hard types put test at 7.996 % before
@example(n_types=34, n_untyped=142, hard_every=14, seed=101979676)  # and at 7.9 %
def test_band_and_ratios_hold_across_dataset_shapes(n_types, n_untyped, hard_every, seed):
    records = _records(n_types=n_types, n_untyped=n_untyped, hard_every=hard_every, seed=seed % 1000)
    result = splitting.split(records, seed=seed)
    n = len(records)
    assert result.hard_share == pytest.approx(0.4, abs=0.02)
    for name, ratio in zip(SPLITS, (0.7, 0.2, 0.1)):
        assert len(result.splits[name]) / n == pytest.approx(ratio, abs=0.02)
