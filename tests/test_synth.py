"""Pointer-Synth: exact labels (tail rule, warping convention, tip on pointer pixels), outputs, determinism, build round trip."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from pointer10k.groundtruth import load_split
from pointer10k.portable import numpy_baseline_env, portable_opencv
from pointer10k.synth import N_TYPES, make_synthetic, make_type, meter_types, select_types, synthesize
from pointer10k.synth import pointers as ptr
from pointer10k.synth.render import render_image
from pointer10k.synth.mount import draw_case_side
from pointer10k.synth.scene import camera_homography, camera_pose, composite, project
from pointer10k.synth.dial import DISC_RING_WIDTH, WINDOW_RIM_WIDTH, fill_poly
from pointer10k.synth.types import MOUNTS, TEMPLATE_SIZE, PointerSpec, rounded_rect

T = TEMPLATE_SIZE


def _round_type(**dial_changes):
    """A round single-dial type with the given dial fields replaced."""
    m = next(t for t in meter_types() if t.family == "round" and t.dials[0].pivot_style == "central")
    dial = dataclasses.replace(m.dials[0], **dial_changes)
    return dataclasses.replace(m, dials=(dial,))


def test_tail_under_cap_is_the_cap_edge():
    m = _round_type(cap_radius=30.0, disc_radius=0.0, disc_over=False)
    dial = m.dials[0]
    spec = PointerSpec("needle", (0, 0, 0), 2.0, 1.0, 0.0, "main")  # no counterweight: true tail at the pivot
    _, tip, tail = ptr.place(dial, 0, spec, dial.values[0] + 0.3 * (dial.values[-1] - dial.values[0]))
    vis = ptr.visible_tail(m, dial, tail, tip)
    assert np.allclose(tail, dial.pivot)
    assert abs(np.linalg.norm(vis - np.asarray(dial.pivot)) - 30.0) < 1e-6
    direction = (tip - tail) / np.linalg.norm(tip - tail)
    assert ptr.visible(m, dial, vis + 1e-3 * direction) and not ptr.visible(m, dial, vis - 1e-3 * direction)


def test_visible_counterweight_is_the_true_tail():
    m = _round_type(cap_radius=10.0, disc_radius=0.0, disc_over=False)
    dial = m.dials[0]
    spec = PointerSpec("blade", (0, 0, 0), 10.0, 1.0, 0.3, "main")
    _, tip, tail = ptr.place(dial, 0, spec, dial.values[0])
    assert np.allclose(ptr.visible_tail(m, dial, tail, tip), tail)
    assert abs(np.linalg.norm(tail - np.asarray(dial.pivot)) - 0.3 * dial.radius) < 1e-9


def test_disc_over_pointer_hides_the_inner_part():
    m = _round_type(cap_radius=12.0, disc_radius=100.0, disc_over=True)
    dial = m.dials[0]
    spec = PointerSpec("needle", (0, 0, 0), 2.0, 1.0, 0.25, "main")
    _, tip, tail = ptr.place(dial, 0, spec, dial.values[-1])
    vis = ptr.visible_tail(m, dial, tail, tip)
    assert abs(np.linalg.norm(vis - np.asarray(dial.pivot)) - (100.0 + DISC_RING_WIDTH / 2)) < 1e-6  # past its ring
    # The visible end lies between the pivot and the tip (the tail side beyond the pivot is all under the disc).
    assert np.dot(vis - np.asarray(dial.pivot), tip - np.asarray(dial.pivot)) > 0


def test_window_meter_tail_on_window_edge():
    m = next(t for t in meter_types() if t.family == "window")
    dial = m.dials[0]
    spec = dial.pointers[0]
    _, tip, tail = ptr.place(dial, 0, spec, 0.5 * (dial.values[0] + dial.values[-1]))
    assert ptr.visible(m, dial, tip) and not ptr.visible(m, dial, tail)
    vis = ptr.visible_tail(m, dial, tail, tip)
    assert abs(vis[1] - (m.window[3] - WINDOW_RIM_WIDTH / 2)) < 1e-6  # enters the window past its lower rim


def test_drag_tail_under_the_main_pointer_is_where_its_axis_leaves_it():
    """A main pointer drawn on top hides the drag pointer's tail: the label moves to the first point it uncovers."""
    m = _round_type(cap_radius=8.0, disc_radius=0.0, disc_over=False)
    dial = m.dials[0]
    main = PointerSpec("fat", (0, 0, 0), 40.0, 1.0, 0.0, "main")
    drag = PointerSpec("needle", (0, 0, 200), 2.0, 0.9, 0.0, "drag")  # true tail at the pivot, under the cap
    value = dial.values[0] + 0.4 * (dial.values[-1] - dial.values[0])
    _, main_tip, main_tail = ptr.place(dial, 0, main, value)
    _, tip, tail = ptr.place(dial, 0, drag, value + 0.02 * (dial.values[-1] - dial.values[0]))
    pivot = np.asarray(dial.pivot, float)
    covers = ptr.outline(main, main_tip, pivot, main_tail)
    alone, under = ptr.visible_tail(m, dial, tail, tip), ptr.visible_tail(m, dial, tail, tip, covers)
    assert abs(np.linalg.norm(alone - pivot) - dial.cap_radius) < 1e-6
    direction = (tip - tail) / np.linalg.norm(tip - tail)
    assert np.linalg.norm(under - pivot) > dial.cap_radius + 5.0
    assert ptr.visible(m, dial, under + 1e-3 * direction, covers)
    assert not ptr.visible(m, dial, under - 1e-3 * direction, covers)


