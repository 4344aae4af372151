"""Which images of a default-dataset split got which camera effects, and how often their meters' template
homography failed in a reading run (`benchmark.read --oracle-pointers`, say): a replay of the generator.

    python benchmarks/camera_effects_and_matching.py --readings results/read/oracle-pointers-s22/readings.csv
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from benchmark.defaults import DEFAULT_SEED, default_dataset_root
from benchmark.reading.failures import DEGENERATE_HOMOGRAPHY, NO_HOMOGRAPHY
from pointer10k.protocol import canonical_split
from pointer10k.synth import meter_types
from pointer10k.synth.degrade import camera_pipeline
from pointer10k.synth.render import render_image

EFFECTS = ("Downscale", "MotionBlur", "GaussianBlur", "Defocus")


class RecordingCamera:
    """The camera pipeline, noting the names of the transforms each call applied."""

    def __init__(self):
        import albumentations as A
        self.pipeline = A.Compose(camera_pipeline().transforms, save_applied_params=True)
        self.applied: list[str] = []

    def set_random_seed(self, seed: int) -> None:
        self.pipeline.set_random_seed(seed)

    def __call__(self, **data):
        out = self.pipeline(**data)
        self.applied = [str(t[0]) for t in out["applied_transforms"]]
        return out


def effects_by_image(root: Path, split: str) -> pd.DataFrame:
    """One row per image of the split: whether each of `EFFECTS` was applied (image id = render index + 1)."""
    images = json.loads((root / "annotations" / f"ann_{canonical_split(split)}.json").read_text())["images"]
    types, camera, rows = meter_types(), RecordingCamera(), []
    for image in images:
        render_image(DEFAULT_SEED, image["id"] - 1, types, camera=camera)
        rows.append({"image_id": image["id"], **{e: any(e in name for name in camera.applied) for e in EFFECTS}})
    return pd.DataFrame(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--readings", type=Path, required=True, nargs="+", help="readings.csv of reading runs")
    parser.add_argument("--split", default="test")
    args = parser.parse_args()
    effects = effects_by_image(default_dataset_root(), args.split)
    for path in args.readings:
        meters = pd.read_csv(path).drop_duplicates("meter_id").merge(effects, on="image_id")
        meters["unmatched"] = meters.failure.isin([DEGENERATE_HOMOGRAPHY, NO_HOMOGRAPHY])
        table = pd.DataFrame({e: meters.groupby(e).unmatched.agg(["sum", "count"]).stack() for e in EFFECTS})
        print(f"{path}: meters without a homography, by camera effect of their image (sum of count)")
        print(table.to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
