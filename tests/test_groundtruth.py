"""The ground-truth reader accepts suite files and the public Pointer-10K files without extension keys."""

import json

import pytest

from pointer10k.groundtruth import DatasetError, load_coco, read_json
from pointer10k.protocol import canonical_split


def _ann(ann_id, image_id, tip, tail, bbox, **extra):
    mid = [(tip[0] + tail[0]) / 2, (tip[1] + tail[1]) / 2]
    return {"id": ann_id, "image_id": image_id, "category_id": 1, "bbox": bbox, "area": bbox[2] * bbox[3],
            "iscrowd": 0, "num_keypoints": 3, "keypoints": [*tip, 2, *mid, 2, *tail, 2], **extra}


def test_public_style_file_groups_meters_by_distinct_box():
    coco = {"images": [{"id": 1, "file_name": "a.jpg", "width": 100, "height": 80}],
            "annotations": [_ann(1, 1, [10, 10], [20, 20], [0, 0, 50, 50]),
                            _ann(2, 1, [12, 30], [20, 20], [0, 0, 50, 50]),
                            _ann(3, 1, [70, 40], [60, 50], [55, 30, 40, 40])]}
    (image,) = load_coco(coco)
    assert [len(m.pointers) for m in image.meters] == [2, 1]
    assert image.meters[0].pointers[0].direction == (-10.0, -10.0)
    assert image.meter_type is None and image.hard is False


def test_meters_without_pointers_are_kept():
    coco = {"images": [{"id": 5, "file_name": "b.jpg", "width": 10, "height": 10, "hard": True,
                        "meter_type": "t1"}],
            "annotations": [], "meters": [{"id": 9, "image_id": 5, "bbox": [1, 1, 5, 5]}]}
    (image,) = load_coco(coco)
    assert image.meters[0].id == 9 and image.meters[0].pointers == () and image.hard


def test_errors_name_the_record(tmp_path):
    coco = {"images": [{"id": 1, "file_name": "a.jpg", "width": 9, "height": 9}],
            "annotations": [_ann(4, 2, [1, 1], [2, 2], [0, 0, 5, 5])]}
    with pytest.raises(DatasetError, match="annotation #0 .*image_id 2"):
        load_coco(coco)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DatasetError, match="bad.json: malformed JSON"):
        read_json(bad)


def test_meter_ids_never_join_pointers_of_two_images():
    images = [{"id": i, "file_name": f"{i}.jpg", "width": 99, "height": 99} for i in (1, 2)]
    shared = {"images": images, "annotations": [_ann(1, 1, [10, 10], [20, 20], [0, 0, 50, 50], meter_id=1),
                                                _ann(2, 2, [30, 30], [20, 20], [0, 0, 50, 50], meter_id=1)]}
    with pytest.raises(DatasetError, match=r"annotation #1 \(id 2\): field 'meter_id' 1 names a meter of image 1"):
        load_coco(shared)
    listed = {"images": images, "annotations": [_ann(1, 2, [10, 10], [20, 20], [0, 0, 50, 50], meter_id=7)],
              "meters": [{"id": 7, "image_id": 1, "bbox": [0, 0, 50, 50]}]}
    with pytest.raises(DatasetError, match="field 'meter_id' 7 names a meter of image 1, not of its image 2"):
        load_coco(listed)
    twice = {"images": images, "annotations": [], "meters": [{"id": 7, "image_id": i, "bbox": [0, 0, 5, 5]}
                                                             for i in (1, 2)]}
    with pytest.raises(DatasetError, match="meter 7: listed for images 1 and 2"):
        load_coco(twice)


def test_duplicate_image_ids_are_an_error():
    image = {"id": 3, "file_name": "a.jpg", "width": 9, "height": 9}
    with pytest.raises(DatasetError, match="image id 3 appears more than once"):
        load_coco({"images": [image, image], "annotations": []})


def test_bom_is_tolerated(tmp_path):
    path = tmp_path / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps({"images": [], "annotations": []}).encode())
    assert load_coco(path) == []


def test_split_aliases():
    assert canonical_split("test") == "test_pointer"
    with pytest.raises(ValueError, match="unknown split"):
        canonical_split("dev")


def _one_image_file():
    return {"images": [{"id": 1, "file_name": "a.jpg", "width": 99, "height": 99}],
            "annotations": [_ann(1, 1, [10, 10], [20, 20], [0, 0, 50, 50], meter_id=3)],
            "meters": [{"id": 3, "image_id": 1, "bbox": [0, 0, 50, 50]}]}


def _set(path, value):
    def change(coco):
        *parents, last = path
        target = coco
        for key in parents:
            target = target[key]
        if value is KeyError:
            del target[last]
        else:
            target[last] = value
    return change


