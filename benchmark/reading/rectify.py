"""Pointers found on each meter's frontal view: the image warped back into its template's frame, then detected.

A patch method sees a tilted meter foreshortened. Once the template → image homography H of a meter
is known, its patch can be cut in the template's frame instead: the image → patch map is the patch
protocol's affine of the template's meter box composed with H⁻¹, applied in one warp (one
interpolation, any template size). The method reads that frontal patch, and its tips and directions
go back into the image through the inverse map, where the reading goes on as before.

The side of the frontal patch is the method's `frontal_patch_scale` × the template box, unless the
caller gives one. It may be several sides: the method then reads a frontal patch of each, and their
pointers are pooled (`benchmark.reading.pooling`). A patch method's default is the patch protocol's
1.25. The VDN's was 1.1 from session 28 (chosen on Pointer-Synth val: 90.89 % of the pointers within ±5 %
of span, against 90.08 % at 1.25, 90.77 % at 1.15 and 89.50 % at 1.0: the dial fills more of the patch and
the tips are placed more finely, while at 1.0 the tips near a small meter's edge suffer), and is 1.0, 1.1
and 1.25 pooled since session 33 (val with matched homographies: 93.93 % against 93.35 % within ±5 %,
72.09 against 67.28 % within ±1 %). The Hough baseline keeps 1.25: its fixed fractions of the patch
(`baselines/hough/params.py`) assume it.

The plain view (`--plain-view`, off by default): the meter's own patch of the image, cut by the patch
protocol from its box, read in the same call and pooled with the frontal patches, for one more patch per
meter. Where the matched homography is a little off, the frontal patches are a little distorted and the
plain patch is not: on Pointer-Synth val with matched homographies it raised `vdn-ensemble`'s share
within ±5 % of span from 94.66 to 95.00 %, but on test it moved the shares of `vdn`, `vdn-ensemble` and
its flip TTA by −0.26, +0.13 and −0.06 points (docs/sections/reading.md, "v6, session 35").
"""

from __future__ import annotations

import argparse
import logging
from typing import Hashable, Mapping, Sequence, TypeVar

import numpy as np

from benchmark.geometry import affine_as_3x3, patch_affine, warp_patch, warp_patch_homography
from benchmark.method import PatchMethod
from benchmark.reading.coordinates import Box
from benchmark.reading.homography import HomographyResult
from benchmark.reading.pipeline import Candidate
from benchmark.reading.pooling import pool_views
from benchmark.reading.templates import TemplateMeter
from benchmark.reading.scale import project_points
from benchmark.runner import checked_answers
from pointer10k.argtypes import positive_float
from pointer10k.protocol import PATCH_SCALE

log = logging.getLogger(__name__)

K = TypeVar("K", bound=Hashable)


