"""bench.live_server: one process per LiveServer, its figures read from that process, killed on
exit."""

from __future__ import annotations

import psutil
import pytest

from bench.live_server import LiveServer, LiveServerError


def test_a_server_reports_its_own_process_refuses_a_second_start_and_dies_on_exit() -> None:
    with LiveServer(env={"CECI_LOG_LEVEL": "warning"}) as server:
        first = server.pid
        assert server.cold_start_s > 0
        rss = server.rss_bytes()
        assert abs(psutil.Process(first).memory_info().rss - rss) < 0.1 * rss
        assert server.peak_rss_bytes() >= rss  # the high-water mark of an earlier reading
        assert server.cpu_s() > 0
        # `with LiveServer().start() as s` must not start a second server and orphan the first
        with pytest.raises(LiveServerError, match="already running"):
            server.start()
        assert server.pid == first
    assert server.proc is not None and server.proc.poll() is not None
