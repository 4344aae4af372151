"""Export a trained VDN for shipping (`python -m baselines.vdn.export --checkpoint runs/…/best.pt --out FILE`).

Keeps `{config, state_dict, meta}` only (no optimiser or training state) and stores the weights
in fp16, halving the file (a `vdn_r18_256` is ~31 MB instead of ~62); `load_model` casts them
back to fp32. BatchNorm running statistics stay fp32: they are a few kB, and small variances
would lose most of their digits as fp16 subnormals.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import torch

from pointer10k import fileio

from .checkpoint import load_model, read_checkpoint, save_checkpoint

FP32_SUFFIXES = ("running_mean", "running_var")


def half_state(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """`state` with every floating tensor but BatchNorm statistics cast to fp16; integer buffers as they are."""
    return {k: v.half() if v.is_floating_point() and not k.endswith(FP32_SUFFIXES) else v.clone()
            for k, v in state.items()}


def export_checkpoint(source: str | Path, out: str | Path, force: bool = False) -> dict[str, Any]:
    """Write the fp16 shipping checkpoint of `source` to `out` (atomically); returns it."""
    source, out = Path(source), Path(out)
    ckpt = read_checkpoint(source)  # a missing, empty or folder checkpoint is named before the output is looked at
    if out.is_dir():
        raise ValueError(f"{out}: is a folder; --out must be the checkpoint file to write")
    if out.exists() and not force:
        raise ValueError(f"{out} exists: pass --force to overwrite it")
    fileio.check_output_path(out, force=True, inputs=[source])
    load_model(source)  # only a checkpoint whose weights fit its config is exported (else a ValueError naming it)
    meta = {**ckpt["meta"], "exported_from": source.name, "weights_dtype": "float16"}
    exported = {"config": ckpt["config"], "state_dict": half_state(ckpt["state_dict"]), "meta": meta}
    save_checkpoint(exported, out)
    return exported


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.vdn.export", description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True, type=Path, help="a training checkpoint (best.pt or last.pt)")
    parser.add_argument("--out", required=True, type=Path, help="the fp16 checkpoint to write")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out")
    args = parser.parse_args(argv)
    try:
        export_checkpoint(args.checkpoint, args.out, args.force)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{args.out}: {args.out.stat().st_size / 2 ** 20:.1f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