def _checked_side(value) -> float:
    """`value` as one frontal patch side (a finite number > 0), else ValueError."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) or \
            not (np.isfinite(value) and value > 0):
        raise ValueError(f"the rectified patch scale (--rectify-scale) must be a finite number > 0, got {value!r}")
    return float(value)


def checked_patch_scale(value) -> float | tuple[float, ...]:
    """`value` as a frontal patch scale: one side (a finite number > 0), or several as a tuple of distinct
    sides; else ValueError. A one-side list is that side."""
    if isinstance(value, (list, tuple)):
        sides = tuple(_checked_side(v) for v in value)
        if not sides or len(set(sides)) != len(sides):
            raise ValueError(f"the rectified patch scales (--rectify-scale) must be one or more distinct sides, "
                             f"got {list(value)!r}")
        return sides[0] if len(sides) == 1 else sides
    return _checked_side(value)


def patch_sides(patch_scale: float | Sequence[float]) -> tuple[float, ...]:
    """The sides of a checked frontal patch scale, one or several."""
    return tuple(patch_scale) if isinstance(patch_scale, tuple) else (patch_scale,)


def scale_label(patch_scale: float | Sequence[float]) -> str:
    """A frontal patch scale as the CLIs print it: `1.1`, or `1 + 1.1 + 1.25` for several sides pooled."""
    return " + ".join(f"{side:g}" for side in patch_sides(checked_patch_scale(patch_scale)))


def frontal_patch_scale(method: PatchMethod, patch_scale: float | Sequence[float] | None = None
                        ) -> float | tuple[float, ...]:
    """The frontal patch's side or sides for `method` (× the template box): `patch_scale` where given, else the
    method's own `frontal_patch_scale` (the protocol's 1.25 for a method that does not say)."""
    return checked_patch_scale(method.frontal_patch_scale if patch_scale is None else patch_scale)


def add_rectify_arguments(parser: argparse.ArgumentParser) -> None:
    """The `--rectify-scale F` and `--plain-view` flags of the CLIs that take `--rectify` (benchmark.read,
    benchmark.read_image)."""
    parser.add_argument("--rectify-scale", type=positive_float, nargs="+", metavar="F",
                        help="with --rectify: the frontal patch's side as a multiple of the template box's longer "
                             "side; several sides read a patch of each and pool their pointers (default: the "
                             "method's own, 1 1.1 1.25 for vdn, chosen on val; the patch protocol's 1.25 for "
                             "hough and plugins that do not say)")
    parser.add_argument("--plain-view", action="store_true",
                        help="with --rectify: also read each meter's own patch of the image (the patch protocol's "
                             "cut of its box) and pool its pointers with the frontal views' (one more patch per "
                             "meter)")


def check_rectify_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """A parser error (exit 2) where `--rectify-scale` or `--plain-view` is given without `--rectify`, which
    they would not change, or `--rectify-scale` is not a valid frontal patch scale (`checked_patch_scale`: a
    side given twice)."""
    for flag, given in (("--rectify-scale", args.rectify_scale is not None), ("--plain-view", args.plain_view)):
        if given and not args.rectify:
            parser.error(f"{flag} changes the frontal views of --rectify: give --rectify too")
    if args.rectify_scale is None:
        return
    try:
        checked_patch_scale(args.rectify_scale)
    except ValueError as e:
        parser.error(str(e))


def check_plain_view(plain_view: bool, rectify: bool) -> None:
    """The API's refusal of the plain view without `rectify`: it is pooled with the frontal views."""
    if plain_view and not rectify:
        raise ValueError("the plain view (--plain-view) is pooled with the frontal views: give --rectify too")


def rectified_patch_map(homography: np.ndarray, template_box: Box, size: int,
                        patch_scale: float = PATCH_SCALE) -> np.ndarray:
    """3 × 3 map from the image to the `size`² frontal patch: H⁻¹, then the affine that puts the square of side
    `patch_scale` × the template box's longer side, centred on the box, onto the patch."""
    scale = PATCH_SCALE / _checked_side(patch_scale)
    affine = affine_as_3x3(patch_affine(template_box, size, scale=scale))
    return affine @ np.linalg.inv(np.asarray(homography, dtype=np.float64))


def _front_side(back: np.ndarray, points: np.ndarray, size: int) -> np.ndarray:
    """Which patch points (N × 2) lie on the camera's side of the horizon: where the patch → image map
    `back` has the sign of w it has at the patch centre. A steep view's patch can reach past the horizon,
    where no image point lies (OpenCV would warp a mirror image there)."""
    w = points @ back[2, :2] + back[2, 2]
    return np.sign(w) == np.sign(back[2] @ (size / 2.0, size / 2.0, 1.0))


def _frontal_patch(image: np.ndarray, patch_map: np.ndarray, size: int) -> np.ndarray:
    """The frontal patch, black past the horizon as it is outside the image."""
    patch = warp_patch_homography(image, patch_map, size)
    centres = np.stack(np.meshgrid(np.arange(size), np.arange(size)), axis=-1).reshape(-1, 2) + 0.5
    patch[~_front_side(np.linalg.inv(patch_map), centres, size).reshape(size, size)] = 0
    return patch


