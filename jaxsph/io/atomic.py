"""Atomic file replacement: write a temporary file beside the target, then ``os.replace``.

A run killed mid-write leaves either the old file or the new one, never a truncated one. The
temporary name starts with a dot, so directory listings of outputs (``snapshot_*.hdf5``) skip it.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path


def temporary_sibling(path: str | os.PathLike) -> Path:
    """A fresh, not yet existing path in the same directory as ``path`` (same file system)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


def _fsync_file(path: Path) -> None:
    """Flush ``path``'s data to disk, so the rename never publishes an empty file after a crash."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` in one step.

    The parent directory is created if needed. If the body raises, the temporary file is removed
    and ``path`` is left untouched. The writer must close the temporary file before the block ends.

    **Arguments:** `path`: the final destination.

    **Returns:** (yields) the temporary `Path` to write to.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_sibling(path)
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Replace ``path`` with ``data`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
