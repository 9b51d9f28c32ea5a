"""`ceci serve` as a subprocess on a free loopback port, the one launcher of the benches and of
the tests that need a real server: ready when GET /readyz answers 200 (with the bearer token when
CECI_API_TOKEN is set), its output collected line by line, its figures read with psutil."""

from __future__ import annotations

import http.client
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence

import psutil

from bench.common import REPO_ROOT

POLL_S = 0.01


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def peak_rss_bytes(pid: int) -> int:
    """The peak resident set size (VmHWM, which psutil lacks) of a process, in bytes."""
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    raise LookupError(f"/proc/{pid}/status has no VmHWM")


class LiveServerError(RuntimeError):
    """The server did not start, or did not log what was awaited; the message has its log tail."""


class LiveServer:
    """A `ceci serve` process with `env` added to this one's and `args` after `--host --port`;
    a context manager (killed on exit if still running)."""

    def __init__(
        self,
        env: Mapping[str, str] | None = None,
        args: Sequence[str] = (),
        start_timeout_s: float = 90.0,
        cwd: str | os.PathLike[str] | None = None,
    ):
        self.env = {**os.environ, **(env or {})}
        self.cwd = cwd if cwd is not None else REPO_ROOT  # another checkout's code: its root
        self.args = list(args)
        self.start_timeout_s = start_timeout_s
        self.lines: list[str] = []
        self.port = 0
        self.cold_start_s = 0.0
        self._changed = threading.Condition()
        self._eof = False
        self.proc: subprocess.Popen[str] | None = None

    def start(self) -> LiveServer:
        """Start the process and wait for /readyz (LiveServerError if this one already runs)."""
        if self.proc is not None and self.proc.poll() is None:
            raise LiveServerError(f"the server (pid {self.proc.pid}) is already running")
        self.port = free_port()
        cmd = [sys.executable, "-m", "service.cli.main", "serve"]
        cmd += ["--host", "127.0.0.1", "--port", str(self.port), *self.args]
        self.lines, self._eof = [], False
        t0 = time.perf_counter()
        self.proc = subprocess.Popen(
            cmd,
            cwd=self.cwd,
            env=self.env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        threading.Thread(target=self._read, args=(self.proc,), daemon=True).start()
        token = self.env.get("CECI_API_TOKEN")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        while time.perf_counter() - t0 < self.start_timeout_s and self.proc.poll() is None:
            if self._status("/readyz", headers) == 200:
                self.cold_start_s = time.perf_counter() - t0
                return self
            time.sleep(POLL_S)
        raise LiveServerError(f"the server did not become ready; log tail:\n{self.tail()}")

    def _status(self, path: str, headers: Mapping[str, str]) -> int | None:
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=5.0)
        try:
            conn.request("GET", path, headers=dict(headers))
            resp = conn.getresponse()
            resp.read()
            return resp.status
        except OSError:
            return None
        finally:
            conn.close()

    def timed_posts(
        self, path: str, bodies: Mapping[str, bytes], rounds: int, warmup: int = 0
    ) -> dict[str, list[float]]:
        """Milliseconds per POST of each body, one of each per round over one keep-alive
        connection, after `warmup` untimed rounds; LiveServerError unless every answer is 200."""
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
        times: dict[str, list[float]] = {name: [] for name in bodies}
        try:
            for i in range(warmup + rounds):
                for name, body in bodies.items():
                    t0 = time.perf_counter()
                    conn.request("POST", path, body, {"Content-Type": "application/json"})
                    resp = conn.getresponse()
                    data = resp.read()
                    if i >= warmup:
                        times[name].append((time.perf_counter() - t0) * 1e3)
                    if resp.status != 200:
                        raise LiveServerError(f"POST {path}: {resp.status} {data[:300]!r}")
        finally:
            conn.close()
        return times

    def _read(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()
        with self._changed:
            self._eof = True
            self._changed.notify_all()

    def wait_for(
        self, pattern: re.Pattern[str] | str, timeout_s: float, count: int = 1
    ) -> re.Match[str]:
        """The `count`-th log line matching `pattern` (searched from the start of the log)."""
        regex = re.compile(pattern) if isinstance(pattern, str) else pattern
        deadline = time.monotonic() + timeout_s
        seen = found = 0
        with self._changed:
            while True:
                for line in self.lines[seen:]:
                    match = regex.search(line)
                    found += match is not None
                    if match is not None and found == count:
                        return match
                seen = len(self.lines)
                left = deadline - time.monotonic()
                if self._eof or left <= 0:
                    break
                self._changed.wait(min(left, 0.5))
        raise LiveServerError(
            f"{found} of {count} log lines matched {regex.pattern!r}; log tail:\n{self.tail()}"
        )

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
        assert self.proc is not None
        self.proc.send_signal(signal.SIGTERM)

    def wait(self, timeout_s: float) -> int:
        assert self.proc is not None
        return self.proc.wait(timeout=timeout_s)

    def rss_bytes(self) -> int:
        return int(psutil.Process(self.pid).memory_info().rss)

    def peak_rss_bytes(self) -> int:
        return peak_rss_bytes(self.pid)

    def cpu_s(self) -> float:
        """User + system CPU seconds the server has used (all its threads)."""
        times = psutil.Process(self.pid).cpu_times()
        return float(times.user + times.system)

    def __enter__(self) -> LiveServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=30)
