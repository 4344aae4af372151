"""Generators 7 to 10 change pixels only, never labels, and leave the versions before them as they were."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import albumentations
import cv2
import numpy as np
import pytest

from pointer10k.synth import photo, synthesize
from pointer10k.synth.types import GENERATOR_VERSION, GENERATOR_VERSIONS

# What each generator version wrote for a small run when it was recorded (see the file), with the libraries it
# was measured with: another OpenCV or albumentations may round differently.
RECORDED = json.loads((Path(__file__).parent / "fixtures" / "generator_bytes.json").read_text())
LIBRARIES = (RECORDED["libraries"]["opencv"], RECORDED["libraries"]["albumentations"])


def _digests(out) -> dict[str, str]:
    images = hashlib.sha256()
    for f in sorted((out / "images").glob("*.jpg")):
        images.update(f.read_bytes())
    return {"images": images.hexdigest(),
            **{name: hashlib.sha256((out / name).read_bytes()).hexdigest()
               for name in ("via_project.json", "extras.json")}}


@pytest.mark.skipif((cv2.__version__, albumentations.__version__) != LIBRARIES,
                    reason=f"the generators' bytes were recorded with OpenCV {LIBRARIES[0]}, "
                           f"albumentations {LIBRARIES[1]}")
@pytest.mark.parametrize("version", [int(v) for v in RECORDED["versions"]])
def test_each_generator_renders_the_bytes_it_was_recorded_with(tmp_path, version):
    """Versions 6 to 9 as they rendered before the next one existed; version 10 as session 41 released it."""
    out = synthesize(tmp_path / f"v{version}", 4, seed=5, workers=1, progress=False, version=version)
    assert _digests(out) == RECORDED["versions"][str(version)]["sha256"]


@pytest.mark.parametrize("version", [7, 8, 9, 10])
def test_later_versions_are_version_6s_scenes_and_labels_in_other_pixels(tmp_path, version):
    v6 = synthesize(tmp_path / "v6", 12, seed=8, workers=1, progress=False, version=6)
    later = synthesize(tmp_path / f"v{version}", 12, seed=8, workers=1, progress=False, version=version)
    assert GENERATOR_VERSION == 10 and GENERATOR_VERSIONS == (6, 7, 8, 9, 10)
    e6, e_later = (json.loads((d / "extras.json").read_text()) for d in (v6, later))
    assert (e6.pop("generator_version"), e_later.pop("generator_version")) == (6, version)
    assert e6 == e_later  # pivots, scale points, readings, tails, homographies: all the same

    def regions(d):
        via = json.loads((d / "via_project.json").read_text())["_via_img_metadata"]
        return [(e["filename"], e["regions"], e["file_attributes"]) for e in via.values()]

    assert regions(v6) == regions(later)
    changed = [(v6 / "images" / f.name).read_bytes() != f.read_bytes() for f in sorted((later / "images").iterdir())]
    assert all(changed)


def test_an_unknown_generator_version_is_refused_before_any_output(tmp_path):
    with pytest.raises(ValueError, match="renders versions 6, 7, 8, 9, 10"):
        synthesize(tmp_path / "v5", 2, seed=0, version=5)
    assert not (tmp_path / "v5").exists()
    run = subprocess.run([sys.executable, "-m", "pointer10k", "synth", "--out", str(tmp_path / "cli"), "--images", "2",
                          "--generator-version", "5"], capture_output=True, text=True)
    assert run.returncode == 2 and "--generator-version" in run.stderr and not (tmp_path / "cli").exists()


def test_the_default_dataset_stays_generator_6s(monkeypatch, tmp_path):
    """The leaderboard and the docs' tables are scored on pointer-synth-v6: it is still what `benchmark` builds."""
    import pointer10k.synth
    from benchmark import defaults

    asked = {}
    monkeypatch.setenv(defaults.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(pointer10k.synth, "make_synthetic", lambda root, **kw: asked.update(kw))
    defaults.ensure_default_dataset(progress=False)
    assert defaults.DEFAULT_DATASET_NAME == "pointer-synth-v6" and asked["version"] == 6


def _blob(shape=(240, 320), centre=(150.0, 110.0), radius=7.0) -> np.ndarray:
    image = np.full((*shape, 3), 60, np.uint8)
    cv2.circle(image, (int(centre[0] * 16), int(centre[1] * 16)), int(radius * 16), (235, 235, 235), -1,
               cv2.LINE_AA, shift=4)
    return image


def _centroid(image: np.ndarray) -> np.ndarray:
    w = np.clip(image.astype(float).mean(axis=2) - 120, 0, None)
    ys, xs = np.mgrid[0:image.shape[0], 0:image.shape[1]]
    return np.array([(w * xs).sum(), (w * ys).sum()]) / w.sum()


@pytest.mark.parametrize("effect", ["expose", "sharpen"])
def test_exposure_and_sharpening_leave_things_where_they_are(effect):
    """Forced on, each changes pixels but leaves a bright blob's centroid within 0.1 px (symmetric kernels)."""
    image = _blob()
    c0 = _centroid(image)
    for seed in range(30):
        out = getattr(photo, effect)(np.random.default_rng(seed), image, p=1.0)
        assert out.shape == image.shape and out.dtype == np.uint8 and not np.array_equal(out, image)
        assert np.linalg.norm(_centroid(out) - c0) < 0.1, (effect, seed)


def test_a_cast_shadow_is_a_gain_of_the_place_darker_and_bluer_than_the_sunlit_part():
    """The same draw darkens any picture by the same per-pixel factor: light changes, nothing moves."""
    lighter, darker = np.full((200, 300, 3), 200, np.uint8), np.full((200, 300, 3), 100, np.uint8)
    for seed in range(20):
        a = photo.cast_shadow(np.random.default_rng(seed), lighter, p=1.0).astype(float)
        b = photo.cast_shadow(np.random.default_rng(seed), darker, p=1.0).astype(float)
        assert np.abs(a / 200 - b / 100).max() < 0.011  # one grey level of rounding at 100
        dark = a.mean(axis=2) < 185
        assert dark.any() and (a == 200).all(axis=2).any()  # the sunlit part keeps its light
        assert (a[dark][:, 0] >= a[dark][:, 2]).all()  # BGR: shade has more blue than red


@pytest.mark.parametrize("effect", ["age_face", "reflect"])
def test_dial_frame_effects_stay_on_the_plate(effect):
    side = 160
    face = np.full((side, side, 3), 200, np.uint8)
    face[40:120, 78:82] = 20  # a tick
    plate = np.zeros((side, side), np.uint8)
    cv2.circle(plate, (80, 80), 60, 255, -1)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        out = (photo.age_face(rng, face, plate, p=1.0) if effect == "age_face"
               else photo.reflect(rng, face, plate, (80.0, 80.0), 60.0, p=1.0))
        assert (out[plate == 0] == face[plate == 0]).all()
        assert not np.array_equal(out[plate > 0], face[plate > 0])
        if effect == "reflect":  # glass adds light, it never takes it away
            assert (out >= face).all()


def test_wear_leaves_sky_and_foliage_alone_and_marks_man_made_surfaces():
    img = np.full((120, 160, 3), 128.0, np.float32)
    for kind in photo.NATURAL:
        assert np.array_equal(photo.wear(np.random.default_rng(0), img.copy(), kind), img)
    worn = [not np.array_equal(photo.wear(np.random.default_rng(s), img.copy(), "painted"), img) for s in range(20)]
    assert 8 <= sum(worn) < 20  # most surfaces, not all


@pytest.mark.parametrize("version, kind", [(7, "ChromaticAberration"), (9, "LensFringes")])
def test_chromatic_aberration_keeps_the_luminance_in_place_at_a_frames_corner(version, kind):
    """Generator 7's and 9's lens fringes move red and blue by up to about a pixel at a 1280 × 960 corner, not
    the blob."""
    import copy

    from pointer10k.synth.degrade import camera_pipeline
    fringe = copy.deepcopy(camera_pipeline(version).transforms[-1])
    assert type(fringe).__name__ == kind
    fringe.p = 1.0
    image = _blob((960, 1280), (1200.0, 900.0))
    c0 = _centroid(image)
    compose = albumentations.Compose([fringe])
    for seed in range(10):
        compose.set_random_seed(seed)
        out = compose(image=image)["image"]
        assert np.linalg.norm(_centroid(out) - c0) < 0.3


@pytest.mark.parametrize("version", GENERATOR_VERSIONS)
def test_an_image_is_the_same_whatever_was_rendered_before_it(version):
    """Images of one type share cached face layers: none may keep what another image drew on them."""
    from pointer10k.synth.render import choose_type, render_image
    from pointer10k.synth.types import meter_types
    types = meter_types()[:3]
    same = [i for i in range(40) if choose_type(9, i, types) == choose_type(9, 0, types)][:4]
    first = render_image(9, same[-1], types, version=version)[0]
    for i in same[:-1]:
        render_image(9, i, types, version=version)
    assert np.array_equal(render_image(9, same[-1], types, version=version)[0], first)


def test_solid_clutter_keeps_its_shape_and_casts_its_shadow_away_from_the_light():
    layer = np.full((100, 100, 3), 200.0, np.float32)
    surfaces = photo.Surfaces(np.random.default_rng(4))
    surfaces.solid(layer, lambda im, col: cv2.rectangle(im, (40, 40), (60, 60), col, -1), (100, 100, 100), 1.5)
    body = layer[43:58, 43:58]
    assert np.abs(body - 100).max() <= 35.0 + 1e-3  # the object's colour, lit by at most ±35 %
    lx, ly = surfaces.light
    side = (int(round(50 - 16 * lx)), int(round(50 - 16 * ly)))  # just outside the box, away from the light
    front = (int(round(50 + 16 * lx)), int(round(50 + 16 * ly)))
    assert layer[side[1], side[0]].mean() < 195 and layer[front[1], front[0]].mean() > 199.5
    assert (layer[:20] == 200).all() and (layer[81:] == 200).all()  # outside its box nothing is computed


def test_lens_fringes_move_red_and_blue_apart_by_a_magnification_and_leave_green():
    """A white dot near a 1280 × 960 corner: channels 0 and 2 move by about k / 4 of the frame, in opposite
    directions for opposite k, as albumentations' k r² distortion moves them there; channel 1 stays."""
    from pointer10k.synth.degrade import lens_fringes
    image = _blob((960, 1280), (1230.0, 920.0), radius=5.0)
    out = lens_fringes(image, 0.004, -0.004)

    def centre(channel):
        w = np.clip(channel.astype(float) - 120, 0, None)
        ys, xs = np.mgrid[0:channel.shape[0], 0:channel.shape[1]]
        return np.array([(w * xs).sum(), (w * ys).sum()]) / w.sum()

    assert np.array_equal(out[..., 1], image[..., 1])
    c0, c2, c1 = centre(out[..., 0]), centre(out[..., 2]), centre(image[..., 1])
    offset = np.array([1230.0, 920.0]) - [639.5, 479.5]
    # k = ±0.004: each channel is scaled by 1 / (1 ∓ 0.002) about the centre
    assert np.allclose(c0 - c1, offset * (1 / 1.002 - 1), atol=0.05)
    assert np.allclose(c2 - c1, offset * (1 / 0.998 - 1), atol=0.05)
