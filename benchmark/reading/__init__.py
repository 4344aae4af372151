"""The meter-reading pipeline of the paper's Sec. III-A: templates, box assignment, homography, Eqs. 1–2.

A template is a frontal image of a meter type (or of a checkpoint) with meter boxes and, per dial, its
scale points and their values. Reading one meter: pair its box with a template box (Hungarian on
centre distance), find the template → image homography by keypoint matching inside the two patches,
project the scale points into the image (Eq. 1), cut each pointer's ray with the scale polyline of the
nearest dial and interpolate the value along the crossed segment (Eq. 2; optionally by angle on the
dial's circle, in the template frame). `read_split` runs this on a dataset whose true readings are
known (Pointer-Synth's extras.json) and `reading_metrics` scores it; `python -m benchmark.read` is the CLI.

Points are continuous image coordinates (pixel (i, j) covers [i, i+1) × [j, j+1)); homographies are
3 × 3 float64 matrices acting on such points.

One job a module, each importing only those listed before it:
`coordinates` (Point, Box), `failures` (the failure reasons of readings.csv), `scale` (scales, Eqs. 1–2,
the reading error), `assignment` (image box → template box), `plausibility` (does a homography show a
physical view that fills the box), `ecc` (dense alignment, the matcher's fallback), `homography` (keypoint
matching, `HomographyMatcher`), `fields` (typed JSON fields), `templates` (VIA template projects), `truth`
(Pointer-Synth's extras.json), `pipeline` (reading one capture, `read_meters`), `rectify` (a patch method
run on each meter's frontal view, warped back through its homography) and `evaluation` (the
benchmark on a labelled split: `read_split`, `reading_metrics`, `run_reading`). Their public names are all
importable from this package.
"""

from benchmark.reading.coordinates import Box, Point
from benchmark.reading.failures import (DEGENERATE_HOMOGRAPHY, FAILURES, FEW_KEYPOINTS, FEW_MATCHES, NO_HOMOGRAPHY,
                                        NO_POINTER, NO_TEMPLATE, OUT_OF_RANGE, WRONG_DIAL)
from benchmark.reading.scale import (CIRCLE_TOLERANCE, CLOSED_TOLERANCE, RAY_BACKOFF, Crossing, PointerReading, Scale,
                                     arc_value, beyond_error, eq2_value, first_crossing, fit_circle, nearest_dial,
                                     pointer_ray, project_points, read_pointer, reading_error, scale_crossing)
from benchmark.reading.assignment import assign_boxes, box_centres
from benchmark.reading.plausibility import box_agreement, plausible_homography
from benchmark.reading.ecc import MOTIONS, EccAligner
from benchmark.reading.homography import (DETECTORS, REFINEMENTS, ROBUST_ESTIMATORS, STAGE_AFFINE, STAGE_ECC,
                                          STAGE_EQUALIZED, STAGE_POLISHED, STAGE_SEARCH, STAGE_TRUE, STAGE_WEAK,
                                          HomographyMatcher, HomographyResult, KeypointFit)
from benchmark.reading.templates import (DIAL_ATTRIBUTE, POINT_BOX_TOLERANCE, TEMPLATES_DIR, TYPE_ATTRIBUTE,
                                         VALUE_ATTRIBUTE, Template, TemplateMeter, load_templates)
from benchmark.reading.truth import EXTRAS_FILE, TrueMeter, TruePointer, load_truth
from benchmark.reading.pipeline import (INTERPOLATIONS, Candidate, match_meters, read_candidate, read_matched,
                                        read_meters, template_meters_of)
from benchmark.reading.rectify import matched_candidates, rectified_candidates, rectified_patch_map
from benchmark.reading.evaluation import (COLUMNS, METER_SIZE_EDGES, POINTER_KINDS, READING_THRESHOLDS, VISIBLE_EDGES,
                                          by_meter_size, by_pointer_kind, default_reading_dir, meter_size_frame,
                                          meter_size_labels, metrics_frame, pointer_kind_frame, read_split,
                                          reading_metrics, run_reading, visible_labels)

__all__ = [
    "Point", "Box",
    "OUT_OF_RANGE", "WRONG_DIAL", "NO_POINTER", "NO_TEMPLATE", "FEW_KEYPOINTS", "FEW_MATCHES", "NO_HOMOGRAPHY",
    "DEGENERATE_HOMOGRAPHY", "FAILURES",
    "RAY_BACKOFF", "CLOSED_TOLERANCE", "CIRCLE_TOLERANCE", "first_crossing", "Scale", "project_points", "Crossing",
    "eq2_value", "pointer_ray", "scale_crossing", "reading_error", "beyond_error", "PointerReading", "fit_circle",
    "arc_value", "read_pointer", "nearest_dial",
    "box_centres", "assign_boxes",
    "box_agreement", "plausible_homography",
    "MOTIONS", "EccAligner",
    "STAGE_TRUE", "STAGE_ECC", "STAGE_SEARCH", "STAGE_POLISHED", "STAGE_AFFINE", "STAGE_WEAK", "STAGE_EQUALIZED",
    "HomographyResult", "DETECTORS", "ROBUST_ESTIMATORS",
    "REFINEMENTS", "KeypointFit", "HomographyMatcher",
    "TEMPLATES_DIR", "VALUE_ATTRIBUTE", "DIAL_ATTRIBUTE", "TYPE_ATTRIBUTE", "POINT_BOX_TOLERANCE", "TemplateMeter",
    "Template", "load_templates",
    "EXTRAS_FILE", "TruePointer", "TrueMeter", "load_truth",
    "INTERPOLATIONS", "Candidate", "template_meters_of", "match_meters", "read_candidate", "read_meters",
    "read_matched", "rectified_patch_map", "rectified_candidates", "matched_candidates",
    "READING_THRESHOLDS", "COLUMNS", "read_split", "reading_metrics", "metrics_frame", "default_reading_dir",
    "run_reading", "METER_SIZE_EDGES", "meter_size_labels", "by_meter_size", "meter_size_frame",
    "POINTER_KINDS", "VISIBLE_EDGES", "visible_labels", "by_pointer_kind", "pointer_kind_frame",
]
