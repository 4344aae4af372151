"""The conventional baseline (paper Sec. II): adaptive binarisation → thinning → Hough lines → rotation centre."""

from .method import HoughMethod
from .params import HoughParams

__all__ = ["HoughMethod", "HoughParams"]
