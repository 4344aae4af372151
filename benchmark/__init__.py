"""Scoring, patch protocol, perturbations and the one-command runner of the Pointer-10K suite."""

import pointer10k  # noqa: F401  (sets the offline environment before any albumentations import)
