"""VDN checkpoints: `{config, state_dict, meta}` dicts of plain types and tensors, safe to `torch.load(weights_only=True)`."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import torch

from pointer10k import fileio

from .configs import VDNConfig
from .model import VDN
from .safe_load import check_finite, load_weights_only


def make_checkpoint(config: VDNConfig, model: torch.nn.Module, meta: dict[str, Any], **extra: Any) -> dict[str, Any]:
    """The checkpoint dict of `model`; `extra` (e.g. training state) is stored beside the three main keys."""
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    return {"config": config.to_dict(), "state_dict": state, "meta": dict(meta), **extra}


def save_checkpoint(checkpoint: dict[str, Any], path: str | Path) -> None:
    """Write `checkpoint` atomically (a killed save never leaves a half-written file)."""
    buffer = io.BytesIO()
    torch.save(checkpoint, buffer)
    fileio.atomic_write_bytes(path, buffer.getvalue(), force=True)


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint with `weights_only=True`; raise ValueError naming the file if it is not one."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path}: is a folder; give the checkpoint file (e.g. runs/NAME/best.pt)")
    if not path.is_file():
        raise ValueError(f"{path}: checkpoint not found")
    ckpt = load_weights_only(path, "VDN checkpoint")
    if not isinstance(ckpt, dict) or not {"config", "state_dict", "meta"} <= set(ckpt):
        raise ValueError(f"{path}: not a VDN checkpoint (expected a dict with config, state_dict, meta)")
    state = ckpt["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(k, str) and isinstance(v, torch.Tensor)
                                              for k, v in state.items()):
        raise ValueError(f"{path}: field state_dict must map parameter names to tensors")
    check_finite(state, str(path))
    if not isinstance(ckpt["meta"], dict):
        raise ValueError(f"{path}: field meta must be a dict, got {type(ckpt['meta']).__name__}")
    return ckpt


def checkpoint_config(path: str | Path, ckpt: dict[str, Any]) -> VDNConfig:
    """The config stored in a checkpoint read by `read_checkpoint`; a malformed one is a ValueError naming the file."""
    try:
        config = VDNConfig.from_dict(ckpt["config"])
        VDN.from_config(config)  # an unknown backbone or an impossible shape fails here, not at inference
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: checkpoint config is malformed: {e}") from None
    return config


def load_model(path: str | Path, config: VDNConfig | None = None) -> tuple[VDN, VDNConfig, dict[str, Any]]:
    """Build the model of a checkpoint (or of `config`, which the checkpoint must fit) and load its weights in fp32."""
    ckpt = read_checkpoint(path)
    stored = checkpoint_config(path, ckpt)
    config = config or stored
    model = VDN.from_config(config)
    load_state(model, ckpt["state_dict"], f"{path} (config {stored.name})", config.name)
    return model, config, ckpt["meta"]


def load_state(model: torch.nn.Module, state: dict[str, torch.Tensor], source: str, config_name: str) -> None:
    """Load `state` into `model`, failing with a message that says the checkpoint does not fit the config."""
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    wrong = [f"{k} {tuple(state[k].shape)} vs {tuple(own[k].shape)}"
             for k in state if k in own and tuple(state[k].shape) != tuple(own[k].shape)]
    if missing or unexpected or wrong:
        raise ValueError(f"checkpoint {source} does not fit config {config_name}: "
                         f"{len(missing)} missing keys {missing[:3]}, {len(unexpected)} unexpected {unexpected[:3]}, "
                         f"{len(wrong)} of wrong shape {wrong[:3]}")
    model.load_state_dict({k: v.to(own[k].dtype) for k, v in state.items()})

