"""The Hough baseline on dials rendered here with OpenCV (no dependency on the Pointer-Synth generator)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from baselines.hough import HoughMethod, HoughParams
from baselines.hough.lines import refine_segment, select_pointers, PointerLine
from benchmark.geometry import apply_affine, apply_linear, invert_affine, patch_affine, warp_patch
from benchmark.method import load_method

SIZE = 256
SHIFT = 4


def _cv(p) -> tuple[int, int]:
    """Continuous coordinates → OpenCV fixed-point pixel-centre coordinates."""
    return int(round((p[0] - 0.5) * (1 << SHIFT))), int(round((p[1] - 0.5) * (1 << SHIFT)))


def render_dial(width: int, height: int, bbox, needles, light_face: bool = True, seed: int = 0):
    """A round dial filling `bbox`, with ticks, a hub and tapered needles given as (angle°, length as share of R).

    Angles are clockwise from the image's +x axis (y down). Returns the BGR image and the (tip, tail) pairs.
    """
    rng = np.random.default_rng(seed)
    background = rng.integers(60, 140, size=(height, width, 3)).astype(np.uint8)
    image = cv2.GaussianBlur(background, (0, 0), 3)
    x, y, w, h = bbox
    c = np.array([x + w / 2.0, y + h / 2.0])
    r = min(w, h) / 2.0
    face, ink = ((245, 245, 240), (25, 25, 25)) if light_face else ((30, 30, 35), (235, 235, 235))
    cv2.circle(image, _cv(c), int(r * (1 << SHIFT)), (90, 90, 90), -1, cv2.LINE_AA, SHIFT)
    cv2.circle(image, _cv(c), int(0.95 * r * (1 << SHIFT)), face, -1, cv2.LINE_AA, SHIFT)
    for k in range(11):
        a = math.radians(135 + 27 * k)
        u = np.array([math.cos(a), math.sin(a)])
        cv2.line(image, _cv(c + 0.78 * r * u), _cv(c + 0.9 * r * u), ink, 2, cv2.LINE_AA, SHIFT)
        cv2.putText(image, str(k), tuple(int(v) for v in c + 0.64 * r * u - (4, -4)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, ink, 1, cv2.LINE_AA)
    pointers = []
    for angle, length in needles:
        u = np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
        n = np.array([-u[1], u[0]])
        tip, tail = c + length * r * u, c - 0.15 * r * u
        half_base = 0.03 * r
        polygon = np.array([_cv(tail + half_base * n), _cv(tip), _cv(tail - half_base * n)], np.int32)
        cv2.fillPoly(image, [polygon], ink, cv2.LINE_AA, SHIFT)
        pointers.append((tip, tail))
    cv2.circle(image, _cv(c), int(0.06 * r * (1 << SHIFT)), ink, -1, cv2.LINE_AA, SHIFT)
    return image, pointers


def read_in_image(method, image, bbox):
    """Run `method` on the protocol patch of `bbox` and map its pointers back to image pixels."""
    affine = patch_affine(bbox, method.input_size)
    patch = warp_patch(image, affine, method.input_size)
    [found] = method.predict_patches(patch[None])
    back = invert_affine(affine)
    return [(apply_affine(back, p.tip), apply_linear(back, p.direction), p.score) for p in found]


def angle_between(u, v) -> float:
    cos = np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v))
    return math.degrees(math.acos(np.clip(cos, -1.0, 1.0)))


def assert_found(found, tip, tail, box_size):
    """Some detection has its tip within 3% of the box size and its direction within 3°."""
    direction = np.asarray(tip) - np.asarray(tail)
    errors = [(np.linalg.norm(t - tip) / box_size, angle_between(d, direction)) for t, d, _ in found]
    assert any(e <= 0.03 and a <= 3.0 for e, a in errors), f"no detection near tip {tip}: {errors}"


BBOX = (130.0, 70.0, 300.0, 300.0)


@pytest.mark.parametrize("angle", [-160, -95, -30, 20, 75, 140])
def test_one_dark_needle_on_light_face(angle):
    image, [(tip, tail)] = render_dial(560, 440, BBOX, [(angle, 0.8)])
    found = read_in_image(HoughMethod(), image, BBOX)
    assert len(found) >= 1
    assert_found(found[:1], tip, tail, math.sqrt(BBOX[2] * BBOX[3]))


@pytest.mark.parametrize("angle", [-120, 10, 100])
def test_one_light_needle_on_dark_face(angle):
    image, [(tip, tail)] = render_dial(560, 440, BBOX, [(angle, 0.8)], light_face=False)
    found = read_in_image(HoughMethod(), image, BBOX)
    assert_found(found[:1], tip, tail, math.sqrt(BBOX[2] * BBOX[3]))


def test_two_needles_both_found():
    image, pointers = render_dial(560, 440, BBOX, [(-60, 0.85), (150, 0.6)])
    found = read_in_image(HoughMethod(), image, BBOX)
    for tip, tail in pointers:
        assert_found(found, tip, tail, math.sqrt(BBOX[2] * BBOX[3]))


@pytest.mark.parametrize("angle", [-90, -120])
def test_off_centre_pivot_with_a_visible_hub(angle):
    """A sector meter: square plate, pivot low in the box, needle longer than the box is high."""
    image = np.full((440, 560, 3), 110, np.uint8)
    x, y, w, h = BBOX
    cv2.rectangle(image, _cv((x, y)), _cv((x + w, y + h)), (240, 240, 240), -1, cv2.LINE_AA, SHIFT)
    pivot = np.array([x + w / 2, y + 0.8 * h])
    u = np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
    tip, tail = pivot + 0.55 * w * u, pivot - 0.05 * w * u
    cv2.line(image, _cv(tail), _cv(tip), (20, 20, 20), 4, cv2.LINE_AA, SHIFT)
    cv2.circle(image, _cv(pivot), int(0.04 * w * (1 << SHIFT)), (20, 20, 20), -1, cv2.LINE_AA, SHIFT)
    found = read_in_image(HoughMethod(), image, BBOX)
    assert_found(found[:1], tip, tail, math.sqrt(w * h))


@pytest.mark.parametrize("value", [0, 128, 255])
def test_uniform_patch_has_no_pointers(value):
    patches = np.full((2, SIZE, SIZE, 3), value, np.uint8)
    assert HoughMethod().predict_patches(patches) == [[], []]


def test_blank_dial_has_no_pointers():
    image, _ = render_dial(560, 440, BBOX, [])
    assert read_in_image(HoughMethod(), image, BBOX) == []


def test_two_needles_at_other_input_size():
    image, pointers = render_dial(560, 440, BBOX, [(-130, 0.8), (-10, 0.65)])
    found = read_in_image(HoughMethod(input_size=384), image, BBOX)
    for tip, tail in pointers:
        assert_found(found, tip, tail, math.sqrt(BBOX[2] * BBOX[3]))


@pytest.mark.parametrize("light_face", [True, False])
@pytest.mark.parametrize("polarity", ["auto", "both"])
def test_needle_not_taken_from_its_flanks(light_face, polarity):
    image, [(tip, tail)] = render_dial(560, 440, BBOX, [(60, 0.8)], light_face=light_face)
    found = read_in_image(HoughMethod(params=HoughParams(polarity=polarity)), image, BBOX)
    assert len(found) == 1
    assert_found(found, tip, tail, math.sqrt(BBOX[2] * BBOX[3]))


def test_builtin_name_loads_and_predictions_are_plain_floats():
    method = load_method("hough", input_size=128)
    assert isinstance(method, HoughMethod) and method.input_size == 128 and method.model_size_mb() is None
    image, _ = render_dial(560, 440, BBOX, [(45, 0.8)])
    patch = warp_patch(image, patch_affine(BBOX, 128), 128)
    [[p, *_]] = method.predict_patches(patch[None])
    assert all(isinstance(v, float) for v in (*p.tip, *p.direction, p.score))
    assert 0.0 < p.score <= 1.0 and math.isclose(math.hypot(*p.direction), 1.0)


def test_deterministic():
    image, _ = render_dial(560, 440, BBOX, [(-20, 0.8), (110, 0.6)])
    patch = warp_patch(image, patch_affine(BBOX, SIZE), SIZE)
    batch = np.stack([patch, patch])
    first, second = HoughMethod().predict_patches(batch)
    assert first == second == HoughMethod().predict_patches(patch[None])[0]


def test_debug_dir_writes_images_for_the_first_patches(tmp_path):
    image, _ = render_dial(560, 440, BBOX, [(30, 0.8)])
    patch = warp_patch(image, patch_affine(BBOX, SIZE), SIZE)
    folder = tmp_path / "debug"
    method = HoughMethod(debug_dir=str(folder), debug_limit=2)
    method.predict_patches(np.stack([patch] * 3))
    names = sorted(p.name for p in folder.iterdir())
    assert names == [f"{i:05d}_{kind}.png" for i in range(2) for kind in
                     ("binary_dark", "binary_light", "lines", "skeleton_dark", "skeleton_light")]
    skeleton = cv2.imread(str(folder / "00000_skeleton_dark.png"), cv2.IMREAD_GRAYSCALE)
    binary = cv2.imread(str(folder / "00000_binary_dark.png"), cv2.IMREAD_GRAYSCALE)
    assert skeleton.shape == (SIZE, SIZE) and 0 < np.count_nonzero(skeleton) < np.count_nonzero(binary)
    lines = cv2.imread(str(folder / "00000_lines.png"))
    assert lines.shape == patch.shape and not np.array_equal(lines, patch)


def test_debug_dir_must_be_new_or_empty(tmp_path):
    (tmp_path / "old.png").write_bytes(b"x")
    with pytest.raises(FileExistsError, match="not empty"):
        HoughMethod(debug_dir=str(tmp_path))


@pytest.mark.parametrize("shape, dtype", [((2, 64, 64), np.uint8), ((1, 64, 48, 3), np.uint8),
                                          ((1, 64, 64, 3), np.float32)])
def test_bad_batches_are_rejected(shape, dtype):
    with pytest.raises(ValueError, match="patches must be"):
        HoughMethod(input_size=64).predict_patches(np.zeros(shape, dtype))


@pytest.mark.parametrize("kwargs", [{"polarity": "red"}, {"block_frac": 0.0}, {"circle_quality": 1.5},
                                    {"circle_min_frac": 0.6}, {"max_pointers": True}])
def test_invalid_params_are_rejected(kwargs):
    with pytest.raises(ValueError, match="HoughParams"):
        HoughParams(**kwargs)


def test_refine_segment_fits_a_subpixel_line_across_a_gap():
    # Pixels of a line y = 0.1 x + 20.5 from x = 10 to 90 with a 4 px hole; the Hough guess is short and tilted.
    xs = np.array([x for x in range(10, 91) if not 50 <= x < 54], float) + 0.5
    points = np.column_stack([xs, np.floor(0.1 * xs + 20.5) + 0.5])
    a, b, support = refine_segment(np.array([30.5, 22.5]), np.array([45.5, 25.5]), points, tol=2.0, gap=5.0)
    assert a[0] == pytest.approx(10.5, abs=0.6) and b[0] == pytest.approx(90.5, abs=0.6)
    assert math.degrees(math.atan2(b[1] - a[1], b[0] - a[0])) == pytest.approx(math.degrees(math.atan(0.1)), abs=0.5)
    assert 0.9 < support <= 1.0


def test_select_pointers_drops_duplicates_and_tails():
    def line(angle, score):
        u = (math.cos(math.radians(angle)), math.sin(math.radians(angle)))
        return PointerLine((u[0] * 50, u[1] * 50), (0.0, 0.0), u, score, "dark")
    chosen = select_pointers([line(0, 0.9), line(5, 0.8), line(178, 0.7), line(90, 0.6), line(200, 0.01)],
                             HoughParams(max_pointers=3, duplicate_angle_deg=7.0, min_score=0.05))
    assert [p.score for p in chosen] == [0.9, 0.6]


def write_dataset(root, split="test_pointer"):
    """A tiny COCO pointer dataset (DESIGN §2) of three rendered one-needle dials under `root`."""
    import json

    (root / "annotations").mkdir(parents=True)
    split_dir = root / "images" / split
    split_dir.mkdir(parents=True)
    images, annotations, meters = [], [], []
    for image_id, (angle, light) in enumerate([(-70, True), (25, False), (160, True)], start=1):
        image, [(tip, tail)] = render_dial(560, 440, BBOX, [(angle, 0.8)], light_face=light, seed=image_id)
        cv2.imwrite(str(split_dir / f"{image_id:012d}.jpg"), image, [cv2.IMWRITE_JPEG_QUALITY, 95])
        images.append({"id": image_id, "file_name": f"{image_id:012d}.jpg", "width": 560, "height": 440})
        mid = (tip + tail) / 2
        annotations.append({"id": image_id, "image_id": image_id, "category_id": 1, "meter_id": image_id,
                            "keypoints": [*tip, 2, *mid, 2, *tail, 2], "num_keypoints": 3, "iscrowd": 0,
                            "bbox": list(BBOX), "area": BBOX[2] * BBOX[3]})
        meters.append({"id": image_id, "image_id": image_id, "bbox": list(BBOX)})
    coco = {"images": images, "annotations": annotations, "meters": meters,
            "categories": [{"id": 1, "name": "meter", "keypoints": ["tip", "mid", "tail"], "skeleton": [[1, 2], [2, 3]]}]}
    (root / "annotations" / f"ann_{split}.json").write_text(json.dumps(coco))
    return root


def test_runner_scores_hough_like_any_method(tmp_path):
    """`benchmark.runner.run("hough", …)` on rendered dials: near-perfect scores, through the suite's scorer."""
    from benchmark.runner import run

    result = run("hough", write_dataset(tmp_path / "data"), "test", write=False, progress=False)
    assert len(result.predictions) == 3
    assert result.metrics["vector"]["AP"] > 0.9
    assert result.metrics["errors"]["recall_oks50"] == 1.0


