"""The prediction format (DESIGN §5): both forms load, every invalid record is refused by name, saving is atomic."""

import json
import logging

import jsonschema
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmark.predictions import (Prediction, PredictionError, _schema_problems, load_predictions,
                                   prediction_schema, save_predictions)

GOOD = {"image_id": 17, "tip": [412.5, 230.0], "direction": [-0.62, 0.78], "score": 0.93}


def wrapped(*records):
    return {"format": "pointer10k-predictions", "version": 1, "method": "m", "split": "test_pointer",
            "predictions": list(records)}


def test_wrapped_and_bare_forms_load_alike():
    a = load_predictions(wrapped(GOOD), image_ids={17})
    b = load_predictions([GOOD], image_ids={17})
    assert a.predictions == b.predictions == [Prediction(17, (412.5, 230.0), (-0.62, 0.78), 0.93)]
    assert (a.method, a.split) == ("m", "test_pointer") and (b.method, b.split) == (None, None)


def test_tail_stands_for_direction_and_meter_id_is_kept():
    record = {"image_id": 3, "tip": [10, 20], "tail": [4, 28], "score": 1, "meter_id": 5}
    (p,) = load_predictions([record]).predictions
    assert p.direction == (6.0, -8.0) and p.meter_id == 5 and isinstance(p.tip[0], float)


def test_image_ids_name_the_images_a_partial_run_covered(tmp_path):
    path = save_predictions(tmp_path / "p.json", [Prediction(17, (1.0, 2.0), (0.0, 1.0), 0.5)], "m", "test",
                            image_ids=[18, 17])
    loaded = load_predictions(path, image_ids={17, 18, 19})
    assert loaded.image_ids == (17, 18) and json.loads(path.read_text())["image_ids"] == [17, 18]
    assert load_predictions(wrapped(GOOD)).image_ids is None


@pytest.mark.parametrize("image_ids, words", [
    ([17, 17], "field 'image_ids': 17 is listed 2 times"),
    ([17, 99], "field 'image_ids': 99 is not an image of the ground truth"),
    ([18], "record #0 (image_id 17): field 'image_id': not among the file's 'image_ids'"),
    ([17, "18"], "image_ids"),
])
def test_bad_image_ids_are_refused(image_ids, words):
    with pytest.raises(PredictionError, match="nothing was scored") as err:
        load_predictions({**wrapped(GOOD), "image_ids": image_ids}, image_ids={17, 18})
    assert words in str(err.value)


def test_split_aliases_are_canonical():
    assert load_predictions({**wrapped(GOOD), "split": "test"}).split == "test_pointer"


def test_schema_is_shipped_and_describes_both_forms():
    schema = prediction_schema()
    assert {"record", "bare", "wrapped"} <= set(schema["$defs"])
    assert schema["$defs"]["wrapped"]["properties"]["format"]["const"] == "pointer10k-predictions"


@pytest.mark.parametrize("change, field", [
    ({"image_id": 99}, "image_id"),
    ({"tip": [float("nan"), 1.0]}, "tip"),
    ({"direction": [float("inf"), 0.0]}, "direction"),
    ({"score": float("nan")}, "score"),
    ({"direction": [0.0, 0.0]}, "direction"),
    ({"direction": [1.0, "x"]}, "direction"),
    ({"tip": [1.0, 2.0, 3.0]}, "tip"),
    ({"tip": [1.0]}, "tip"),
    ({"score": "high"}, "score"),
    ({"image_id": "17"}, "image_id"),
    ({"score": None}, "score"),
])
def test_invalid_field_is_named_with_record_and_image(change, field):
    records = [GOOD, GOOD, {**GOOD, **change}]
    with pytest.raises(PredictionError) as err:
        load_predictions(wrapped(*records), image_ids={17})
    message = str(err.value)
    assert "record #2" in message and f"'{field}'" in message
    assert f"image_id {change.get('image_id', 17)}" in message
    assert "record #0" not in message and "record #1" not in message


@pytest.mark.parametrize("record, words", [
    ({k: v for k, v in GOOD.items() if k != "score"}, "missing field 'score'"),
    ({k: v for k, v in GOOD.items() if k != "tip"}, "missing field 'tip'"),
    ({k: v for k, v in GOOD.items() if k != "direction"}, "missing field 'direction' (or 'tail')"),
    ({"image_id": 17, "direction": [1, 0]}, "record #1 (image_id 17): missing fields 'tip', 'score'"),
    ({**GOOD, "tail": [1, 2]}, "'direction' and 'tail' both given"),
    ({**GOOD, "direction": None, "tail": [412.5, 230.0]}, "record #1"),
    ({"image_id": 17, "tip": [5, 5], "tail": [5, 5], "score": 1}, "field 'tail': equals the tip"),
    ({"image_id": 17, "tip": [2 ** 53 + 1, 5], "tail": [2 ** 53, 5], "score": 1},
     "field 'tail': equals the tip (as floating-point numbers)"),
    ({**GOOD, "direction": [0.0, -0.0]}, "field 'direction': zero vector"),
    ({**GOOD, "category_id": 2}, "field 'category_id': 2 is not the pointer category 1"),
])
def test_structural_problems_are_named(record, words):
    with pytest.raises(PredictionError, match="nothing was scored") as err:
        load_predictions([GOOD, record])
    assert words in str(err.value) and "record #1 (image_id 17)" in str(err.value)


