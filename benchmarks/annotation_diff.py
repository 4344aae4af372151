"""How far the labels of two builds of one dataset differ (e.g. two generator versions of the same seed).

Pointers are compared in file order, per split. An image where any tip moved was drawn as another scene
(a different random draw) and is left out; for the rest it reports how many tails and meter boxes moved.

    python benchmarks/annotation_diff.py ~/.cache/pointer10k/pointer-synth-v5 ~/.cache/pointer10k/pointer-synth-v6
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from pointer10k.protocol import SPLITS


def _pointers(root: Path, split: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(image ids, keypoints n × 3 × 3, meter boxes n × 4) of a split's annotation file."""
    data = json.loads((root / "annotations" / f"ann_{split}.json").read_text())
    anns = data["annotations"]
    return (np.array([a["image_id"] for a in anns]), np.array([a["keypoints"] for a in anns], float).reshape(-1, 3, 3),
            np.array([a["bbox"] for a in anns], float))


def compare(root_a: Path, root_b: Path) -> pd.DataFrame:
    rows = []
    for split in SPLITS:
        ids_a, kp_a, box_a = _pointers(root_a, split)
        ids_b, kp_b, box_b = _pointers(root_b, split)
        if not np.array_equal(ids_a, ids_b):
            raise SystemExit(f"{split}: the two builds do not hold the same pointers in the same images")
        tip = np.hypot(*(kp_a[:, 0, :2] - kp_b[:, 0, :2]).T)
        redrawn = np.isin(ids_a, ids_a[tip > 1e-3])
        tail = np.hypot(*(kp_a[:, 2, :2] - kp_b[:, 2, :2]).T)[~redrawn]
        box = np.abs(box_a - box_b).max(axis=1)[~redrawn]
        rows.append({"split": split, "pointers": len(ids_a), "images_redrawn": len(set(ids_a[redrawn])),
                     "pointers_compared": int((~redrawn).sum()),
                     "tail_moved_0.5px": float((tail > 0.5).mean()), "tail_moved_2px": float((tail > 2).mean()),
                     "box_moved_0.5px": float((box > 0.5).mean()),
                     "box_move_median_px": float(np.median(box[box > 0.5])) if (box > 0.5).any() else 0.0})
    return pd.DataFrame(rows).set_index("split")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("root_a", type=Path)
    parser.add_argument("root_b", type=Path)
    args = parser.parse_args()
    print(compare(args.root_a.expanduser(), args.root_b.expanduser()).to_string(float_format=lambda v: f"{v:.3f}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
