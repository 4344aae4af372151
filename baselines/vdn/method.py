"""`VDNMethod`: the reference VDN behind the suite's patch interface (DESIGN §8), batched, bf16 where the CPU has it.

The runner cuts the meter patches and maps the answers back to the original image; this class
only turns N × S × S × 3 uint8 BGR patches into pointers in patch pixels: preprocess, one
forward pass under `torch.inference_mode` in channels-last, max-pool NMS peaks with sub-pixel
refinement, a second pass for tips merged into a neighbour's peak, and (α, β) read at each
peak (`baselines.vdn.inference`, the code validation uses too). For speed the network is an
`InferenceVDN`: BatchNorm folded into the convolutions, ReLUs fused into them on the CPU, and,
in bf16, the body's weights stored in bf16 (what autocast would cast them to on every call).
"""

from __future__ import annotations

import contextlib
import copy
import logging
import math
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from benchmark.method import PatchMethod, PointerEstimate

from .checkpoint import load_model
from .configs import VDNConfig
from .fusion import fold_batchnorm, fuse_conv_relu
from .inference import DIRECTION_READOUTS, RESIDUAL_THRESHOLD, SCORE_RULES, Peak, extract_peaks, peaks_to_image
from .model import VDN
from .precision import bf16_for
from .tta import VIEW_SETS, averaged_outputs

log = logging.getLogger(__name__)

DEFAULT_CHECKPOINT = Path(__file__).parent / "weights" / "vdn_r18_256_synth.pt"
IDENTITY = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # patch → patch: answers stay in patch pixels
PRECISIONS = ("auto", "fp32", "bf16")


