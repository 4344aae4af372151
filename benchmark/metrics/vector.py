"""The joint vector metric of DESIGN §6: similarity = OKS × VDS of the same pair, same COCO machinery.

A pointer counts only where both its tip and its direction are right.
"""

from __future__ import annotations

import numpy as np
from pycocotools.cocoeval import COCOeval

from .oks import PointerEval
from .vds import VDSeval


def vector_similarity(oks_value: np.ndarray, vds_value: np.ndarray) -> np.ndarray:
    return oks_value * vds_value


class VectorEval(PointerEval):
    """COCOeval with the OKS of each pair replaced by OKS × VDS."""

    def computeOks(self, imgId, catId):  # noqa: N802, N803 — pycocotools' seam and names
        tip = COCOeval.computeOks(self, imgId, catId)
        if len(tip) == 0:
            return []
        return vector_similarity(tip, VDSeval.computeOks(self, imgId, catId))
