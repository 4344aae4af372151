"""`python -m benchmark.read_image PHOTO --templates T`: read the meters of one photograph, with no ground truth.

The reading benchmark (`benchmark.read`) scores a labelled split; this is the deployment path of
Sec. III-A on a single capture: a pointer method finds the pointers in each meter box, the keypoint
homography maps the meter's template into the photo, and Eq. 2 reads each pointer on its dial. The
meter boxes are given (`--box`, as a meter detector would give them), or the whole photo is one meter
(a close-up). It prints one line per pointer, and can write the readings as JSON and the photo with the
projected scales, pointers and values drawn.
"""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from pointer10k import fileio
from pointer10k.groundtruth import DatasetError, ImageRecord, Meter
from pointer10k.resize import check_decodes

from .method import ImageMethod, PatchMethod, add_method_option_argument, load_method, parse_method_options
from .reading.coordinates import Box
from .reading.evaluation import prediction_candidates
from .reading.homography import STAGE_SEARCH, STAGE_WEAK, HomographyMatcher, HomographyResult
from .reading.pipeline import Candidate, match_meters, read_matched, read_meters, template_meters_of
from .reading.rectify import (
    add_rectify_arguments, check_plain_view, check_rectify_arguments, frontal_patch_scale, matched_candidates,
)
from .reading.scale import PointerReading
from .reading.templates import Template, load_templates

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MeterReading:
    """One meter of the photo: its box, template meter, homography (or why none) and its pointers' readings."""

    box: Box
    template_meter: int | None
    homography: HomographyResult
    pointers: tuple[tuple[Candidate, PointerReading], ...]


def choose_template(templates: dict[str, Template], name: str | None, source: Path) -> Template:
    """The template named `name`, or the only one there is; ValueError naming the choices otherwise."""
    if name is not None:
        if name not in templates:
            raise ValueError(f"{source}: no template {name!r} (there are: {', '.join(sorted(templates)) or 'none'})")
        return templates[name]
    if len(templates) != 1:
        raise ValueError(f"{source}: {len(templates)} templates ({', '.join(sorted(templates))}); "
                         "name one with --template")
    return next(iter(templates.values()))


def read_photo(image: np.ndarray, template: Template, boxes: Sequence[Box], method: ImageMethod | PatchMethod,
               pointers: int | None = None, matcher: HomographyMatcher | None = None,
               rectify: bool = False, rectify_scale: float | Sequence[float] | None = None,
               plain_view: bool = False) -> list[MeterReading]:
    """Read every meter box of `image`: the method's `pointers` best-scored pointers per meter (default one
    per dial of its template meter), each read on its nearest dial through the keypoint homography.

    `rectify`: the method (a PatchMethod) looks at each matched meter's frontal view instead of its patch
    (`benchmark.reading.rectify`), a patch of `rectify_scale` × the template box, or patches of several sides
    pooled (None: the method's own); `plain_view` pools each meter's own patch of the photo in."""
    from .runner import predict_image

    if rectify and not isinstance(method, PatchMethod):
        raise ValueError(f"--rectify needs a patch method (such as vdn); {method.name} reads whole images")
    check_plain_view(plain_view, rectify)
    matcher = matcher or HomographyMatcher()
    t_meters = template_meters_of(boxes, template)
    if rectify:
        rectify_scale = frontal_patch_scale(method, rectify_scale)  # a bad side fails before the matching
        views = match_meters(image, boxes, template, matcher)
        frontal = matched_candidates(method, image, dict(enumerate(views)), rectify_scale,
                                     dict(enumerate(boxes)) if plain_view else None)
        found = {(0, k): f for k, f in frontal.items()}
    else:
        record = ImageRecord(0, "photo", image.shape[1], image.shape[0],
                             tuple(Meter(k, 0, tuple(map(float, b))) for k, b in enumerate(boxes)))
        found = prediction_candidates(predict_image(method, image, record), [record])
    chosen = []
    for k, t in enumerate(t_meters):
        keep = pointers if pointers is not None else (len(template.meters[t].dials) if t is not None else 0)
        chosen.append(sorted(found.get((0, k), []), key=lambda c: -c.score)[:keep])
    results = read_matched(views, chosen) if rectify else read_meters(image, boxes, template, chosen, matcher)
    return [MeterReading(tuple(box), t, result, tuple(zip(c, readings)))
            for box, t, c, (result, readings) in zip(boxes, t_meters, chosen, results)]


