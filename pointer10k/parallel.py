"""A thread-pool map with a progress bar that stops promptly on the first failure or Ctrl-C."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, TypeVar

from tqdm import tqdm

T = TypeVar("T")
R = TypeVar("R")


def thread_map(fn: Callable[[T], R], items: Iterable[T], workers: int, desc: str, progress: bool = True,
               leave: bool = True) -> list[R]:
    """`[fn(x) for x in items]` on `workers` threads, in order; on an error the queued work is cancelled.

    Threads suit the work here (file copies, OpenCV decode/resize/encode release the GIL). Running
    tasks finish before the error propagates, so nothing writes into a folder being cleaned up.
    """
    items = list(items)
    pool = ThreadPoolExecutor(max_workers=max(1, workers))
    try:
        results = list(tqdm(pool.map(fn, items), total=len(items), desc=desc, unit="img",
                            disable=not progress, leave=leave))
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return results
