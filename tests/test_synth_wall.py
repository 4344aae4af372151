"""Generator 8's wall: plane coordinates that agree with the dial's homography, filtered joints, seamless grain."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pointer10k.synth import wall
from pointer10k.synth.scene import camera_pose, project
from pointer10k.synth.types import meter_types


def _pose(tilt_max: float, seed: int = 3, roll_max: float = 20.0):
    m = meter_types()[0]
    return m, camera_pose(np.random.default_rng(seed), m, (640, 360), 300, tilt_max=tilt_max, roll_max=roll_max,
                          image_width=1280)


@pytest.mark.parametrize("seed", range(4))
def test_the_walls_coordinates_are_those_of_the_plane_behind_the_dial(seed):
    """Each pixel's (u, v), taken back through the template → image homography of the wall's plane, lands on it."""
    m, pose = _pose(45.0, seed)
    depth, cm_per_px = 40.0, 0.05
    plane = wall._Plane(pose, depth, 640, 360, cm_per_px, m.plate_centre, 0.0)
    rows, cols = np.mgrid[20:340:37, 20:620:53]
    ok = plane.valid[rows, cols] >= 1
    u = plane.u[rows, cols][ok] / cm_per_px + m.plate_centre[0]
    v = plane.v[rows, cols][ok] / cm_per_px + m.plate_centre[1]
    back = project(pose.homography(depth), np.c_[u, v])
    centres = np.c_[2 * cols[ok] + 1, 2 * rows[ok] + 1]  # half-resolution pixel centres, full-resolution px
    assert ok.sum() > 50 and np.abs(back - centres).max() < 0.5


def test_a_tilted_wall_is_foreshortened_and_a_frontal_one_is_not():
    _, frontal = _pose(0.0)
    m, tilted = _pose(45.0, seed=5)
    flat = wall._Plane(frontal, 40.0, 640, 360, 0.05, m.plate_centre, 0.0)
    assert np.ptp(flat.su) < 1e-3 * flat.su.mean() and np.allclose(flat.su, flat.sv, rtol=1e-3)
    steep = wall._Plane(tilted, 40.0, 640, 360, 0.05, m.plate_centre, 0.0)
    area = steep.su * steep.sv
    assert area.max() > 1.3 * area.min()  # the far side of the wall spans more cm per pixel
    # the footprints are the derivatives of the coordinates
    du = np.hypot(np.diff(steep.u, axis=1)[:-1], np.diff(steep.u, axis=0)[:, :-1])
    assert np.allclose(du[100:200, 100:400], steep.su[100:200, 100:400], rtol=0.05)


@pytest.mark.parametrize("footprint", [0.05, 0.7, 3.0, 40.0])
def test_joints_keep_their_mean_cover_at_any_distance(footprint):
    """A box filter of the pixel's footprint keeps the joints' mean cover (width / period): no moiré, no fading."""
    x = np.linspace(0, 100, 200_001, dtype=np.float32)[:-1]
    cover = wall.line_coverage(x, 10.0, 1.0, np.full_like(x, footprint))
    assert cover.min() >= 0 and cover.max() <= 1 + 1e-6
    assert cover.mean() == pytest.approx(0.1, abs=2e-3)


def test_near_joints_are_crisp():
    x = np.array([0.0, 0.4, 0.6, 5.0, 9.6], np.float32)
    cover = wall.line_coverage(x, 10.0, 1.0, np.full_like(x, 0.01))
    assert np.allclose(cover, [1, 1, 0, 0, 1], atol=1e-4)


def test_the_grain_tile_has_no_seam():
    tile = wall.periodic_noise(np.random.default_rng(0))
    steps = np.abs(np.diff(tile, axis=0)).mean()
    seam = np.abs(tile[0] - tile[-1]).mean()
    assert seam < 1.5 * steps and abs(tile.std() - 1) < 1e-3
    assert wall.noise_bank(1.8)[0] is wall.noise_bank(1.8)[0]  # made once per process, the same in every worker


@pytest.mark.parametrize("kind", wall.WALLS)
def test_every_wall_kind_renders_finite_light(kind):
    m, pose = _pose(30.0)
    plane = wall._Plane(pose, 40.0, 320, 180, 0.05, m.plate_centre, 0.02)
    rng = np.random.default_rng(1)
    layers, colours = wall.PATTERNS[kind](rng, plane, 0.7)
    assert len(layers) == len(colours)
    for layer in layers:
        assert layer.shape == (180, 320) and np.isfinite(layer).all() and -1e-5 <= layer.min() and layer.max() <= 1.5


def test_draw_wall_paints_the_layer_or_leaves_it():
    m, pose = _pose(30.0)
    untouched = np.full((360, 640, 3), 77, np.float32)
    assert wall.draw_wall(np.random.default_rng(0), untouched, m, pose, (1280, 720), p=0.0) is None
    assert (untouched == 77).all()
    painted = [np.full((360, 640, 3), 77, np.float32) for _ in range(6)]
    alphas = [wall.draw_wall(np.random.default_rng(seed), layer, m, pose, (1280, 720), p=1.0)
              for seed, layer in enumerate(painted)]
    for layer, alpha in zip(painted, alphas):
        assert alpha.shape == (360, 640) and 0 <= alpha.min() and alpha.max() <= 1 and alpha.mean() > 0.2
        assert np.abs(layer - 77).max(axis=2)[alpha == 0].max(initial=0) == 0  # beyond the wall, the scene as it was
        assert (np.abs(layer - 77).max(axis=2) > 0.5).mean() > 0.2
    assert len({layer.tobytes() for layer in painted}) == 6


def test_every_background_kind_has_a_wall_share():
    from pointer10k.synth.scene import BACKGROUNDS
    assert set(wall.WALL_SHARE) == set(BACKGROUNDS) and all(0 < p < 1 for p in wall.WALL_SHARE.values())


@pytest.mark.parametrize("seed", range(6))
def test_clutter_left_out_of_a_sky_makes_the_same_draws(seed):
    """Generator 8 paints no boxes or cards in the air, and its scene's later draws stay generator 6's."""
    from pointer10k.synth.scene import _clutter
    sky = np.full((120, 160, 3), 200.0, np.float32)
    with_objects, without = np.random.default_rng(seed), np.random.default_rng(seed)
    _clutter(with_objects, sky.copy(), 160, 120, "sky")
    bare = _clutter(without, sky.copy(), 160, 120, "sky", objects=False)
    assert np.allclose(bare, 200.0, atol=1e-3)
    assert with_objects.random() == without.random()


def _round_case(grey: int, plate_radius: int):
    """A 200 px grey meter: its image, its silhouette (radius 90) and its dial plate."""
    img = np.full((200, 200, 3), grey, np.uint8)
    silhouette = np.zeros((200, 200), np.uint8)
    cv2.circle(silhouette, (100, 100), 90, 255, -1)
    plate = np.zeros((200, 200), np.uint8)
    cv2.circle(plate, (100, 100), plate_radius, 255, -1)
    return img, silhouette, plate


def test_weathering_touches_the_case_only():
    """Dirt, rust and fading land on the bezel and housing: the dial plate and what lies outside the meter stay."""
    from pointer10k.synth.weather import weather_case
    img, silhouette, plate = _round_case(150, 70)
    assert weather_case(np.random.default_rng(0), img, silhouette, plate, p=0.0) is img
    changed = 0
    for seed in range(8):
        out = weather_case(np.random.default_rng(seed), img, silhouette, plate, p=1.0)
        assert (out[plate > 0] == 150).all() and (out[silhouette == 0] == 150).all()
        changed += int((out != 150).any())
    assert changed == 8


def test_conduits_run_straight_along_the_wall_and_boxes_sit_beside_the_meter():
    """On a frontal wall a conduit covers whole rows or whole columns; a box covers a rectangle off the meter."""
    m, frontal = _pose(0.0, roll_max=0.0)
    plane = wall._Plane(frontal, 40.0, 320, 180, 0.08, m.plate_centre, 0.0, (1280, 720))
    runs = boxes = 0
    for seed in range(30):
        rng = np.random.default_rng(seed)
        if rng.random() < 0.5:
            cover, look, colour = wall._conduit(rng, plane, 15.0)
            rows, cols = (cover > 0.99).all(axis=1).any(), (cover > 0.99).all(axis=0).any()
            runs += int(rows or cols)
        else:
            cover, look, colour = wall._box(rng, plane, 15.0)
            boxes += int(cover.max() > 0.99 and cover[90, 160] < 0.01)  # the meter's own centre stays clear
        assert 0 <= cover.min() and cover.max() <= 1 and np.isfinite(look).all() and look.min() >= 0
    assert runs > 3 and boxes > 3


@pytest.mark.parametrize("seed", range(4))
def test_what_stands_out_of_the_wall_is_seen_where_the_camera_sees_it(seed):
    """At each pixel, the point of the plane `height` cm in front of the wall that `raised` names projects back onto
    that pixel through the camera; `lift` takes it back to the wall's point there."""
    m, pose = _pose(45.0, seed)
    depth, cm_per_px, height = 40.0, 0.05, 6.0
    plane = wall._Plane(pose, depth, 640, 360, cm_per_px, m.plate_centre, 0.0)
    rows, cols = np.mgrid[20:340:37, 20:620:53]
    ok = plane.valid[rows, cols] >= 1
    ru, rv = (f[rows, cols][ok] for f in plane.raised(height))
    template = np.c_[ru, rv] / cm_per_px + m.plate_centre
    back = pose.project(template, depth - height / cm_per_px)
    centres = np.c_[2 * cols[ok] + 1, 2 * rows[ok] + 1]
    assert ok.sum() > 50 and np.abs(back - centres).max() < 0.5
    on_wall = plane.lift(np.c_[ru, rv], height)
    assert np.abs(on_wall - np.c_[plane.u[rows, cols][ok], plane.v[rows, cols][ok]]).max() < 1e-3
    assert plane.shrink(0.0) == 1.0 and 0 < plane.shrink(height) < 1


