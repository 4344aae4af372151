"""`--debug-dir` output: for the first few patches, the binarised image, the skeleton and the lines."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from pointer10k.fileio import OutputExistsError, OutputPathError, atomic_output_dir

from .params import HoughParams
from .pipeline import PatchReading, read_patch

Point = tuple[float, float]
SHIFT = 4  # cv2 drawing with 4 fractional bits, so sub-pixel positions are drawn where they are
DEBUG_FILE = re.compile(r"\d{5,}_(binary_[a-z]+|skeleton_[a-z]+|lines)\.png")  # the names DebugWriter writes


def _cv_point(x: float, y: float) -> tuple[int, int]:
    """Continuous patch coordinates → OpenCV fixed-point pixel-centre coordinates."""
    return int(round((x - 0.5) * (1 << SHIFT))), int(round((y - 0.5) * (1 << SHIFT)))


def draw_reading(patch_bgr: np.ndarray, reading: PatchReading, truth: Sequence[tuple[Point, Point]] = ()) -> np.ndarray:
    """The patch with all Hough segments (yellow), the centre hypotheses (grey; the chosen one cyan), the pointers
    (red, tip green, with scores) and, where given, the true (tip, tail) pairs as magenta arrows."""
    canvas = patch_bgr.copy()
    for tip, tail in truth:
        cv2.arrowedLine(canvas, _cv_point(*tail), _cv_point(*tip), (255, 0, 255), 1, cv2.LINE_AA, SHIFT, 0.08)
    for stage in reading.stages:
        for x0, y0, x1, y1 in stage.segments:
            cv2.line(canvas, _cv_point(x0, y0), _cv_point(x1, y1), (0, 220, 255), 1, cv2.LINE_AA, SHIFT)
    for h in reading.hypotheses:
        colour = (255, 255, 0) if h == reading.centre else (160, 160, 160)
        if h.source != "patch":
            cv2.circle(canvas, _cv_point(h.x, h.y), int(round(h.radius * (1 << SHIFT))), colour, 1,
                       cv2.LINE_AA, SHIFT)
        cv2.drawMarker(canvas, (int(h.x), int(h.y)), colour, cv2.MARKER_CROSS, 9, 1)
    for p in reading.pointers:
        cv2.line(canvas, _cv_point(*p.tail), _cv_point(*p.tip), (0, 0, 255), 2, cv2.LINE_AA, SHIFT)
        cv2.circle(canvas, _cv_point(*p.tip), 3 << SHIFT, (0, 200, 0), -1, cv2.LINE_AA, SHIFT)
        cv2.putText(canvas, f"{p.score:.2f}", (int(p.tip[0]) + 4, int(p.tip[1]) - 4),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 255), 1, cv2.LINE_AA)
    return canvas


def _write_png(path: Path, image: np.ndarray) -> None:
    """Write a PNG atomically (temporary file in the same folder, then rename)."""
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise OSError(f"cannot encode {path}")
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data.tobytes())
    os.replace(tmp, path)


class DebugWriter:
    """Writes `<index>_binary_<polarity>.png`, `<index>_skeleton_<polarity>.png` and `<index>_lines.png`
    for the first `limit` patches into `folder`, which must be new or empty (outputs are never overwritten)."""

    def __init__(self, folder: str | os.PathLike, limit: int = 8):
        self.folder = Path(folder)
        if self.folder.exists() and (not self.folder.is_dir() or any(self.folder.iterdir())):
            raise FileExistsError(f"debug folder {self.folder} exists and is not empty; choose a new one")
        if limit < 0:
            raise ValueError(f"debug_limit must be non-negative, got {limit}")
        self.limit = limit
        self.written = 0

    def write(self, patch_bgr: np.ndarray, reading: PatchReading, truth: Sequence[tuple[Point, Point]] = ()) -> None:
        """Write the images of one patch (and its true pointers, where a diagnostic tool knows them),
        unless `limit` patches have been written already."""
        if self.written >= self.limit:
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        stem = f"{self.written:05d}"
        for stage in reading.stages:
            _write_png(self.folder / f"{stem}_binary_{stage.polarity}.png", stage.binary)
            _write_png(self.folder / f"{stem}_skeleton_{stage.polarity}.png", stage.skeleton)
        _write_png(self.folder / f"{stem}_lines.png", draw_reading(patch_bgr, reading, truth))
        self.written += 1


def check_debug_target(out: str | os.PathLike, force: bool) -> None:
    """`--force` replaces an earlier debug folder, nothing else: a file, or a folder holding anything but the debug
    images (a run's results, the current folder given as `--debug-dir ""` or `.`), is refused even with it."""
    path = Path(out)
    if not str(out).strip():  # a str: Path("") is "."
        raise OutputPathError("--debug-dir: empty path; give a new folder")
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{path}: exists and is not a folder; --debug-dir needs a new folder "
                              "(--force replaces only an earlier debug folder)")
    if force and path.is_dir():
        foreign = sorted(p.name for p in path.iterdir() if not (p.is_file() and DEBUG_FILE.fullmatch(p.name)))
        if foreign:
            raise OutputExistsError(f"{path}: holds {foreign[0]!r}{f' and {len(foreign) - 1} more' if len(foreign) > 1 else ''}, "
                                    "which is not a debug image; --force replaces only an earlier debug folder")


def debug_split(data: str | os.PathLike | None, split: str, out: str | os.PathLike, limit: int = 8,
                size: int = 256, perturb: str | None = None, force: bool = False,
                params: HoughParams | None = None) -> Path:
    """Write the debug images of the first `limit` meter patches of a split (true pointers drawn too)."""
    from benchmark.geometry import Perturbation, apply_affine
    from benchmark.patches import iter_image_patches
    from benchmark.runner import resolve_data
    from pointer10k.groundtruth import load_split

    params = params if params is not None else HoughParams()
    check_debug_target(out, force)
    perturbation = Perturbation.parse(perturb)
    root = resolve_data(data)
    records, image_dir = load_split(root, split)
    meters = {(r.id, m.id): m for r in records for m in r.meters}
    with atomic_output_dir(out, force=force, inputs=[root]) as tmp:
        writer = DebugWriter(tmp, limit)
        for _, patches in iter_image_patches(records, image_dir, size, perturbation):
            for patch in patches:
                if writer.written >= limit:
                    break
                truth = [(tuple(apply_affine(patch.affine, p.tip)), tuple(apply_affine(patch.affine, p.tail)))
                         for p in meters[patch.image_id, patch.meter_id].pointers]
                writer.write(patch.pixels, read_patch(patch.pixels, params), truth)
            if writer.written >= limit:
                break
    return Path(out)