MALFORMED = {
    "image without width": (_set(["images", 0, "width"], KeyError), "image 1: field 'width' must be an integer"),
    "meter without bbox": (_set(["meters", 0, "bbox"], KeyError), r"meter #0 \(id 3\): field 'bbox'"),
    "annotation not an object": (_set(["annotations", 0], 5), "annotation #0 .*expected an object, got int"),
    "annotations null": (_set(["annotations"], None), "field 'annotations' must be a list"),
    "keypoint null": (_set(["annotations", 0, "keypoints", 0], None), "field 'keypoints' must hold finite numbers"),
    "keypoint text": (_set(["annotations", 0, "keypoints", 1], "x"), "field 'keypoints' must hold finite numbers"),
    "keypoint NaN": (_set(["annotations", 0, "keypoints", 6], float("nan")), "field 'keypoints'"),
    "keypoint beyond float": (_set(["annotations", 0, "keypoints", 7], 10 ** 400), "field 'keypoints'"),
    "pointer box off its meter's": (_set(["annotations", 0, "bbox"], [0, 0, 40, 50]),
                                    "annotation #0 .*field 'bbox' .* differs from the box"),
    "tail not labelled": (_set(["annotations", 0, "keypoints", 8], 0), "field 'keypoints': the tail has visibility 0"),
    "image id text": (_set(["annotations", 0, "image_id"], "one"), "field 'image_id' must be an integer"),
    "meter of no image": (_set(["meters", 0, "image_id"], 7), "meter #0 .*field 'image_id' 7 is not in 'images'"),
    "images not a list": (_set(["images"], {}), "not a COCO file"),
    "hard as text": (_set(["images", 0, "hard"], "false"), "image 1: field 'hard' must be true or false"),
    "meter type a number": (_set(["images", 0, "meter_type"], 3), "image 1: field 'meter_type' must be a string"),
    "source a list": (_set(["images", 0, "source"], ["x"]), "image 1: field 'source' must be a string"),
    "file name climbing out": (_set(["images", 0, "file_name"], "../../src/x.jpg"),
                               "image 1: field 'file_name' '../../src/x.jpg' leaves the image folder"),
    "file name absolute": (_set(["images", 0, "file_name"], "/etc/x.jpg"), "field 'file_name' '/etc/x.jpg' leaves"),
    "file name a number": (_set(["images", 0, "file_name"], 7), "field 'file_name' must be a non-empty string"),
    "width zero": (_set(["images", 0, "width"], 0), "image 1: field 'width' must be at least 1"),
    "height negative": (_set(["images", 0, "height"], -640), "image 1: field 'height' must be at least 1"),
    "box of negative width": (_set(["meters", 0, "bbox"], [0, 0, -5, 50]), r"meter #0 \(id 3\): .*negative width"),
    "box of no height": (_set(["meters", 0, "bbox"], [0, 0, 40, 0]), r"meter #0 \(id 3\): .*zero width or height"),
    "no annotations list": (_set(["annotations"], KeyError), "not a COCO annotation file: no 'annotations' list"),
    "another category": (_set(["annotations", 0, "category_id"], 99), "field 'category_id' is 99; pointers are"),
    "crowd": (_set(["annotations", 0, "iscrowd"], 1), "field 'iscrowd' is 1: a crowd region is not a pointer"),
    "no keypoints counted": (_set(["annotations", 0, "num_keypoints"], 0),
                             "annotation #0 .*field 'num_keypoints' is 0.*COCOeval would ignore this pointer"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_records_are_errors_naming_file_record_and_field(case, tmp_path):
    change, message = MALFORMED[case]
    coco = _one_image_file()
    load_coco(coco)  # valid before the change
    change(coco)
    path = tmp_path / "ann.json"
    path.write_text(json.dumps(coco))
    with pytest.raises(DatasetError, match=f"ann.json: .*{message}"):
        load_coco(path)


def test_a_repeated_key_is_an_error_naming_it(tmp_path):
    """`json` keeps the last of two equal keys; a labelled file that says two things is refused instead."""
    text = json.dumps(_one_image_file()).replace('"iscrowd": 0', '"iscrowd": 0, "iscrowd": 1', 1)
    path = tmp_path / "ann.json"
    path.write_text(text)
    with pytest.raises(DatasetError, match="ann.json: malformed JSON: key 'iscrowd' appears twice in one object"):
        load_coco(path)


def test_repeated_annotation_ids_and_file_names_are_errors():
    coco = _one_image_file()
    coco["annotations"].append({**coco["annotations"][0]})
    with pytest.raises(DatasetError, match=r"annotation #1 \(id 1\): field 'id' 1 is already the id of annotation #0"):
        load_coco(coco)
    coco = _one_image_file()
    coco["images"].append({**coco["images"][0], "id": 2})
    with pytest.raises(DatasetError, match="image 2: field 'file_name' 'a.jpg' is image 1's too"):
        load_coco(coco)
    coco["images"][1]["file_name"] = "./a.jpg"  # the same file, written another way
    with pytest.raises(DatasetError, match="image 2: field 'file_name' './a.jpg' is image 1's too"):
        load_coco(coco)


def test_a_folder_given_as_the_file_is_an_error_naming_it(tmp_path):
    with pytest.raises(DatasetError, match=f"{tmp_path}: cannot read"):
        read_json(tmp_path)
