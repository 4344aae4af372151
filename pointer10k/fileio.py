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
import signal
import tempfile
from pathlib import Path
from typing import Any, Iterable, Iterator

log = logging.getLogger(__name__)


class OutputExistsError(FileExistsError):
    """The output already exists and `force` was not given."""


class OutputPathError(OutputExistsError, ValueError):
    """The output cannot be written at this path; both an OutputExistsError and a ValueError, so every CLI's
    existing handler reports it as bad input."""


class OutputRaceError(OutputExistsError):
    """The output did not exist when checked, but another process wrote it before this one could."""


class OutputHoldsInputError(OutputPathError):
    """The output path is one of the command's inputs, or a folder that holds one: writing it would destroy it."""


def refuse_inputs_inside(out: str | Path, inputs: Iterable[str | Path]) -> None:
    """Writing `out` must never replace or delete an input: refuse an `out` that is an input, holds one,
    or lies inside an input folder (a dataset root, an image folder), where it could replace its files."""
    root = Path(out).resolve()
    for src in inputs:
        path = Path(src).resolve()
        if path == root or root in path.parents:
            raise OutputHoldsInputError(f"{out}: the output is or contains the input {src}; choose another output path")
        if path in root.parents and path.is_dir():
            raise OutputHoldsInputError(f"{out}: the output lies inside the input folder {src}; "
                                        "choose a path outside it")


def check_output_path(path: str | Path, force: bool = False, inputs: Iterable[str | Path] = (),
                      folder: bool = False) -> None:
    """Fail now, before any work, where writing `path` at the end would fail or destroy something.

    Refused: an existing non-empty output without `force`, an output that is or holds an input, an
    existing file where the output is a `folder` (even with `force`, which replaces an earlier output
    folder, not a user's file), and a path below a file or in a folder this process may not write to
    (tried by making and removing an empty temporary folder there).
    """
    refuse_inputs_inside(path, inputs)
    path = Path(path).absolute()
    if folder:
        _refuse_file_as_folder(path)
    _refuse_existing(path, force)
    ancestor = path.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputPathError(f"{path}: cannot be created: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputPathError(f"{path}: cannot be created: no permission to write in {ancestor}")
    try:  # permission bits say nothing of pseudo or read-only file systems (/proc, a read-only mount)
        os.rmdir(tempfile.mkdtemp(dir=ancestor, prefix=".probe.", suffix=".tmp"))
    except OSError as e:
        raise OutputPathError(f"{path}: cannot be created: {ancestor} does not take new files ({e.strerror})") from None


def _holds_something(path: Path) -> bool:
    """Whether `path` is taken: a file, or a folder that is not empty (an empty one may be filled)."""
    return path.exists() and not (path.is_dir() and not any(path.iterdir()))


def _refuse_file_as_folder(path: Path) -> None:
    if path.exists() and not path.is_dir():  # a dangling link is no one's data: replaced as before
        raise OutputPathError(f"{path}: is a file, and this output is a folder; --force replaces an earlier output "
                              "folder, never a file: give another --out")


def _refuse_existing(path: Path, force: bool) -> None:
    if not _holds_something(path):
        return
    if not force:
        raise OutputExistsError(f"{path}: output already exists (use --force to replace it)")
    resolved = path.resolve()
    here = Path.cwd().resolve()
    if resolved == here or resolved in here.parents or resolved == Path.home().resolve():
        # `--out . --force` (or a folder above it, or home) would delete everything in it, not an old output
        raise OutputPathError(f"{path}: is the current folder, one above it or the home folder, and not empty; "
                              "--force replaces an earlier output, so give a folder of its own")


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


def atomic_write_bytes(path: str | Path, data: bytes, force: bool = False, inputs: Iterable[str | Path] = ()) -> Path:
    """Write `data` to `path` through a temporary sibling file and a rename; `path` may not be one of `inputs`.

    Without `force` the file is linked into place rather than renamed, so that a file another process
    wrote there after the check is never replaced (OutputRaceError); on a file system without hard
    links the rename, atomic but not exclusive, stands in.
    """
    path = Path(path).absolute()  # `Path("x").parent` is ".", but `Path(".").name` is "": work on absolute paths
    if path.is_dir():
        raise OutputExistsError(f"{path}: is a folder, expected a file path")
    check_output_path(path, force, inputs)
    created = _make_parents(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp makes 0600; give what open() would
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if force:
            os.replace(tmp, path)
        else:
            _link_exclusively(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        _remove_empty(created)
        raise
    return path


def _link_exclusively(tmp: str, path: Path) -> None:
    """Put `tmp` at `path` only if nothing is there (a hard link, then the temporary name goes)."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise OutputRaceError(f"{path}: written meanwhile by another process (use --force to replace it)") from None
    except OSError:  # no hard links here (some network and FAT file systems)
        os.replace(tmp, path)
        return
    os.unlink(tmp)


def current_umask() -> int:
    """The process umask (reading it means setting it, so it is set straight back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | Path, text: str, force: bool = False, inputs: Iterable[str | Path] = ()) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"), force, inputs)


def json_bytes(obj: Any, indent: int | None = None) -> bytes:
    """Deterministic UTF-8 JSON (NaN/inf refused, since they are not JSON), newline-terminated."""
    return (json.dumps(obj, ensure_ascii=False, allow_nan=False, indent=indent) + "\n").encode("utf-8")


def atomic_write_json(path: str | Path, obj: Any, force: bool = False, indent: int | None = None,
                      inputs: Iterable[str | Path] = ()) -> Path:
    return atomic_write_bytes(path, json_bytes(obj, indent), force, inputs)


@contextlib.contextmanager
def atomic_output_dir(path: str | Path, force: bool = False, inputs: Iterable[str | Path] = ()) -> Iterator[Path]:
    """Yield a temporary sibling folder to fill; on success it replaces `path`, on any failure it vanishes.

    A non-empty existing `path` is refused unless `force`, at the start and again at the end (another
    process may have written it meanwhile); with `force` it is replaced only once the new content is
    complete. A `path` that is one of `inputs` or holds one, or is a file, is refused even with `force`.
    """
    check_output_path(path, force, inputs, folder=True)
    path = Path(path).absolute()
    created = _make_parents(path)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        os.chmod(tmp, 0o777 & ~current_umask())  # mkdtemp makes 0700; give what mkdir() would
        yield tmp
        if not force and (path.is_symlink() or _holds_something(path)):
            raise OutputRaceError(f"{path}: written meanwhile by another process (use --force to replace it)")
        _refuse_file_as_folder(path)  # a file put there meanwhile is not an earlier output either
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


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Inside the block, SIGTERM (`kill`, a job scheduler's stop) raises KeyboardInterrupt as Ctrl-C does,
    so that temporary outputs are removed on the way out instead of being left behind; then the old handler."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread: signals cannot be handled here
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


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