def _weighted_centre(weight: np.ndarray, plane) -> np.ndarray:
    return np.array([(weight * plane.u).sum(), (weight * plane.v).sum()]) / weight.sum()


@pytest.mark.parametrize("seed", range(8))
def test_a_raised_box_shows_its_sides_away_from_the_cameras_foot_and_its_shadow_away_from_the_light(seed):
    """Generator 9's box: its face stands out towards the camera, so perspective pushes it away from the camera's
    foot on the wall and the sides facing the foot show; its shadow falls away from the light."""
    m, pose = _pose(40.0, seed)
    plane = wall._Plane(pose, 40.0, 320, 180, 0.2, m.plate_centre, 0.0, (1280, 720))
    rng = np.random.default_rng(seed)
    a = np.random.default_rng(100 + seed).uniform(-np.pi, np.pi)
    light = (np.cos(a), np.sin(a))
    probe = np.random.default_rng(seed)  # the same draws, to know where the base is
    angle = probe.uniform(-np.pi, np.pi)
    base_centre = np.array([np.cos(angle), np.sin(angle)]) * probe.uniform(1.2, 3.0) * 15.0
    cover, shade, colour, shadow = wall._raised_box(rng, plane, 15.0, light, 0.8)
    assert cover.max() == 1 and 0 <= shadow.min() and shadow.max() <= 1 and np.isfinite(shade).all()
    seen = _weighted_centre(cover, plane) - base_centre
    away = base_centre - plane.foot
    assert seen @ away > 0
    cast = shadow * (1 - cover)
    assert (_weighted_centre(cast, plane) - base_centre) @ np.asarray(light) < 0


