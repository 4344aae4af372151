"""Named VDN configurations: the paper's Table I/II models and the CPU default `vdn_r18_256`."""

from __future__ import annotations

from dataclasses import MISSING, asdict, dataclass, fields, replace
from typing import Any


@dataclass(frozen=True)
class VDNConfig:
    """Everything that defines a VDN model and its training run."""

    name: str
    backbone: str
    input_size: int = 384
    deconv_filters: int = 256  # DESIGN §9
    num_deconv: int = 3
    sigma: float = 3.0  # heatmap Gaussian, heatmap pixels
    epochs: int = 200
    batch_size: int = 8
    lr: float = 1e-3
    lr_milestones: tuple[float, ...] = (0.7, 0.95)  # fractions of the epochs (paper: 140 and 190 of 200)
    lr_factor: float = 0.1
    mu: float = 1.0  # weight of the scalar-map loss, ramped by ε/E
    mu_ramp: bool = True  # False: μ from the first epoch (fine-tuning heads that are already trained)
    val_every: int = 10  # epochs
    peak_threshold: float = 0.1
    peak_min_distance: int = 3  # heatmap pixels

    def __post_init__(self):
        """Refuse settings no run can use, naming the field (a CLI override or a checkpoint's config)."""
        for name in ("input_size", "deconv_filters", "num_deconv", "epochs", "batch_size", "val_every",
                     "peak_min_distance"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"config {self.name!r}: {name} must be an integer ≥ 1, got {value!r}")
        for name in ("lr", "sigma"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < float("inf"):
                raise ValueError(f"config {self.name!r}: {name} must be a positive finite number, got {value!r}")
        for name in ("lr_factor", "mu", "peak_threshold"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < float("inf"):
                raise ValueError(f"config {self.name!r}: {name} must be a finite number ≥ 0, got {value!r}")

    @property
    def stride(self) -> int:
        return 2 ** (5 - self.num_deconv)

    @property
    def heatmap_size(self) -> int:
        return self.input_size // self.stride

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["lr_milestones"] = list(self.lr_milestones)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "VDNConfig":
        if not isinstance(d, dict):
            raise ValueError(f"a config must be a dict of fields, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"config {d.get('name')!r}: unknown fields {unknown}")
        missing = sorted(f.name for f in fields(cls)
                         if f.name not in d and f.default is MISSING and f.default_factory is MISSING)
        if missing:
            raise ValueError(f"config {d.get('name')!r}: missing fields {missing}")
        d = dict(d)
        if "lr_milestones" in d:
            d["lr_milestones"] = tuple(d["lr_milestones"])
        return cls(**d)

    def with_overrides(self, **overrides: Any) -> "VDNConfig":
        """A copy with the given non-None fields replaced (CLI overrides)."""
        return replace(self, **{k: v for k, v in overrides.items() if v is not None})


CONFIGS: dict[str, VDNConfig] = {c.name: c for c in (
    VDNConfig("vdn_r18_384", "resnet18"),  # the paper's Table I: 384 in, 96 heatmap, batch 8, 200 epochs
    VDNConfig("vdn_r34_384", "resnet34"),
    VDNConfig("vdn_r50_384", "resnet50"),
    VDNConfig("vdn_res2net50_384", "res2net50_26w_4s"),
    # CPU default, sized in docs/sections/vdn.md from the measured step throughput on 2 cores.
    VDNConfig("vdn_r18_256", "resnet18", input_size=256, epochs=10, batch_size=16, val_every=3),
)}


def get_config(name: str) -> VDNConfig:
    if name not in CONFIGS:
        raise ValueError(f"unknown config {name!r}: expected one of {', '.join(CONFIGS)}")
    return CONFIGS[name]
