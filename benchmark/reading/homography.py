"""Template → image homography of one meter by keypoint matching (Sec. III-A), ECC where keypoints fail.

`HomographyMatcher.match` gives a `HomographyResult`: the homography in full-image coordinates and the
stage that produced it (the `homography_stage` column of readings.csv), or the reason there is none.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Sequence

import cv2
import numpy as np

from benchmark.geometry import affine_as_3x3, apply_affine, patch_affine, warp_patch
from benchmark.reading.coordinates import Box
from benchmark.reading.ecc import EccAligner, _native_cut
from benchmark.reading.failures import DEGENERATE_HOMOGRAPHY, FEW_KEYPOINTS, FEW_MATCHES, NO_HOMOGRAPHY
from benchmark.reading.plausibility import box_agreement, plausible_homography
from pointer10k.protocol import PATCH_SCALE


# Which stage produced a homography (the `homography_stage` column of readings.csv).
STAGE_TRUE = "oracle"  # the true homography (--oracle-homography)
STAGE_ECC = "ecc"      # dense intensity alignment (EccAligner), where keypoints failed
STAGE_SEARCH = "search"  # the best box start on a fine rotation grid (EccAligner.search), where all else failed
STAGE_POLISHED = "+ecc"  # suffix: a keypoint homography polished by ECC
STAGE_AFFINE = "-affine"  # suffix: an affine model fitted to a detector's matches (no homography was sure)
STAGE_WEAK = "-weak"  # suffix: a homography that fills the box less well than a sure one (no better model)
STAGE_EQUALIZED = "-eq"  # suffix of a detector: its keypoints of contrast-equalised patches (CLAHE)


@dataclass(frozen=True)
class HomographyResult:
    """A template → image homography in full-image coordinates, or the reason there is none.

    `stage` says what produced it: a keypoint detector ("sift", "orb"; "sift-eq" on contrast-equalised
    patches; "sift-affine" for its affine model, "sift-weak" for a model short of sure), "ecc", a
    keypoint detector polished by ECC ("sift+ecc"), "search" (the rotation search), or "oracle" (the
    true one); empty on a failure.
    `correlation` is the final ECC coefficient where ECC ran to the accepted homography, or the rotation
    search's score of the start it took.
    """

    homography: np.ndarray | None
    reason: str = ""
    n_matches: int = 0
    n_inliers: int = 0
    stage: str = ""
    correlation: float | None = None

    @property
    def ok(self) -> bool:
        return self.homography is not None


DETECTORS = ("sift", "orb")
ROBUST_ESTIMATORS = {"ransac": cv2.RANSAC, "magsac": cv2.USAC_MAGSAC}


def _box_to_box(t_affine, template_box: Box, i_affine, image_box: Box, points: np.ndarray) -> np.ndarray:
    """Template patch points where the axis-aligned map of the template box onto the image box puts them."""
    def corners(affine, box):
        x, y, w, h = box
        return apply_affine(affine, [(x, y), (x + w, y + h)])

    (t0, t1), (i0, i1) = corners(t_affine, template_box), corners(i_affine, image_box)
    return i0 + (points - t0) * (i1 - i0) / (t1 - t0)


def _descriptor_distances(a: np.ndarray, b: np.ndarray, norm: int) -> np.ndarray:
    """All pairwise descriptor distances: L2 for SIFT, Hamming for ORB's binary strings."""
    if norm == cv2.NORM_HAMMING:
        bits_a, bits_b = np.unpackbits(a, axis=1).astype(np.float32), np.unpackbits(b, axis=1).astype(np.float32)
        return bits_a @ (1 - bits_b).T + (1 - bits_a) @ bits_b.T
    a, b = a.astype(np.float32), b.astype(np.float32)
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return np.sqrt(np.maximum(d2, 0.0))


def _box_mask(size: int, affine: np.ndarray, bbox: Box, grow: float) -> np.ndarray:
    """uint8 mask of the meter box (grown by `grow` × its size on each side) in patch pixels."""
    x, y, w, h = bbox
    (x0, y0), (x1, y1) = apply_affine(affine, [(x - grow * w, y - grow * h),
                                               (x + (1 + grow) * w, y + (1 + grow) * h)])
    mask = np.zeros((size, size), np.uint8)
    mask[max(int(np.floor(y0)), 0):max(int(np.ceil(y1)), 0), max(int(np.floor(x0)), 0):max(int(np.ceil(x1)), 0)] = 255
    return mask


REFINEMENTS = ("none", "ecc", "ecc+polish")


