"""Pointer-Synth: procedural analog-meter photographs with exact pointer labels (the embedded default dataset)."""

from .generate import DEFAULT_IMAGES, join_extras, make_synthetic, select_types, synthesize
from .render import render_image
from .types import FAMILIES, N_TYPES, POINTER_STYLES, TEMPLATE_SIZE, MeterType, make_type, meter_types

__all__ = ["synthesize", "make_synthetic", "join_extras", "select_types", "render_image", "meter_types",
           "make_type", "MeterType", "FAMILIES", "POINTER_STYLES", "N_TYPES", "TEMPLATE_SIZE", "DEFAULT_IMAGES"]
