"""The ≤1280 px rule: sizes, label scaling that matches the pixels, byte copies, EXIF orientation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from PIL import Image

from pointer10k import resize
from pointer10k.groundtruth import DatasetError, ImageRecord, Meter, Pointer


def _record(width, height):
    pointer = Pointer(id=1, meter_id=1, tip=(1200.5, 400.5), tail=(1400.0, 700.0))
    meter = Meter(id=1, image_id=1, bbox=(1000.0, 300.0, 800.0, 800.0), pointers=(pointer,))
    return ImageRecord(id=1, file_name="x.jpg", width=width, height=height, meters=(meter,))


@pytest.mark.parametrize("size, expected", [
    ((2560, 1440), (1280, 720)),
    ((800, 600), (800, 600)),
    ((1280, 960), (1280, 960)),
    ((1281, 721), (1280, 720)),
    ((4000, 3), (1280, 1)),
])
def test_target_size(size, expected):
    assert resize.target_size(*size) == expected


def test_scale_record_halves_keypoints_and_boxes():
    scaled = resize.scale_record(_record(2560, 1440), 1280, 720)
    (meter,) = scaled.meters
    (pointer,) = meter.pointers
    assert (scaled.width, scaled.height) == (1280, 720)
    assert meter.bbox == (500.0, 150.0, 400.0, 400.0)
    assert pointer.tip == (600.25, 200.25) and pointer.tail == (700.0, 350.0)
    assert resize.scale_record(_record(800, 600), 800, 600) == _record(800, 600)


def test_resized_labels_follow_the_pixels(tmp_path):
    """A bright square centred on a labelled point stays centred on the scaled label."""
    image = np.zeros((1440, 2560, 3), np.uint8)
    x, y = 1201.0, 401.0  # continuous coordinates: the square covers pixels 1191..1210
    image[int(y) - 10:int(y) + 10, int(x) - 10:int(x) + 10] = 255
    src, dst = tmp_path / "wide.png", tmp_path / "out.jpg"
    cv2.imwrite(str(src), image)
    assert resize.export_image(resize.probe(src), dst) == (1280, 720)
    out = cv2.imread(str(dst), cv2.IMREAD_GRAYSCALE).astype(float)
    ys, xs = np.mgrid[0:720, 0:1280]
    mass = out.sum()
    centre = ((xs + 0.5) * out).sum() / mass, ((ys + 0.5) * out).sum() / mass
    assert centre == pytest.approx((x / 2, y / 2), abs=0.1)


def test_small_jpeg_copied_byte_for_byte_and_png_reencoded_at_its_size(tmp_path):
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (600, 800, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "a.jpg"), image)
    cv2.imwrite(str(tmp_path / "b.png"), image)
    assert resize.export_image(resize.probe(tmp_path / "a.jpg"), tmp_path / "a_out.jpg") == (800, 600)
    assert (tmp_path / "a_out.jpg").read_bytes() == (tmp_path / "a.jpg").read_bytes()
    assert resize.export_image(resize.probe(tmp_path / "b.png"), tmp_path / "b_out.jpg") == (800, 600)
    with Image.open(tmp_path / "b_out.jpg") as im:
        assert (im.format, im.size) == ("JPEG", (800, 600))


def test_exif_rotated_jpeg_is_measured_and_written_upright(tmp_path):
    stored = np.zeros((100, 200, 3), np.uint8)  # stored 200 wide × 100 high, left half white
    stored[:, :100] = 255
    exif = Image.Exif()
    exif[0x0112] = 6  # rotate 90° clockwise for display
    Image.fromarray(stored).save(tmp_path / "r.jpg", exif=exif, quality=95)
    info = resize.probe(tmp_path / "r.jpg")
    assert (info.width, info.height, info.orientation) == (100, 200, 6)
    assert resize.needs_reencode(info)
    assert resize.export_image(info, tmp_path / "out.jpg") == (100, 200)
    out = cv2.imread(str(tmp_path / "out.jpg"), cv2.IMREAD_GRAYSCALE)
    assert out.shape == (200, 100)
    assert out[:100].mean() > 200 and out[100:].mean() < 50  # displayed: top half white


def test_missing_and_unreadable_images(tmp_path):
    with pytest.raises(DatasetError, match="image file not found"):
        resize.probe(tmp_path / "nothing.jpg")
    (tmp_path / "junk.jpg").write_bytes(b"this is not an image")
    with pytest.raises(DatasetError, match="junk.jpg: unreadable image"):
        resize.probe(tmp_path / "junk.jpg")


def test_truncated_jpeg_is_unreadable(tmp_path):
    """The header of a truncated JPEG still reads, and OpenCV decodes it grey-padded; check_decodes refuses it."""
    cv2.imwrite(str(tmp_path / "a.jpg"), np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8))
    resize.check_decodes(tmp_path / "a.jpg")
    data = (tmp_path / "a.jpg").read_bytes()
    (tmp_path / "cut.jpg").write_bytes(data[: len(data) // 2])
    assert resize.probe(tmp_path / "cut.jpg").width == 160
    with pytest.raises(DatasetError, match="cut.jpg: unreadable image"):
        resize.check_decodes(tmp_path / "cut.jpg")


def test_a_200_megapixel_photo_is_probed_not_refused_as_a_decompression_bomb(tmp_path):
    ok, data = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))
    data = bytearray(data.tobytes())
    sof = data.index(b"\xff\xc0")  # baseline SOF0: length (2 bytes), precision (1), height (2), width (2)
    data[sof + 5:sof + 9] = (12240).to_bytes(2, "big") + (16320).to_bytes(2, "big")
    path = tmp_path / "phone.jpg"
    path.write_bytes(bytes(data))
    info = resize.probe(path)
    assert (info.width, info.height) == (16320, 12240)


def test_a_format_pillow_reads_but_opencv_does_not_is_refused_at_probe(tmp_path):
    path = tmp_path / "x.tga"
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(path)
    with pytest.raises(DatasetError, match="TGA is not a format OpenCV decodes"):
        resize.probe(path)
