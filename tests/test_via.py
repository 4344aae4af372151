"""VIA 2 project, VIA 2 export and VIA 3 project reading (DESIGN §3)."""

from __future__ import annotations

import json

import pytest
from tooling_helpers import VIA2_EXPORT, VIA2_NESTED, VIA2_PROJECT, VIA3_PROJECT, via2_project, write_json

from pointer10k import via


def _content(images):
    """Labels without provenance, in file-name order, for comparing readers."""
    return [(im.file_name, im.meter_type, im.hard, im.source,
             [(m.bbox, [(p.tip, p.tail) for p in m.pointers]) for m in im.meters])
            for im in sorted(images, key=lambda im: im.file_name)]


def test_via2_project_two_meters_and_a_two_pointer_meter():
    images = {im.file_name: im for im in via.load(VIA2_PROJECT)}
    assert sorted(images) == ["a.jpg", "b.png", "wide.jpg"]
    a = images["a.jpg"]
    assert [m.bbox for m in a.meters] == [(40, 50, 240, 220), (360, 100, 200, 200)]
    first, second = a.meters
    # first point is the tip, last point the tail, also for a three-point polyline
    assert [(p.tip, p.tail) for p in first.pointers] == [((100.5, 80.25), (160, 170)), ((250, 200), (160, 160))]
    assert [(p.tip, p.tail) for p in second.pointers] == [((400, 150), (460, 200))]
    assert (a.meter_type, a.hard, a.source) == ("manometer", False, "real")
    assert images["b.png"].hard is True


def test_point_pairs_use_keypoint_and_pointer_attributes_and_option_ids():
    b = next(im for im in via.load(VIA2_PROJECT) if im.file_name == "b.png")
    (meter,) = b.meters
    # the project stores radio option ids "1"/"2"; _via_attributes maps them to tip/tail
    assert sorted((p.tip, p.tail) for p in meter.pointers) == [((150, 150), (300, 250)), ((450, 350), (300, 250))]


def test_export_and_via3_read_the_same_labels_as_the_project():
    reference = _content(via.load(VIA2_PROJECT))
    assert _content(via.load(VIA2_EXPORT)) == reference
    assert _content(via.load(VIA3_PROJECT)) == reference


def test_nested_boxes_smallest_wins_and_closed_polygon_keeps_its_last_distinct_point():
    (image,) = via.load(VIA2_NESTED)
    outer, inner = image.meters
    assert [(p.tip, p.tail) for p in outer.pointers] == [((100, 100), (400, 250))]
    assert [(p.tip, p.tail) for p in inner.pointers] == [((350, 200), (400, 250)), ((480, 330), (410, 270))]
    assert image.meter_type is None and image.hard is False and image.source is None


def test_utf8_bom_is_read(tmp_path):
    path = tmp_path / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + VIA2_PROJECT.read_bytes())
    assert _content(via.load(path)) == _content(via.load(VIA2_PROJECT))


def test_via1_style_regions_keyed_by_index(tmp_path):
    project = via2_project()
    entry = project["_via_img_metadata"]["wide.jpg91011"]
    entry["regions"] = {str(i): r for i, r in enumerate(entry["regions"])}
    images = via.load(write_json(tmp_path / "v1.json", project))
    wide = next(im for im in images if im.file_name == "wide.jpg")
    assert [(p.tip, p.tail) for p in wide.pointers] == [((1200.5, 400.5), (1400, 700))]


def test_an_image_labelled_twice_is_an_error():
    with pytest.raises(via.ViaError, match="labelled twice"):
        via.load_many([VIA2_PROJECT, VIA2_EXPORT])


@pytest.mark.parametrize("data, message", [
    ({"_via_img_metadata": {}, "_via_data_format_version": "1.0.6"}, "unknown VIA version"),
    ({"project": {"data_format_version": "4.0.0"}, "file": {}, "view": {}, "metadata": {}}, "unknown VIA version"),
    ({"images": [], "annotations": []}, "unknown VIA format"),
    ([1, 2, 3], "unknown VIA format"),
])
def test_unknown_formats_and_versions(tmp_path, data, message):
    path = write_json(tmp_path / "x.json", data)
    with pytest.raises(via.ViaError, match=message) as err:
        via.load(path)
    assert str(path) in str(err.value)


