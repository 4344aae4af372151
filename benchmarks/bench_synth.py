"""Pointer-Synth speed: images per second of `synthesize` (wall clock and CPU seconds per image).

    nice -n 10 python benchmarks/bench_synth.py --images 200 --seed 3 --workers 2 [--generator-version 6]
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

from pointer10k.synth import synthesize
from pointer10k.synth.types import GENERATOR_VERSION, GENERATOR_VERSIONS


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--images", type=int, default=200)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: CPU count)")
    parser.add_argument("--generator-version", type=int, choices=GENERATOR_VERSIONS, default=GENERATOR_VERSION)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        synthesize(Path(tmp) / "out", args.images, args.seed, workers=args.workers, progress=False,
                   version=args.generator_version)
        wall = time.perf_counter() - start
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
    load = os.getloadavg()[0]
    print(f"generator {args.generator_version}, {args.images} images, {args.workers or os.cpu_count()} workers: "
          f"{wall:.1f} s wall, "
          f"{args.images / wall:.1f} images/s; {1000 * cpu / args.images:.0f} ms CPU per image; "
          f"load average {load:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
