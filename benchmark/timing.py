"""Table II figures: the method's own speed (after warm-up, no I/O, no patch making) and its environment."""

from __future__ import annotations

import os
import platform
import time
from dataclasses import dataclass, field
from importlib import metadata

from .allocator import keeps_freed_memory

LIBRARIES = ("numpy", "torch", "opencv-python-headless", "pycocotools", "scikit-image", "scipy", "pandas")


@dataclass
class MethodClock:
    """Accumulates the wall time spent inside a method's predict calls, and how many items they read."""

    seconds: float = 0.0
    items: int = 0
    calls: int = 0
    warmup_seconds: float = 0.0
    warmup_items: int = 0
    _start: float = field(default=0.0, repr=False)

    def start(self) -> None:
        self._start = time.perf_counter()

    def stop(self, items: int, warmup: bool = False) -> None:
        elapsed = time.perf_counter() - self._start
        if warmup:
            self.warmup_seconds += elapsed
            self.warmup_items += items
        else:
            self.seconds += elapsed
            self.items += items
            self.calls += 1

    @property
    def rate(self) -> float | None:
        """Items per second over the timed (post warm-up) calls, None if nothing was timed."""
        return self.items / self.seconds if self.seconds > 0 and self.items else None


def library_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return versions


def thread_counts() -> dict[str, int]:
    """Threads available to the method: torch intra-op threads, OpenCV threads, visible CPU cores."""
    import cv2
    import torch

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    return {"torch": torch.get_num_threads(), "opencv": cv2.getNumThreads(), "cpu_cores": cores}


def device_name(method) -> str:
    """The device a method runs on (its `device` attribute, else cpu), with the CPU or GPU model."""
    device = str(getattr(method, "device", "cpu"))
    if device.startswith("cuda"):
        import torch

        if torch.cuda.is_available():
            return f"{device} ({torch.cuda.get_device_name(torch.device(device))})"
    processor = platform.processor() or platform.machine()
    return f"{device} ({processor})" if processor else device


def timing_record(method, clock: MethodClock, unit: str, batch_size: int, n_images: int,
                  total_seconds: float) -> dict:
    """The `timing.json` content of one run."""
    size = method.model_size_mb() if hasattr(method, "model_size_mb") else None
    return {
        "method": getattr(method, "name", type(method).__name__),
        f"{unit}_per_s": clock.rate,
        "unit": unit,
        "timed_items": clock.items,
        "timed_seconds": clock.seconds,
        "timed_calls": clock.calls,
        "warmup_items": clock.warmup_items,
        "warmup_seconds": clock.warmup_seconds,
        "model_size_mb": size,
        "batch_size": batch_size,
        "device": device_name(method),
        "threads": thread_counts(),
        "malloc_keeps_freed_memory": keeps_freed_memory(),
        "n_images": n_images,
        "total_seconds": total_seconds,
        "libraries": library_versions(),
        "platform": platform.platform(),
    }