@dataclass
class KeypointFit:
    """What one detector's sequential fit found: a sure model, or the weaker ones and why none is sure.

    `weak`: physical models whose box IoU lies between the matcher's `min_box_iou` and `sure_box_iou`,
    in the order found; `affine`: the affine fallback where it passed its checks; `rejected`: physical
    models off the box (starts for the dense stage); `failure`: the reason to report if nothing is used.
    """

    failure: HomographyResult
    sure: HomographyResult | None = None
    weak: list[HomographyResult] = field(default_factory=list)
    affine: HomographyResult | None = None
    rejected: list[np.ndarray] = field(default_factory=list)


@dataclass
class HomographyMatcher:
    """Template patch → image patch homography: SIFT (then ORB) keypoints, Lowe's ratio test, MAGSAC++.

    Both meters are cut with the suite's patch protocol (`benchmark.geometry.patch_affine`) at
    `patch_size` pixels and matched only inside their boxes (grown by `box_margin`), so the
    background never votes (Sec. III-A). Matching is guided: a template keypoint may only pair with
    image keypoints within `guide_radius` × patch size of where the box-to-box map puts it (None:
    unguided); the ratio test then runs among those. The robust fit (`ransac`: "magsac" for
    cv2.USAC_MAGSAC, or "ransac") is sequential: a model is set aside with its inliers and the rest
    tried again, `ransac_rounds` times, until one is *sure*: a physical view (it does not fold, mirror
    or blow up the template box) whose view of the template meter fills the image box with an IoU of
    at least `sure_box_iou` (`box_agreement`; the true view scores ≈ 1). Where no detector gives a sure
    model, an affine model fitted to a detector's matches (`affine`; small and distant meters show
    little perspective, and 3 points pin an affine map where 4 are needed for a homography) is taken
    if it holds `affine_min_inliers` inliers and an IoU of `affine_box_iou`; else the first physical
    model with an IoU of at least `min_box_iou`, unless the dense stage, started from it and from the
    box, passes its checks; if none holds, the meter is reported as degenerate rather than read.
    `equalize` (a CLAHE clip limit, over `equalize_tiles` × `equalize_tiles` tiles; None: off) adds a
    second round of the detectors on contrast-equalised gray patches of both meters, tried only where
    no detector was sure on the plain ones: haze, glare and low light flatten a capture's local
    contrast, which SIFT's and ORB's thresholds need. Its sure models rank with the plain ones; its
    affine and weak models come only after every fallback of the plain round, the dense stage included.
    `refine` adds the dense stage (`ecc`, an EccAligner): "ecc" runs it where the plain detectors give
    no affine or weak model and neither round a sure one, from the box-to-box map and from each model
    the plain fit set aside, and in place of a weak model of either round where it passes; "ecc+polish"
    also polishes keypoint homographies with it; "none" is keypoints only. A dense result passes the
    same checks plus ECC's correlation threshold; where every stage fails, the first detector's reason
    is reported, unless `search` is on (with a dense stage): then the box starts on a fine rotation grid
    are scored as they stand (`EccAligner.search`) and the best is taken where its correlation reaches
    `ecc.min_search_correlation` and it passes the checks. The detectors are made from the settings at
    construction, so change a setting by making a new matcher (`dataclasses.replace`). Defaults were tuned on
    Pointer-Synth train and val meters (docs/sections/reading.md).
    """

    detector: str = "sift+orb"
    patch_size: int = 384
    max_features: int = 4000
    ratio: float = 0.9
    ransac: str = "magsac"
    ransac_threshold: float = 3.0
    ransac_rounds: int = 5
    guide_radius: float | None = 0.15
    contrast_threshold: float = 0.02
    min_box_iou: float = 0.6
    sure_box_iou: float = 0.93
    affine: bool = True
    affine_box_iou: float = 0.9
    affine_min_inliers: int = 8
    min_matches: int = 12
    min_inliers: int = 10
    box_margin: float = 0.05
    max_area_ratio: float = 8.0
    refine: str = "ecc"
    match_resolution: bool = True
    resolution_step: int = 16
    equalize: float | None = 4.0
    equalize_tiles: int = 4
    search: bool = True
    ecc: EccAligner = field(default_factory=EccAligner)
    _extractors: list = field(default_factory=list, init=False, repr=False)
    _clahe: object = field(default=None, init=False, repr=False)
    _cache: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self):
        if self.ransac not in ROBUST_ESTIMATORS:
            raise ValueError(f"robust estimator {self.ransac!r}: expected one of {', '.join(ROBUST_ESTIMATORS)}")
        if self.refine not in REFINEMENTS:
            raise ValueError(f"refinement {self.refine!r}: expected one of {', '.join(REFINEMENTS)}")
        names = self.detector.split("+")
        if not names or any(n not in DETECTORS for n in names):
            raise ValueError(f"keypoint detector {self.detector!r}: expected one of {', '.join(DETECTORS)} "
                             "or a fallback chain such as 'sift+orb'")
        if self.equalize is not None and (isinstance(self.equalize, bool) or not self.equalize > 0 or
                                          not isinstance(self.equalize_tiles, int) or self.equalize_tiles < 1):
            raise ValueError(f"equalize {self.equalize!r} over {self.equalize_tiles!r} tiles: expected a positive "
                             "CLAHE clip limit and a whole number of tiles ≥ 1 (or equalize=None)")
        detectors = [(name, cv2.SIFT_create(nfeatures=self.max_features, contrastThreshold=self.contrast_threshold),
                      cv2.NORM_L2) if name == "sift" else (name, cv2.ORB_create(nfeatures=self.max_features),
                                                           cv2.NORM_HAMMING) for name in names]
        self._extractors = [(name, features, norm, False) for name, features, norm in detectors]
        if self.equalize is not None:  # the same detectors again, on equalised patches
            self._clahe = cv2.createCLAHE(self.equalize, (self.equalize_tiles, self.equalize_tiles))
            self._extractors += [(name + STAGE_EQUALIZED, features, norm, True) for name, features, norm in detectors]

    def parameters(self) -> dict:
        """The matcher's settings as plain values (for reading_metrics.json)."""
        out = {k: v for k, v in vars(self).items() if not k.startswith("_") and k != "ecc"}
        if self.refine != "none":
            out["ecc"] = {k: list(v) if isinstance(v, tuple) else v for k, v in vars(self.ecc).items()}
        return out

    def seen_at(self, image_box: Box) -> int | None:
        """The patch size at which the camera saw this meter, where that is below `patch_size` (else None),
        rounded to `resolution_step` px so that template keypoints can be cached per resolution."""
        if not self.match_resolution:
            return None
        native = int(round(PATCH_SCALE * max(image_box[2], image_box[3]) / self.resolution_step)) * self.resolution_step
        return max(native, self.resolution_step) if native < self.patch_size else None

    def _describe(self, features, image: np.ndarray, bbox: Box, seen_at: int | None = None,
                  equalized: bool = False):
        affine = patch_affine(bbox, self.patch_size)
        if seen_at is None:
            patch = warp_patch(image, affine, self.patch_size)
        else:
            # A small meter is upsampled into the patch, so the template is first cut at the image meter's
            # resolution and upsampled the same way: both then carry the same blur, and SIFT sees alike.
            patch = cv2.resize(_native_cut(image, bbox, self.patch_size), (seen_at, seen_at),
                               interpolation=cv2.INTER_AREA)
            patch = cv2.resize(patch, (self.patch_size, self.patch_size), interpolation=cv2.INTER_LINEAR)
        gray = cv2.cvtColor(patch, cv2.COLOR_BGR2GRAY) if patch.ndim == 3 else patch
        if equalized:
            gray = self._clahe.apply(gray)
        mask = _box_mask(self.patch_size, affine, bbox, self.box_margin)
        keypoints, descriptors = features.detectAndCompute(gray, mask)
        # OpenCV keypoints sit on pixel centres at integers; the suite's points at i + 0.5.
        points = np.array([k.pt for k in keypoints], dtype=np.float64).reshape(-1, 2) + 0.5
        return affine, points, descriptors

    def match(self, template_image: np.ndarray, template_box: Box, image: np.ndarray, image_box: Box,
              template_key: object = None) -> HomographyResult:
        """The homography mapping template pixels to image pixels of one meter, or a failure reason.

        Each detector of the chain ('sift+orb') is tried on the plain patches, then on contrast-equalised
        ones (`equalize`), and the first sure model is taken. Where none is sure, the plain detectors'
        fallbacks come first (`_fallback`, with the dense stage of `refine`), then the equalised ones'
        without the dense stage's last resort (the box starts and set-aside models on their own): on
        Pointer-Synth val, equalised affine models were wrong more often than the dense results they
        would have replaced. Where all of that fails, the rotation search (`search`) is the last resort;
        then the reason reported is the first detector's. A hashable `template_key` lets
        the template's keypoints be computed once and reused.
        """
        seen_at = self.seen_at(image_box)
        fits: dict[bool, list[tuple[str, KeypointFit]]] = {False: [], True: []}
        for name, features, norm, equalized in self._extractors:
            if template_key is None:
                described = self._describe(features, template_image, template_box, seen_at, equalized)
            else:
                key = (name, template_key, tuple(template_box), seen_at)
                if key not in self._cache:
                    self._cache[key] = self._describe(features, template_image, template_box, seen_at, equalized)
                described = self._cache[key]
            fit = self._match(described, self._describe(features, image, image_box, equalized=equalized), norm,
                              template_box, image_box)
            if fit.sure is not None:
                return self._polished(replace(fit.sure, stage=name), template_image, template_box, image, image_box)
            fits[equalized].append((name, fit))
        found = self._fallback(fits[False], template_image, template_box, image, image_box, from_box=True)
        if found is None and fits[True]:
            found = self._fallback(fits[True], template_image, template_box, image, image_box, from_box=False)
        if found is None and self.search and self.refine != "none":
            found = self._first_passing(self.ecc.search(template_image, template_box, image, image_box),
                                        self.ecc.min_search_correlation, self.min_box_iou, STAGE_SEARCH,
                                        template_box, image_box)
        return fits[False][0][1].failure if found is None else found

    def _fallback(self, named_fits: Sequence[tuple[str, KeypointFit]], template_image: np.ndarray, template_box: Box,
                  image: np.ndarray, image_box: Box, from_box: bool) -> HomographyResult | None:
        """Where no detector was sure: an affine model that fills the box, else the first weaker homography,
        which the dense stage (started from it and from the box) replaces where it passes its checks; with
        `from_box`, else the dense stage from the box and the models set aside. None where nothing holds."""
        affines = [replace(fit.affine, stage=name + STAGE_AFFINE) for name, fit in named_fits if fit.affine is not None]
        if affines:
            return self._polished(affines[0], template_image, template_box, image, image_box)
        weaks = [replace(weak, stage=name + STAGE_WEAK) for name, fit in named_fits for weak in fit.weak]
        if weaks:
            weak = weaks[0]
            if self.refine != "none":
                starts = [weak.homography] + self.ecc.starts(template_box, image_box)
                dense = self._dense(template_image, template_box, image, image_box, starts)
                if dense is not None:
                    return replace(dense, n_matches=weak.n_matches, n_inliers=weak.n_inliers)
            return weak
        if not from_box or self.refine == "none":
            return None
        first = named_fits[0][1].failure
        starts = self.ecc.starts(template_box, image_box) + [h for _, fit in named_fits for h in fit.rejected]
        dense = self._dense(template_image, template_box, image, image_box, starts)
        return None if dense is None else replace(dense, n_matches=first.n_matches, n_inliers=first.n_inliers)

    def _polished(self, result: HomographyResult, template_image: np.ndarray, template_box: Box,
                  image: np.ndarray, image_box: Box) -> HomographyResult:
        """A keypoint result, polished by ECC where `refine` is "ecc+polish" and the polish passes the checks."""
        if self.refine != "ecc+polish":
            return result
        polished = self._dense(template_image, template_box, image, image_box, [result.homography])
        if polished is None:
            return result
        return replace(result, homography=polished.homography, stage=result.stage + STAGE_POLISHED,
                       correlation=polished.correlation)

    def _dense(self, template_image: np.ndarray, template_box: Box, image: np.ndarray, image_box: Box,
               starts: Sequence[np.ndarray]) -> HomographyResult | None:
        """The best ECC alignment from `starts` that passes the checks and the correlation threshold, or None."""
        return self._first_passing(self.ecc.align(template_image, template_box, image, image_box, starts),
                                   self.ecc.min_correlation, max(self.min_box_iou, self.ecc.min_box_iou), STAGE_ECC,
                                   template_box, image_box)

    def _first_passing(self, scored: Sequence[tuple[float, np.ndarray]], min_correlation: float, min_iou: float,
                       stage: str, template_box: Box, image_box: Box) -> HomographyResult | None:
        """The first of the (correlation, homography) candidates, best first, that reaches `min_correlation`, is a
        physical view and fills the image box with an IoU ≥ `min_iou`; None where none does."""
        for correlation, homography in scored:
            if correlation < min_correlation:
                break
            if plausible_homography(homography, template_box, image_box, self.max_area_ratio) and \
                    box_agreement(homography, template_box, image_box) >= min_iou:
                return HomographyResult(homography, "", stage=stage, correlation=correlation)
        return None

    def _match(self, template, image, norm: int, template_box: Box, image_box: Box) -> KeypointFit:
        """Guided matching, the ratio test and the sequential robust fit of one detector's keypoints."""
        (t_affine, t_pts, t_desc), (i_affine, i_pts, i_desc) = template, image
        if t_desc is None or i_desc is None or len(t_pts) < 2 or len(i_pts) < 2:
            return KeypointFit(HomographyResult(None, FEW_KEYPOINTS))
        distance = _descriptor_distances(t_desc, i_desc, norm)
        if self.guide_radius is not None:
            # The two boxes frame the same dial: a template keypoint may only match image keypoints near
            # where the box-to-box map puts it, which keeps repeated ticks and numerals apart.
            guess = _box_to_box(t_affine, template_box, i_affine, image_box, t_pts)
            far = np.hypot(guess[:, None, 0] - i_pts[None, :, 0], guess[:, None, 1] - i_pts[None, :, 1])
            distance = np.where(far <= self.guide_radius * self.patch_size, distance, np.inf)
        order = np.argsort(distance, axis=1)[:, :2]
        rows = np.arange(len(t_pts))
        best = distance[rows, order[:, 0]]
        second = distance[rows, order[:, 1]] if distance.shape[1] > 1 else np.full(len(t_pts), np.inf)
        keep = np.isfinite(best) & (best < self.ratio * second)
        n_good = int(keep.sum())
        if n_good < self.min_matches:
            return KeypointFit(HomographyResult(None, FEW_MATCHES, n_matches=n_good))
        matched = t_pts[keep], i_pts[order[keep, 0]]
        src, dst = matched
        to_image = np.linalg.inv(affine_as_3x3(i_affine))

        def in_image(h_patch: np.ndarray) -> np.ndarray:
            full = to_image @ h_patch @ affine_as_3x3(t_affine)
            return full / full[2, 2]

        fit = KeypointFit(HomographyResult(None, NO_HOMOGRAPHY, n_matches=n_good))
        for _ in range(self.ransac_rounds):
            # Sequential RANSAC: a model that is not sure has its inliers set aside and the rest tried again,
            # since a dial's symmetric ticks can outvote the true view.
            h_patch, inliers = cv2.findHomography(src, dst, ROBUST_ESTIMATORS[self.ransac], self.ransac_threshold)
            n_inliers = int(inliers.sum()) if inliers is not None else 0
            if h_patch is None or n_inliers < self.min_inliers:
                if fit.failure.reason == NO_HOMOGRAPHY:
                    fit.failure = HomographyResult(None, NO_HOMOGRAPHY, n_matches=n_good, n_inliers=n_inliers)
                break
            inlier = inliers.ravel() > 0
            refit, _ = cv2.findHomography(src[inlier], dst[inlier], 0)  # least squares on the inliers
            full = in_image(h_patch if refit is None else refit)
            found = HomographyResult(full, "", n_matches=n_good, n_inliers=n_inliers)
            agreement = box_agreement(full, template_box, image_box)
            if plausible_homography(full, template_box, image_box, self.max_area_ratio):
                if agreement >= self.sure_box_iou:
                    fit.sure = found
                    return fit
                if agreement >= self.min_box_iou:
                    fit.weak.append(found)
                else:
                    fit.rejected.append(full)  # a physical view off the box: a start for the dense stage
            fit.failure = HomographyResult(None, DEGENERATE_HOMOGRAPHY, n_matches=n_good, n_inliers=n_inliers)
            src, dst = src[~inlier], dst[~inlier]
            if len(src) < self.min_matches:
                break
        if self.affine:
            fit.affine = self._affine(*matched, in_image, template_box, image_box)
        return fit

    def _affine(self, src: np.ndarray, dst: np.ndarray, in_image, template_box: Box,
                image_box: Box) -> HomographyResult | None:
        """An affine model of the matches (RANSAC, then refined on its inliers) if it passes the affine checks."""
        model, inliers = cv2.estimateAffine2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=self.ransac_threshold,
                                              maxIters=5000, confidence=0.999)
        if model is None or int(inliers.sum()) < self.affine_min_inliers:
            return None
        full = in_image(affine_as_3x3(model))
        if not plausible_homography(full, template_box, image_box, self.max_area_ratio) or \
                box_agreement(full, template_box, image_box) < self.affine_box_iou:
            return None
        return HomographyResult(full, "", n_matches=len(src), n_inliers=int(inliers.sum()))
