"""File helpers shared by every layer of `model`: the sha256 of a file's bytes, and atomic writes
(a temporary file in the output's folder, flushed and fsynced, then renamed over it)."""

from __future__ import annotations

import contextlib
import hashlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO


class OutputWriteError(OSError):
    """An output file could not be written; the previous file, if any, is intact. The message
    names the output (`path`), not the input."""

    def __init__(self, path: str | Path, exc: BaseException):
        self.path = Path(path)
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        super().__init__(getattr(exc, "errno", None), f"cannot write {str(path)!r}: {reason}")

    def __str__(self) -> str:
        return str(self.strerror)


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, as hex."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _temp_name(target: Path) -> Path:
    """A fresh hidden name beside `target`, keeping its suffix (some writers pick the format
    by it)."""
    return target.with_name(f".{target.stem}.{secrets.token_hex(4)}.tmp{target.suffix}")


def _fsync_folder(folder: Path) -> None:
    with contextlib.suppress(OSError):  # not every file system syncs a folder
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside `path` for a writer that takes a path: once the block ends, the
    file there is fsynced and renamed to `path`. On any error the temporary file is removed and
    `path` is left as it was; OSErrors become OutputWriteError naming `path`."""
    target = Path(path)
    tmp = _temp_name(target)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OutputWriteError):
            raise
        raise OutputWriteError(target, exc) from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_folder(target.parent)


@contextlib.contextmanager
def atomic_output(path: str | Path) -> Iterator[BinaryIO]:
    """A binary file to write `path`'s new content to (see `atomic_path`); flushed, fsynced and
    renamed over `path` when the block ends without an error. Created with the usual mode
    (0666 less the umask)."""
    with atomic_path(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())


def write_atomic(path: str | Path, data: bytes | str) -> Path:
    """Write `data` (str: as UTF-8) to `path` atomically. Raises OutputWriteError naming `path`."""
    with atomic_output(path) as f:
        f.write(data.encode("utf-8") if isinstance(data, str) else data)
    return Path(path)