def test_no_pointer_shape_reaches_past_its_true_tail():
    """The counterweight disc stays inside the tail: the true tail is the last point of the pointer on its axis."""
    for m in meter_types():
        for dial in m.dials:
            for spec in dial.pointers:
                _, tip, tail = ptr.place(dial, 0, spec, dial.values[0])
                pivot = np.asarray(dial.pivot, float)
                back = (tail - tip) / np.linalg.norm(tail - tip)
                for shape in ptr.outline(spec, tip, pivot, tail):
                    if isinstance(shape, tuple):
                        assert (shape[1] - tail) @ back + shape[2] <= 1e-9, (m.name, spec)
                    else:
                        assert ((shape - tail) @ back).max() <= 1e-9, (m.name, spec)


def test_rect_plate_box_is_that_of_its_rounded_corners():
    """The meter box of a rounded rectangular plate bounds the drawn plate, not its sharp corners, after a tilt."""
    m = next(t for t in meter_types() if t.plate == "rect" and t.corner > 30)
    h = camera_homography(np.random.default_rng(4), m, (450, 450), 360.0, image_width=900)
    h = h @ np.array([[1, 0.08, 0], [0.05, 1, 0], [0, 0, 1]])  # a shear: corners move unequally
    plate = np.zeros((T, T), np.uint8)
    fill_poly(plate, rounded_rect(m.plate_centre, m.plate_size, m.corner, n=64), 255)
    warped = cv2.warpPerspective(plate, h, (900, 900), flags=cv2.INTER_LINEAR)
    ys, xs = np.nonzero(warped > 127)
    drawn = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)
    outline = project(h, m.plate_outline())
    box = np.r_[outline.min(axis=0), outline.max(axis=0)]
    assert np.abs(box - drawn).max() < 1.5, (box, drawn)


@pytest.mark.parametrize("style", ["needle", "blade", "arrow", "fat"])
@pytest.mark.parametrize("side", [160, 640])
def test_tip_lies_on_pointer_pixels(style, side):
    m = _round_type()
    dial = m.dials[0]
    k = side / T
    spec = PointerSpec(style, (0, 0, 0), {"needle": 1.2, "blade": 10, "arrow": 4, "fat": 40}[style], 1.0, 0.2, "main")
    for value in np.linspace(dial.values[0], dial.values[-1], 7):
        _, tip, tail = ptr.place(dial, 0, spec, value)
        mask = np.zeros((side, side), np.uint8)
        ptr.draw(mask, spec, tip, np.asarray(dial.pivot), tail, colour=255, scale=k)
        x, y = tip * k
        near = mask[int(np.floor(y - 1)):int(np.floor(y + 1)) + 1, int(np.floor(x - 1)):int(np.floor(x + 1)) + 1]
        assert near.max() > 0, (style, side, value)
        # …and nothing of the pointer lies beyond the tip along its axis.
        d = (tip - np.asarray(dial.pivot)) / np.linalg.norm(tip - np.asarray(dial.pivot))
        ys, xs = np.nonzero(mask > 64)
        along = ((np.c_[xs, ys] + 0.5) / k - tip) @ d
        assert along.max() < 1.5 / k


