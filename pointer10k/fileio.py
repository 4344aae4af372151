"""Atomic outputs: a file or a whole folder appears complete or not at all, and is never overwritten by accident.

Every writer of the suite goes through these helpers: a temporary sibling is written first and
renamed into place at the end, so a crash, an error or Ctrl-C leaves no half-written output.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterable, Iterator

log = logging.getLogger(__name__)


class OutputExistsError(FileExistsError):
    """The output already exists and `force` was not given."""


def _refuse_existing(path: Path, force: bool) -> None:
    if force or not path.exists():
        return
    if path.is_dir() and not any(path.iterdir()):
        return
    raise OutputExistsError(f"{path}: output already exists (use --force to replace it)")


def _make_parents(path: Path) -> list[Path]:
    """Create the missing parent folders of `path`; return those created, deepest first."""
    created = []
    parent = path.parent
    while not parent.exists():
        created.append(parent)
        parent = parent.parent
    for folder in reversed(created):
        folder.mkdir()
    return created


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:
        with contextlib.suppress(OSError):
            folder.rmdir()


def atomic_write_bytes(path: str | Path, data: bytes, force: bool = False) -> Path:
    """Write `data` to `path` through a temporary sibling file and a rename."""
    path = Path(path)
    if path.is_dir():
        raise OutputExistsError(f"{path}: is a folder, expected a file path")
    _refuse_existing(path, force)
    created = _make_parents(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp makes 0600; give what open() would
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        _remove_empty(created)
        raise
    return path


def current_umask() -> int:
    """The process umask (reading it means setting it, so it is set straight back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | Path, text: str, force: bool = False) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"), force)


def json_bytes(obj: Any, indent: int | None = None) -> bytes:
    """Deterministic UTF-8 JSON (NaN/inf refused, since they are not JSON), newline-terminated."""
    return (json.dumps(obj, ensure_ascii=False, allow_nan=False, indent=indent) + "\n").encode("utf-8")


def atomic_write_json(path: str | Path, obj: Any, force: bool = False, indent: int | None = None) -> Path:
    return atomic_write_bytes(path, json_bytes(obj, indent), force)


@contextlib.contextmanager
def atomic_output_dir(path: str | Path, force: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling folder to fill; on success it replaces `path`, on any failure it vanishes.

    A non-empty existing `path` is refused unless `force`; with `force` it is replaced only once the
    new content is complete.
    """
    path = Path(path)
    _refuse_existing(path, force)
    created = _make_parents(path)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        os.chmod(tmp, 0o777 & ~current_umask())  # mkdtemp makes 0700; give what mkdir() would
        yield tmp
        old = None
        if path.exists() or path.is_symlink():
            old = path.parent / f".{path.name}.{tmp.name.rsplit('.', 2)[-2]}.old"
            os.replace(path, old)
        os.replace(tmp, path)
        if old is not None:
            if old.is_dir() and not old.is_symlink():
                shutil.rmtree(old)
            else:
                old.unlink()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(created)
        raise


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def manifest_hash(root: str | Path, relpaths: Iterable[str]) -> str:
    """sha256 of the manifest lines "<sha256 of file>  <relative path>\\n" for `relpaths`, in sorted order.

    The same as `sha256sum` output over those files, sorted by path and hashed again; it depends only
    on file contents and names, so identical inputs give identical hashes.
    """
    root = Path(root)
    lines = [f"{sha256_file(root / rel)}  {rel}\n" for rel in sorted(relpaths)]
    return hashlib.sha256("".join(lines).encode("utf-8")).hexdigest()
