"""Export a trained VDN for shipping (`python -m baselines.vdn.export --checkpoint runs/…/best.pt --out FILE`).

Keeps `{config, state_dict, meta}` only (no optimiser or training state) and stores the weights
in fp16, halving the file (a `vdn_r18_256` is ~31 MB instead of ~62); `load_model` casts them
back to fp32. BatchNorm running statistics stay fp32: they are a few kB, and small variances
would lose most of their digits as fp16 subnormals. Several `--checkpoint`s of one config are
averaged weight by weight first (a uniform "model soup", Wortsman et al., ICML 2022): the
checkpoints of successive fine-tuning stages lie close enough for their mean to be a model too.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

import torch

from pointer10k import fileio

from .checkpoint import checkpoint_config, load_state, read_checkpoint, save_checkpoint
from .model import VDN

FP32_SUFFIXES = ("running_mean", "running_var")


def half_state(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """`state` with every floating tensor but BatchNorm statistics cast to fp16; integer buffers as they are."""
    return {k: v.half() if v.is_floating_point() and not k.endswith(FP32_SUFFIXES) else v.clone()
            for k, v in state.items()}


def check_weights_fit(sources: Sequence[Path], ckpts: Sequence[dict[str, Any]]) -> None:
    """Every checkpoint shares the last one's config name and its weights fit that config (its training
    fields, e.g. epochs and lr, may differ); else a ValueError naming the file."""
    config = checkpoint_config(sources[-1], ckpts[-1])
    model = VDN.from_config(config)
    for path, ckpt in zip(sources, ckpts):
        name = checkpoint_config(path, ckpt).name
        if name != config.name:
            raise ValueError(f"{path}: config {name!r} differs from {config.name!r} of {sources[-1]}; "
                             "only checkpoints of one config can be averaged")
        load_state(model, ckpt["state_dict"], str(path), config.name)


def average_checkpoints(sources: Sequence[Path], ckpts: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The checkpoint whose floating tensors are the mean of `ckpts`' (in fp32), for checkpoints that
    pass `check_weights_fit`; config, integer buffers and meta (its `val` too: the last's own
    validation) come from the last, and `meta["averaged_from"]` names every source."""
    last = ckpts[-1]
    state = {k: torch.stack([c["state_dict"][k].float() for c in ckpts]).mean(0) if v.is_floating_point() else v
             for k, v in last["state_dict"].items()}
    return {"config": last["config"], "state_dict": state,
            "meta": {**last["meta"], "averaged_from": [str(path) for path in sources]}}


def export_checkpoint(source: str | Path | Sequence[str | Path], out: str | Path, force: bool = False) -> dict[str, Any]:
    """Write the fp16 shipping checkpoint of `source` (one path, or several to average) to `out` atomically; returns it."""
    sources = [Path(source)] if isinstance(source, (str, Path)) else [Path(p) for p in source]
    out = Path(out)
    ckpts = [read_checkpoint(path) for path in sources]  # bad sources are named before the output is looked at
    check_weights_fit(sources, ckpts)
    if out.is_dir():
        raise ValueError(f"{out}: is a folder; --out must be the checkpoint file to write")
    if out.exists() and not force:
        raise ValueError(f"{out} exists: pass --force to overwrite it")
    fileio.check_output_path(out, force=True, inputs=sources)
    if len(ckpts) == 1:
        ckpt = {**ckpts[0], "meta": {**ckpts[0]["meta"], "exported_from": sources[0].name}}
    else:
        ckpt = average_checkpoints(sources, ckpts)
    exported = {"config": ckpt["config"], "state_dict": half_state(ckpt["state_dict"]),
                "meta": {**ckpt["meta"], "weights_dtype": "float16"}}
    save_checkpoint(exported, out)
    return exported


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.vdn.export", description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True, type=Path, nargs="+",
                        help="a training checkpoint (best.pt or last.pt); several of one config are averaged")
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
