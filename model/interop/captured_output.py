"""Capturing what a C or C++ library prints to stdout, so that it never reaches the process's
output raw (Spark-DSG's loader prints notices that echo text from the file it reads)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_CAPTURE_LOCK = threading.Lock()
_MAX_CAPTURED = 16 * 1024


def _flush_c_stdout() -> None:
    with contextlib.suppress(OSError, AttributeError):  # no C library to ask
        ctypes.CDLL(None).fflush(None)


@contextmanager
def library_output() -> Iterator[list[str]]:
    """The lines a C/C++ library writes to stdout (file descriptor 1) in the block, escaped
    (control characters as \\xNN, at most 10 lines of 300 characters), instead of letting them
    reach the process's output. Serialized by a lock: fd 1 is process-wide."""
    lines: list[str] = []
    with _CAPTURE_LOCK, tempfile.TemporaryFile() as tmp:
        sys.stdout.flush()
        _flush_c_stdout()
        saved = os.dup(1)
        os.dup2(tmp.fileno(), 1)
        try:
            yield lines
        finally:
            _flush_c_stdout()
            os.dup2(saved, 1)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read(_MAX_CAPTURED).decode("utf-8", "replace")
            kept = [printable(line.strip())[:300] for line in text.splitlines() if line.strip()]
            lines.extend(kept[:10])


def printable(text: str) -> str:
    """`text` with control characters written as escapes (one line, nothing raw)."""
    return "".join(
        c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text
    )
