"""Methods scored by the suite: the reference VDN and the Hough baseline."""

import pointer10k  # noqa: F401  (sets the offline environment before any albumentations import)
