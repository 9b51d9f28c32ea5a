"""Run `ceci serve` as a subprocess on a free loopback port: for the soak bench and the
shutdown tests.

The server binds 127.0.0.1 on a port that was free a moment before (asked of the OS); it is ready
when GET /healthz answers 200 (uvicorn binds only after the model has loaded, and /healthz needs
no token). Its stderr is collected line by line in a background thread, so
callers can wait for a log line.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType

import httpx

REPO_ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def proc_status_kb(pid: int, key: str) -> int:
    """A `kB` field of /proc/<pid>/status (e.g. VmRSS, VmHWM)."""
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    raise LookupError(f"/proc/{pid}/status has no {key}")


class LiveServerError(RuntimeError):
    """The server did not start, or did not log what was awaited; the message has its log tail."""


class LiveServer:
    """A `ceci serve` process; use as a context manager (it is killed on exit if still running)."""

    def __init__(self, env: Mapping[str, str] | None = None, start_timeout_s: float = 90.0):
        self.env = {**os.environ, **(env or {})}
        self.start_timeout_s = start_timeout_s
        self.lines: list[str] = []
        self.port = 0
        self._changed = threading.Condition()
        self._eof = False
        self.proc: subprocess.Popen[str] | None = None

    # ----------------------------------------------------------------- lifecycle
    def start(self) -> LiveServer:
        """Start the process and wait for /healthz; LiveServerError if this one already runs
        (a second start would leave the first process running, unowned)."""
        if self.proc is not None and self.proc.poll() is None:
            raise LiveServerError(f"the server (pid {self.proc.pid}) is already running")
        self.port = free_port()
        cmd = [
            sys.executable,
            "-m",
            "service.cli.main",
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
        ]
        self.proc = subprocess.Popen(
            cmd,
            cwd=REPO_ROOT,
            env=self.env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        threading.Thread(target=self._read, daemon=True).start()
        deadline = time.monotonic() + self.start_timeout_s
        while time.monotonic() < deadline and self.proc.poll() is None:
            try:
                if httpx.get(f"{self.base_url}/healthz", timeout=5.0).status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        raise LiveServerError(f"the server did not become ready; log tail:\n{self.tail()}")

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stderr is not None
        for line in self.proc.stderr:
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()
        with self._changed:
            self._eof = True
            self._changed.notify_all()

    def wait_for(self, pattern: re.Pattern[str] | str, timeout_s: float) -> re.Match[str]:
        """The first log line matching `pattern` (searched from the start of the log)."""
        regex = re.compile(pattern) if isinstance(pattern, str) else pattern
        deadline = time.monotonic() + timeout_s
        seen = 0
        with self._changed:
            while True:
                for line in self.lines[seen:]:
                    found = regex.search(line)
                    if found is not None:
                        return found
                seen = len(self.lines)
                left = deadline - time.monotonic()
                if self._eof or left <= 0:
                    break
                self._changed.wait(min(left, 0.5))
        raise LiveServerError(f"no log line matched {regex.pattern!r}; log tail:\n{self.tail()}")

    def tail(self, n: int = 20) -> str:
        return "\n".join(self.lines[-n:])

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def terminate(self) -> None:
        """Send SIGTERM (a graceful stop)."""
        assert self.proc is not None
        self.proc.send_signal(signal.SIGTERM)

    def wait(self, timeout_s: float) -> int:
        assert self.proc is not None
        return self.proc.wait(timeout=timeout_s)

    def rss_kb(self) -> int:
        """The server's resident set size now (VmRSS from /proc/<pid>/status), in KiB."""
        return proc_status_kb(self.pid, "VmRSS")

    def __enter__(self) -> LiveServer:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=30)
