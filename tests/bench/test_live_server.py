"""bench.live_server: one process per LiveServer, killed on exit."""

from __future__ import annotations

import pytest

from bench.live_server import LiveServer, LiveServerError


def test_a_second_start_is_refused_and_exit_kills_the_process() -> None:
    # `with LiveServer().start() as s` used to start two servers and leave the first running
    with LiveServer(env={"CECI_LOG_LEVEL": "warning"}) as server:
        first = server.pid
        with pytest.raises(LiveServerError, match="already running"):
            server.start()
        assert server.pid == first
    assert server.proc is not None and server.proc.poll() is not None
