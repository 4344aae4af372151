"""The embedded default dataset: Pointer-Synth v6, generated once (seed 0) into a cache folder and reused.

It stays generator 6's rendering while the generator has moved on to later versions: the leaderboard's
entries and every table of the docs are scored on it, and the generator renders each version to the
same bytes as when it was current.

`default_dataset_root()` names the folder (`$POINTER10K_CACHE/pointer-synth-v6`, default
`~/.cache/pointer10k/pointer-synth-v6`); `ensure_default_dataset()` builds it when missing. Two
processes asking at once are serialised by a lock file, and the dataset is generated into a
temporary folder that is renamed at the end, so nobody ever sees half a dataset.
"""

from __future__ import annotations

import fcntl
import logging
import os
from pathlib import Path


log = logging.getLogger(__name__)

DEFAULT_GENERATOR_VERSION = 6  # the generator version the default dataset is rendered by
DEFAULT_DATASET_NAME = f"pointer-synth-v{DEFAULT_GENERATOR_VERSION}"
DEFAULT_N_IMAGES = 5440
DEFAULT_SEED = 0
CACHE_ENV = "POINTER10K_CACHE"


def cache_dir() -> Path:
    """The suite's cache folder: `$POINTER10K_CACHE`, else `~/.cache/pointer10k`."""
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "pointer10k"


def default_dataset_root() -> Path:
    return cache_dir() / DEFAULT_DATASET_NAME


def is_complete(root: Path) -> bool:
    """A built dataset has its `meta.json` (written last by the builder) and the test annotations."""
    return (root / "meta.json").is_file() and (root / "annotations" / "ann_test_pointer.json").is_file()


def ensure_default_dataset(workers: int | None = None, progress: bool = True) -> Path:
    """Return the default dataset's root, generating it first (with progress bars unless not `progress`) if it
    is missing."""
    root = default_dataset_root()
    if is_complete(root):
        return root
    root.parent.mkdir(parents=True, exist_ok=True)
    with open(root.parent / f".{root.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # a second run waits here, then finds the finished dataset
        try:
            if not is_complete(root):
                from pointer10k.synth import make_synthetic

                log.info("building the default Pointer-Synth dataset (generator %d, %d images, seed %d) into %s",
                         DEFAULT_GENERATOR_VERSION, DEFAULT_N_IMAGES, DEFAULT_SEED, root)
                # make_synthetic fills a temporary sibling and renames it whole, extras and templates included.
                make_synthetic(root, n_images=DEFAULT_N_IMAGES, seed=DEFAULT_SEED, workers=workers, force=root.exists(),
                               progress=progress, version=DEFAULT_GENERATOR_VERSION)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return root