@pytest.mark.parametrize("doc, words", [
    ({**wrapped(GOOD), "format": "coco"}, "field 'format'"),
    ({**wrapped(GOOD), "version": 2}, "field 'version'"),
    ({"format": "pointer10k-predictions", "version": 1}, "missing field 'predictions'"),
    ({"predictions": []}, "1 problem.*\n  missing fields 'format', 'version'$"),
    (42, "expected a JSON object"),
])
def test_file_level_problems_are_named(doc, words):
    with pytest.raises(PredictionError, match=words):
        load_predictions(doc)


def test_many_errors_are_summarised():
    with pytest.raises(PredictionError, match=r"8 problem.*\n(.*\n){5}  … and 3 more"):
        load_predictions([{**GOOD, "score": "x"}] * 8)


def test_files_nan_literals_bom_and_malformed_json(tmp_path):
    path = tmp_path / "p.json"
    path.write_text('[{"image_id": 17, "tip": [NaN, 1], "direction": [1, 0], "score": 1}]')
    with pytest.raises(PredictionError, match=rf"(?s){path}: .*record #0 \(image_id 17\): field 'tip'"):
        load_predictions(path)
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps([GOOD]).encode())
    assert len(load_predictions(path).predictions) == 1
    path.write_text("[{")
    with pytest.raises(PredictionError, match="malformed JSON"):
        load_predictions(path)
    with pytest.raises(PredictionError, match="file not found"):
        load_predictions(tmp_path / "missing.json")


def test_a_repeated_key_is_refused_not_settled_by_the_last_value(tmp_path):
    path = tmp_path / "p.json"
    path.write_text('[{"image_id": 17, "tip": [NaN, 1], "tip": [1, 1], "direction": [1, 0], "score": 1}]')
    with pytest.raises(PredictionError, match=r"malformed JSON: key 'tip' appears twice in one object "
                                              r"\(keys image_id, tip, tip, direction, score; image_id 17\)"):
        load_predictions(path)
    assert load_predictions([{**GOOD, "category_id": 1}]).predictions == load_predictions([GOOD]).predictions


def test_numbers_beyond_float_range_are_named_not_crashed(tmp_path):
    path = tmp_path / "p.json"
    path.write_text('[{"image_id": 17, "tip": [1%s, 1], "direction": [1, 0], "score": 1}]' % ("0" * 400))
    with pytest.raises(PredictionError, match=r"record #0 \(image_id 17\): field 'tip': \[1000.*… is not finite"):
        load_predictions(path)
    path.write_text('[{"image_id": 17, "tip": [1%s, 1], "direction": [1, 0], "score": 1}]' % ("0" * 5000))
    with pytest.raises(PredictionError, match=rf"{path}: malformed JSON"):
        load_predictions(path)


def test_tip_minus_tail_overflow_is_named():
    record = {"image_id": 17, "tip": [1e308, 1.0], "tail": [-1e308, 1.0], "score": 1}
    with pytest.raises(PredictionError, match=r"record #1 \(image_id 17\): field 'tail': tip − tail overflows"):
        load_predictions([GOOD, record])


def test_more_than_20_on_one_image_warns(caplog):
    with caplog.at_level(logging.WARNING, logger="benchmark.predictions"):
        load_predictions([GOOD] * 21)
    assert "only the top 20 by score count" in caplog.text and "image_id 17 with 21" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="benchmark.predictions"):
        load_predictions([GOOD] * 20)
    assert caplog.text == ""


def test_save_round_trips_atomically_and_refuses_to_overwrite(tmp_path):
    predictions = [Prediction(1, (0.1, 0.2), (1e-3, -2.0), 0.3), Prediction(2, (5.0, 6.0), (1.0, 0.0), 1.0, 4)]
    path = save_predictions(tmp_path / "out" / "predictions.json", predictions, "vdn", "val")
    loaded = load_predictions(path)
    assert loaded.predictions == predictions and (loaded.method, loaded.split) == ("vdn", "val_pointer")
    assert json.loads(path.read_text())["format"] == "pointer10k-predictions"
    with pytest.raises(FileExistsError):
        save_predictions(path, predictions[:1], "vdn", "val")
    save_predictions(path, predictions[:1], "vdn", "val", force=True)
    assert len(load_predictions(path).predictions) == 1
    assert sorted(p.name for p in path.parent.iterdir()) == ["predictions.json"]


def test_save_refuses_invalid_predictions_and_writes_nothing(tmp_path):
    with pytest.raises(PredictionError, match=r"(?s)p\.json: .*record #0 .*'direction'"):
        save_predictions(tmp_path / "p.json", [Prediction(1, (0.0, 0.0), (0.0, 0.0), 0.5)], "m", "test")
    assert not (tmp_path / "p.json").exists()


scalars = st.one_of(st.integers(-3, 3), st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1.0, 2.0]),
                    st.booleans(), st.none(), st.text(max_size=2))
values = st.one_of(scalars, st.lists(scalars, max_size=3))
records = st.dictionaries(st.sampled_from(["image_id", "tip", "direction", "tail", "score", "meter_id",
                                           "category_id", "other"]), values, max_size=7)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.one_of(records, st.just(GOOD), scalars), min_size=1, max_size=6))
def test_shape_cached_validation_agrees_with_jsonschema(docs):
    """Validating one record per shape gives jsonschema's own verdict on the whole file, record by record."""
    full = jsonschema.Draft202012Validator(prediction_schema())
    assert (not _schema_problems(docs, "bare")) == full.is_valid(docs)
    failing = {f"record #{k} " for k, r in enumerate(docs) if not full.is_valid([r])}
    reported = {p.split("(")[0] for p in _schema_problems(docs, "bare")}
    assert reported == failing
