"""Share of a Pointer-Synth split's pointers read within ±5 % of span, by the background each scene was drawn on.

    python benchmarks/readings_by_background.py ~/.cache/pointer10k/pointer-synth-v9 \
        results/s40/read-oracle-v9-test results/s40/read-vdn-rect-v9-test [--small 100]

`benchmark.read` records no background: this renders each image of the reading runs again (with the
seed and generator version the dataset's `extras.json` names), notes which of `scene.BACKGROUNDS` it
drew and whether a wall (generator 8 on) stands in front of it, and tabulates the runs' `readings.csv`
by those (with `--small PX`, instead by background and whether the meter's box is under PX on its longer
side). It reads the runs and the dataset as data and writes nothing.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from pointer10k.synth import render, scene, wall
from pointer10k.synth.types import meter_types


def scene_backgrounds(root: Path, image_ids) -> dict[int, tuple[str, bool]]:
    """(background kind, wall drawn) of each built image id, by rendering its scene again."""
    meta = json.loads((root / "meta.json").read_text())
    extras = json.loads((root / "extras.json").read_text())
    version, seed = extras["generator_version"], extras["seed"]
    types = meter_types()
    seen: dict[str, object] = {}
    background_layer, draw_wall = render.background_layer, wall.draw_wall

    def spy_background(*args, **kwargs):
        out = background_layer(*args, **kwargs)
        seen["kind"] = out[1]
        return out

    def spy_wall(*args, **kwargs):
        out = draw_wall(*args, **kwargs)
        seen["wall"] = out is not None
        return out

    # Generators 8 on call it from `render`, the earlier ones through `scene.background`.
    render.background_layer = scene.background_layer = spy_background
    wall.draw_wall = spy_wall
    try:
        kinds = {}
        for image_id in tqdm(sorted(image_ids), desc="re-rendering", unit="img"):
            seen.clear()
            name = meta["source_files"][str(image_id)]
            render.render_image(seed, int(Path(name).stem.split("_")[-1]), types, version=version)
            kinds[image_id] = (str(seen["kind"]), bool(seen.get("wall", False)))
    finally:
        render.background_layer = scene.background_layer = background_layer
        wall.draw_wall = draw_wall
    return kinds


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("data", type=Path, help="the Pointer-Synth dataset the runs read (make-synthetic's output)")
    parser.add_argument("runs", type=Path, nargs="+", help="output folders of `python -m benchmark.read`")
    parser.add_argument("--small", type=float, default=None, metavar="PX",
                        help="split by meter size (box under PX px or not) instead of by wall")
    args = parser.parse_args()
    runs = {run.name: pd.read_csv(run / "readings.csv") for run in args.runs}
    ids = set().union(*(set(r.image_id) for r in runs.values()))
    kinds = scene_backgrounds(args.data, ids)
    columns = {}
    for name, rows in runs.items():
        within = (rows.error_pct.abs() <= 5) & rows.failure.isna()
        split = (rows.meter_px.map(lambda px: f"< {args.small:g} px" if px < args.small else f"≥ {args.small:g} px")
                 if args.small else rows.image_id.map(lambda i: "wall" if kinds[i][1] else "no wall"))
        by = pd.DataFrame({"background": rows.image_id.map(lambda i: kinds[i][0]), "split": split, "within": within})
        groups = by.groupby(["background", "split"]).within
        columns[(name, "±5 %")] = 100 * groups.mean()
        columns[(name, "pointers")] = groups.size()
    print(pd.DataFrame(columns).round(2).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
