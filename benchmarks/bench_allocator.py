"""The runner's patch rate with and without `benchmark.allocator.keep_freed_memory`, in alternating fresh processes.

    python benchmarks/bench_allocator.py [--method vdn] [--rounds 2]

Each round runs `python -m benchmark.run --method M --quiet` twice in new processes (allocator
settings are process-wide and last for the process): once with `keep_freed_memory` replaced by a
no-op, once as shipped. It prints the Table II rate of each run; the answers are the same.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

RUN = ("import sys, benchmark.run as r\n"
       "if sys.argv[1] == 'off': r.keep_freed_memory = lambda: False\n"
       "raise SystemExit(r.main(['--method', sys.argv[2], '--out', sys.argv[3], '--force', '--quiet']))")


def rate(setting: str, method: str, out: Path) -> tuple[float, bool]:
    """(patches/s, allocator setting recorded) of one runner process."""
    subprocess.run([sys.executable, "-c", RUN, setting, method, str(out)], check=True, stdout=subprocess.DEVNULL)
    timing = json.loads((out / "timing.json").read_text())
    return timing[f"{timing['unit']}_per_s"], timing["malloc_keeps_freed_memory"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", default="vdn")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(1, args.rounds + 1):
            off, _ = rate("off", args.method, Path(tmp) / "off")
            on, kept = rate("on", args.method, Path(tmp) / "on")
            print(f"round {round_}: default malloc {off:.1f} patches/s, freed memory kept {on:.1f} patches/s "
                  f"({on / off - 1:+.0%}; recorded: {kept})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
