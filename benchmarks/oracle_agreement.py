"""Which losses of a reading run each oracle explains: its pointers cross-tabulated against its two oracle runs.

    python benchmarks/oracle_agreement.py results/read/vdn-ens-tta-rect-s34 \
        --oracle-pointers results/read/oracle-pointers-s32 --oracle-homography results/read/vdn-ens-rect-oh-s34

A run with real pointers and real matching loses a pointer to its matching (the `--oracle-pointers` run,
true pointers through the matched homography, misses it too), to its pointers (the `--oracle-homography`
run of the same method misses it too), or to neither alone: both oracle runs read it within the tolerance
and the run does not, because the two errors add up or because the method, shown a frontal view cut
through a slightly wrong homography, finds another pointer there. The script prints the 2 × 2 table of
the two oracles with the run's share within the tolerance in each cell, and the pointers of the last kind
by family and by how far the run missed. It reads `readings.csv` of each folder as data and writes nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

KEY = ["image_id", "meter_id", "pointer_id"]


def within(run: Path, tolerance: float) -> pd.DataFrame:
    """A run's rows indexed by pointer, with `ok`: read (no failure) within ±`tolerance` % of span."""
    rows = pd.read_csv(run / "readings.csv").set_index(KEY)
    rows["ok"] = (rows.error_pct.abs() <= tolerance) & rows.failure.isna()
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a `benchmark.read` output folder with real pointers and matching")
    parser.add_argument("--oracle-pointers", type=Path, required=True, help="the `--oracle-pointers` run's folder")
    parser.add_argument("--oracle-homography", type=Path, required=True,
                        help="the same method's `--oracle-homography` run's folder")
    parser.add_argument("--tolerance", type=float, default=5.0, help="%% of span (default 5)")
    args = parser.parse_args()
    run = within(args.run, args.tolerance)
    by_h, by_p = within(args.oracle_pointers, args.tolerance), within(args.oracle_homography, args.tolerance)
    if not set(run.index) == set(by_h.index) == set(by_p.index):
        raise SystemExit("the three runs do not hold the same labelled pointers: give runs of one split of one dataset")
    table = pd.DataFrame({"matching right": by_h.ok.reindex(run.index), "pointers right": by_p.ok.reindex(run.index),
                          "run right": run.ok})
    cells = table.groupby(["matching right", "pointers right"])["run right"].agg(pointers="size", run_within="mean")
    cells["run_within"] = (100 * cells.run_within).round(2)
    print(f"{args.run.name}: {100 * run.ok.mean():.2f} % of {len(run)} pointers within ±{args.tolerance:g} % of span\n")
    print(cells.to_string(), "\n")
    lost = run[table["matching right"] & table["pointers right"] & ~table["run right"]]
    print(f"lost where both oracles read within ±{args.tolerance:g} %: {len(lost)} pointers "
          f"({100 * len(lost) / len(run):.2f} points)")
    if len(lost):
        family = lost.meter_type.str.split("-").str[1]
        error = lost.error_pct.abs()
        bins = ["≤ 10 %", "10–25 %", "> 25 %"]
        size = pd.cut(error, [0, 10, 25, float("inf")], labels=bins).astype(str)
        size[lost.failure.notna()] = "failed: " + lost.failure[lost.failure.notna()]
        table = pd.crosstab(family.rename("family"), size.rename("missed by"), margins=True, margins_name="all")
        print(table[[c for c in bins if c in table] + [c for c in table if c not in bins]].to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
