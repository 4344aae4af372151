"""The protocol constants of the suite (DESIGN.md), defined once; every other module imports them."""

from __future__ import annotations

PROTOCOL_VERSION = "pointer10k-v1"

# Dataset layout (DESIGN §2).
SPLITS = ("train_pointer", "val_pointer", "test_pointer")
SPLIT_ALIASES = {"train": "train_pointer", "val": "val_pointer", "test": "test_pointer"}
CATEGORY_ID = 1
CATEGORY = {
    "id": CATEGORY_ID,
    "name": "meter",
    "supercategory": "meter",
    "keypoints": ["tip", "mid", "tail"],
    "skeleton": [[1, 2], [2, 3]],
}
IMAGE_NAME_FORMAT = "{:012d}.jpg"

# Splits and resizing (DESIGN §4).
SPLIT_RATIOS = {"train_pointer": 0.7, "val_pointer": 0.2, "test_pointer": 0.1}
HARD_TEST_FRACTION = 0.4
HARD_TEST_TOLERANCE = 0.02
MAX_IMAGE_WIDTH = 1280

# Prediction format (DESIGN §5).
PREDICTION_FORMAT = "pointer10k-predictions"
PREDICTION_VERSION = 1

# Metrics (DESIGN §6).
OKS_SIGMA = 0.1  # pycocotools convention: variance is (2σ)² · area
VDS_KAPPA = 0.2  # radians
MAX_DETS = 20  # COCO's keypoint maxDets; pycocotools' summarize() asks for exactly 20, so this is not a setting
STAT_KEYS = ("AP", "AP50", "AP75", "APm", "APl", "AR", "AR50", "AR75", "ARm", "ARl")
MATCH_OKS = 0.5  # detections matched at OKS ≥ this feed the human-readable error summary

# Patch protocol and perturbations (DESIGN §7).
PATCH_SCALE = 1.25
PAPER_INPUT_SIZE = 384
MASK_SIGMA = 3
SCALE_FACTORS = (0.5, 0.75, 1.0, 1.25, 1.5)
MASK_TIP_GAMMAS = (3, 5, 7, 9)
MASK_TAIL_GAMMAS = (9, 11, 13, 15)


def canonical_split(name: str) -> str:
    """Return the canonical split name for `name` (`test` → `test_pointer`); raise ValueError otherwise."""
    split = SPLIT_ALIASES.get(name, name)
    if split not in SPLITS:
        raise ValueError(f"unknown split {name!r}: expected one of {', '.join(SPLITS)} or {', '.join(SPLIT_ALIASES)}")
    return split


def same_split(a: str, b: str) -> bool:
    """Whether two split names (canonical, alias or any other text) name the same split."""
    return SPLIT_ALIASES.get(a, a) == SPLIT_ALIASES.get(b, b)
