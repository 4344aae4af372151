"""`torch.load` of untrusted files with `weights_only=True`, its failures said plainly.

torch's own message on a refused file advises loading it with `weights_only=False`, which can run code;
these messages never repeat that advice, and tell a damaged file from one with disallowed content.
"""

from __future__ import annotations

import pickle
import warnings
from pathlib import Path
from typing import Any, Mapping

import torch


def load_weights_only(path: str | Path, what: str) -> Any:
    """The content of torch file `path`, loaded with `weights_only=True` onto the CPU; ValueError naming the
    file, `what` it should have been and why it is not, otherwise."""
    path = Path(path)
    if path.is_file() and path.stat().st_size == 0:
        raise ValueError(f"{path}: empty file, not a {what} (an interrupted copy or download?)")
    try:
        with warnings.catch_warnings():  # e.g. "Detected pickle protocol 4": noise beside the error below
            warnings.simplefilter("ignore", UserWarning)
            return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        if "global" in str(e).lower():  # "Unsupported global: GLOBAL os.system was not an allowed global"
            reason = ("it holds objects other than tensors and plain data, which are never loaded "
                      "(files load with weights_only=True)")
        else:  # "Unsupported operand 148": random bytes, a truncated pickle
            reason = "the file is damaged or was not written by torch.save"
    except Exception as e:  # missing, a folder, a truncated zip archive
        reason = str(e) or type(e).__name__
    raise ValueError(f"{path}: not a loadable {what}: {reason}") from None


def check_finite(state: Mapping[str, torch.Tensor], where: str) -> None:
    """ValueError naming the first floating-point tensor of `state` that holds NaN or infinite values: such
    weights predict nothing (and train on a NaN loss) without any other sign."""
    for name, tensor in state.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise ValueError(f"{where}: field state_dict: {name!r} holds NaN or infinite values")
