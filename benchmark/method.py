"""The method interface (DESIGN §8): a method turns an image and its meter boxes into pointers.

Two shapes are supported. An `ImageMethod` sees the whole BGR image and the meter boxes. A
`PatchMethod` sees batches of square meter patches made by the suite's patch protocol
(`benchmark.geometry`), and answers in patch pixels; the runner maps the answers back to the
original image. Neither ever receives ground-truth pointers.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from pointer10k.protocol import PATCH_SCALE

Point = tuple[float, float]
Box = tuple[float, float, float, float]

BUILTIN_METHODS = {
    "vdn": "baselines.vdn.method:VDNMethod",
    "vdn-tta": "baselines.vdn.method:VDNFlipMethod",
    "vdn-ensemble": "baselines.vdn.ensemble:VDNEnsembleMethod",
    "hough": "baselines.hough.method:HoughMethod",
}


@dataclass(frozen=True)
class MeterBox:
    """A meter to read: its id and dial-plate box [x, y, w, h] in image pixels."""

    id: int
    bbox: Box


@dataclass(frozen=True)
class PointerEstimate:
    """A detected pointer: tip, tail → tip direction (any non-zero length), confidence."""

    tip: Point
    direction: Point
    score: float
    meter_id: int | None = None


class _Method(ABC):
    """What every method may declare beside its predictions."""

    def side_outputs(self) -> list[Path]:
        """Folders the method itself writes (a debug folder), for the runner to check like its own output."""
        return []


class ImageMethod(_Method):
    """A method that reads whole images."""

    name: str = "image-method"

    @abstractmethod
    def predict(self, image_bgr: np.ndarray, meters: Sequence[MeterBox]) -> list[PointerEstimate]:
        """Pointers of all `meters` of one image, in original image pixels."""


class PatchMethod(_Method):
    """A method that reads meter patches of `input_size`² pixels (BGR uint8), in batches.

    `frontal_patch_scale`: the side of the frontal patch that `benchmark.read --rectify` cuts for it, as a
    multiple of the template box's longer side, or a tuple of sides whose pointers are pooled; by default
    the patch protocol's 1.25, the patches a method is built for (`benchmark.reading.rectify`).
    """

    name: str = "patch-method"
    input_size: int = 256
    frontal_patch_scale: float | tuple[float, ...] = PATCH_SCALE

    @abstractmethod
    def predict_patches(self, patches: np.ndarray) -> list[list[PointerEstimate]]:
        """For an N × S × S × 3 batch, one list of pointers per patch, in patch pixels."""

    def model_size_mb(self) -> float | None:
        """Size of the method's parameters in MB (Table II), or None where it has none."""
        return None


def add_method_option_argument(parser: argparse.ArgumentParser) -> None:
    """The repeatable `--method-option KEY=VALUE` flag of the CLIs that build a method (run, read, curves)."""
    parser.add_argument("--method-option", action="append", metavar="KEY=VALUE",
                        help="a constructor option of the method, repeatable (vdn: tta=flip, min_distance=1, "
                             "residual_threshold=null, score=heatmap, precision=fp32)")


def parse_method_options(items: Sequence[str] | None) -> dict[str, Any]:
    """`KEY=VALUE` strings (the `--method-option` flag) as a dict; VALUE is read as JSON where it parses
    (numbers, true/false, null), else kept as a string."""
    options: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isidentifier():
            raise ValueError(f"--method-option {item!r}: expected KEY=VALUE, e.g. min_distance=1 or tta=flip")
        try:
            options[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            options[key.strip()] = value
    return options


def load_method(spec: str, method_options: dict[str, Any] | None = None, **options) -> ImageMethod | PatchMethod:
    """Instantiate a built-in method (`vdn`, `vdn-tta`, `vdn-ensemble`, `hough`) or a plugin given as
    `package.module:ClassName`.

    `options` (the runner's checkpoint, device, batch_size) are passed to the constructor where it
    accepts them; `method_options` (a user's `--method-option`s) must all be accepted, else ValueError.
    """
    target = BUILTIN_METHODS.get(spec, spec)
    module_name, sep, class_name = target.partition(":")
    if not sep or not module_name or not class_name:
        raise ValueError(f"method {spec!r}: expected one of {', '.join(BUILTIN_METHODS)} or package.module:ClassName")
    try:
        cls = getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"method {spec!r}: cannot load {target}: {e}") from None
    if not (isinstance(cls, type) and issubclass(cls, (ImageMethod, PatchMethod))):
        raise ValueError(f"method {spec!r}: {target} is not an ImageMethod or PatchMethod subclass")
    params = inspect.signature(cls).parameters
    accepts_any = any(p.kind is p.VAR_KEYWORD for p in params.values())
    if options.get("checkpoint") is not None and not (accepts_any or "checkpoint" in params):
        raise ValueError(f"method {spec!r} takes no checkpoint; --checkpoint is for learned methods such as vdn")
    kwargs = {k: v for k, v in options.items() if v is not None and (accepts_any or k in params)}
    flags = [k for k in (method_options or {}) if k in options]
    if flags:  # the runner reports and batches by its own value: a second route would make them disagree
        raise ValueError(f"--method-option {flags[0]}=… is set by the command's --{flags[0].replace('_', '-')}; "
                         "use that instead")
    unknown = [k for k in (method_options or {}) if not accepts_any and k not in params]
    if unknown:
        takes = ", ".join(k for k, p in params.items() if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD))
        raise ValueError(f"method {spec!r} takes no option {', '.join(map(repr, unknown))} (it takes: {takes})")
    kwargs.update(method_options or {})
    try:
        return cls(**kwargs)
    except TypeError as e:  # an option of a type the constructor cannot take (a list where it wants a name …)
        raise ValueError(f"method {spec!r}: its options were refused: {e}") from None