@pytest.mark.parametrize("family", ["round", "window", "water"])
def test_case_side_shows_only_outside_the_dial_and_only_when_tilted(family):
    """The case's side, which the dial is composited over, shows beyond the dial's outline only when tilted."""
    m = next(t for t in meter_types() if t.family == family and t.mount != "panel")  # panel meters show little case
    type_id = m.type_id
    light = np.array([0.0, -0.6, -0.8])
    for tilt, expect_side in ((0.0, False), (40.0, True)):
        rng = np.random.default_rng(type_id)
        pose = camera_pose(rng, m, (320, 240), 300.0, tilt_max=tilt, roll_max=0.0, image_width=640)
        if tilt:  # the pose's tilt is drawn, up to tilt_max: force it to the full angle for the test
            pose = dataclasses.replace(pose, rotation=_tilt(np.deg2rad(tilt)))
        image = np.zeros((480, 640, 3), np.uint8)
        draw_case_side(image, m, pose, light, 1.0)
        painted = image.max(axis=2) > 0
        front = np.zeros((480, 640), np.uint8)
        cv2.fillPoly(front, [np.round(pose.project(m.outer_outline(96)) - 0.5).astype(np.int32)], 255)
        outside = cv2.dilate(front, np.ones((5, 5), np.uint8)) == 0
        assert (painted & outside).sum() > 500 if expect_side else not (painted & outside).any()


