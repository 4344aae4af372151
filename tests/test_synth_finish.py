"""Generator 10's mounts: the same draws as generator 9's, smooth cylinders, panels with shadows and engraved legends."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import albumentations
import cv2
import numpy as np
import pytest

from pointer10k.portable import portable_opencv
from pointer10k.synth import finishing, mount, synthesize
from pointer10k.synth.dial import fill_poly
from pointer10k.synth.render import render_image
from pointer10k.synth.scene import camera_pose
from pointer10k.synth.types import meter_types


def _meter(mount_kind: str):
    return next(m for m in meter_types() if m.mount == mount_kind)


def _frontal(m, size: float = 300.0):
    return camera_pose(np.random.default_rng(0), m, (320, 240), size, tilt_max=0.0, roll_max=0.0, image_width=640)


def _finish(kind: str = "concrete", seed: int = 1) -> finishing.Finish:
    return finishing.Finish(finishing.finish_stream(seed, 0), kind, None, (640, 480))


@pytest.mark.parametrize("kind", ["panel", "stem", "pipe", "pole", "back"])
def test_a_finished_mount_makes_generator_9s_draws(kind):
    """The scene after a mount is the same in both versions: the main stream ends where generator 9's ended."""
    m = _meter(kind)
    pose = _frontal(m)
    states = []
    for style in (None, _finish()):
        rng = np.random.default_rng(5)
        mount.draw_mount(np.full((480, 640, 3), 128, np.uint8), m, pose, rng, 1.0, crowded=False, finish=style)
        states.append(rng.bit_generator.state)
    assert states[0] == states[1]


def test_generator_10_changes_only_images_whose_meters_stand_on_a_mount():
    """Meters with nothing behind them but their case render to generator 9's bytes; the others do not."""
    types = meter_types()
    same, differ = [], []
    with portable_opencv():
        for i in range(40):
            image9, label = render_image(11, i, types, version=9)
            image10, _ = render_image(11, i, types, version=10)
            (same if label.meters[0].meter_type.mount == "back" else differ).append(np.array_equal(image9, image10))
    assert same and all(same)
    assert differ and not any(differ)


def _profile(strips: int) -> np.ndarray:
    """The grey levels across a horizontal cylinder drawn frontally in `strips` strips, top to bottom."""
    m = _meter("back")
    pose = _frontal(m)
    image = np.zeros((480, 640, 3), np.uint8)
    cx, cy = m.plate_centre
    mount._cylinder(image, pose, (cx - 300, cy), (cx + 300, cy), 80.0, 0.0, (150, 150, 150),
                    np.array([0.0, -0.6, -0.8]), 0.3, strips)
    column = image[:, 320].astype(float).mean(axis=1)
    return column[column > 0][3:-3]  # without the anti-aliased silhouette


def test_a_cylinder_in_fine_strips_is_shaded_without_steps():
    coarse, fine = _profile(9), _profile(finishing.SMOOTH_STRIPS)
    assert abs(len(coarse) - len(fine)) <= 2  # the same cylinder
    assert np.abs(np.diff(fine)).max() < 0.4 * np.abs(np.diff(coarse)).max()


def _tilted(m, degrees: float):
    """The first frontal-centred pose of `m` whose dial plane is tilted by at least `degrees`."""
    for seed in range(200):
        pose = camera_pose(np.random.default_rng(seed), m, (320, 240), 300, tilt_max=45.0, roll_max=0.0,
                           image_width=640)
        if np.degrees(np.arccos(pose.rotation[2, 2])) >= degrees:
            return pose
    raise AssertionError("no pose tilted that far")


