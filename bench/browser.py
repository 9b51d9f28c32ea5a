"""Headless Chromium for the viewer's browser test and bench: the system's Chromium (Debian's
`chromium` package), driven by Playwright. Never `playwright install`: that downloads a browser
of its own, which this project's machines cannot fetch.

`browser_missing()` says why no browser can run here (None when one can); `open_browser()` starts
one with a fresh, empty profile and the flags that work on these machines, and cleans both up.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

CHROMIUM_PATHS = ("/usr/bin/chromium", "/usr/bin/chromium-browser")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
VIEWPORT_SIZE = (1366, 768)  # a laptop screen


def chromium_path() -> str | None:
    """`$CECI_CHROMIUM`, else the system's Chromium, else None."""
    given = os.environ.get("CECI_CHROMIUM")
    candidates = [given] if given else [*CHROMIUM_PATHS, shutil.which("chromium") or ""]
    for path in candidates:
        if path and os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    return None


def browser_missing() -> str | None:
    """Why the browser cannot run here, or None."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the Python package playwright is not installed (it is a dev dependency)"
    if chromium_path() is None:
        return (
            "no Chromium found (/usr/bin/chromium): install Debian's package, "
            "`apt-get install -y chromium` (.ci/run does), or set CECI_CHROMIUM"
        )
    return None


@contextmanager
def open_browser() -> Iterator[Any]:
    """A Playwright browser context (the system's Chromium, a new empty profile)."""
    from playwright.sync_api import ViewportSize, sync_playwright

    path = chromium_path()
    if path is None:
        raise RuntimeError(browser_missing() or "no Chromium")
    profile = tempfile.mkdtemp(prefix="ceci-chromium-")
    try:
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                profile,
                executable_path=path,
                headless=True,
                args=FLAGS,
                viewport=ViewportSize(width=VIEWPORT_SIZE[0], height=VIEWPORT_SIZE[1]),
            )
            try:
                yield context
            finally:
                context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