def test_debug_cli_writes_a_few_patches_and_keeps_existing_output(tmp_path, capsys):
    from baselines.hough.__main__ import main

    data, out = write_dataset(tmp_path / "data"), tmp_path / "debug"
    argv = ["--debug-dir", str(out), "--data", str(data), "--split", "test", "--limit", "2"]
    assert main(argv) == 0
    assert sorted(p.name for p in out.glob("*_lines.png")) == ["00000_lines.png", "00001_lines.png"]
    assert main(argv) == 2 and "--force" in capsys.readouterr().err
    assert main(argv + ["--force", "--limit", "1"]) == 0
    assert sorted(p.name for p in out.glob("*_lines.png")) == ["00000_lines.png"]


def test_debug_cli_force_replaces_only_an_earlier_debug_folder(tmp_path, capsys, monkeypatch):
    """`--force` once replaced whatever the path named: a run's file, a results folder, the current folder."""
    from baselines.hough.__main__ import main

    data = write_dataset(tmp_path / "data")
    results = tmp_path / "results"
    results.mkdir()
    (results / "predictions.json").write_text("{}")
    base = ["--data", str(data), "--split", "test", "--limit", "1", "--force"]
    assert main(["--debug-dir", str(results / "predictions.json"), *base]) == 2
    assert "is not a folder" in capsys.readouterr().err and (results / "predictions.json").read_text() == "{}"
    assert main(["--debug-dir", str(results), *base]) == 2
    assert "'predictions.json', which is not a debug image" in capsys.readouterr().err
    monkeypatch.chdir(results)
    assert main(["--debug-dir", ".", *base]) == 2
    with pytest.raises(SystemExit):  # Path("") is the current folder
        main(["--debug-dir", "", *base])
    assert "--debug-dir: empty path" in capsys.readouterr().err
    assert sorted(p.name for p in results.iterdir()) == ["predictions.json"]
