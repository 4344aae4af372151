"""Write a COCO annotation file with one build's labels and another build's meter boxes, to see how much
of a score change between two builds of a dataset the boxes (OKS areas) explain.

Images where a tip moved (another scene) keep their own boxes. Score with
`python -m benchmark.score --pred P --gt OUT`.

    python benchmarks/swap_boxes.py --labels ~/.cache/pointer10k/pointer-synth-v6 \
        --boxes ~/.cache/pointer10k/pointer-synth-v5 --split test --out /tmp/v6_with_v5_boxes.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pointer10k import fileio
from pointer10k.protocol import canonical_split


def swapped(labels: dict, boxes: dict) -> tuple[dict, int]:
    """`labels` with the pointer and meter boxes of `boxes` (same images and pointers, in order)."""
    moved = {b["image_id"] for a, b in zip(boxes["annotations"], labels["annotations"])
             if abs(a["keypoints"][0] - b["keypoints"][0]) + abs(a["keypoints"][1] - b["keypoints"][1]) > 1e-3}
    out = json.loads(json.dumps(labels))
    for key in ("annotations", "meters"):
        for mine, theirs in zip(out.get(key, []), boxes.get(key, [])):
            if mine["image_id"] not in moved:
                mine.update({f: theirs[f] for f in ("bbox", "area") if f in theirs})
    return out, len(moved)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--labels", type=Path, required=True, help="dataset root whose labels are kept")
    parser.add_argument("--boxes", type=Path, required=True, help="dataset root whose meter boxes are taken")
    parser.add_argument("--split", default="test")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--force", action="store_true", help="replace an existing --out")
    args = parser.parse_args()
    name = f"ann_{canonical_split(args.split)}.json"
    labels, boxes = (json.loads((root.expanduser() / "annotations" / name).read_text())
                     for root in (args.labels, args.boxes))
    out, moved = swapped(labels, boxes)
    fileio.atomic_write_json(args.out, out, force=args.force)
    print(f"wrote {args.out}: boxes of {args.boxes} on the labels of {args.labels}; {moved} images kept their own")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
