"""Output files that cannot lie: written under a temporary name, renamed when complete.

A run cut by a full disk, an error or a signal then leaves either the previous file or none, never
a truncated one that a reader would take as valid. Errors name the file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from crane_pin.exceptions import OutputError

__all__ = ["OutputError", "atomic_path", "atomic_write", "write_text"]


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **open_kw: Any) -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; on success flush, fsync and rename it to ``path``.

    Parameters
    ----------
    path : str or Path
        The final file.
    mode : str
        ``"w"`` (text, UTF-8 unless ``encoding`` is given) or ``"wb"``.

    Raises
    ------
    OutputError
        ``"<path>: cannot write (<reason>)"``; the temporary file is removed and ``path`` is left
        as it was.
    """
    if "b" not in mode:
        open_kw.setdefault("encoding", "utf-8")
    with _replacing(Path(path), ".part") as (fd, _), os.fdopen(fd, mode, **open_kw) as fh:
        yield fh


def atomic_path(path: str | Path) -> contextlib.AbstractContextManager[Path]:
    """Like :func:`atomic_write` for writers that take a file name (``savefig``, ``savez``,
    ``to_parquet``): yields a temporary path with the same suffix, renamed to ``path`` after
    the block."""
    return _atomic_path(Path(path))


@contextlib.contextmanager
def _atomic_path(path: Path) -> Iterator[Path]:
    with _replacing(path, f".part{path.suffix}") as (fd, tmp):
        os.close(fd)  # the writer opens the file by its name
        yield tmp


@contextlib.contextmanager
def _replacing(path: Path, suffix: str) -> Iterator[tuple[int, Path]]:
    """A temporary file next to ``path`` (its open descriptor and its name) that replaces
    ``path`` when the block ends: synced to disk first, with the permissions a new file gets
    (``mkstemp`` makes it 0600). Removed if the block fails; an ``OSError`` becomes an
    :class:`OutputError` naming ``path``."""
    tmp = None
    try:
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
        tmp = Path(name)
        yield fd, tmp
        sync = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(sync)
        finally:
            os.close(sync)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_write`); returns the path."""
    with atomic_write(path) as fh:
        fh.write(text)
    return Path(path)


def _umask() -> int:
    """The process umask, read from ``/proc`` where it can be: setting it to read it back, even
    for a moment, gives a file another thread creates meanwhile the wrong permissions."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0)
    os.umask(mask)
    return mask