def _tilt(angle: float) -> np.ndarray:
    """Rotation about the x axis by `angle`: the meter's top leans away from the camera."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


@pytest.mark.parametrize("seed", range(6))
def test_warped_pixels_match_projected_labels(seed):
    """A blob drawn at a template point lands, after the compositing warp, where the label projects it (< 0.5 px)."""
    rng = np.random.default_rng(seed)
    m = make_type(seed)
    for size in (90.0, 400.0):
        h = camera_homography(rng, m, (320, 240), size, image_width=640)
        point = rng.uniform(200, 440, 2)
        tmpl = np.zeros((T, T, 3), np.uint8)
        yy, xx = np.mgrid[0:T, 0:T] + 0.5
        blob = np.exp(-((xx - point[0]) ** 2 + (yy - point[1]) ** 2) / (2 * 12.0 ** 2))
        tmpl[...] = (blob * 255)[..., None].astype(np.uint8)
        image = np.zeros((480, 640, 3), np.uint8)
        composite(image, tmpl, np.full((T, T), 255, np.uint8), h, rng, np.ones((480, 640, 1), np.float32))
        w = image[..., 0].astype(float)
        w[w < 0.2 * w.max()] = 0
        ys, xs = np.mgrid[0:480, 0:640] + 0.5
        centroid = np.array([(w * xs).sum(), (w * ys).sum()]) / w.sum()
        # Perspective moves a blob's centroid slightly off its centre's image; compare with the projected centroid.
        tw = blob.copy()
        tw[tw < 0.2 * tw.max()] = 0
        q = project(h, np.c_[xx.ravel(), yy.ravel()])
        expected = (q * tw.ravel()[:, None]).sum(axis=0) / tw.sum()
        assert np.linalg.norm(centroid - expected) < 0.5, (seed, size, centroid, expected)


def test_hard_flags_do_not_depend_on_an_earlier_call():
    default = [t.hard for t in meter_types()]
    meter_types(40)  # a smaller catalogue picks its own hard types
    assert [t.hard for t in meter_types()] == default
    assert sum(default) > 0 and not all(default)


def test_image_labels_inside_boxes_and_frame():
    types = meter_types()
    for i in range(12):
        image, label = render_image(11, i, types)
        assert image.shape == (label.height, label.width, 3)
        for meter in label.meters:
            x, y, w, h = meter.bbox
            assert 0 <= x and 0 <= y and x + w <= label.width and y + h <= label.height
            for p in meter.pointers:
                assert x <= p.tip[0] <= x + w and y <= p.tip[1] <= y + h
                if p.tail_visible is not None:
                    assert np.linalg.norm(p.tail_visible - p.tip) > 1.0


def test_synthesize_outputs_and_determinism(tmp_path):
    a = synthesize(tmp_path / "a", 6, seed=5, workers=1, progress=False, templates=True)
    b = synthesize(tmp_path / "b", 6, seed=5, workers=2, progress=False, templates=True)
    c = synthesize(tmp_path / "c", 6, seed=6, workers=1, progress=False)
    assert not (c / "templates").exists() and (c / "extras.json").is_file()  # templates only on request
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files_a == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert all((a / f).read_bytes() == (b / f).read_bytes() for f in files_a)
    assert (a / "images" / "synth_000000.jpg").read_bytes() != (c / "images" / "synth_000000.jpg").read_bytes()
    via = json.loads((a / "via_project.json").read_text())
    assert set(via) >= {"_via_settings", "_via_img_metadata"}
    entry = next(iter(via["_via_img_metadata"].values()))
    assert entry["file_attributes"]["source"] == "synthetic"
    shapes = {r["shape_attributes"]["name"] for r in entry["regions"]}
    assert shapes <= {"rect", "polyline"} and "rect" in shapes
    extras = json.loads((a / "extras.json").read_text())
    assert len(extras["images"]) == 6
    meter = extras["images"][0]["meters"][0]
    hm = np.asarray(meter["homography"])
    for dial in meter["dials"]:
        for sp in dial["scale_points"]:
            assert np.allclose(project(hm, sp["xy_template"])[0], sp["xy"], atol=1e-3)
    tvia = json.loads((a / "templates" / "via_templates.json").read_text())
    for e in tvia["_via_img_metadata"].values():
        assert (a / "templates" / e["filename"]).is_file()
        points = [r for r in e["regions"] if r["shape_attributes"]["name"] == "point"]
        assert points and all("value" in r["region_attributes"] for r in points)


def _synth_bytes(out, env: dict[str, str]) -> dict[str, bytes]:
    """Run `pointer10k synth` (22 images, seed 4) in a subprocess with `env` added; every output file's bytes."""
    subprocess.run([sys.executable, "-m", "pointer10k", "synth", "--out", str(out), "--images", "22", "--seed", "4",
                    "--workers", "2", "--quiet"], check=True, env={**os.environ, **env}, capture_output=True)
    return {str(f.relative_to(out)): f.read_bytes() for f in sorted(out.rglob("*")) if f.is_file()}


def test_images_do_not_depend_on_the_cpus_simd_level(tmp_path):
    """OpenCV limited to SSE2/SSE3 (as on a CPU without AVX) renders the same bytes as on this CPU.

    Without `pointer10k.portable`, image 21 of this run differs (OpenCV's blur filters round differently
    with AVX2), and with OpenCV's float Gaussian on its AVX2 path (commit 4d916f5) several more.
    """
    here = _synth_bytes(tmp_path / "here", {})
    older_cpu = _synth_bytes(tmp_path / "sse", {"OPENCV_CPU_DISABLE": "SSE4_1,SSE4_2,POPCNT,AVX,FP16,AVX2,FMA3"})
    assert here.keys() == older_cpu.keys() and all(here[f] == older_cpu[f] for f in here)


