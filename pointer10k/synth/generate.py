"""`synthesize` (images + VIA + extras, templates on request) and `make_synthetic` (synthesize, then build the COCO dataset)."""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import shutil
import signal
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
from tqdm import tqdm

from .. import fileio
from ..portable import numpy_baseline_env, use_portable_opencv
from ..protocol import SPLITS
from .export import EXTRAS_FORMAT, EXTRAS_VERSION, extras_entry, template_jpeg, via_entry, via_project, write_templates
from .render import choose_type, render_image
from .types import (FAMILIES, GENERATOR_VERSION, N_TYPES, TEMPLATE_SIZE, MeterType, check_version, make_type,
                    meter_types)

log = logging.getLogger(__name__)

DEFAULT_IMAGES = 5440  # as many as Pointer-10K
VIA_FILE = "via_project.json"
EXTRAS_FILE = "extras.json"
TEMPLATES_DIR = "templates"
_CHUNK = 8
MAX_TYPE_ID = 99_999  # designs beyond the default pool that `--types` may name (extra training data)


def image_name(index: int) -> str:
    return f"synth_{index:06d}.jpg"


def select_types(spec: str | Sequence[str | int] | None) -> list[MeterType]:
    """Meter types by family name, type name (`synth-round-007`), id or id range (`240-739`); None: all default types.

    Families name types of the default pool (ids 0–N_TYPES−1). Ids and ranges may go beyond it, up to
    MAX_TYPE_ID: those designs expand the same way but are in no default dataset, so a training set
    rendered from them adds designs that the default val and test splits never hold.
    """
    all_types = meter_types()
    if spec is None:
        return all_types
    items = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else list(spec)
    chosen: dict[int, MeterType] = {}
    for item in items:
        if item == "":
            continue
        key = str(item)
        if key in FAMILIES:
            matched = [t for t in all_types if t.family == key]
        elif (ids := _id_range(key)) is not None:
            lo, hi = ids
            matched = [all_types[i] if i < N_TYPES else make_type(i) for i in range(lo, hi + 1)]
        else:
            matched = [t for t in all_types if t.name == key]
        if not matched:
            raise ValueError(f"unknown meter type {key!r}: expected a family ({', '.join(FAMILIES)}), a type id or "
                             f"range of ids in 0–{MAX_TYPE_ID} (0–{N_TYPES - 1} are the default pool), or a name "
                             "like synth-round-007")
        chosen.update({t.type_id: t for t in matched})
    if not chosen:
        raise ValueError(f"--types {spec!r} names no meter type: give families, type ids or names, separated by commas")
    return [chosen[k] for k in sorted(chosen)]


def _id_range(key: str) -> tuple[int, int] | None:
    """(first, last) of a type id `7` or range `240-739` within 0–MAX_TYPE_ID; None where `key` is neither."""
    lo, dash, hi = key.partition("-")
    hi = hi if dash else lo
    if not (lo.isdigit() and hi.isdigit()):
        return None
    first, last = int(lo), int(hi)
    return (first, last) if first <= last <= MAX_TYPE_ID else None


_TYPES: list[MeterType] = []  # the run's meter types, in this process (set per run, or per worker)