@pytest.mark.parametrize("seed", range(8))
def test_a_raised_conduit_casts_its_shadow_beside_it_away_from_the_light(seed):
    m, frontal = _pose(0.0, roll_max=0.0)
    plane = wall._Plane(frontal, 40.0, 320, 180, 0.08, m.plate_centre, 0.0, (1280, 720))
    a = np.random.default_rng(100 + seed).uniform(-np.pi, np.pi)
    light = (np.cos(a), np.sin(a))
    cover, shade, colour, shadow = wall._raised_conduit(np.random.default_rng(seed), plane, 15.0, light, 0.7)
    cast = shadow * (1 - cover)
    assert cover.max() > 0.99 and cast.max() > 0.5
    assert (_weighted_centre(cast, plane) - _weighted_centre(cover, plane)) @ np.asarray(light) < 0
    lit, dim = shade[cover > 0.99].max(), shade[cover > 0.99].min()
    assert lit > 1.5 * dim  # round: a lit side and a dark side


def test_solid_fixtures_are_generator_9s_alone():
    """draw_wall with solid=False is generator 8's wall, to the bit; with solid=True the fixtures change it."""
    m, pose = _pose(30.0)
    differ = 0
    for seed in range(6):
        flat, solid = (np.full((180, 320, 3), 77, np.float32) for _ in range(2))
        wall.draw_wall(np.random.default_rng(seed), flat, m, pose, (640, 360), p=1.0)
        again = np.full((180, 320, 3), 77, np.float32)
        wall.draw_wall(np.random.default_rng(seed), again, m, pose, (640, 360), p=1.0, solid=False)
        wall.draw_wall(np.random.default_rng(seed), solid, m, pose, (640, 360), p=1.0, solid=True)
        assert np.array_equal(flat, again) and np.isfinite(solid).all()
        differ += int(not np.array_equal(flat, solid))
    assert differ == 6


def test_dirt_in_the_groove_darkens_the_case_just_outside_the_plate():
    from pointer10k.synth.weather import weather_case
    img, silhouette, plate = _round_case(200, 80)
    groove = np.zeros((200, 200), np.uint8)
    cv2.circle(groove, (100, 100), 84, 255, -1)
    groove[plate > 0] = 0
    darker = 0
    for seed in range(8):
        plain = weather_case(np.random.default_rng(seed), img, silhouette, plate, p=1.0).astype(float)
        dirty = weather_case(np.random.default_rng(seed), img, silhouette, plate, p=1.0, groove=True).astype(float)
        assert (dirty[plate > 0] == 200).all() and (dirty[silhouette == 0] == 200).all()
        assert (dirty <= plain + 1).all()  # dirt only ever darkens here
        darker += int(dirty[groove > 0].mean() < plain[groove > 0].mean() - 3)
    assert darker >= 6