def test_portable_opencv_restores_the_settings_and_numpy_env_is_scoped():
    before = (cv2.useOptimized(), cv2.getNumThreads())
    with portable_opencv():
        assert (cv2.useOptimized(), cv2.getNumThreads()) == (False, 1)
    assert (cv2.useOptimized(), cv2.getNumThreads()) == before
    key = "NPY_DISABLE_CPU_FEATURES"
    outside = os.environ.get(key)
    with numpy_baseline_env():
        assert "AVX2" in os.environ[key] and "X86_V4" in os.environ[key]
    assert os.environ.get(key) == outside


def test_existing_output_refused(tmp_path):
    synthesize(tmp_path / "a", 1, seed=0, workers=1, progress=False)
    with pytest.raises(FileExistsError):
        synthesize(tmp_path / "a", 1, seed=0, workers=1, progress=False)


def test_make_synthetic_round_trip(tmp_path):
    root = make_synthetic(tmp_path / "R", n_images=12, seed=2, workers=1, progress=False)
    extras = json.loads((root / "extras.json").read_text())
    by_id = {e["image_id"]: e for e in extras["images"]}
    n = 0
    for split in ("train", "val", "test"):
        for record in load_split(root, split)[0]:
            e = by_id[record.id]
            assert e["built_file_name"] == record.file_name
            tips = [p["tip"] for m in e["meters"] for d in m["dials"] for p in d["pointers"] if p["tail"] is not None]
            got = sorted(tuple(p.tip) for mt in record.meters for p in mt.pointers)
            assert len(got) == len(tips)
            assert np.allclose(sorted(map(tuple, tips)), got, atol=2e-3)
            n += 1
    assert n == 12
    assert (root / "templates" / "via_templates.json").is_file()
    again = make_synthetic(tmp_path / "R2", n_images=12, seed=2, workers=2, progress=False)
    meta, meta2 = (json.loads((r / "meta.json").read_text()) for r in (root, again))
    assert meta["sources"]["generator"] == "pointer-synth" and meta["sources"]["seed"] == 2
    assert {**meta, "built_at": None} == {**meta2, "built_at": None}  # no temporary path recorded


