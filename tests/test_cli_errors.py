"""Every bad input of DESIGN §3 through the CLI: non-zero exit, a message naming file and region, no output."""

from __future__ import annotations

import copy
import subprocess
import sys

import pytest
from tooling_helpers import VIA2_PROJECT, via2_project, write_images, write_json

from pointer10k.cli import build_parser, main
from pointer10k.protocol import SPLITS

A_KEY = "a.jpg1234"


def _polyline(xs, ys):
    return {"shape_attributes": {"name": "polyline", "all_points_x": xs, "all_points_y": ys}, "region_attributes": {}}


def _set_regions(project, regions):
    project["_via_img_metadata"][A_KEY]["regions"] = regions
    return project


def _edit(change):
    project = copy.deepcopy(via2_project())
    change(project)
    return project


RECT = {"shape_attributes": {"name": "rect", "x": 40, "y": 50, "width": 240, "height": 220}, "region_attributes": {}}

CASES = {
    "pointer in no box": (lambda p: _set_regions(p, [RECT, _polyline([600, 500], [400, 420])]),
                          ["'a.jpg'", "region #1 (polyline)", "lies in no meter box"]),
    "pointers and no box": (lambda p: _set_regions(p, [_polyline([100, 150], [80, 160])]),
                            ["'a.jpg'", "no meter box"]),
    "polyline with one point": (lambda p: _set_regions(p, [RECT, _polyline([100], [80])]),
                                ["'a.jpg'", "region #1 (polyline)", "at least 2 points"]),
    "zero-length pointer": (lambda p: _set_regions(p, [RECT, _polyline([100, 100], [80, 80])]),
                            ["'a.jpg'", "region #1 (polyline)", "zero-length"]),
    "escaping file name": (lambda p: p["_via_img_metadata"][A_KEY].update(filename="../../etc/a.jpg"),
                           ["'../../etc/a.jpg'", "escapes the image folder"]),
    "missing image": (lambda p: p["_via_img_metadata"][A_KEY].update(filename="missing.jpg"),
                      ["missing.jpg", "not found"]),
    "unreadable image": (lambda p: p["_via_img_metadata"][A_KEY].update(filename="junk.jpg"),
                         ["junk.jpg", "unreadable image"]),
    "truncated image": (lambda p: p["_via_img_metadata"][A_KEY].update(filename="cut.jpg"),
                        ["cut.jpg", "unreadable image"]),
    "unknown VIA version": (lambda p: p.update(_via_data_format_version="9.0.0"),
                            ["unknown VIA version"]),
    "point outside the image": (lambda p: _set_regions(p, [
        {"shape_attributes": {"name": "rect", "x": 500, "y": 400, "width": 300, "height": 200}, "region_attributes": {}},
        _polyline([700, 600], [550, 450])]), ["'a.jpg'", "region #1 (polyline)", "outside the 640x480 image"]),
    "meter box off the image": (lambda p: _set_regions(p, [
        RECT, {"shape_attributes": {"name": "rect", "x": 50000, "y": 50, "width": 60, "height": 60},
               "region_attributes": {}}]), ["'a.jpg'", "region #1 (rect)", "meter box", "outside the 640x480 image"]),
}


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    folder = write_images(tmp_path_factory.mktemp("images"))
    (folder / "junk.jpg").write_bytes(b"\xff\xd8 definitely not a JPEG")
    whole = (folder / "a.jpg").read_bytes()
    (folder / "cut.jpg").write_bytes(whole[: len(whole) // 2])
    return folder


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("command", ["build", "convert"])
def test_bad_input_exits_non_zero_names_the_problem_and_leaves_nothing(case, command, images, tmp_path, capsys):
    change, fragments = CASES[case]
    via = write_json(tmp_path / "project.json", _edit(change))
    before = via.read_bytes()
    out = tmp_path / ("R" if command == "build" else "ann.json")
    rc = main([command, "--via", str(via), "--images", str(images), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc != 0
    message = err.splitlines()[-1].split("\r")[-1]  # after any progress bar
    assert message.startswith(f"error: {via}: ")
    for fragment in fragments:
        assert fragment in message
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["project.json"]  # no temporary left either
    assert via.read_bytes() == before


def test_malformed_json(images, tmp_path, capsys):
    via = tmp_path / "project.json"
    via.write_text(VIA2_PROJECT.read_text()[:-20])
    assert main(["build", "--via", str(via), "--images", str(images), "--out", str(tmp_path / "R")]) != 0
    err = capsys.readouterr().err
    assert "project.json" in err and "malformed JSON" in err
    assert not (tmp_path / "R").exists()


def test_existing_output_is_not_overwritten_without_force(images, tmp_path, capsys):
    out = tmp_path / "ann.json"
    out.write_text("precious")
    args = ["convert", "--via", str(VIA2_PROJECT), "--images", str(images), "--out", str(out)]
    assert main(args) != 0
    assert "already exists" in capsys.readouterr().err and out.read_text() == "precious"
    assert main([*args, "--force"]) == 0
    assert out.read_text().startswith("{")


def test_every_subcommand_has_help():
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices  # the registered subcommands
    assert {"convert", "split", "build"} <= set(commands)
    for name in [None, *commands]:
        with pytest.raises(SystemExit) as exit_:
            parser.parse_args(["--help"] if name is None else [name, "--help"])
        assert exit_.value.code == 0


def test_module_entry_point_reports_errors_with_exit_code_2(tmp_path):
    missing = tmp_path / "nope.json"
    run = subprocess.run([sys.executable, "-m", "pointer10k", "convert", "--via", str(missing), "--images",
                          str(tmp_path), "--out", str(tmp_path / "a.json")], capture_output=True, text=True)
    assert run.returncode == 2
    assert f"error: {missing}: file not found" in run.stderr


def test_force_never_lets_an_output_replace_its_own_input(images, tmp_path, capsys):
    via = tmp_path / "project.json"
    via.write_bytes(VIA2_PROJECT.read_bytes())
    ann = tmp_path / "ann.json"
    assert main(["convert", "--via", str(via), "--images", str(images), "--out", str(ann)]) == 0
    converted = ann.read_bytes()
    assert main(["convert", "--via", str(via), "--images", str(images), "--out", str(via), "--force"]) == 2
    assert "is or contains the input" in capsys.readouterr().err
    assert via.read_bytes() == VIA2_PROJECT.read_bytes()
    assert main(["split", "--ann", str(ann), "--out", str(tmp_path), "--force"]) == 2
    assert "is or contains the input" in capsys.readouterr().err
    assert ann.read_bytes() == converted and via.is_file()


def test_convert_never_replaces_a_labelled_photograph(images, tmp_path, capsys):
    photo = images / "a.jpg"
    before = photo.read_bytes()
    assert main(["convert", "--via", str(VIA2_PROJECT), "--images", str(images), "--out", str(photo), "--force"]) == 2
    assert "is or contains the input" in capsys.readouterr().err and photo.read_bytes() == before


def test_the_current_folder_can_be_the_output(images, tmp_path, monkeypatch):
    ann = tmp_path / "ann.json"
    assert main(["convert", "--via", str(VIA2_PROJECT), "--images", str(images), "--out", str(ann)]) == 0
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    assert main(["split", "--ann", str(ann), "--out", "."]) == 0
    assert sorted(p.name for p in here.iterdir()) == [*sorted(f"ann_{s}.json" for s in SPLITS), "split.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ann.json", "here"]
