"""Writing labels: the VIA 2 project (meters as rects, pointers as tip → tail polylines), extras.json and templates/."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from .. import fileio
from .dial import render_layers
from .render import ImageLabel
from .types import TEMPLATE_SIZE, DialSpec, MeterType

VIA_VERSION = "2.0.10"
EXTRAS_FORMAT = "pointer-synth-extras"
EXTRAS_VERSION = 1
TEMPLATE_VIA = "via_templates.json"


def _r(x) -> float:
    return round(float(x), 6)


def _pt(p) -> list[float]:
    return [_r(p[0]), _r(p[1])]


def _pts(points: np.ndarray) -> list[list[float]]:
    """`_pt` of each row of an N × 2 array."""
    return [[round(x, 6), round(y, 6)] for x, y in np.asarray(points, float).tolist()]


@lru_cache(maxsize=256)
def _template_scale(dial: DialSpec) -> tuple[tuple[float, ...], np.ndarray, tuple[tuple[float, float], ...]]:
    """A dial's scale points as (rounded values, template points, rounded template points): the same in every image."""
    pts = dial.scale_points()
    xy = np.array([p for _, p in pts], float).reshape(-1, 2)
    return tuple(_r(v) for v, _ in pts), xy, tuple(tuple(q) for q in _pts(xy))


def via_entry(file_name: str, size: int, label: ImageLabel) -> dict:
    """One `_via_img_metadata` entry: meter rects, pointer polylines (first point tip, last point visible tail)."""
    regions = []
    m0 = label.meters[0].meter_type
    for meter in label.meters:
        x, y, w, h = meter.bbox
        regions.append({"shape_attributes": {"name": "rect", "x": _r(x), "y": _r(y), "width": _r(w), "height": _r(h)},
                        "region_attributes": {}})
        for p in meter.pointers:
            if p.tail_visible is None:
                continue
            regions.append({"shape_attributes": {"name": "polyline", "all_points_x": [_r(p.tip[0]), _r(p.tail_visible[0])],
                                                 "all_points_y": [_r(p.tip[1]), _r(p.tail_visible[1])]},
                            "region_attributes": {}})
    return {"filename": file_name, "size": size, "regions": regions,
            "file_attributes": {"meter_type": m0.name, "source": "synthetic", "hard": "true" if m0.hard else "false"}}


def via_project(entries: list[dict], name: str) -> dict:
    """A VIA 2 project file holding `entries`."""
    meta = {f"{e['filename']}{e['size']}": e for e in entries}
    file_attr = {k: {"type": "text", "description": "", "default_value": ""} for k in ("meter_type", "source", "hard")}
    return {
        "_via_settings": {"ui": {"annotation_editor_height": 25, "annotation_editor_fontsize": 0.8,
                                 "leftsidebar_width": 18, "image_grid": {"img_height": 80, "rshape_fill": "none",
                                                                         "rshape_fill_opacity": 0.3,
                                                                         "rshape_stroke": "yellow",
                                                                         "rshape_stroke_width": 2,
                                                                         "show_region_shape": True,
                                                                         "show_image_policy": "all"},
                                 "image": {"region_label": "__via_region_id__", "region_color": "__via_default_region_color__",
                                           "region_label_font": "10px Sans", "on_image_annotation_editor_placement": "NEAR_REGION"}},
                          "core": {"buffer_size": 18, "filepath": {}, "default_filepath": ""},
                          "project": {"name": name}},
        "_via_img_metadata": meta,
        "_via_attributes": {"region": {"value": {"type": "text", "description": "scale value", "default_value": ""},
                                       "dial": {"type": "text", "description": "dial index", "default_value": ""}}
                            if name == "templates" else {}, "file": file_attr},
        "_via_data_format_version": VIA_VERSION,
        "_via_image_id_list": list(meta),
    }