@pytest.mark.slow
def test_an_interrupted_make_synthetic_leaves_nothing(tmp_path, monkeypatch):
    """The extras and templates are added before the dataset takes its name, not after."""
    import pointer10k.synth.generate as generate

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(generate.shutil, "copytree", interrupted)
    with pytest.raises(KeyboardInterrupt):
        make_synthetic(tmp_path / "R", n_images=3, seed=0, workers=1, progress=False)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_mid_render_leaves_nothing_and_one_message(signum, tmp_path):
    """Ctrl-C or `kill` while workers render: exit 130, no temporary folder, no worker tracebacks."""
    out = tmp_path / "D"
    proc = subprocess.Popen([sys.executable, "-m", "pointer10k", "synth", "--out", str(out), "--images", "400",
                             "--seed", "1", "--workers", "2", "-q"], stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while not any(tmp_path.glob(".D.*/images/*.jpg")) and time.monotonic() < deadline:  # rendering has begun
        time.sleep(0.05)
    os.killpg(proc.pid, signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted; no partial output was left" in err
    assert "Traceback" not in err and list(tmp_path.iterdir()) == []


def test_variety_and_no_crash_over_500_images():
    """Every family, pointer style, pivot style, mount, multi-pointer meters and multi-meter scenes appear; no crash."""
    types = meter_types()
    families, styles, pivots, roles, mounts = set(), set(), set(), set(), set()
    multi_meter = multi_pointer = hidden_tail = 0
    for i in range(500):
        _, label = render_image(123, i, types)
        multi_meter += len(label.meters) > 1
        for meter in label.meters:
            m = meter.meter_type
            families.add(m.family)
            mounts.add(m.mount)
            pivots.update(d.pivot_style for d in m.dials)
            styles.update(p.spec.style for p in meter.pointers)
            roles.update(p.spec.role for p in meter.pointers)
            multi_pointer += len(meter.pointers) > 1
            hidden_tail += sum(p.tail_visible is not None and np.linalg.norm(p.tail_visible - p.tail_true) > 1
                               for p in meter.pointers)
    assert families == {"round", "square", "window", "dual", "water"}
    assert styles == {"needle", "blade", "arrow", "fat"}
    assert pivots == {"central", "eccentric", "hidden"}
    assert roles == {"main", "drag", "max"}
    assert mounts == set(MOUNTS)
    assert multi_meter >= 25 and multi_pointer >= 100 and hidden_tail >= 100


def _inside_plate(m, points) -> np.ndarray:
    cx, cy = m.plate_centre
    if m.plate == "circle":
        return np.hypot(points[:, 0] - cx, points[:, 1] - cy) <= m.plate_size[0]
    return (np.abs(points[:, 0] - cx) <= m.plate_size[0]) & (np.abs(points[:, 1] - cy) <= m.plate_size[1])


def test_every_types_scale_lies_on_its_plate_with_dense_points():
    """Scale points (the templates' labels) lie on the dial plate, and neighbours are ≤ 3° apart (Eq. 2 exactness)."""
    for m in meter_types():
        for dial in m.dials:
            points = np.array([p for _, p in dial.scale_points()])
            assert _inside_plate(m, points).all(), m.name
            angles = np.degrees(np.arctan2(points[:, 0] - dial.pivot[0], dial.pivot[1] - points[:, 1]))
            gaps = np.abs((np.diff(angles) + 180) % 360 - 180)
            assert gaps.max() <= 3.0 + 1e-9, (m.name, gaps.max())


def test_substation_and_water_meter_designs_are_present():
    """The designs real photographs break simple renderers with: sub-dial water meters, hidden eccentric pivots,
    discs over most of the pointer, dark needles over dark discs."""
    types = meter_types()
    water = [m for m in types if m.family == "water"]
    assert any(len(m.dials) == 4 for m in water) and any(len(m.dials) == 1 for m in water)
    for m in water:
        assert all(d.pointers[0].style == "fat" and d.pointers[0].colour == (30, 30, 205) for d in m.dials), m.name
    dials = [(m, d) for m in types for d in m.dials]
    assert any(m.family == "round" and d.pivot_style == "hidden" and d.disc_over for m, d in dials)
    assert max(d.disc_radius / d.radius for _, d in dials if d.disc_over) > 0.65
    dark = [d for _, d in dials if d.disc_radius > 0 and not d.disc_over and max(d.disc_colour) < 60]
    assert any(d.pointers[0].colour in ((25, 25, 25), (60, 58, 55)) for d in dark)


def test_every_pointer_stands_out_from_its_face():
    """No white needle on a white face or black on black: a labelled pointer is always visible at its tip."""
    from pointer10k.synth.types import MIN_POINTER_CONTRAST
    for m in meter_types():
        for dial in m.dials:
            for p in dial.pointers:
                assert np.linalg.norm(np.subtract(p.colour, m.face)) >= MIN_POINTER_CONTRAST, (m.name, p.role)


def test_drag_pointers_mostly_sit_just_ahead_of_the_main_one():
    """A maximum/drag pointer is left where the main pointer pushed it: most sit 5–25° ahead of it, never < 4° apart."""
    from pointer10k.synth.render import MIN_POINTER_GAP
    types = [m for m in meter_types() if any(len(d.pointers) > 1 for d in m.dials)]
    ahead, gaps = [], []
    for i in range(300):
        _, label = render_image(7, i, types)
        for meter in label.meters:
            for di, dial in enumerate(meter.meter_type.dials):
                on_dial = [p for p in meter.pointers if p.dial_index == di]
                main = next(p for p in on_dial if p.spec.role == "main")
                for p in on_dial:
                    if p is not main:
                        d = (p.angle - main.angle + 180) % 360 - 180
                        gaps.append(abs(d))
                        ahead.append(5.0 - 1e-6 <= d * np.sign(dial.sweep) <= 25.0 + 1e-6)
    assert len(ahead) >= 100
    assert 0.45 <= np.mean(ahead) <= 0.8
    assert min(gaps) >= MIN_POINTER_GAP - 1e-6


def test_some_hubs_hide_a_large_inner_part_of_the_pointer():
    """Big hubs (water meters and some process gauges) cover a fifth or more of the scale radius."""
    big = [d for m in meter_types() if m.family != "water" for d in m.dials if d.cap_radius > 0.2 * d.radius]
    assert len(big) >= 5


def test_the_parent_of_a_parallel_run_does_not_import_torch():
    """Only the render workers need albumentations; the CLI starts without it."""
    code = "import sys, pointer10k.cli; print('torch' in sys.modules, 'albumentations' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_a_render_worker_loads_albumentations_without_torch_and_torch_still_imports_after():
    code = ("import sys; from pointer10k.synth.degrade import camera_pipeline; camera_pipeline(); "
            "print('torch' in sys.modules); import torch; print(torch.zeros(1).numel())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "1"]


def test_types_by_range_reach_beyond_the_default_pool():
    chosen = select_types(f"3-5,{N_TYPES}-{N_TYPES + 2},window")
    ids = [t.type_id for t in chosen]
    assert ids[:3] == [3, 4, 5] and {N_TYPES, N_TYPES + 1, N_TYPES + 2} <= set(ids)
    assert all(t.family == "window" for t in chosen if t.type_id not in (3, 4, 5) and t.type_id < N_TYPES)
    extra = {t.type_id: t for t in chosen}[N_TYPES + 1]
    assert extra == make_type(N_TYPES + 1) and not extra.hard  # not in the default pool, so never held out
    assert select_types("7")[0] == meter_types()[7]  # a default id keeps its hard flag
    for bad in ("5-3", "1-2-3", "100000", "-4"):
        with pytest.raises(ValueError, match="unknown meter type"):
            select_types(bad)


def test_default_dataset_is_named_after_the_generator_version_it_is_rendered_by():
    from benchmark.defaults import DEFAULT_DATASET_NAME, DEFAULT_GENERATOR_VERSION
    from pointer10k.synth.types import GENERATOR_VERSIONS
    assert DEFAULT_DATASET_NAME == f"pointer-synth-v{DEFAULT_GENERATOR_VERSION}"
    assert DEFAULT_GENERATOR_VERSION in GENERATOR_VERSIONS


def test_camera_effects_do_not_move_the_image_under_its_labels():
    """Every transform of the camera pipeline (generator 7's, which holds generator 6's), forced on, leaves a round
    blob's centroid in place (< 0.1 px on average): labels come from the geometry, so no degradation may shift
    pixels."""
    import copy

    import albumentations as A

    from pointer10k.synth.degrade import camera_pipeline
    image = np.full((121, 121, 3), 40, np.uint8)
    cv2.circle(image, (60, 60), 6, (230, 230, 230), -1, cv2.LINE_AA)
    ys, xs = np.mgrid[0:121, 0:121]

    def centroid(img):
        w = np.clip(img.astype(float).mean(axis=2) - 100, 0, None)
        return np.array([(w * xs).sum(), (w * ys).sum()]) / w.sum()

    def leaves(transforms):
        for t in transforms:
            yield from leaves(t.transforms) if isinstance(t, A.OneOf) else [t]

    c0 = centroid(image)
    for t in leaves(camera_pipeline(7).transforms):
        t = copy.deepcopy(t)
        t.p = 1.0
        pipeline = A.Compose([t])
        shifts = []
        for seed in range(40):
            pipeline.set_random_seed(seed)
            shifts.append(centroid(pipeline(image=image)["image"]) - c0)
        assert np.linalg.norm(np.mean(shifts, axis=0)) < 0.1 and np.abs(shifts).max() < 1.5, (type(t).__name__,
                                                                                               np.mean(shifts, axis=0))


def test_nonzero_box_is_the_smallest_box_around_the_non_zero_pixels():
    from pointer10k.synth.pixels import nonzero_box
    mask = np.zeros((50, 80), np.uint8)
    mask[7, 12] = 1
    mask[30:33, 60] = 200
    assert nonzero_box(mask) == (slice(7, 33), slice(12, 61))
    assert nonzero_box(np.zeros((5, 5), np.uint8)) == (slice(0, 0), slice(0, 0))


def test_glass_changes_the_plate_only_and_each_side_of_its_box():
    """The glass is computed inside the plate's box: pixels off the plate stay, plate pixels at every edge change."""
    from pointer10k.synth.degrade import glass
    face = np.full((160, 160, 3), 128, np.uint8)
    plate = np.zeros((160, 160), np.uint8)
    cv2.circle(plate, (70, 90), 50, 255, -1)
    ys, xs = np.nonzero(plate)
    changed = False
    for seed in range(8):
        out = glass(np.random.default_rng(seed), face, plate, (70, 90), 50.0)
        assert (out[plate == 0] == 128).all()
        diff = (out != face).any(axis=2)
        changed |= bool(diff[ys.min()].any() and diff[ys.max()].any() and diff[:, xs.min()].any()
                        and diff[:, xs.max()].any())
    assert changed


def _sensor_noise_with_opencv_add(image, std, chroma, seed):
    """The definition `sensor_noise` keeps: the same noise, added by OpenCV's saturating mixed-type add."""
    h, w = image.shape[:2]
    half = ((h + 1) // 2, (w + 1) // 2)
    cv2.setRNGSeed(seed)
    lum, col = np.empty(half, np.int16), np.empty((*half, 3), np.int16)
    cv2.randn(lum, 0.0, std * 255 * (1 - chroma))
    cv2.randn(col, 0.0, std * 255 * chroma)
    col += lum[..., None]
    return cv2.add(image, cv2.resize(col, (w, h), interpolation=cv2.INTER_LINEAR), dtype=cv2.CV_8U)


@pytest.mark.parametrize("std,chroma,seed", [(0.01, 0.2, 1), (0.06, 0.5, 2), (0.3, 0.4, 3), (0.06, 0.35, 4)])
def test_sensor_noise_is_the_saturating_add_of_its_noise(std, chroma, seed):
    from pointer10k.synth.degrade import sensor_noise
    image = np.random.default_rng(seed).integers(0, 256, (97, 131, 3), dtype=np.uint8)
    image[:20] = 0
    image[-20:] = 255  # both ends saturate
    out = sensor_noise(image, std, chroma, seed)
    np.testing.assert_array_equal(out, _sensor_noise_with_opencv_add(image, std, chroma, seed))
    assert (out != image).mean() > 0.3


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_per_pixel_and_per_channel_give_the_broadcast_values(dtype):
    """The expanded operands hold exactly what NumPy's broadcasts would, for maps, strided views and colours."""
    from pointer10k.synth.pixels import per_channel, per_pixel
    rng = np.random.default_rng(5)
    image = (rng.random((37, 53, 3)) * 200).astype(np.float32)
    m = (rng.random((40, 60)) * 255).astype(dtype)
    for x in (m, m[..., None], m[3:, 7:], m[::2, ::3]):
        expanded = per_pixel(x)
        assert expanded.shape == (*x.shape[:2], 3) and expanded.dtype == dtype
        np.testing.assert_array_equal(expanded, np.broadcast_to(x.reshape(*x.shape[:2], 1), expanded.shape))
    colour = np.array([0.3, 1.7, 250.0], np.float32)
    np.testing.assert_array_equal(image * per_channel(colour, 53), image * colour)
    assert per_channel(np.array([10, 20, 30]), 4).dtype == np.array([10, 20, 30]).dtype


def test_as_pixels_copies_whole_pixels_under_a_mask():
    from pointer10k.synth.pixels import as_pixels
    rng = np.random.default_rng(6)
    dst = rng.integers(0, 256, (30, 40, 4), dtype=np.uint8)
    src = rng.integers(0, 256, (30, 40, 4), dtype=np.uint8)
    mask = rng.random((30, 40)) > 0.5
    expected = dst.copy()
    expected[mask] = src[mask]
    np.copyto(as_pixels(dst), as_pixels(src), where=mask)
    np.testing.assert_array_equal(dst, expected)
    assert as_pixels(dst).shape == (30, 40) and np.shares_memory(as_pixels(dst), dst)
