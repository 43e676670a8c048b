"""Atomic file writing: a crash never leaves a half-written file that later loads.

Each writer writes a hidden temporary file beside the target (``.<name>.<random>.tmp`` or
``.<stem>.tmp-<random><suffix>``), fsyncs it, renames it over the target and fsyncs the directory. On any
exception (KeyboardInterrupt included) the temporary file is deleted. A process killed outright (SIGKILL,
power loss) cannot clean up: :func:`remove_stale_temp_files` removes what it left, and train.py calls it
when a run starts or resumes.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = [
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_json",
    "atomic_save",
    "is_temp_file",
    "remove_stale_temp_files",
]

_TMP_SUFFIX = ".tmp"  # atomic_write: .<name>.<random>.tmp
_TMP_MARK = ".tmp-"  # atomic_save: .<stem>.tmp-<random><suffix> (the saver may need the real suffix)


def is_temp_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a temporary file of these writers (hidden, with their marker)."""
    name = Path(path).name
    return name.startswith(".") and (name.endswith(_TMP_SUFFIX) or _TMP_MARK in name)


def remove_stale_temp_files(directory: str | os.PathLike) -> list[Path]:
    """Delete the writers' temporary files in ``directory`` (not recursive), left by a killed process.

    Only call it where no other process is writing at the same time. Returns the removed paths."""
    removed = []
    directory = Path(directory)
    if not directory.is_dir():
        return removed
    for p in directory.iterdir():
        if is_temp_file(p) and p.is_file() and not p.is_symlink():
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
                removed.append(p)
    return removed


def _fsync_dir(directory: Path) -> None:
    """Persist a rename (best effort: not every platform or file system lets a directory be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **kwargs):
    """Open a temporary file beside ``path``; on success fsync it and rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=_TMP_SUFFIX, dir=path.parent)
    try:
        try:
            f = os.fdopen(fd, mode, **kwargs)
        except BaseException:
            os.close(fd)
            raise
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def atomic_write_bytes(path, data: bytes | str) -> None:
    with atomic_write(path, "wb") as f:
        f.write(data.encode() if isinstance(data, str) else data)


def atomic_write_text(path, text: str) -> None:
    with atomic_write(path, "w", encoding="utf-8") as f:
        f.write(text)


def atomic_write_json(path, obj: Any, *, allow_nan: bool = True) -> None:
    """``obj`` as indented JSON; ``allow_nan=False`` refuses NaN/inf (``ValueError``) so the file is strict JSON."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=str, allow_nan=allow_nan) + "\n")


def atomic_save(path, saver: Callable[[str], None]) -> None:
    """Call ``saver(tmp_path)`` (e.g. ``model.save``) and rename the result over ``path``.

    The temporary name keeps the final suffix, so savers that append ``.zip`` when it is missing
    (SB3) write exactly the file we rename. If the saver fails, the temporary file is deleted.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}{_TMP_MARK}", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        saver(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)
