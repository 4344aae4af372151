"""Pointer-Synth tail labels against rendered pixels: how far each label is from what a person would click.

For every design of the default pool and a few drawn readings, each pointer is drawn alone at template
scale; its visible pixels are those not under the over-layer (caps, discs, window housing, bezel), outside
the plate, or under a pointer drawn after it. The label is compared with the visible pixel closest to the
true tail: a label more than 2 px nearer the true tail than any visible pixel sits on a hidden part, one
more than 2 px farther skips visible pixels.

    python benchmarks/tail_label_audit.py --trials 6
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

from pointer10k.synth import meter_types
from pointer10k.synth import pointers as ptr
from pointer10k.synth.dial import render_layers
from pointer10k.synth.render import place_pointers
from pointer10k.synth.types import TEMPLATE_SIZE

_CENTRES = np.mgrid[0:TEMPLATE_SIZE, 0:TEMPLATE_SIZE] + 0.5  # pixel centres (y, x), template px


def _nearest(mask: np.ndarray, point: np.ndarray) -> float:
    """Distance from `point` to the nearest pixel centre of `mask` (inf if empty)."""
    if not mask.any():
        return float("inf")
    ys, xs = _CENTRES[0][mask], _CENTRES[1][mask]
    return float(np.hypot(xs - point[0], ys - point[1]).min())


def audit(trials: int) -> pd.DataFrame:
    """One row per placed pointer: family, role, style and the label's error against the pixels."""
    shape = (TEMPLATE_SIZE, TEMPLATE_SIZE)
    rows = []
    for m in meter_types():
        _, over, sil = render_layers(m.type_id, m)
        hidden = (over[..., 3] > 127) | (sil < 128)
        for trial in range(trials):
            placed, draws = place_pointers(np.random.default_rng([99, m.type_id, trial]), m)
            masks = [ptr.pointer_mask(shape, *d) > 127 for d in draws]
            for p in placed:
                if p.tail_visible is None:
                    continue
                pivot = np.asarray(m.dials[p.dial_index].pivot, float)
                rank = next(i for i, d in enumerate(draws) if d[0] is p.spec and np.array_equal(d[1], p.tip))
                later = np.zeros(shape, bool)
                for mask in masks[rank + 1:]:
                    later |= mask
                seen = ptr.pointer_mask(shape, p.spec, p.tip, pivot, p.tail_true) > 127
                seen &= ~hidden & ~later
                nearest = _nearest(seen, p.tail_true)
                rows.append({"family": m.family, "role": p.spec.role, "style": p.spec.style,
                             "error_px": float(np.linalg.norm(p.tail_visible - p.tail_true)) - nearest})
    return pd.DataFrame(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=6, help="readings drawn per design")
    args = parser.parse_args()
    df = audit(args.trials)
    df["hidden_part"] = df.error_px < -2
    df["skips_pixels"] = df.error_px > 2
    df["off_by_2px"] = df.hidden_part | df.skips_pixels
    table = df.groupby("role")[["hidden_part", "skips_pixels", "off_by_2px"]].agg(["sum", "mean"])
    print(f"{len(df)} labelled pointers, {args.trials} readings per design; tail label vs the visible pixel "
          f"closest to the true tail (template px)")
    print(table.to_string(float_format=lambda v: f"{v:.3f}"))
    print(f"all: {int(df.off_by_2px.sum())} of {len(df)} ({df.off_by_2px.mean():.1%}) more than 2 px off")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
