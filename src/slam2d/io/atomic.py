"""Atomic file writes: write to a temporary file in the target's directory, fsync, ``os.replace``.

A reader never sees a half-written file, and a writer that raises midway leaves any previous
file at ``path`` untouched (the temporary file is removed).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text"]


def _fsync_dir(directory: Path) -> None:
    """Best-effort fsync of a directory so the rename itself is durable (POSIX only)."""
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


def _temp_in(path: Path) -> Path:
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    # mkstemp creates 0600 files; give the result the permissions a plain open() would.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(name, 0o666 & ~umask)
    return Path(name)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success fsync it and ``os.replace`` it onto ``path``.

    For writers that need a file name (PIL, matplotlib, ``np.save``). The temporary name keeps
    ``path``'s suffix so format detection by extension still works. On an exception the temporary
    file is removed and ``path`` keeps its previous content. The parent directory must exist.
    """
    target = Path(path)
    try:
        tmp = _temp_in(target)
    except OSError as exc:
        raise _naming(exc, target) from None
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError):
            raise _naming(exc, target) from None
        raise
    _fsync_dir(target.parent)


def _naming(exc: OSError, target: Path) -> OSError:
    """``exc`` with the file being written as its file name (a full disk names no file itself)."""
    if exc.filename is not None and str(exc.filename) != "":
        return exc
    return OSError(exc.errno, exc.strerror or str(exc), str(target))


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Atomically replace the file at ``path`` with ``data``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
        f.flush()


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Atomically replace the file at ``path`` with ``text`` (``\\n`` line endings, not translated)."""
    atomic_write_bytes(path, text.encode(encoding))
