"""VDN patch rate with and without the ReLU fused into the convolutions (`baselines.vdn.fusion`), interleaved.

    python benchmarks/bench_fusion.py [--data ROOT] [--patches 320] [--rounds 4] [--threads 2]

Both methods load the same checkpoint and read the same test patches through `predict_patches`
(network and peak read-out, as the runner times it); the unfused one is the same graph with the
fused op switched off, so each round compares the two a few seconds apart on the same machine
state. The answers of both are checked to agree.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from baselines.vdn import fusion
from baselines.vdn.method import VDNMethod
from benchmark.allocator import keep_freed_memory
from benchmark.patches import iter_image_patches, stack
from benchmark.runner import resolve_data
from pointer10k.groundtruth import load_split

BATCH = 16


def rate(method: VDNMethod, batches: list[np.ndarray], fused: bool) -> float:
    """Patches per second of `method.predict_patches` over `batches` (after one warm-up batch)."""
    fusion.ONEDNN_POINTWISE = fused
    method.predict_patches(batches[0])
    started = time.perf_counter()
    for batch in batches:
        method.predict_patches(batch)
    return sum(len(b) for b in batches) / (time.perf_counter() - started)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, help="dataset root (default: the embedded Pointer-Synth set)")
    parser.add_argument("--patches", type=int, default=320)
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    if not fusion.ONEDNN_POINTWISE:
        raise SystemExit("this torch build has no oneDNN pointwise convolution: nothing to compare")
    torch.set_num_threads(args.threads)
    keep_freed_memory()  # as the runner does (benchmark.allocator)
    records, image_dir = load_split(resolve_data(args.data), "test")
    method = VDNMethod(batch_size=BATCH)
    patches = []
    for _, ps in iter_image_patches(records, image_dir, method.input_size):
        patches += ps
        if len(patches) >= args.patches:
            break
    batches = [stack(patches[i:i + BATCH]) for i in range(0, min(len(patches), args.patches), BATCH)]
    print(f"{method.name}: {sum(map(len, batches))} test patches, batch {BATCH}, {args.threads} threads, "
          f"precision {'bf16' if method.bf16 else 'fp32'}")
    for round_ in range(1, args.rounds + 1):
        fused, plain = rate(method, batches, True), rate(method, batches, False)
        print(f"round {round_}: fused {fused:.1f} patches/s, unfused {plain:.1f} patches/s ({fused / plain - 1:+.0%})")
    fusion.ONEDNN_POINTWISE = True
    a = method.predict_patches(batches[0])
    fusion.ONEDNN_POINTWISE = False
    b = method.predict_patches(batches[0])
    fusion.ONEDNN_POINTWISE = True
    same = all(len(x) == len(y) and all(np.allclose(p.tip, q.tip, atol=1e-3) for p, q in zip(x, y)) for x, y in zip(a, b))
    print("answers agree" if same else "ANSWERS DIFFER")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
