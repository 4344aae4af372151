"""Image probing and the ≤1280 px rule (DESIGN §4): wider images are scaled to 1280 px, labels with them.

Sizes are those an OpenCV reader sees, i.e. after the EXIF orientation is applied (browsers, and so
VIA, show images the same way). A JPEG that needs neither resizing nor rotation is copied byte for
byte; anything else is decoded, rotated, resized with area interpolation and re-encoded as JPEG.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from .groundtruth import DatasetError, ImageRecord
from .protocol import MAX_IMAGE_WIDTH

JPEG_QUALITY = 95
_JPEG_FORMATS = ("JPEG", "MPO")  # MPO: camera JPEGs with extra embedded frames; the first frame is the image
_EXIF_ORIENTATION = 0x0112
_ROTATED = (5, 6, 7, 8)  # EXIF orientations that swap width and height
# Pillow's names of the formats OpenCV's imdecode also reads (the build decodes with OpenCV).
OPENCV_FORMATS = frozenset({"BMP", "DIB", "JPEG", "MPO", "JPEG2000", "PNG", "WEBP", "AVIF", "PPM", "PFM", "SUN",
                            "TIFF", "GIF"})
# Dataset images are the user's own files, not untrusted uploads: Pillow's decompression-bomb guard
# (an error above 179 MP, so a 200 MP phone photo) is raised to OpenCV's own decoding limit of 2^30 pixels.
OPENCV_MAX_PIXELS = 1 << 30
if Image.MAX_IMAGE_PIXELS is not None and Image.MAX_IMAGE_PIXELS < OPENCV_MAX_PIXELS // 2:
    Image.MAX_IMAGE_PIXELS = OPENCV_MAX_PIXELS // 2  # Pillow warns above this and refuses above twice it


@dataclass(frozen=True)
class ImageInfo:
    path: Path
    width: int  # as displayed (EXIF orientation applied)
    height: int
    format: str
    orientation: int = 1


def probe(path: str | Path) -> ImageInfo:
    """Read an image's header (not its pixels); raise DatasetError if it is missing or not an image."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: image file not found")
    try:
        with Image.open(path) as im:
            width, height = im.size
            fmt = im.format or "?"
            orientation = int(im.getexif().get(_EXIF_ORIENTATION, 1) or 1)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, Image.DecompressionBombError) as e:
        raise DatasetError(f"{path}: unreadable image: {e}") from None
    if fmt not in OPENCV_FORMATS:
        raise DatasetError(f"{path}: unreadable image: {fmt} is not a format OpenCV decodes "
                           f"({', '.join(sorted(OPENCV_FORMATS))})")
    if orientation in _ROTATED:
        width, height = height, width
    return ImageInfo(path=path, width=width, height=height, format=fmt, orientation=orientation)


def check_decodes(path: str | Path) -> None:
    """Decode the whole image so that a truncated or corrupt file is an error, not a grey-padded dataset image.

    The header alone (`probe`) and OpenCV (which only warns) both accept a truncated JPEG. JPEGs are
    decoded at 1/8 scale (Pillow's draft mode), which still reads every byte of the compressed data.
    """
    try:
        with Image.open(path) as im:
            im.draft("RGB", (max(1, im.width // 8), max(1, im.height // 8)))
            im.load()
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as e:
        raise DatasetError(f"{path}: unreadable image: {e}") from None


def target_size(width: int, height: int, max_width: int = MAX_IMAGE_WIDTH) -> tuple[int, int]:
    """Output size: width capped at `max_width` with the aspect kept; smaller images unchanged."""
    if width <= max_width:
        return width, height
    return max_width, max(1, int(math.floor(height * max_width / width + 0.5)))


def scale_record(record: ImageRecord, width: int, height: int) -> ImageRecord:
    """`record` with its size set to `width` × `height` and every box and point scaled with the pixels.

    In continuous coordinates a resize from W to W' maps x to x·W'/W exactly (OpenCV's resize samples
    pixel centres consistently with it), per axis.
    """
    sx, sy = width / record.width, height / record.height
    if sx == 1.0 and sy == 1.0:
        return record
    meters = tuple(
        replace(m, bbox=(m.bbox[0] * sx, m.bbox[1] * sy, m.bbox[2] * sx, m.bbox[3] * sy),
                pointers=tuple(replace(p, tip=(p.tip[0] * sx, p.tip[1] * sy), tail=(p.tail[0] * sx, p.tail[1] * sy))
                               for p in m.pointers))
        for m in record.meters
    )
    return replace(record, width=width, height=height, meters=meters)


def needs_reencode(info: ImageInfo, max_width: int = MAX_IMAGE_WIDTH) -> bool:
    return info.format not in _JPEG_FORMATS or info.orientation != 1 or info.width > max_width


def export_image(info: ImageInfo, dst: str | Path, max_width: int = MAX_IMAGE_WIDTH) -> tuple[int, int]:
    """Write the image as a ≤`max_width` px JPEG at `dst` (copy when possible); return its size."""
    dst = Path(dst)
    if not needs_reencode(info, max_width):
        shutil.copyfile(info.path, dst)
        return info.width, info.height
    data = np.fromfile(info.path, dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_COLOR)  # applies the EXIF orientation, as probe() assumed
    if image is None:
        raise DatasetError(f"{info.path}: unreadable image: OpenCV could not decode it")
    if (image.shape[1], image.shape[0]) != (info.width, info.height):
        raise DatasetError(f"{info.path}: decoded size {image.shape[1]}x{image.shape[0]} differs from the header's "
                           f"{info.width}x{info.height}")
    width, height = target_size(info.width, info.height, max_width)
    if (width, height) != (info.width, info.height):
        image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
    ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise DatasetError(f"{info.path}: JPEG encoding failed")
    dst.write_bytes(encoded.tobytes())
    return width, height