def test_a_box_stands_at_most_half_way_to_the_camera():
    """A close-up can bring the camera within a box's depth of the wall; the box is then made shallower, and its
    face stays in front of the camera (no perspective through the camera's centre)."""
    m, pose = _pose(0.0, roll_max=0.0)
    plane = wall._Plane(pose, 40.0, 320, 180, 0.002, m.plate_centre, 0.0, (1280, 720))
    camera_cm = plane.cm_per_px * plane.distance
    heights = []
    lift = plane.lift
    plane.lift = lambda points, height: heights.append(height) or lift(points, height)
    for seed in range(10):
        cover, shade, colour, shadow = wall._raised_box(np.random.default_rng(seed), plane, camera_cm, (1.0, 0.0), 0.8)
        assert np.isfinite(shade).all() and 0 <= cover.min() and cover.max() <= 1
    assert camera_cm < 2 * 18 and max(heights) <= 0.5 * camera_cm + 1e-9 and plane.shrink(max(heights)) >= 0.5
    assert np.isclose(max(heights), 0.5 * camera_cm)  # some were made shallower
    assert min(heights) < 0.5 * camera_cm  # the others keep their own depth


def test_the_leaf_tiles_wrap_without_a_seam_and_are_made_once():
    from pointer10k.synth.foliage import leaf_tiles
    tiles = leaf_tiles()
    assert tiles is leaf_tiles() and len(tiles) == 3
    for tile in tiles:
        cover = tile[..., 0].astype(float)
        steps = np.abs(np.diff(cover, axis=0)).mean()
        assert np.abs(cover[0] - cover[-1]).mean() < 1.5 * steps and np.abs(cover[:, 0] - cover[:, -1]).mean() < 1.5 * steps
        assert 0.6 < (cover > 127).mean() < 1.0  # mostly leaves, with gaps


@pytest.mark.parametrize("seed", range(4))
def test_a_canopy_of_leaves_fills_the_layer_with_finite_light(seed):
    from pointer10k.synth.foliage import foliage
    img = foliage(np.random.default_rng(seed), 320, 180)
    assert img.shape == (180, 320, 3) and img.dtype == np.float32 and np.isfinite(img).all()
    assert 0 <= img.min() and img.max() < 400 and img.std() > 5


def test_generator_9s_foliage_replaces_generator_6s_and_keeps_its_draws():
    """A foliage scene with `leaves` makes generator 6's draws (so the rest of the scene stays), paints the leaves
    instead of its noise, and puts no clutter in front of them."""
    from functools import partial

    from pointer10k.synth.foliage import foliage
    from pointer10k.synth.scene import background_layer
    seed = next(s for s in range(200) if background_layer(np.random.default_rng(s), 320, 180)[1] == "foliage")
    plain, leafy = np.random.default_rng(seed), np.random.default_rng(seed)
    old, kind = background_layer(plain, 320, 180)
    new, kind2 = background_layer(leafy, 320, 180, leaves=partial(foliage, np.random.default_rng(0)))
    assert kind == kind2 == "foliage" and plain.random() == leafy.random()
    canopy = foliage(np.random.default_rng(0), 160, 90)
    focus = [canopy] + [cv2.GaussianBlur(canopy, (0, 0), sigma) for sigma in (0.7, 1.5, 3.0, 6.0)]
    assert any(np.allclose(new, seen, atol=1e-3) for seen in focus)  # only depth of field over it
    assert not np.allclose(old, new)


def test_cracked_glass_lies_on_the_plate_only_and_is_thin():
    from pointer10k.synth.weather import crack_glass
    img, silhouette, plate = _round_case(128, 80)
    assert crack_glass(np.random.default_rng(0), img, plate, (100.0, 100.0), 80.0, p=0.0) is img
    for seed in range(6):
        out = crack_glass(np.random.default_rng(seed), img, plate, (100.0, 100.0), 80.0, p=1.0)
        changed = (out != 128).any(axis=2)
        assert changed.any() and not changed[plate == 0].any()
        assert changed.mean() < 0.15  # lines, not a veil
        assert (out > 128).any() and (out < 128).any()  # a bright edge beside a dark one
        assert np.array_equal(out, crack_glass(np.random.default_rng(seed), img, plate, (100.0, 100.0), 80.0, p=1.0))