def _panel_image(kind: str, tilt: bool = False, grow: int = 7):
    m = _meter("panel")
    pose = _tilted(m, 30.0) if tilt else camera_pose(np.random.default_rng(2), m, (320, 240), 120, tilt_max=0.0,
                                                      roll_max=0.0, image_width=640)
    corners = np.array([[100.0, 100.0], [540.0, 100.0], [540.0, 540.0], [100.0, 540.0]])
    image = np.full((480, 640, 3), 200, np.uint8)
    finishing.panel(image, pose, corners, 20.0, (60, 120, 60), np.array([0.5, -0.5, -0.7071]), 1.0, 80.0,
                 _finish(kind))
    face = np.zeros((480, 640), np.uint8)
    fill_poly(face, pose.project(corners, 20.0), 255)
    return image, cv2.dilate(face, np.ones((grow, grow), np.uint8))  # the face with its rims


def test_a_panel_casts_a_shadow_beside_it_away_from_the_light_and_only_darkens():
    image, face = _panel_image("concrete")
    outside = image[face == 0].astype(int)
    assert (outside <= 200).all()
    shaded = (image.astype(int).sum(axis=2) < 3 * 195) & (face == 0)
    ys, xs = np.nonzero(shaded)
    assert len(xs) > 100
    centre = np.argwhere(face > 0).mean(axis=0)  # (y, x)
    # The light comes from the right and above (camera frame: +x right, −y up), so the shadow falls left and down.
    assert xs.mean() < centre[1] and ys.mean() > centre[0]


def test_a_panel_casts_no_shadow_on_a_far_background():
    image, face = _panel_image("sky")
    assert (image[face == 0] == 200).all()


def test_a_tilted_panel_shows_the_edge_that_faces_the_camera():
    """Past its face and rims, a frontal panel changes a thin anti-aliased line; a tilted one shows a side too."""
    def beyond_face(tilt: bool) -> float:
        image, face = _panel_image("sky", tilt, grow=3)
        outline = cv2.findContours(face, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0][0]
        return float(((face == 0) & (image != 200).any(axis=2)).sum() / cv2.arcLength(outline, True))

    assert beyond_face(True) > 1.5 * beyond_face(False) + 0.2


def test_a_legend_plate_is_engraved_text_inside_its_plate():
    m = _meter("panel")
    pose = _frontal(m, 400.0)
    image = np.full((480, 640, 3), 90, np.uint8)
    finishing.legend(image, pose, (200.0, 300.0, 440.0, 340.0), 0.0, (235, 235, 230), True, _finish())
    changed = np.argwhere((image != 90).any(axis=2))
    plate = pose.project(np.array([[200.0, 300.0], [440.0, 340.0]]))
    assert (changed.min(axis=0)[::-1] >= np.floor(plate[0]) - 1).all()
    assert (changed.max(axis=0)[::-1] <= np.ceil(plate[1]) + 1).all()
    inside = image[int(plate[0][1]) + 2:int(plate[1][1]) - 2, int(plate[0][0]) + 2:int(plate[1][0]) - 2]
    grey = inside.astype(int).mean(axis=2)
    assert (grey > 200).mean() > 0.5  # a light card
    half = len(grey) // 2
    assert (grey[:half] < 100).mean() > 0.01 and (grey[half:] < 100).mean() > 0.01  # two lines of dark letters


def test_generator_10_renders_the_panel_scene_it_was_recorded_with(tmp_path):
    """The pinned 4-image run holds no panel meter, so image 6 of the same seed, a panel scene, is pinned too."""
    recorded = json.loads((Path(__file__).parent / "fixtures" / "generator_bytes.json").read_text())
    if (cv2.__version__, albumentations.__version__) != (recorded["libraries"]["opencv"],
                                                         recorded["libraries"]["albumentations"]):
        pytest.skip("the generators' bytes were recorded with other library versions")
    pin = recorded["versions"]["10"]["panel_scene"]
    out = synthesize(tmp_path / "v10", pin["images"], seed=pin["seed"], workers=1, progress=False, version=10)
    assert hashlib.sha256((out / "images" / pin["file"]).read_bytes()).hexdigest() == pin["sha256"]