def readings_json(readings: Sequence[MeterReading], template: Template, photo: Path) -> dict:
    """The readings as JSON: per meter its box and homography stage (or failure), per pointer tip, direction,
    score, dial and value (null with `beyond` where the ray misses the scale)."""
    meters = []
    for k, m in enumerate(readings):
        t = None if m.template_meter is None else template.meters[m.template_meter]
        meters.append({
            "meter": k, "box": list(m.box), "template_meter": m.template_meter,
            "homography": None if not m.homography.ok else np.asarray(m.homography.homography).tolist(),
            "homography_stage": m.homography.stage, "failure": m.homography.reason,
            "pointers": [{"tip": list(c.tip), "direction": list(c.direction), "score": c.score, "dial": r.dial,
                          "dial_name": t.dials[r.dial].name if t is not None else "", "value": r.value,
                          "beyond": r.beyond} for c, r in m.pointers]})
    return {"image": str(photo), "template": template.name, "meters": meters}


def draw_readings(image: np.ndarray, readings: Sequence[MeterReading], template: Template) -> np.ndarray:
    """The photo with each meter's box, its projected scale points (Eq. 1), its pointers and their values."""
    out = image.copy()
    thick = max(1, round(max(image.shape[:2]) / 600))
    for m in readings:
        x, y, w, h = m.box
        ok = m.homography.ok
        cv2.rectangle(out, (int(x), int(y)), (int(x + w), int(y + h)), (0, 200, 0) if ok else (0, 0, 255), thick)
        if not ok:
            _label(out, f"no homography: {m.homography.reason}", (x, y - 4), (0, 0, 255), thick)
            continue
        for dial in template.meters[m.template_meter].dials:
            points = dial.project(m.homography.homography).points
            cv2.polylines(out, [np.round(points).astype(np.int32)], False, (255, 200, 0), thick, cv2.LINE_AA)
            for p in points:
                cv2.circle(out, (int(round(p[0])), int(round(p[1]))), 2 * thick, (255, 200, 0), -1, cv2.LINE_AA)
        for c, r in m.pointers:
            tip = np.asarray(c.tip, float)
            d = np.asarray(c.direction, float) / max(np.hypot(*c.direction), 1e-9)
            back = tip - d * 0.3 * max(w, h)
            cv2.line(out, tuple(np.round(back).astype(int)), tuple(np.round(tip).astype(int)), (0, 0, 255), thick,
                     cv2.LINE_AA)
            cv2.circle(out, tuple(np.round(tip).astype(int)), 3 * thick, (0, 0, 255), -1, cv2.LINE_AA)
            text = f"{r.value:.4g}" if r.value is not None else (f"{r.beyond} scale" if r.beyond else "off scale")
            _label(out, text, (tip[0] + 4 * thick, tip[1]), (0, 0, 255), thick)
    return out


def _label(image: np.ndarray, text: str, at, colour, thick: int) -> None:
    """`text` at `at` in `colour` on a white halo, legible on any dial."""
    org = (int(at[0]), int(max(12 * thick, at[1])))
    cv2.putText(image, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * thick, (255, 255, 255), 3 * thick, cv2.LINE_AA)
    cv2.putText(image, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * thick, colour, thick, cv2.LINE_AA)


