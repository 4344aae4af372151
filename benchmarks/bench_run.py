"""Time the one-command benchmark by phase: dataset (generation on a fresh cache), inference, scoring, total.

    python benchmarks/bench_run.py --method vdn                       # later runs (dataset cached)
    python benchmarks/bench_run.py --method vdn --fresh-cache /tmp/c  # the first run, dataset built from nothing

The targets of issue 7: first run ≤ 10 minutes on 2 cores, later runs ≤ 2 minutes.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from benchmark import defaults
from benchmark.method import load_method
from benchmark.runner import predict_split, score_split
from pointer10k.groundtruth import load_split


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="vdn")
    parser.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--split", default="test")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--fresh-cache", type=Path, help="build the default dataset into this (new) cache folder")
    args = parser.parse_args()
    if args.fresh_cache:
        os.environ[defaults.CACHE_ENV] = str(args.fresh_cache)

    times = {}
    start = time.perf_counter()
    root = args.data or defaults.ensure_default_dataset()
    times["dataset"] = time.perf_counter() - start
    t = time.perf_counter()
    records, image_dir = load_split(root, args.split)
    method = load_method(args.method, batch_size=args.batch_size)
    times["load"] = time.perf_counter() - t
    t = time.perf_counter()
    inference = predict_split(method, records, image_dir, batch_size=args.batch_size, progress=False)
    times["inference"] = time.perf_counter() - t
    t = time.perf_counter()
    metrics = score_split(records, inference.predictions)
    times["scoring"] = time.perf_counter() - t
    times["total"] = time.perf_counter() - start

    n_meters = sum(len(r.meters) for r in records)
    print(f"{args.method} on {root} ({args.split}): {len(records)} images, {n_meters} meters, "
          f"AP^kp {metrics['oks']['AP']:.3f}, AP^vd {metrics['vds']['AP']:.3f}")
    print(f"method alone: {inference.clock.rate:.1f} {inference.unit}/s (batch {args.batch_size})")
    for phase, seconds in times.items():
        print(f"{phase:>10}: {seconds:8.1f} s")


if __name__ == "__main__":
    main()
