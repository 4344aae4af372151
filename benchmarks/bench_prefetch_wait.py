"""The runner's patch rate with the timed calls waiting for idle decode threads, and without, in alternation.

    python benchmarks/bench_prefetch_wait.py [--method vdn] [--split test] [--limit 300] [--rounds 4]

One process: a warm-up run, then `rounds` pairs of in-memory runs (nothing written), the order of
each pair swapped every round. "idle" is the runner as shipped (`PatchPrefetcher.wait_idle` before
every timed call); "overlap" replaces the wait with a no-op, as the runner was before session 10,
so that the decode threads run during the timed calls. Prints the Table II rate and the wall time.
"""

from __future__ import annotations

import argparse
import time

from benchmark.allocator import keep_freed_memory
from benchmark.patches import PatchPrefetcher
from benchmark.runner import run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="vdn")
    parser.add_argument("--split", default="test")
    parser.add_argument("--limit", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=4)
    args = parser.parse_args()
    keep_freed_memory()
    wait_idle = PatchPrefetcher.wait_idle
    run(args.method, None, args.split, limit=60, write=False, progress=False)  # warm the process
    for k in range(args.rounds):
        for setting in (("overlap", "idle") if k % 2 == 0 else ("idle", "overlap")):
            PatchPrefetcher.wait_idle = wait_idle if setting == "idle" else (lambda self: None)
            start = time.perf_counter()
            result = run(args.method, None, args.split, limit=args.limit, write=False, progress=False)
            rate = result.timing[f"{result.timing['unit']}_per_s"]
            print(f"round {k} {setting:8s} {rate:6.1f} {result.timing['unit']}/s  wall {time.perf_counter() - start:.1f} s",
                  flush=True)
    PatchPrefetcher.wait_idle = wait_idle


if __name__ == "__main__":
    main()