def extras_entry(file_name: str, label: ImageLabel) -> dict:
    """Everything the VIA labels cannot hold: pivots, scale points, readings, true tails, homographies."""
    meters = []
    for k, meter in enumerate(label.meters):
        m = meter.meter_type
        hm = meter.homography
        dials = []
        for di, dial in enumerate(m.dials):
            values, xy, xy_template = _template_scale(dial)
            dials.append({
                "pivot": _pt(_project(hm, [dial.pivot])[0]), "pivot_template": _pt(dial.pivot),
                "pivot_style": dial.pivot_style, "range": [dial.values[0], dial.values[-1]],
                "scale_points": [{"value": v, "xy": q, "xy_template": list(p)}
                                 for v, q, p in zip(values, _pts(_project(hm, xy)), xy_template)],
                "pointers": [{"role": p.spec.role, "style": p.spec.style, "reading": _r(p.reading),
                              "tip": _pt(p.tip), "tail": None if p.tail_visible is None else _pt(p.tail_visible),
                              "tail_true": _pt(p.tail_true), "visible": p.tail_visible is not None}
                             for p in meter.pointers if p.dial_index == di],
            })
        meters.append({"index": k, "meter_type": m.name, "family": m.family, "hard": m.hard,
                       "bbox": [_r(v) for v in meter.bbox], "homography": [[float(v) for v in row] for row in hm],
                       "dials": dials})
    return {"file_name": file_name, "width": label.width, "height": label.height, "jpeg_quality": label.jpeg_quality,
            "meters": meters}


def _project(h, points) -> np.ndarray:
    p = np.asarray(points, float).reshape(-1, 2)
    q = np.c_[p, np.ones(len(p))] @ np.asarray(h).T
    return q[:, :2] / q[:, 2:3]


def template_image(m: MeterType) -> np.ndarray:
    """The frontal template of a type: face and over-layer without pointers, on white outside the meter."""
    face, over, sil = render_layers(m.type_id, m)
    a = over[..., 3:4].astype(np.float32) / 255.0
    img = face.astype(np.float32) * (1 - a) + over[..., :3].astype(np.float32) * a
    s = sil[..., None].astype(np.float32) / 255.0
    return (img * s + 255 * (1 - s)).astype(np.uint8)


def template_jpeg(m: MeterType) -> bytes:
    ok, buf = cv2.imencode(".jpg", template_image(m), [cv2.IMWRITE_JPEG_QUALITY, 95])
    if not ok:
        raise RuntimeError(f"JPEG encoding failed for template {m.name}")
    return buf.tobytes()


def template_entry(m: MeterType, size: int) -> dict:
    """VIA entry of a type's template: the meter rect and every scale point with its `value` (and `dial`)."""
    outline = m.plate_outline()
    x0, y0 = outline.min(axis=0)
    x1, y1 = outline.max(axis=0)
    regions = [{"shape_attributes": {"name": "rect", "x": _r(x0), "y": _r(y0), "width": _r(x1 - x0),
                                     "height": _r(y1 - y0)}, "region_attributes": {}}]
    for di, dial in enumerate(m.dials):
        for v, p in dial.scale_points():
            regions.append({"shape_attributes": {"name": "point", "cx": _r(p[0]), "cy": _r(p[1])},
                            "region_attributes": {"value": f"{v:.6g}", "dial": str(di)}})
    return {"filename": f"{m.name}.jpg", "size": size, "regions": regions,
            "file_attributes": {"meter_type": m.name, "source": "synthetic", "hard": "true" if m.hard else "false"}}


def write_templates(folder: Path, templates: dict[int, tuple[MeterType, bytes]]) -> None:
    """`folder/<type>.jpg` for every type given plus one VIA project of their scale points and meter rects."""
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for type_id in sorted(templates):
        m, data = templates[type_id]
        (folder / f"{m.name}.jpg").write_bytes(data)
        entries.append(template_entry(m, len(data)))
    (folder / TEMPLATE_VIA).write_bytes(fileio.json_bytes(via_project(entries, "templates")))


__all__ = ["via_entry", "via_project", "extras_entry", "write_templates", "template_image", "template_jpeg",
           "template_entry", "TEMPLATE_SIZE"]
