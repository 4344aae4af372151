"""Pointer-10K dataset tooling: VIA → COCO, splits, resizing, statistics and the Pointer-Synth generator."""

import os

__version__ = "0.1.0"

# albumentations asks PyPI for a newer version on every import (a network call, ~0.5 s, in every worker
# process) unless this is set; the suite downloads nothing behind the user's back. Child processes inherit it.
os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
