"""The one global parameter set of the Hough baseline: the same values for every meter.

The paper's point (Sec. II) is that the conventional pipeline needs per-meter tuning; this
baseline deliberately gets none. Lengths are fractions of the patch side S, so the same
parameters hold at any input size; under the patch protocol the meter box spans the central
80% of the patch, so the dial's inscribed circle has radius 0.4·S. The defaults were tuned once, by
hand, on rendered Pointer-Synth patches and the first 300 images of Pointer-Synth val (never test),
with `benchmarks/tune_hough.py`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

POLARITIES = ("auto", "dark", "light", "both")


@dataclass(frozen=True)
class HoughParams:
    """Parameters of binarise → thin → Hough; lengths as fractions of the patch side S."""

    # Local contrast normalisation (CLAHE) before thresholding.
    clahe_clip: float = 2.0
    clahe_tiles: int = 8
    # Which pointers to look for: "dark" on light faces, "light" on dark faces, "auto" picks the
    # minority side of the dial's Otsu split (the face is the majority), "both" runs both.
    polarity: str = "both"
    # Adaptive mean threshold: window side and the offset (grey levels) a pixel must differ by.
    block_frac: float = 0.12
    threshold_offset: float = 10.0
    # Only the disc of this radius about the patch centre is analysed (drops background clutter).
    roi_frac: float = 0.42
    # Clean-up: connected components smaller than this share of S² are noise.
    min_component_frac: float = 0.0005
    # Probabilistic Hough transform on the skeleton: votes, shortest segment, largest gap.
    hough_votes_frac: float = 0.05
    min_line_frac: float = 0.04
    max_gap_frac: float = 0.02
    # Dial circle (rotation centre): radius range, how far its centre may sit from the patch
    # centre, and the HOUGH_GRADIENT_ALT circle "perfectness" (0–1).
    circle_min_frac: float = 0.25
    circle_max_frac: float = 0.5
    circle_centre_tol_frac: float = 0.1
    circle_quality: float = 0.9
    # Hub circles (the spindle cap, anywhere in the analysed disc) are further centre hypotheses.
    hub_min_frac: float = 0.015
    hub_max_frac: float = 0.08
    max_hubs: int = 2
    # A pointer's segment must pass within this radius of the rotation centre (or lie on a line that
    # does and start within `max_start_frac` of it: a cap may hide the pivot) and reach this far.
    centre_radius_frac: float = 0.1
    max_start_frac: float = 0.25
    min_reach_frac: float = 0.08
    # Skeleton pixels within this distance of a line support it; the tip may grow along the
    # binarised pointer by at most this much past the skeleton's end (thinning shortens ends).
    inlier_frac: float = 0.008
    tip_extension_frac: float = 0.03
    # Score terms: the length at which the length term saturates; the contrast (grey levels of the
    # normalised patch, line vs. both sides at this offset) at which the contrast term saturates.
    full_length_frac: float = 0.2
    contrast_offset_frac: float = 0.02
    full_contrast: float = 30.0
    # Lines closer than this in angle (or this close to anti-parallel: a pointer's tail) are one pointer.
    duplicate_angle_deg: float = 7.0
    max_pointers: int = 3
    min_score: float = 0.01

    def __post_init__(self):
        if self.polarity not in POLARITIES:
            raise ValueError(f"HoughParams.polarity: {self.polarity!r} is not one of {', '.join(POLARITIES)}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "polarity":
                continue
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f"HoughParams.{f.name}: expected a number, got {value!r}")
            if f.name == "threshold_offset":
                continue
            if f.name in ("min_score", "max_hubs") and value >= 0:
                continue
            if not value > 0:
                raise ValueError(f"HoughParams.{f.name}: must be positive, got {value!r}")
        for low, high in (("circle_min_frac", "circle_max_frac"), ("hub_min_frac", "hub_max_frac")):
            if getattr(self, low) >= getattr(self, high):
                raise ValueError(f"HoughParams: {low} must be smaller than {high}")
        if not 0 < self.circle_quality <= 1:
            raise ValueError(f"HoughParams.circle_quality: must lie in (0, 1], got {self.circle_quality}")
