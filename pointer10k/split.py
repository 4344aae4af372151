"""The 7:2:1 split grouped by meter type, with held-out hard types only in test (DESIGN §4).

Hard types: the candidates are the `hard_types` given, else the types whose images carry `hard: true`,
else every type; a seeded search picks the subset whose image count is closest to
hard_fraction × test ratio × N. All other groups (a type, or an untyped image on its own) are dealt
largest first to the split furthest below its target, test's target being the non-hard count that
makes the hard share exactly `hard_fraction`, capped so that test never takes more than 20 % of the
images (7:2:1 comes first; hard types holding more than that make up test alone, with a warning; hard
types too few for the hard share of a test split of 8 % leave test at 10 ± 2 % with a lower share, warned);
single-group moves and swaps then pull the share inside the ±2-point band where the group sizes allow it. In the output, `hard` says whether the type was held out.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from . import fileio
from .argtypes import int_at_least
from .coco import from_records
from .groundtruth import DatasetError, ImageRecord, load_coco
from .protocol import HARD_TEST_FRACTION, HARD_TEST_TOLERANCE, SPLIT_RATIOS, SPLITS

log = logging.getLogger(__name__)

TRAIN, VAL, TEST = SPLITS
_SUBSET_TRIALS = 256
_MAX_MOVES = 1000
# The test split may grow past its 10 % to reach the hard share, but never past twice that: 7:2:1 comes first.
MAX_TEST_SHARE = 2 * SPLIT_RATIOS["test_pointer"]


@dataclass(frozen=True)
class SplitResult:
    splits: dict[str, list[ImageRecord]]  # canonical split name → records sorted by id, `hard` set
    hard_types: tuple[str, ...]
    seed: int
    hard_fraction: float

    @property
    def hard_share(self) -> float:
        test = self.splits[TEST]
        return sum(r.hard for r in test) / len(test) if test else 0.0

    def summary(self) -> dict[str, Any]:
        """Counts per split and the split parameters (what meta.json records)."""
        return {
            "seed": self.seed,
            "hard_fraction": self.hard_fraction,
            "hard_types": list(self.hard_types),
            "hard_share_test": round(self.hard_share, 6),
            "counts": {name: {"images": len(rs), "meters": sum(len(r.meters) for r in rs),
                              "pointers": sum(len(r.pointers) for r in rs), "hard_images": sum(r.hard for r in rs)}
                       for name, rs in self.splits.items()},
        }


def split(records: Sequence[ImageRecord], seed: int = 0, hard_fraction: float = HARD_TEST_FRACTION,
          hard_types: Iterable[str] | None = None, tolerance: float = HARD_TEST_TOLERANCE) -> SplitResult:
    """Split image records 7:2:1, grouped by meter type, hard types held out in test; deterministic per seed."""
    if not 0.0 <= hard_fraction < 1.0:
        raise ValueError(f"hard_fraction must be in [0, 1), got {hard_fraction}")
    rng = np.random.default_rng(seed)
    groups: dict[str, list[ImageRecord]] = {}
    for r in sorted(records, key=lambda r: r.id):
        key = r.meter_type if r.meter_type is not None else f"\0image {r.id}"  # untyped: a group of its own
        groups.setdefault(key, []).append(r)
    types = sorted(k for k in groups if not k.startswith("\0"))
    n = len(records)

    chosen: list[str] = []
    if hard_fraction > 0:
        candidates = _candidates(groups, types, hard_types)
        if candidates:
            chosen = _pick_hard(candidates, groups, hard_fraction * SPLIT_RATIOS[TEST] * n, rng)
            flagged_left = sorted(t for t in set(candidates) - set(chosen) if any(r.hard for r in groups[t]))
            if flagged_left:
                log.info("types flagged hard but not held out (test's %.0f%% hard share is filled without them; "
                         "name the ones to hold out with --hard-types): %s", 100 * hard_fraction,
                         ", ".join(flagged_left))
        else:
            log.warning("no meter types to hold out: the test split has no hard images")
    hard = set(chosen)
    n_hard = sum(len(groups[t]) for t in chosen)

    rest = [k for k in groups if k not in hard]
    n_rest = n - n_hard
    if n_hard > MAX_TEST_SHARE * n:
        log.warning("the hard types %s hold %d of %d images, more than the %.0f%% a test split may take: test holds "
                    "only them, and the split is not 7:2:1 (choose smaller ones with --hard-types, or pass "
                    "--hard-fraction 0)", ", ".join(chosen), n_hard, n, 100 * MAX_TEST_SHARE)
    cap = max(0.0, MAX_TEST_SHARE * n - n_hard)  # non-hard images test may take
    too_few = False  # the hard types cannot give test its hard share at 10 ± 2 % of the images
    test_target = min(n_hard * (1 - hard_fraction) / hard_fraction, cap) if n_hard else SPLIT_RATIOS[TEST] * n
    if n_hard:
        lo = n_hard * (1 - hard_fraction - tolerance) / (hard_fraction + tolerance)
        hi = n_hard * (1 - hard_fraction + tolerance) / (hard_fraction - tolerance) if hard_fraction > tolerance else n
        hi = min(hi, cap)  # the cap on test wins over the band
        lo = min(lo, hi)
        # Within the hard share's band, keep test within RATIO_TOLERANCE of its 10 % where the two overlap
        # (coarse hard types can otherwise put test off 10 % with a perfect hard share).
        size_lo, size_hi = ((SPLIT_RATIOS[TEST] + d) * n - n_hard for d in (-RATIO_TOLERANCE, RATIO_TOLERANCE))
        if max(lo, size_lo) <= min(hi, size_hi):
            lo, hi = max(lo, size_lo), min(hi, size_hi)
        elif hi < size_lo:  # too few hard images for the hard share of a test split of 10 ± 2 %: 7:2:1 comes first
            lo, hi = max(size_lo, 0.0), max(size_hi, 0.0)
            too_few = True
            log.warning("the hard types %s hold only %d of %d images, too few for %.0f%% of a test split of %.0f%%: "
                        "test keeps its share and a lower hard share (flag more types hard, or name them with "
                        "--hard-types)", ", ".join(chosen), n_hard, n, 100 * hard_fraction,
                        100 * SPLIT_RATIOS[TEST])
        if not lo <= test_target <= hi:
            test_target = float(np.clip(SPLIT_RATIOS[TEST] * n - n_hard, lo, hi))
    train_val = SPLIT_RATIOS[TRAIN] + SPLIT_RATIOS[VAL]
    targets = {TRAIN: (n_rest - test_target) * SPLIT_RATIOS[TRAIN] / train_val,
               VAL: (n_rest - test_target) * SPLIT_RATIOS[VAL] / train_val, TEST: test_target}
    assignment = _deal(rest, groups, targets, rng)
    if n_hard:
        _tune_test(assignment, groups, targets, lo, hi)

    out: dict[str, list[ImageRecord]] = {name: [] for name in SPLITS}
    for key in chosen:
        out[TEST].extend(groups[key])
    for name, keys in assignment.items():
        for key in keys:
            out[name].extend(groups[key])
    out = {name: sorted((replace(r, hard=r.meter_type in hard) for r in rs), key=lambda r: r.id)
           for name, rs in out.items()}
    result = SplitResult(splits=out, hard_types=tuple(sorted(chosen)), seed=seed, hard_fraction=hard_fraction)
    empty = [name for name in SPLITS if not out[name]]
    if empty:
        log.warning("%s %s empty: the split goes by meter type and %d type(s) cannot fill all three (label more "
                    "types, or pass --hard-fraction 0 to hold none out)", " and ".join(empty),
                    "is" if len(empty) == 1 else "are", len(groups))
    if n_hard and not too_few and abs(result.hard_share - hard_fraction) > tolerance:
        log.warning("hard share of the test split is %.1f%%, outside %.0f ± %.0f%%: the meter-type groups are "
                    "too coarse for this dataset", 100 * result.hard_share, 100 * hard_fraction, 100 * tolerance)
    return result


RATIO_TOLERANCE = 0.02  # how far a split's share of the images may stray from 7:2:1 (tests/test_split.py)


def _candidates(groups: dict[str, list[ImageRecord]], types: list[str], hard_types: Iterable[str] | None) -> list[str]:
    if hard_types is not None:
        given = sorted({t.strip() for t in hard_types if t.strip()})
        unknown = [t for t in given if t not in groups]
        if unknown:
            raise DatasetError(f"--hard-types: unknown meter type(s) {', '.join(unknown)}; "
                               f"known: {', '.join(types) or '(none)'}")
        return given
    flagged = [t for t in types if any(r.hard for r in groups[t])]
    return flagged or types


def _pick_hard(candidates: list[str], groups: dict[str, list[ImageRecord]], target: float,
               rng: np.random.Generator) -> list[str]:
    """A non-empty subset of candidate types whose image count is closest to `target` (seeded random search)."""
    sizes = np.array([len(groups[t]) for t in candidates])
    best: tuple[float, list[int]] | None = None
    for _ in range(_SUBSET_TRIALS):
        total, picked = 0, []
        for i in rng.permutation(len(candidates)):
            if not picked or abs(total + sizes[i] - target) < abs(total - target):
                picked.append(int(i))
                total += int(sizes[i])
        error = abs(total - target)
        if best is None or error < best[0]:
            best = (error, picked)
    assert best is not None
    return sorted(candidates[i] for i in best[1])


def _deal(keys: list[str], groups: dict[str, list[ImageRecord]], targets: dict[str, float],
          rng: np.random.Generator) -> dict[str, list[str]]:
    """Largest group first (seeded order among equals) to the split with the largest relative deficit."""
    order = [keys[i] for i in rng.permutation(len(keys))]
    order.sort(key=lambda k: -len(groups[k]))  # stable: equal sizes keep the seeded order
    filled = {name: 0 for name in SPLITS}
    out: dict[str, list[str]] = {name: [] for name in SPLITS}
    for key in order:
        name = max(SPLITS, key=lambda s: (targets[s] - filled[s]) / targets[s] if targets[s] > 0 else -np.inf)
        out[name].append(key)
        filled[name] += len(groups[key])
    return out


def _tune_test(assignment: dict[str, list[str]], groups: dict[str, list[ImageRecord]], targets: dict[str, float],
               lo: float, hi: float) -> None:
    """Move or swap single groups between test and train/val until test's non-hard count lies in [lo, hi].

    Each step takes the move that best closes the gap to the band (then to the exact target); it stops
    when none helps. Train and val are never emptied, so tiny datasets keep every split usable.
    """
    def count(name: str) -> int:
        return sum(len(groups[k]) for k in assignment[name])

    def miss(t: float) -> float:
        return max(lo - t, t - hi, 0.0)

    def by_size(keys: Iterable[tuple[str, str]]) -> list[tuple[str, str]]:
        """One representative per (split, size): groups of equal size are interchangeable here."""
        seen: dict[tuple[str, int], tuple[str, str]] = {}
        for key, name in keys:
            seen.setdefault((name, len(groups[key])), (key, name))
        return list(seen.values())

    goal = targets[TEST]
    for _ in range(_MAX_MOVES):
        t = count(TEST)
        if miss(t) == 0:
            return
        outside = by_size((k, name) for name in (TRAIN, VAL) if len(assignment[name]) > 1 for k in assignment[name])
        inside = by_size((k, TEST) for k in assignment[TEST])
        dest = max((TRAIN, VAL), key=lambda name: (targets[name] - count(name)) / max(targets[name], 1e-9))
        options = [(t + len(groups[k]), [(k, name, TEST)]) for k, name in outside]
        options += [(t - len(groups[k]), [(k, TEST, dest)]) for k, _ in inside]
        options += [(t - len(groups[a]) + len(groups[b]), [(a, TEST, name), (b, name, TEST)])
                    for a, _ in inside for b, name in outside]
        if not options:
            return
        new_t, moves = min(options, key=lambda o: (miss(o[0]), abs(o[0] - goal)))
        if (miss(new_t), abs(new_t - goal)) >= (miss(t), abs(t - goal)):
            return
        for key, source, target in moves:
            assignment[source].remove(key)
            assignment[target].append(key)


def write_split(result: SplitResult, out_dir: str | Path, force: bool = False,
                inputs: Sequence[str | Path] = ()) -> Path:
    """Write `ann_<split>.json` for each split plus `split.json` (the summary) into `out_dir`, atomically."""
    with fileio.atomic_output_dir(out_dir, force=force, inputs=inputs) as tmp:
        for name, rs in result.splits.items():
            fileio.atomic_write_json(tmp / f"ann_{name}.json", from_records(rs))
        fileio.atomic_write_json(tmp / "split.json", result.summary(), indent=2)
    return Path(out_dir)


def parse_types(text: str | None) -> list[str] | None:
    return None if text is None else [t for t in text.split(",") if t.strip()]


def add_split_arguments(p) -> None:
    """--seed, --hard-fraction and --hard-types, shared by `split` and `build`."""
    p.add_argument("--seed", type=int_at_least(0), default=0, help="split seed (default 0)")
    p.add_argument("--hard-fraction", type=float, default=HARD_TEST_FRACTION,
                   help=f"share of hard images in test (default {HARD_TEST_FRACTION})")
    p.add_argument("--hard-types", default=None, metavar="A,B",
                   help="candidate hard types (default: types flagged hard, else all types)")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "split", help="split a COCO pointer file 7:2:1 by meter type, hard types only in test",
        description="Split one COCO pointer file into train/val/test (7:2:1 by images, grouped by meter_type; "
                    "untyped images are their own group). A chosen set of hard types goes to test only, so that "
                    "--hard-fraction of the test images are hard. Writes ann_<split>.json and split.json into DIR.")
    p.add_argument("--ann", required=True, metavar="ANN.json", help="COCO pointer file (e.g. from `convert`)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_split_arguments(p)
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    p.set_defaults(func=_run_split)


def _run_split(args) -> int:
    result = split(load_coco(args.ann), seed=args.seed, hard_fraction=args.hard_fraction,
                   hard_types=parse_types(args.hard_types))
    write_split(result, args.out, force=args.force, inputs=[args.ann])
    s = result.summary()
    counts = ", ".join(f"{name} {c['images']}" for name, c in s["counts"].items())
    print(f"wrote {args.out}: {counts} images; test hard share {100 * result.hard_share:.1f}% "
          f"({len(result.hard_types)} hard types)")
    return 0