def parse_box(text: str) -> Box:
    """`X,Y,W,H` in pixels, as a meter detector gives a box; ArgumentTypeError otherwise."""
    try:
        box = tuple(float(v) for v in text.split(","))
    except ValueError:
        box = ()
    if len(box) != 4 or not all(np.isfinite(box)) or box[2] <= 0 or box[3] <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected X,Y,W,H in pixels with W, H > 0")
    return box


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m benchmark.read_image",
        description="Read the meters of one photograph (no ground truth): pointers from a method, the template → "
                    "photo homography by keypoint matching, Eq. 2 on each pointer's dial.")
    parser.add_argument("image", type=Path, help="the photograph (any format OpenCV reads)")
    parser.add_argument("--templates", type=Path, required=True,
                        help="a VIA 2/3 template project, or a folder of them (reading.md: how to label one)")
    parser.add_argument("--template", help="the template's name (its meter_type), where there are several")
    parser.add_argument("--box", type=parse_box, action="append", metavar="X,Y,W,H",
                        help="a meter's dial-plate box, repeatable (default: the whole photo is one meter); "
                             "write one that starts with a minus as --box=-5,10,200,200")
    parser.add_argument("--pointers", type=int, help="pointers to read per meter (default: one per dial)")
    parser.add_argument("--method", default="vdn",
                        help="vdn, vdn-tta, vdn-ensemble, hough, or package.module:ClassName")
    parser.add_argument("--rectify", action="store_true",
                        help="run the method on each matched meter's frontal view, warped back through its "
                             "homography, instead of on its patch (patch methods such as vdn)")
    add_rectify_arguments(parser)
    parser.add_argument("--checkpoint", type=Path, help="model weights for methods that take them (vdn)")
    add_method_option_argument(parser)
    parser.add_argument("--device", help="cpu or cuda (methods that use torch)")
    parser.add_argument("--json", type=Path, help="also write the readings here as JSON")
    parser.add_argument("--draw", type=Path, help="also write the photo with scales, pointers and values (PNG)")
    parser.add_argument("--force", action="store_true", help="replace existing --json / --draw files")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    check_rectify_arguments(parser, args)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    inputs = [args.image, args.templates, *([args.checkpoint] if args.checkpoint is not None else [])]
    try:
        _check_outputs(args, inputs)  # before the work, not after it
        image = cv2.imread(str(args.image), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError(f"{args.image}: file missing or not a readable image")
        check_decodes(args.image)  # a truncated JPEG, which OpenCV pads grey with a warning that names no file
        template = choose_template(load_templates(args.templates), args.template, args.templates)
        boxes = args.box or [(0.0, 0.0, float(image.shape[1]), float(image.shape[0]))]
        if len(template.meters) > 1 and len(boxes) != len(template.meters):
            log.warning("template %r has %d meters and the photo %d boxes: boxes pair with template meters by "
                        "centre distance, as for captures from the template's own checkpoint",
                        template.name, len(template.meters), len(boxes))
        method = load_method(args.method, parse_method_options(args.method_option), checkpoint=args.checkpoint,
                             device=args.device)
        readings = read_photo(image, template, boxes, method, args.pointers, rectify=args.rectify,
                              rectify_scale=args.rectify_scale, plain_view=args.plain_view)
    except (DatasetError, ValueError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(readings_text(readings, template), end="")  # before the files: a failed write loses no reading
    try:
        if args.json is not None:
            fileio.atomic_write_json(args.json, readings_json(readings, template, args.image), indent=1,
                                     force=args.force, inputs=inputs)
        if args.draw is not None:
            ok, png = cv2.imencode(".png", draw_readings(image, readings, template))
            if not ok:
                raise ValueError(f"{args.draw}: OpenCV could not encode the drawing as PNG")
            fileio.atomic_write_bytes(args.draw, png.tobytes(), force=args.force, inputs=inputs)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


def _check_outputs(args: argparse.Namespace, inputs: Sequence[Path]) -> None:
    """--pointers ≥ 1, and --json / --draw: two different files, neither an input, none replaced without --force."""
    if args.pointers is not None and args.pointers < 1:
        raise ValueError(f"--pointers must be ≥ 1, got {args.pointers}")
    if args.json is not None and args.draw is not None and args.json.resolve() == args.draw.resolve():
        raise ValueError(f"--json and --draw both name {args.json}: give two files")
    for path in (args.json, args.draw):
        if path is not None:
            fileio.check_output_path(path, args.force, inputs=inputs)


# The rotation search and a weak model give a view wherever something in the box correlates with the template,
# even a meter of another type (docs/sections/reading.md); a reader of one photo is told so.
UNSURE_VIEW = "no keypoint model was sure: check that the drawn scale sits on the meter's"


def _unsure(stage: str | None) -> bool:
    return bool(stage) and (stage == STAGE_SEARCH or stage.endswith(STAGE_WEAK))


def readings_text(readings: Sequence[MeterReading], template: Template) -> str:
    """One line per meter (its box, and its homography stage or why there is none) and per pointer read."""
    lines = []
    for k, m in enumerate(readings):
        box = ", ".join(f"{v:.0f}" for v in m.box)
        if not m.homography.ok:
            lines.append(f"meter {k} [{box}]: no reading ({m.homography.reason})")
            continue
        lines.append(f"meter {k} [{box}]: template {template.name!r}, homography {m.homography.stage}"
                     + (f" ({UNSURE_VIEW})" if _unsure(m.homography.stage) else ""))
        if not m.pointers:
            lines.append("  no pointer found")
        for j, (c, r) in enumerate(m.pointers):
            dial = template.meters[m.template_meter].dials[r.dial].name or str(r.dial)
            value = f"{r.value:.6g}" if r.value is not None else (f"{r.beyond} the scale" if r.beyond else "off scale")
            lines.append(f"  pointer {j}: {value} on dial {dial} (score {c.score:.2f}, tip {c.tip[0]:.1f}, "
                         f"{c.tip[1]:.1f})")
    return "".join(line + "\n" for line in lines)


if __name__ == "__main__":
    with fileio.sigterm_as_interrupt():
        raise SystemExit(main())
