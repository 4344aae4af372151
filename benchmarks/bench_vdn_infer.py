"""Inference throughput of `VDNMethod` on this machine: patches/s by batch size and precision, against matmul peak.

    nice -n 10 python -m benchmarks.bench_vdn_infer --config vdn_r18_256 --batch 1 8 32 --threads 1

Times `predict_patches` (preprocess, forward, max-pool NMS peaks) on random uint8 patches after
one warm-up call. Each line gives patches per wall-clock second and per CPU second of this
process: on a machine shared with other jobs the second is the steadier figure (with one thread
it is what an idle core gives). The achieved GFLOP/s of the network (FLOPs counted by
`torch.utils.flop_counter`) are set against the measured peak of a large `torch.matmul` in the
same dtype, timed the same way.
"""

from __future__ import annotations

import argparse
import itertools
import os
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from baselines.vdn.configs import get_config
from benchmark.allocator import keep_freed_memory
from baselines.vdn.method import VDNMethod
from baselines.vdn.model import VDN


def timed(fn, min_seconds: float, min_calls: int = 2) -> tuple[int, float, float]:
    """Call `fn` until both `min_calls` calls and `min_seconds` of wall time have passed: (calls, wall s, CPU s)."""
    calls, wall0, cpu0 = 0, time.perf_counter(), time.process_time()
    while calls < min_calls or time.perf_counter() - wall0 < min_seconds:
        fn()
        calls += 1
    return calls, time.perf_counter() - wall0, time.process_time() - cpu0


def matmul_peak(dtype: torch.dtype, n: int, min_seconds: float) -> tuple[float, float]:
    """(wall, CPU) GFLOP/s of an n × n by n × n `torch.matmul` in `dtype`."""
    a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
    torch.matmul(a, b)  # warm-up: first-call kernel selection
    calls, wall, cpu = timed(lambda: torch.matmul(a, b), min_seconds)
    flops = 2 * n ** 3 * calls
    return flops / wall / 1e9, flops / cpu / 1e9


def forward_flops(model: VDN, size: int) -> int:
    """FLOPs (2 per multiply-add) of one patch through the network."""
    x = torch.zeros(1, 3, size, size).contiguous(memory_format=torch.channels_last)
    with torch.inference_mode(), FlopCounterMode(display=False) as counter:
        model(x)
    return counter.get_total_flops()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="vdn_r18_256", help="VDN configuration (random weights)")
    parser.add_argument("--checkpoint", type=Path, help="time this checkpoint instead (same network cost)")
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 8, 32])
    parser.add_argument("--precision", nargs="+", default=["fp32", "bf16"], choices=["fp32", "bf16"])
    parser.add_argument("--threads", type=int, default=torch.get_num_threads(), help="torch intra-op threads")
    parser.add_argument("--seconds", type=float, default=3.0, help="minimum timed wall seconds per setting")
    parser.add_argument("--matmul-size", type=int, default=2048)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    keep_freed_memory()  # as the runner does (benchmark.allocator)
    if args.checkpoint:
        methods = {p: VDNMethod(args.checkpoint, precision=p, batch_size=max(args.batch)) for p in args.precision}
    else:
        config = get_config(args.config)
        model = VDN.from_config(config)
        methods = {p: VDNMethod.from_model(model, config, precision=p, batch_size=max(args.batch))
                   for p in args.precision}
    first = next(iter(methods.values()))
    size = first.input_size
    gflop = forward_flops(first.model, size) / 1e9
    peaks = {p: matmul_peak(torch.bfloat16 if p == "bf16" else torch.float32, args.matmul_size, args.seconds)
             for p in args.precision}
    print(f"{first.name}: {size} px input, {gflop:.2f} GFLOP per patch, {args.threads} torch threads, "
          f"load average {os.getloadavg()[0]:.1f}")
    for p, (wall, cpu) in peaks.items():
        print(f"matmul {args.matmul_size}² {p}: {wall:.0f} GFLOP/s wall, {cpu:.0f} GFLOP/s per CPU second")
    print(f"{'precision':>9} {'batch':>5} {'patches/s':>9} {'per CPU s':>9} {'GFLOP/s':>8} {'of peak':>7}")
    rng = np.random.default_rng(0)
    for p, batch in itertools.product(args.precision, args.batch):
        patches = rng.integers(0, 256, (batch, size, size, 3), dtype=np.uint8)
        method = methods[p]
        method.batch_size = batch
        method.predict_patches(patches)  # warm-up (oneDNN primitive creation)
        calls, wall, cpu = timed(lambda: method.predict_patches(patches), args.seconds)
        rate, cpu_rate = calls * batch / wall, calls * batch / cpu
        print(f"{p:>9} {batch:>5} {rate:>9.1f} {cpu_rate:>9.1f} {cpu_rate * gflop:>8.0f} "
              f"{cpu_rate * gflop / peaks[p][1]:>7.0%}", flush=True)


if __name__ == "__main__":
    main()
