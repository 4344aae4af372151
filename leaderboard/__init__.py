"""Accepted results, one file per entry, and the built leaderboard."""

import pointer10k  # noqa: F401  (sets the offline environment before any albumentations import)