def _worker_init(types: list[MeterType]) -> None:
    """Each worker receives the run's types once (rather than expanding all 240 designs again).

    It runs OpenCV's portable code on one thread (one process per core; `pointer10k.portable`), so
    that its images are the same on every CPU and for any number of workers. Ctrl-C and SIGTERM (sent
    to the whole process group) are the parent's to handle: it cancels the chunks not started, the
    workers end their chunk and exit, and no worker dies under the pool's feet or prints a traceback.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    use_portable_opencv()
    _TYPES[:] = types


def _render_chunk(args: tuple[int, int, list[int], bool]):
    """Worker: render and JPEG-encode a chunk of images of one type (and that type's template if asked).

    Returns ([(index, jpeg bytes, VIA entry, extras entry)], (type id, template jpeg) or None).
    """
    version, seed, indices, with_template = args
    out = []
    template = None
    for i in indices:
        image, label = render_image(seed, i, _TYPES, version=version)
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, label.jpeg_quality])
        if not ok:
            raise RuntimeError(f"JPEG encoding failed for image {i}")
        data = buf.tobytes()
        name = image_name(i)
        out.append((i, data, via_entry(name, len(data), label), extras_entry(name, label)))
        if with_template and template is None:
            m = label.meters[0].meter_type
            template = (m.type_id, template_jpeg(m))
    return out, template


def _jobs(version: int, seed: int, n_images: int, types: list[MeterType],
          templates: bool) -> list[tuple[int, int, list[int], bool]]:
    """Chunks of image indices of one meter type each (so a worker's face cache is hit; output is order-free)."""
    by_type: dict[int, list[int]] = {}
    for i in range(n_images):
        by_type.setdefault(choose_type(seed, i, types).type_id, []).append(i)
    jobs = []
    for t in sorted(by_type):
        idx = by_type[t]
        for k in range(0, len(idx), _CHUNK):
            jobs.append((version, seed, idx[k:k + _CHUNK], templates and k == 0))
    return jobs


def synthesize(out_dir: str | Path, n_images: int, seed: int, types: str | Sequence[str | int] | None = None,
               workers: int | None = None, force: bool = False, progress: bool = True, templates: bool = False,
               version: int = GENERATOR_VERSION) -> Path:
    """Render `n_images` into `out_dir` as generator `version` does: images/*.jpg, via_project.json, extras.json
    (atomically).

    `templates`: also templates/, the frontal template of every type used, which `benchmark.read` needs;
    `make_synthetic` always writes them, a plain image run only on request (they cost ~25 ms per type).
    """
    if n_images < 1:
        raise ValueError(f"--images must be ≥ 1, got {n_images}")
    check_version(version)
    chosen = select_types(types)
    workers = max(1, workers or os.cpu_count() or 1)
    out_dir = Path(out_dir)
    vias: dict[int, dict] = {}
    extras: dict[int, dict] = {}
    with fileio.atomic_output_dir(out_dir, force=force) as tmp:
        images = tmp / "images"
        images.mkdir()
        jobs = _jobs(version, seed, n_images, chosen, templates)
        by_id = {t.type_id: t for t in chosen}
        rendered: dict[int, tuple[MeterType, bytes]] = {}
        bar = tqdm(total=n_images, desc="rendering", unit="img", disable=not progress)

        def take(result) -> None:
            results, template = result
            for i, data, via, extra in results:
                (images / image_name(i)).write_bytes(data)
                vias[i], extras[i] = via, extra
            if template is not None:
                rendered[template[0]] = (by_id[template[0]], template[1])
            bar.update(len(results))

        # Always in spawned workers, even one: a fresh process can start NumPy on its portable code
        # paths (`pointer10k.portable`), and fork after OpenCV has started threads can deadlock.
        ctx = multiprocessing.get_context("spawn")
        with numpy_baseline_env(), ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                                       initializer=_worker_init, initargs=(chosen,)) as pool:
            try:
                for result in pool.map(_render_chunk, jobs):
                    take(result)
            except BaseException:  # Ctrl-C, SIGTERM or an error: drop the chunks not started, then clean up
                pool.shutdown(wait=False, cancel_futures=True)
                raise
        bar.close()
        order = sorted(vias)
        fileio.atomic_write_json(tmp / VIA_FILE, via_project([vias[i] for i in order], "pointer-synth"))
        fileio.atomic_write_json(tmp / EXTRAS_FILE, {
            "format": EXTRAS_FORMAT, "version": EXTRAS_VERSION, "generator_version": version,
            "seed": seed, "n_images": n_images,
            "template_size": TEMPLATE_SIZE, "coordinates": "continuous image pixels; pixel (i, j) covers [i, i+1)",
            "homography": "template → image, applied to continuous template coordinates (x, y, 1)",
            "images": [extras[i] for i in order]})
        if templates:
            write_templates(tmp / TEMPLATES_DIR, rendered)
    log.info("synthesized %d images into %s", n_images, out_dir)
    return out_dir


def make_synthetic(out_root: str | Path, n_images: int = DEFAULT_IMAGES, seed: int = 0, workers: int | None = None,
                   force: bool = False, types: str | Sequence[str | int] | None = None,
                   progress: bool = True, version: int = GENERATOR_VERSION) -> Path:
    """Synthesize into a temporary folder, build the DESIGN §2 dataset at `out_root`, add extras.json and templates/.

    All of it is assembled in a temporary sibling of `out_root` that replaces it only when complete,
    so an interrupted run leaves nothing behind and an existing dataset stays as it was.
    """
    from ..build import build

    check_version(version)
    with fileio.atomic_output_dir(out_root, force=force) as final, \
            tempfile.TemporaryDirectory(dir=final.parent, prefix=f"{final.name}.synth.") as tmp:
        src = synthesize(Path(tmp) / "raw", n_images, seed, types=types, workers=workers, progress=progress,
                         templates=True, version=version)
        meta = build([src / VIA_FILE], src / "images", final, seed=seed, force=True, name="pointer-synth",
                     workers=workers, progress=progress)
        # The build names its sources by path, here a temporary folder: name the generator run instead,
        # so that meta.json too is the same for the same seed (built_at aside).
        meta["sources"] = {"generator": "pointer-synth", "generator_version": version, "seed": seed,
                           "images": n_images, "types": "all" if types is None else types,
                           "via": [{"path": VIA_FILE, "sha256": v["sha256"]} for v in meta["sources"]["via"]]}
        fileio.atomic_write_json(final / "meta.json", meta, indent=2, force=True)
        # Added after the build (whose content hash covers annotations and images only); joined by file_name.
        extras = join_extras(json.loads((src / EXTRAS_FILE).read_text()), final)
        fileio.atomic_write_json(final / EXTRAS_FILE, extras)
        shutil.copytree(src / TEMPLATES_DIR, final / TEMPLATES_DIR)
    return Path(out_root)


def join_extras(extras: dict, out_root: Path) -> dict:
    """Give each extras image its built `image_id`, `split` and built file name; rescale images the build resized."""
    meta = json.loads((out_root / "meta.json").read_text())
    id_of = {name: int(i) for i, name in meta["source_files"].items()}
    built: dict[int, tuple[str, dict]] = {}
    for split in SPLITS:
        data = json.loads((out_root / "annotations" / f"ann_{split}.json").read_text())
        for im in data["images"]:
            built[int(im["id"])] = (split, im)
    for entry in extras["images"]:
        image_id = id_of[entry["file_name"]]
        split, im = built[image_id]
        s = im["width"] / entry["width"]
        entry.update(image_id=image_id, split=split, built_file_name=im["file_name"])
        if s != 1.0:
            _scale_entry(entry, s)
            entry["width"], entry["height"] = im["width"], im["height"]
    return extras


def _scale_entry(entry: dict, s: float) -> None:
    """Scale every image-space quantity of an extras entry by `s` (the build's ≤1280 px resize)."""
    xy = lambda p: None if p is None else [round(p[0] * s, 4), round(p[1] * s, 4)]  # noqa: E731
    for m in entry["meters"]:
        m["bbox"] = [round(v * s, 4) for v in m["bbox"]]
        m["homography"] = (np.diag([s, s, 1.0]) @ np.asarray(m["homography"])).tolist()
        for d in m["dials"]:
            d["pivot"] = xy(d["pivot"])
            for p in d["scale_points"]:
                p["xy"] = xy(p["xy"])
            for p in d["pointers"]:
                p["tip"], p["tail"], p["tail_true"] = xy(p["tip"]), xy(p["tail"]), xy(p["tail_true"])
