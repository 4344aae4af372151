"""Training-step throughput of a VDN on this CPU: fp32 vs bf16 autocast, channels-last, batch sizes, threads.

    nice -n 10 python -m benchmarks.bench_vdn_train --config vdn_r18_256 --batch 8 16 --threads 1 2

Prints one line per setting (patches/s of full optimisation steps: preprocess, forward, loss, backward,
Adam) and the per-sample data cost of the augmented Dataset when `--data` is given.
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

import torch

from baselines.vdn.configs import get_config
from baselines.vdn.model import VDN
from baselines.vdn.train import train_step


def step_rate(config, batch: int, bf16: bool, channels_last: bool, steps: int, warmup: int = 2) -> float:
    torch.manual_seed(0)
    model = VDN.from_config(config).train()
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    h = config.heatmap_size
    data = {"image": torch.randint(0, 256, (batch, config.input_size, config.input_size, 3), dtype=torch.uint8),
            "heatmap": torch.rand(batch, 1, h, h), "scalar": torch.rand(batch, 2, h, h) * 2 - 1}
    if not channels_last:
        model.preprocess = lambda x: VDN.preprocess(model, x).contiguous()
    for _ in range(warmup):
        train_step(model, optimizer, data, 1.0, bf16)
    started = time.perf_counter()
    for _ in range(steps):
        train_step(model, optimizer, data, 1.0, bf16)
    return steps * batch / (time.perf_counter() - started)


def data_rate(config, root: Path, samples: int) -> float:
    from baselines.vdn.data import MeterPatches
    ds = MeterPatches.from_split(root, "train_pointer", config.input_size, config.heatmap_size, augment=True)
    started = time.perf_counter()
    for i in range(samples):
        ds[(0, i % len(ds))]
    return (time.perf_counter() - started) / samples * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="vdn_r18_256")
    parser.add_argument("--batch", type=int, nargs="+", default=[8, 16])
    parser.add_argument("--threads", type=int, nargs="+", default=[torch.get_num_threads()])
    parser.add_argument("--deconv-filters", type=int, nargs="+", default=[256])
    parser.add_argument("--precision", nargs="+", default=["fp32", "bf16"], choices=["fp32", "bf16"])
    parser.add_argument("--layout", nargs="+", default=["channels_last"], choices=["channels_last", "contiguous"])
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--data", type=Path, help="dataset root: also time the augmented Dataset per sample")
    args = parser.parse_args()
    base = get_config(args.config)
    print(f"{'filters':>7} {'threads':>7} {'batch':>5} {'precision':>9} {'layout':>13} {'patches/s':>9}")
    for filters, threads, batch, precision, layout in itertools.product(
            args.deconv_filters, args.threads, args.batch, args.precision, args.layout):
        torch.set_num_threads(threads)
        rate = step_rate(base.with_overrides(deconv_filters=filters), batch, precision == "bf16",
                         layout == "channels_last", args.steps)
        print(f"{filters:>7} {threads:>7} {batch:>5} {precision:>9} {layout:>13} {rate:>9.1f}", flush=True)
    if args.data:
        print(f"data: {data_rate(base, args.data, 200):.1f} ms per augmented sample (one process)")


if __name__ == "__main__":
    main()
