"""Time scoring against plain pycocotools: all three metrics (`benchmark.metrics.evaluate`) vs. COCO OKS alone.

The issue's target: scoring 10,000 ground-truth pointers against 30,000 predictions takes at most
twice what pycocotools needs for the OKS part alone. Both are measured here, on the same random
data, in one run (best of --repeat):

    python benchmarks/bench_score.py --pointers 10000 --predictions 30000 --repeat 3

With --write DIR it also writes the data as DIR/ann.json (COCO) and DIR/predictions.json, so that
`python -m benchmark.score --pred DIR/predictions.json --gt DIR/ann.json` can be tried on it.
"""

from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path
from typing import Callable

import numpy as np
from pycocotools.coco import COCO

from benchmark.metrics import evaluate
from benchmark.metrics.oks import PointerEval, coco_ground_truth, coco_results, load_results, quiet
from benchmark.predictions import Prediction, save_predictions
from pointer10k import coco
from pointer10k.groundtruth import ImageRecord, Meter, Pointer


def random_benchmark(n_pointers: int, n_predictions: int, seed: int) -> tuple[list[ImageRecord], list[Prediction]]:
    """Images of 1–2 meters with 1–3 pointers each; noisy detections of the pointers plus false alarms."""
    rng = np.random.default_rng(seed)
    images, truth = [], []
    while len(truth) < n_pointers:
        image_id = len(images) + 1
        meters = []
        for _ in range(int(rng.integers(1, 3))):
            meter_id = sum(len(im.meters) for im in images) + len(meters) + 1
            w, h = rng.uniform(24, 400, 2)
            x, y = rng.uniform(0, 800, 2)
            pointers = []
            for _ in range(int(min(rng.integers(1, 4), n_pointers - len(truth)))):
                tip = (x + rng.uniform(0, w), y + rng.uniform(0, h))
                angle, length = rng.uniform(0, 2 * np.pi), rng.uniform(0.1, 0.4) * min(w, h)
                tail = (tip[0] - length * np.cos(angle), tip[1] - length * np.sin(angle))
                pointer = Pointer(id=len(truth) + 1, meter_id=meter_id, tip=tip, tail=tail)
                pointers.append(pointer)
                truth.append((image_id, pointer, np.sqrt(w * h)))
            meters.append(Meter(id=meter_id, image_id=image_id, bbox=(x, y, w, h), pointers=tuple(pointers)))
        images.append(ImageRecord(id=image_id, file_name=f"{image_id:012d}.jpg", width=1280, height=1280,
                                  meters=tuple(m for m in meters if m.pointers)))
    predictions = []
    for k in range(n_predictions):
        image_id, pointer, scale = truth[k % len(truth)]
        tip = np.add(pointer.tip, rng.normal(0, 0.08 * scale, 2))
        d = np.array(pointer.direction)
        angle = np.arctan2(d[1], d[0]) + rng.normal(0, 0.25)
        if k >= 2 * len(truth):  # the last third: false alarms anywhere in the image
            tip, angle = rng.uniform(0, 1280, 2), rng.uniform(0, 2 * np.pi)
        predictions.append(Prediction(image_id=image_id, tip=(float(tip[0]), float(tip[1])),
                                      direction=(float(np.cos(angle)), float(np.sin(angle))),
                                      score=float(rng.uniform())))
    return images, predictions


def plain_pycocotools_oks(dataset: dict, results: list[dict]) -> None:
    """Only pycocotools' own work for the OKS part: COCO index, loadRes, evaluate/accumulate/summarize."""
    coco_gt = COCO()
    coco_gt.dataset = dataset
    with quiet():
        coco_gt.createIndex()
    PointerEval(coco_gt, load_results(coco_gt, results)).run()


def best_time(fn: Callable[[], object], repeat: int, setup: Callable[[], tuple] = tuple) -> float:
    """Best wall time of `fn(*setup())` over `repeat` runs; `setup` is not timed."""
    times = []
    for _ in range(repeat):
        args = setup()
        start = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - start)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pointers", type=int, default=10_000, help="ground-truth pointers (default 10000)")
    parser.add_argument("--predictions", type=int, default=30_000, help="predictions (default 30000)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each; the best counts (default 3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reference", action="store_true",
                        help="also time evaluate(engine='cocoeval'): three COCOeval runs")
    parser.add_argument("--write", type=Path, metavar="DIR", help="also write DIR/ann.json and DIR/predictions.json")
    parser.add_argument("--force", action="store_true", help="replace existing files under --write")
    args = parser.parse_args(argv)

    images, predictions = random_benchmark(args.pointers, args.predictions, args.seed)
    if args.write is not None:
        coco.write(coco.from_records(images, "bench_score random data"), args.write / "ann.json", force=args.force)
        save_predictions(args.write / "predictions.json", predictions, "bench-score-noise", "test", force=args.force)
        print(f"wrote {args.write / 'ann.json'} and {args.write / 'predictions.json'}")
    print(f"{len(images)} images, {args.pointers} pointers, {len(predictions)} predictions; best of {args.repeat}")
    dataset, results = coco_ground_truth(images).dataset, coco_results(images, predictions)
    plain = best_time(plain_pycocotools_oks, args.repeat, lambda: (copy.deepcopy(dataset), copy.deepcopy(results)))
    joint = best_time(lambda: evaluate(images, predictions), args.repeat)
    print(f"pycocotools OKS alone:                  {plain:7.3f} s")
    print(f"evaluate(): OKS + VDS + Vector + errors: {joint:7.3f} s  ({joint / plain:.2f}x; target <= 2x)")
    if args.reference:
        reference = best_time(lambda: evaluate(images, predictions, engine="cocoeval"), args.repeat)
        print(f"evaluate(engine='cocoeval'):            {reference:7.3f} s  ({reference / plain:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