class VDNMethod(PatchMethod):
    """A trained VDN reading meter patches of its config's input size.

    `checkpoint` defaults to the shipped `baselines/vdn/weights/vdn_r18_256_synth.pt`; `precision`
    is auto (bf16 where the device has it natively: AMX/AVX512-BF16 CPUs, bf16 GPUs), fp32 or
    bf16; `threshold` and `min_distance` override the config's peak settings; `batch_size` caps
    how many patches go through the network at once (8 was the fastest on the 2-core AMX CPU);
    `tta` averages the outputs over flipped ("flip", 2 passes) or all dihedral ("dihedral", 8 passes)
    views of each patch (`baselines.vdn.tta`), "none" is the paper's single pass; `direction` is the
    (α, β) read-out of `inference.extract_peaks`: "disk" (default) or the paper's "peak" pixel;
    `residual_threshold` is the second pass that finds tips merged into a neighbour's maximum
    (`inference.residual_peaks`), None for DESIGN's NMS peaks alone; `score` ranks the pointers:
    "joint" (default) by heatmap value times the length of their (α, β), "heatmap" by the heatmap
    value alone, as the paper does (`inference.extract_peaks`).
    """

    name = "vdn"
    # `--rectify` cuts three frontal patches per meter, at 1.0, 1.1 and 1.25 × the template box, and pools their
    # pointers: chosen on Pointer-Synth val in session 33 (93.93 % within ±5 % against 93.35 % for session 28's
    # single 1.1, and 72.09 against 67.28 % within ±1 %; benchmark.reading.rectify, benchmark.reading.pooling).
    frontal_patch_scale = (1.0, 1.1, 1.25)

    def __init__(self, checkpoint: str | Path | None = None, device: str = "cpu", batch_size: int = 8,
                 precision: str = "auto", threshold: float | None = None, min_distance: int | None = None,
                 tta: str = "none", direction: str = "disk", residual_threshold: float | None = RESIDUAL_THRESHOLD,
                 score: str = "joint"):
        path = Path(checkpoint) if checkpoint is not None else DEFAULT_CHECKPOINT
        if not path.is_file():
            raise ValueError(
                f"{path}: no VDN checkpoint there. Train one with `python -m baselines.vdn.train --config "
                f"vdn_r18_256 --data ROOT` and pass `--checkpoint runs/vdn_r18_256/best.pt`"
                + ("" if checkpoint is not None else ", or put the shipped model at that path"))
        model, config, meta = load_model(path)
        self.checkpoint = path
        self._setup(model, config, meta, device, batch_size, precision, threshold, min_distance, tta, direction,
                    residual_threshold, score)

    @classmethod
    def from_model(cls, model: torch.nn.Module, config: VDNConfig, device: str = "cpu", batch_size: int = 8,
                   precision: str = "auto", threshold: float | None = None,
                   min_distance: int | None = None, tta: str = "none", direction: str = "disk",
                   residual_threshold: float | None = RESIDUAL_THRESHOLD, score: str = "joint") -> "VDNMethod":
        """A method around an in-memory network: a `VDN`, or any module with its `preprocess` and outputs."""
        method = cls.__new__(cls)
        method.checkpoint = None
        method._setup(model, config, {}, device, batch_size, precision, threshold, min_distance, tta, direction,
                      residual_threshold, score)
        return method

    def _setup(self, model, config, meta, device, batch_size, precision, threshold, min_distance, tta,
               direction, residual_threshold, score) -> None:
        if not isinstance(precision, str) or precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, not {precision!r}")
        if not isinstance(tta, str) or tta not in VIEW_SETS:
            raise ValueError(f"tta must be one of {', '.join(VIEW_SETS)}, not {tta!r}")
        if not isinstance(direction, str) or direction not in DIRECTION_READOUTS:
            raise ValueError(f"direction must be one of {', '.join(DIRECTION_READOUTS)}, not {direction!r}")
        if not isinstance(score, str) or score not in SCORE_RULES:
            raise ValueError(f"score must be one of {', '.join(SCORE_RULES)}, not {score!r}")
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, not {batch_size!r}")
        for name, value in (("threshold", threshold), ("residual_threshold", residual_threshold)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                      or not math.isfinite(value) or value < 0):
                raise ValueError(f"{name} must be a finite number ≥ 0 (or null), not {value!r}")
        if min_distance is not None and (isinstance(min_distance, bool) or not isinstance(min_distance, int)
                                         or min_distance < 1):
            raise ValueError(f"min_distance must be an integer ≥ 1 (heatmap pixels), not {min_distance!r}")
        try:
            self.device = torch.device(device)
        except (RuntimeError, TypeError) as e:
            raise ValueError(f"device {device!r}: not a torch device ({e})") from None
        if self.device.type not in ("cpu", "cuda"):
            raise ValueError(f"device {device!r}: expected cpu or cuda")
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device {device!r}: CUDA is not available here")
        self.config, self.meta = config, meta
        self.name = config.name.replace("_", "-") + ("" if tta == "none" else f"+{tta}")
        self.tta, self.views, self.direction, self.score = tta, VIEW_SETS[tta], direction, score
        self.input_size = config.input_size
        self.batch_size = batch_size
        self.threshold = config.peak_threshold if threshold is None else float(threshold)
        self.min_distance = config.peak_min_distance if min_distance is None else int(min_distance)
        self.residual_threshold = None if residual_threshold is None else float(residual_threshold)
        self.precision = precision
        self.bf16 = bf16_for(self.device, precision)
        self.model = model.to(self.device, memory_format=torch.channels_last).eval()
        if isinstance(model, VDN):
            self.network = InferenceVDN(self.model, torch.bfloat16 if self.bf16 else torch.float32)
        else:
            self.network = self.model

    def autocast(self):
        """bf16 autocast for a network that is not an `InferenceVDN` (which holds bf16 weights itself), else nothing."""
        if not self.bf16 or isinstance(self.network, InferenceVDN):
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=torch.bfloat16)

    def forward(self, patches: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Heatmap N×1×h×w and scalar map N×2×h×w (fp32, on the CPU) of a uint8 BGR batch, `batch_size` at a time."""
        return self._outputs(self._check(patches))

    @torch.inference_mode()
    def _outputs(self, patches: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """`forward` on patches already checked: one pass of the network, no test-time augmentation."""
        heatmaps, scalars = [], []
        for start in range(0, len(patches), self.batch_size):
            x = torch.from_numpy(np.ascontiguousarray(patches[start:start + self.batch_size])).to(self.device)
            x = self.model.preprocess(x)
            with self.autocast():
                heatmap, scalar = self.network(x)
            heatmaps.append(heatmap.float().cpu())
            scalars.append(scalar.float().cpu())
        return torch.cat(heatmaps), torch.cat(scalars)

    def predict_patches(self, patches: np.ndarray) -> list[list[PointerEstimate]]:
        """For an N × S × S × 3 uint8 BGR batch, the pointers of each patch in patch pixels, strongest first."""
        if len(patches) == 0:
            return []
        patches = self._check(patches)
        heatmap, scalar = averaged_outputs(self._outputs, patches, self.views)
        stride = patches.shape[1] / heatmap.shape[-1]
        return [[PointerEstimate(tip, direction, score) for tip, direction, score in
                 peaks_to_image(patch_peaks, stride, IDENTITY)] for patch_peaks in self.peaks(heatmap, scalar)]

    def peaks(self, heatmap: Tensor, scalar: Tensor) -> list[list[Peak]]:
        """This method's read-out of network outputs: its peak settings applied by `inference.extract_peaks`."""
        return extract_peaks(heatmap, scalar, self.threshold, self.min_distance, direction=self.direction,
                             residual_threshold=self.residual_threshold, sigma=self.config.sigma, score=self.score)

    def model_size_mb(self) -> float:
        """Parameters and buffers at 4 bytes each, in MiB (Table II's "Size (MB)": 59 for ResNet-18)."""
        count = sum(t.numel() for t in self.model.state_dict().values() if t.is_floating_point())
        return count * 4 / 2 ** 20

    def _check(self, patches: np.ndarray) -> np.ndarray:
        patches = np.asarray(patches)
        if patches.ndim != 4 or patches.shape[3] != 3 or patches.shape[1] != patches.shape[2]:
            raise ValueError(f"patches must be N × S × S × 3 BGR, got shape {patches.shape}")
        if patches.dtype != np.uint8:
            raise ValueError(f"patches must be uint8, got {patches.dtype}")
        if patches.shape[1] % 32:
            raise ValueError(f"patch side {patches.shape[1]} is not a multiple of 32 (the backbone's stride)")
        if patches.shape[1] != self.input_size:
            log.warning("patch side %d differs from the model's input size %d", patches.shape[1], self.input_size)
        return patches


class VDNFlipMethod(VDNMethod):
    """`--method vdn-tta`: the VDN with flip test-time augmentation, two passes per patch (`tta="flip"`;
    "dihedral" for eight). `tta="none"` is refused: that is `--method vdn`, and its results would be filed
    under vdn-tta."""

    def __init__(self, checkpoint: str | Path | None = None, device: str = "cpu", batch_size: int = 8,
                 precision: str = "auto", threshold: float | None = None, min_distance: int | None = None,
                 tta: str = "flip", direction: str = "disk", residual_threshold: float | None = RESIDUAL_THRESHOLD,
                 score: str = "joint"):
        if tta == "none":
            raise ValueError("vdn-tta with tta=none is the plain VDN: use --method vdn")
        super().__init__(checkpoint, device, batch_size, precision, threshold, min_distance, tta, direction,
                         residual_threshold, score)


class InferenceVDN(nn.Module):
    """A `VDN` (eval mode) for inference: BatchNorm folded into the (de)convolutions before it, ReLUs fused
    into the convolutions they follow (`fusion`), the body in `dtype`, the 1×1 heads in fp32 so that the
    heatmap keeps the digits its sub-pixel refinement reads."""

    def __init__(self, vdn: VDN, dtype: torch.dtype = torch.float32):
        super().__init__()
        vdn = copy.deepcopy(vdn).eval()
        body = fuse_conv_relu(fold_batchnorm(_Body(vdn.backbone, vdn.deconv)))
        self.body = body.to(dtype=dtype, memory_format=torch.channels_last)
        self.heatmap_head, self.scalar_head = vdn.heatmap_head.float(), vdn.scalar_head.float()
        self.dtype = dtype

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        features = self.body(x.to(self.dtype)).float()
        return self.heatmap_head(features), torch.tanh(self.scalar_head(features))


class _Body(nn.Module):
    def __init__(self, backbone: nn.Module, deconv: nn.Module):
        super().__init__()
        self.backbone, self.deconv = backbone, deconv

    def forward(self, x: Tensor) -> Tensor:
        return self.deconv(self.backbone.forward_features(x))