def test_malformed_json_names_the_file(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"_via_img_metadata": {')
    with pytest.raises(via.DatasetError, match="malformed JSON") as err:
        via.load(path)
    assert "broken.json" in str(err.value)


def _with_regions(regions, filename="a.jpg"):
    return {"_via_img_metadata": {f"{filename}1": {"filename": filename, "size": 1, "regions": regions,
                                                 "file_attributes": {}}}}


RECT = {"shape_attributes": {"name": "rect", "x": 0, "y": 0, "width": 100, "height": 100}, "region_attributes": {}}


def _line(xs, ys):
    return {"shape_attributes": {"name": "polyline", "all_points_x": xs, "all_points_y": ys}, "region_attributes": {}}


def _point(x, y, **attrs):
    return {"shape_attributes": {"name": "point", "cx": x, "cy": y}, "region_attributes": attrs}


@pytest.mark.parametrize("regions, filename, message", [
    ([RECT, _line([150, 50], [50, 50])], "a.jpg", r"region #1 \(polyline\): tip at \(150, 50\) lies in no meter box"),
    ([_line([10, 50], [10, 50])], "a.jpg", "pointer.* but no meter box"),
    ([RECT, _line([10], [10])], "a.jpg", r"region #1 \(polyline\): a pointer needs at least 2 points"),
    ([RECT, _line([10, 10], [20, 20])], "a.jpg", r"region #1 \(polyline\): zero-length pointer"),
    ([RECT], "../outside.jpg", "escapes the image folder"),
    ([RECT], "/etc/passwd", "escapes the image folder"),
    ([RECT, _point(10, 10, keypoint="tip", pointer="1")], "a.jpg", "pointer '1'.*exactly one tip and one tail"),
    ([RECT, _point(10, 10, pointer="1")], "a.jpg", r"region #1 \(point\): a point region needs region attribute 'keypoint'"),
    ([RECT, _point(10, 10, keypoint="tip")], "a.jpg", "needs region attribute 'pointer'"),
    ([RECT, {"shape_attributes": {"name": "circle", "cx": 5, "cy": 5, "r": 3}, "region_attributes": {}}],
     "a.jpg", "unsupported shape 'circle'"),
    ([{"shape_attributes": {"name": "rect", "x": 0, "y": 0, "width": 0, "height": 10}, "region_attributes": {}}],
     "a.jpg", "zero or negative size"),
    ([RECT, _line([10, "x"], [10, 20])], "a.jpg", "must be a number"),
])
def test_bad_regions_name_file_image_and_region(tmp_path, regions, filename, message):
    path = write_json(tmp_path / "bad.json", _with_regions(regions, filename))
    with pytest.raises(via.ViaError, match=message) as err:
        via.load(path)
    assert str(path) in str(err.value) and filename in str(err.value)


def test_via3_bad_region_names_the_metadata_id(tmp_path):
    project = json.loads(VIA3_PROJECT.read_text())
    project["metadata"]["1_p2"]["xy"] = [5, 400, 150, 400, 150]
    with pytest.raises(via.ViaError, match=r"image 'a.jpg': metadata '1_p2' \(line\): zero-length pointer"):
        via.load(write_json(tmp_path / "v3.json", project))


def test_checkbox_attributes_map_option_ids(tmp_path):
    project = via2_project()
    project["_via_attributes"]["file"]["hard"] = {"type": "checkbox", "options": {"h": "true"}, "default_options": {}}
    project["_via_img_metadata"]["a.jpg1234"]["file_attributes"]["hard"] = {"h": True}
    a = next(im for im in via.load(write_json(tmp_path / "v2.json", project)) if im.file_name == "a.jpg")
    assert a.hard is True
    v3 = json.loads(VIA3_PROJECT.read_text())
    v3["attribute"]["1"].update(type=2, options={"m": "manometer", "x": "spare"})
    v3["metadata"]["1_fa"]["av"]["1"] = "m"
    a = next(im for im in via.load(write_json(tmp_path / "v3.json", v3)) if im.file_name == "a.jpg")
    assert a.meter_type == "manometer"


@pytest.mark.parametrize("options, stored, hard", [
    ({"yes": "Hard meter type"}, {"yes": True}, True),   # the id is the flag word, the label a description
    ({"h": "Hard meter type"}, {"h": True}, True),       # neither is: a ticked checkbox reads as true
    ({"h": "Hard meter type"}, {"h": False}, False),     # nothing ticked
    ({"opt": "no"}, {"opt": True}, False),               # the label is the flag word
])
def test_the_hard_checkbox_reads_the_same_from_a_project_and_its_export(tmp_path, options, stored, hard):
    project = via2_project()
    project["_via_attributes"]["file"]["hard"] = {"type": "checkbox", "options": options, "default_options": {}}
    project["_via_img_metadata"]["a.jpg1234"]["file_attributes"]["hard"] = stored
    a = next(im for im in via.load(write_json(tmp_path / "v2.json", project)) if im.file_name == "a.jpg")
    assert a.hard is hard


@pytest.mark.parametrize("stored", ["ture", "maybe", "2", "t"])
def test_a_hard_text_that_is_no_flag_word_is_an_error_not_false(tmp_path, stored):
    project = via2_project()
    project["_via_img_metadata"]["a.jpg1234"]["file_attributes"]["hard"] = stored
    with pytest.raises(via.ViaError, match=rf"image 'a.jpg'.*expected true/false, got '{stored}'"):
        via.load(write_json(tmp_path / "v2.json", project))


def test_pointers_are_numbered_in_region_order_whatever_their_shape(tmp_path):
    regions = [RECT, _point(20, 20, keypoint="tip", pointer="p"), _point(50, 50, keypoint="tail", pointer="p"),
               _line([80, 50], [30, 50])]
    (image,) = via.load(write_json(tmp_path / "v2.json", _with_regions(regions)))
    assert [p.tip for p in image.meters[0].pointers] == [(20.0, 20.0), (80.0, 30.0)]


@pytest.mark.parametrize("change, message", [
    (lambda p: p["file"].update({"1": "a.jpg"}), "file '1' is not in 'file' or has no 'fname'"),
    (lambda p: p["metadata"]["1_p2"].update(xy=5), "metadata '1_p2': field 'xy' must be a list"),
    (lambda p: p["metadata"]["1_p2"].update(xy=None), "metadata '1_p2': field 'xy' must be a list"),
    (lambda p: p["metadata"]["1_p2"].update(av=["x"]), "metadata '1_p2': field 'av' must be an object"),
])
def test_via3_values_of_the_wrong_type_are_errors_naming_the_record(tmp_path, change, message):
    project = json.loads(VIA3_PROJECT.read_text())
    change(project)
    with pytest.raises(via.ViaError, match=message):
        via.load(write_json(tmp_path / "v3.json", project))


@pytest.mark.parametrize("change, message", [
    (lambda p: p.update(_via_attributes="x"), r"field '_via_attributes' must be an object, got a string"),
    (lambda p: p["_via_attributes"].update(region=[]), r"field '_via_attributes.region' must be an object"),
    (lambda p: p["_via_attributes"]["region"].update(keypoint="radio"),
     r"_via_attributes: region attribute 'keypoint': must be an object, got a string"),
    (lambda p: p["_via_attributes"]["region"]["keypoint"].update(options=["tip", "tail"]),
     r"region attribute 'keypoint': field 'options' must be an object"),
    (lambda p: p["_via_img_metadata"]["a.jpg1234"].update(file_attributes="hard"),
     r"image 'a.jpg': field 'file_attributes' must be an object, got a string"),
    (lambda p: p["_via_img_metadata"]["a.jpg1234"]["regions"][0].update(region_attributes=["keypoint"]),
     r"image 'a.jpg': region #0 \(rect\): field 'region_attributes' must be an object, got a list"),
    (lambda p: p["_via_img_metadata"]["a.jpg1234"]["file_attributes"].update(meter_type=["a", "b"]),
     r"image 'a.jpg': file attribute 'meter_type': must be text, a number or \(checkbox\) an object, got a list"),
    (lambda p: p["_via_img_metadata"]["a.jpg1234"]["regions"][0]["shape_attributes"].update(x=10**400),
     r"image 'a.jpg': region #0 \(rect\): field 'x' must be finite, got an integer of 401 digits"),
])
def test_via2_values_of_the_wrong_type_are_errors_naming_the_record(tmp_path, change, message):
    project = via2_project()
    change(project)
    path = write_json(tmp_path / "v2.json", project)
    with pytest.raises(via.ViaError, match=message) as err:
        via.load(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("change, message", [
    (lambda p: p["attribute"].update({"1": "meter_type"}), "attribute '1' must be an object, got a string"),
    (lambda p: p["attribute"]["4"].update(options=["tip", "tail"]),
     "attribute '4': field 'options' must be an object of option id → label, got a list"),
    (lambda p: p["view"].update({"1": "1"}), "view '1' must be an object with a list 'fid_list'"),
    (lambda p: p["view"]["1"].update(fid_list=1), "view '1' must be an object with a list 'fid_list'"),
    (lambda p: p["metadata"]["1_m1"].update(xy=[2.7, 40, 50, 240, 220]),
     r"image 'a.jpg': metadata '1_m1': field 'xy\[0\]' \(the shape code\) must be an integer, got 2.7"),
    (lambda p: p["metadata"]["1_fa"]["av"].update({"1": ["a", "b"]}),
     "image 'a.jpg': metadata '1_fa': attribute 'meter_type': must be text, a number .* got a list"),
])
def test_via3_structures_of_the_wrong_type_are_errors_naming_the_record(tmp_path, change, message):
    project = json.loads(VIA3_PROJECT.read_text())
    change(project)
    path = write_json(tmp_path / "v3.json", project)
    with pytest.raises(via.ViaError, match=message) as err:
        via.load(path)
    assert str(path) in str(err.value)


def test_a_numeric_attribute_value_is_read_as_its_text(tmp_path):
    project = via2_project()
    project["_via_img_metadata"]["a.jpg1234"]["file_attributes"]["meter_type"] = 7
    a = next(im for im in via.load(write_json(tmp_path / "v2.json", project)) if im.file_name == "a.jpg")
    assert a.meter_type == "7"


def _via2_with(field, value):
    """The VIA 2 fixture with image a.jpg's `filename` or file attribute `field` set to `value`."""
    project = via2_project()
    entry = project["_via_img_metadata"]["a.jpg1234"]
    (entry if field == "filename" else entry["file_attributes"])[field] = value
    return project


def _via3_with(field, value):
    """The VIA 3 fixture with file 1's `fname` or a.jpg's meter_type set to `value`."""
    project = json.loads(VIA3_PROJECT.read_text())
    if field == "fname":
        project["file"]["1"]["fname"] = value
    else:
        project["metadata"]["1_fa"]["av"]["1"] = value
    return project


@pytest.mark.parametrize("project, message", [
    (lambda: _via2_with("meter_type", "mano\udcffmeter"), r"image 'a.jpg': file attribute 'meter_type': "),
    (lambda: _via2_with("filename", "a\udcff.jpg"), r"entry 'a.jpg1234': field 'filename': "),
    (lambda: _via3_with("meter_type", "\udcff"), r"image 'a.jpg': metadata '1_fa': attribute 'meter_type': "),
    (lambda: _via3_with("fname", "\udcff.jpg"), r"file '1': field 'fname': "),
])
def test_a_lone_surrogate_is_an_error_when_reading_not_when_writing(tmp_path, project, message):
    path = tmp_path / "surrogate.json"
    path.write_text(json.dumps(project()))  # ensure_ascii: the file holds the escape "\udcff", which json.loads accepts
    with pytest.raises(via.ViaError, match=message + r".*lone surrogate .*cannot be written as UTF-8") as err:
        via.load(path)
    assert str(path) in str(err.value)
