"""Which arithmetic a VDN runs in: bf16 autocast where the hardware does bf16 natively, fp32 elsewhere."""

from __future__ import annotations

import contextlib
from pathlib import Path

import torch

PRECISIONS = ("auto", "fp32", "bf16")


def use_bf16(precision: str) -> bool:
    """bf16 autocast where asked, or under `auto` where the CPU has native bf16 (AVX512-BF16 / AMX)."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be auto, fp32 or bf16, not {precision!r}")
    if precision == "auto":
        return _has_bf16_flag()
    return precision == "bf16"


def bf16_for(device: torch.device, precision: str) -> bool:
    """`use_bf16` for `device`: on CUDA, auto means the GPU supports bf16."""
    if torch.device(device).type == "cuda":
        use_bf16(precision)  # validates the name
        return precision == "bf16" or (precision == "auto" and torch.cuda.is_bf16_supported())
    return use_bf16(precision)


def _has_bf16_flag() -> bool:
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "avx512_bf16" in flags or "amx_bf16" in flags


def autocast(enabled: bool, device_type: str = "cpu"):
    """bf16 autocast on `device_type` when `enabled`, else a no-op context."""
    return torch.autocast(device_type, dtype=torch.bfloat16) if enabled else contextlib.nullcontext()
