"""Reading the meters of one capture: each box's template meter and homography, each pointer on its dial.

`read_meters` is the deployment path of Sec. III-A (no ground truth); `read_candidate` reads one pointer,
by Eq. 2 in the image ("chord") or by angle in the frontal template ("arc").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from benchmark.reading.assignment import assign_boxes
from benchmark.reading.coordinates import Box, Point
from benchmark.reading.failures import NO_TEMPLATE
from benchmark.reading.homography import HomographyMatcher, HomographyResult
from benchmark.reading.scale import PointerReading, project_points, read_pointer
from benchmark.reading.templates import Template, TemplateMeter


INTERPOLATIONS = ("chord", "arc")


@dataclass(frozen=True)
class Candidate:
    """A pointer to read: tip, tail → tip direction, the tail where known, and the method's score."""

    tip: Point
    direction: Point
    tail: Point | None = None
    score: float = 1.0


def template_meters_of(boxes: Sequence[Box], template: Template) -> list[int | None]:
    """For each image meter box, the index of its template meter (None where none is assigned).

    A template with one meter is a model of a meter type and pairs with every meter of that type; a
    template with several (one capture of a checkpoint) is paired box to box by the Hungarian method.
    """
    if len(template.meters) == 1:
        return [0] * len(boxes)
    paired = dict(assign_boxes(boxes, [t.bbox for t in template.meters]))
    return [paired.get(i) for i in range(len(boxes))]


def match_meters(image: np.ndarray, boxes: Sequence[Box], template: Template, matcher: HomographyMatcher,
                 template_image: np.ndarray | None = None) -> list[tuple[TemplateMeter | None, HomographyResult]]:
    """Per meter box of `image`: its template meter and the template → image homography, or why there is none."""
    template_image = template.image() if template_image is None else template_image
    out = []
    for box, k in zip(boxes, template_meters_of(boxes, template)):
        if k is None:
            out.append((None, HomographyResult(None, NO_TEMPLATE)))
        else:
            t_meter = template.meters[k]
            out.append((t_meter, matcher.match(template_image, t_meter.bbox, image, box,
                                               template_key=(template.name, k))))
    return out


def read_candidate(t_meter: TemplateMeter, homography: np.ndarray, candidate: Candidate,
                   interpolation: str = "chord") -> PointerReading:
    """Read one pointer of an image meter with its template meter and template → image homography.

    "chord": Eq. 1 projects the scale points into the image, Eq. 2 reads there (the paper). "arc": the
    pointer goes back through M⁻¹ into the frontal template, where round scales are circles.
    """
    if interpolation == "arc":
        return read_pointer(t_meter.dials, *_to_template(homography, candidate), arc=True)
    dials = [d.project(homography) for d in t_meter.dials]
    return read_pointer(dials, candidate.tip, candidate.direction, candidate.tail)


def read_meters(image: np.ndarray, boxes: Sequence[Box], template: Template,
                candidates: Sequence[Sequence[Candidate]], matcher: HomographyMatcher | None = None,
                interpolation: str = "chord") -> list[tuple[HomographyResult, list[PointerReading]]]:
    """Read the meters of one capture (no ground truth): per box, the homography and one reading per candidate.

    This is the deployment path of Sec. III-A: boxes from a meter detector, `candidates` from a pointer
    detector (in image pixels), `template` labelled once per meter type or checkpoint. Where there is
    no homography the readings list is empty and the result says why.
    """
    matcher = HomographyMatcher() if matcher is None else matcher
    if len(candidates) != len(boxes):
        raise ValueError(f"{len(boxes)} meter boxes but candidates for {len(candidates)}: give one list per box")
    return read_matched(match_meters(image, boxes, template, matcher), candidates, interpolation)


def read_matched(views: Sequence[tuple[TemplateMeter | None, HomographyResult]],
                 candidates: Sequence[Sequence[Candidate]], interpolation: str = "chord"
                 ) -> list[tuple[HomographyResult, list[PointerReading]]]:
    """`read_meters` once the meters are matched: per (template meter, homography), one reading per candidate,
    none where there is no homography."""
    return [(homography, [read_candidate(t_meter, homography.homography, c, interpolation) for c in found]
             if homography.ok else []) for (t_meter, homography), found in zip(views, candidates)]


def _to_template(homography: np.ndarray, candidate: Candidate) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(tip, direction, tail) of an image pointer mapped into the template frame (lines stay lines)."""
    inverse = np.linalg.inv(homography)
    tip = np.asarray(candidate.tip, dtype=np.float64)
    d = np.asarray(candidate.direction, dtype=np.float64)
    behind = tip - d / np.hypot(*d)  # one pixel back along the pointer
    tip_t, behind_t = project_points(inverse, [tip, behind])
    tail_t = None if candidate.tail is None else project_points(inverse, [candidate.tail])[0]
    return tip_t, tip_t - behind_t, tail_t
