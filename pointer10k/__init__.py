"""Pointer-10K dataset tooling: VIA → COCO, splits, resizing, statistics and the Pointer-Synth generator."""

__version__ = "0.1.0"
