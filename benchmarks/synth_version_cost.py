"""CPU time per image of two Pointer-Synth generator versions, rendered in one process in interleaved blocks.

    python benchmarks/synth_version_cost.py --versions 8 9 [--blocks 8 --block 20 --seed 3]

`bench_synth.py` times whole runs, whose spread on this shared machine (up to 1.5× within an hour)
hides a difference of a few ms per image. Here both versions render the same image indices, block by
block, the order swapped every block (the one rendered first pays for a colder cache), on the
portable code paths the workers use; the mean of both orders is the cost to compare. Run it as
`NPY_DISABLE_CPU_FEATURES=… python …` (the value of `pointer10k.portable.NUMPY_DISABLED_FEATURES`)
to match the workers' NumPy as well.
"""

from __future__ import annotations

import argparse
import time

from pointer10k.portable import use_portable_opencv
from pointer10k.synth.render import render_image
from pointer10k.synth.types import GENERATOR_VERSIONS, meter_types


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--versions", type=int, nargs=2, choices=GENERATOR_VERSIONS, default=(8, 9))
    parser.add_argument("--blocks", type=int, default=8, help="blocks of images per version (default 8)")
    parser.add_argument("--block", type=int, default=20, help="images per block (default 20)")
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    use_portable_opencv()
    types = meter_types()
    for v in args.versions:  # build each version's camera pipeline and the first type's cached layers
        render_image(args.seed, 0, types, version=v)
    ms: dict[int, list[float]] = {v: [] for v in args.versions}
    for b in range(args.blocks):
        indices = range(b * args.block, (b + 1) * args.block)
        for v in (args.versions if b % 2 == 0 else args.versions[::-1]):
            start = time.process_time()
            for i in indices:
                render_image(args.seed, i, types, version=v)
            ms[v].append(1000 * (time.process_time() - start) / args.block)
    first, second = args.versions
    diffs = [b - a for a, b in zip(ms[first], ms[second])]
    print(f"{args.blocks} blocks of {args.block} images, seed {args.seed}, CPU ms per image: "
          + ", ".join(f"generator {v} {sum(x) / len(x):.1f}" for v, x in ms.items())
          + f"; generator {second} − {first} per block: " + " ".join(f"{d:+.1f}" for d in diffs)
          + f" (mean {sum(diffs) / len(diffs):+.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