def rectified_candidates(method: PatchMethod, image: np.ndarray, views: Sequence[tuple[np.ndarray, Box]],
                         patch_scale: float | Sequence[float] | None = None,
                         image_boxes: Sequence[Box] | None = None) -> list[list[Candidate]]:
    """For each (template → image homography, template meter box), the method's pointers on the frontal
    patch (of side `patch_scale` × the template box, the method's own where None), in image pixels; one call
    of the method for all the views of an image. With several sides, each view's pointers on its patches
    of every side are pooled (`pool_views`). `image_boxes`, where given (one meter box in the image per
    view), adds the plain view: each meter's own patch of the image by the patch protocol, read in the same
    call and pooled with its frontal patches. A pointer found past the horizon of a steep view (no image
    point lies there) is left out."""
    if not views:
        return []
    if image_boxes is not None and len(image_boxes) != len(views):
        raise ValueError(f"{len(image_boxes)} image boxes for {len(views)} views: give one per view")
    size = method.input_size
    sides = patch_sides(frontal_patch_scale(method, patch_scale))
    maps = [rectified_patch_map(h, box, size, side) for h, box in views for side in sides]
    patches = [_frontal_patch(image, m, size) for m in maps]
    if image_boxes is not None:
        plain = [patch_affine(box, size) for box in image_boxes]
        patches += [warp_patch(image, a, size) for a in plain]
        maps += [affine_as_3x3(a) for a in plain]
    answers = method.predict_patches(np.ascontiguousarray(np.stack(patches), dtype=np.uint8))
    answers = checked_answers(method, answers, len(maps))
    found = [_image_candidates(method, m, estimates, size) for m, estimates in zip(maps, answers)]
    n = len(sides)
    frontal, own = found[:len(views) * n], found[len(views) * n:]  # `own`: the plain views, if any
    per_view = [frontal[i * n:(i + 1) * n] + own[i:i + 1] for i in range(len(views))]
    if len(per_view[0]) == 1:
        return [lists[0] for lists in per_view]
    return [pool_views(lists, _image_size(h, box)) for (h, box), lists in zip(views, per_view)]


def _image_candidates(method: PatchMethod, patch_map: np.ndarray, estimates, size: int) -> list[Candidate]:
    """A frontal patch's pointers (patch pixels) as candidates in image pixels, through the inverse map."""
    back = np.linalg.inv(patch_map)
    found = []
    for e in estimates:
        tip = np.asarray(e.tip, dtype=np.float64)
        d = np.asarray(e.direction, dtype=np.float64)
        norm = float(np.hypot(*d))
        if not (norm > 0 and np.isfinite([*tip, norm, e.score]).all()):
            log.warning("method %s: a pointer without a usable tip, direction or score is ignored", method.name)
            continue
        ends = np.array([tip, tip - d / norm])
        if not _front_side(back, ends, size).all():
            continue  # past the horizon: found in the blacked-out part of the patch
        tip_image, behind = project_points(back, ends)  # lines stay lines
        found.append(Candidate((float(tip_image[0]), float(tip_image[1])),
                               (float(tip_image[0] - behind[0]), float(tip_image[1] - behind[1])),
                               None, float(e.score)))
    return found


def _image_size(homography: np.ndarray, template_box: Box) -> float:
    """The meter's size in the image: the longer side of the bounding box of its template box mapped by H (a
    view the matcher accepts keeps the box on the camera's side, `plausibility`)."""
    x, y, w, h = template_box
    corners = project_points(np.asarray(homography, dtype=np.float64),
                             np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], dtype=np.float64))
    return float(np.ptp(corners, axis=0).max())


def matched_candidates(method: PatchMethod, image: np.ndarray,
                       views: Mapping[K, tuple[TemplateMeter | None, HomographyResult]],
                       patch_scale: float | Sequence[float] | None = None,
                       image_boxes: Mapping[K, Box] | None = None) -> dict[K, list[Candidate]]:
    """The method's pointers on the frontal views of those `views` (template meter, homography) that matched,
    under the same keys; the others are not detected. `image_boxes` (the meters' boxes in the image, by the
    same keys) adds the plain view to each (`rectified_candidates`)."""
    keys = [k for k, (t_meter, homography) in views.items() if t_meter is not None and homography.ok]
    found = rectified_candidates(method, image, [(views[k][1].homography, views[k][0].bbox) for k in keys],
                                 patch_scale, None if image_boxes is None else [image_boxes[k] for k in keys])
    return dict(zip(keys, found))
