"""The session log's writer waits for the server to pause: nothing is written while requests
keep coming, everything in order once it pauses or closes, and beyond MAX_QUEUED requests the
newest are dropped and counted (the messages themselves: test_mcap_runs.py)."""

import pytest

import rtsceres
from rtsceres.geocom.server import GeoComServer

pytest.importorskip("rosbags", reason="the session log needs rosbags and mcap (pip install .[mcap])")
from rtsceres.files.mcap_reader import by_topic, read_mcap  # noqa: E402
from rtsceres.viewer import session_log  # noqa: E402
from test_viewer import request, wait_for  # noqa: E402

#: A pause no test's requests leave between them: the server counts as busy throughout.
NEVER_IDLE = 3600.0


def _lines(n):
    return [f"%R1Q,9027:{0.01 * k:.2f},1.5,0,0,0" for k in range(n)]


def test_nothing_is_written_while_the_server_is_busy_and_everything_in_order_at_close(tmp_path, monkeypatch):
    monkeypatch.setattr(session_log, "IDLE_AFTER", NEVER_IDLE)
    path = tmp_path / "busy.mcap"
    lines = _lines(40)
    with GeoComServer(rtsceres.VirtualRTS.preset("plt300"), port=0) as server:
        log = session_log.SessionLog(server, path)
        request(server.port, *lines)
        wait_for(lambda: len(log._pending) == len(lines), "every request handed to the log")  # after its reply
        assert log.written == 0
        log.close()
        assert log.written == len(lines) and log.dropped == 0
    topics = by_topic(read_mcap(path))
    assert [m.message.data.split(" -> ")[0] for m in topics["/geocom"]] == lines
    assert len(topics["/joint_states"]) == len(lines)


def test_the_writer_writes_once_the_server_pauses(tmp_path):
    path = tmp_path / "pause.mcap"
    lines = _lines(5)
    with GeoComServer(rtsceres.VirtualRTS.preset("plt300"), port=0) as server:
        with session_log.SessionLog(server, path) as log:
            request(server.port, *lines)
            wait_for(lambda: log.written == len(lines), "the paused server's requests written")
    assert [m.message.data.split(" -> ")[0] for m in by_topic(read_mcap(path))["/geocom"]] == lines


def test_beyond_max_queued_the_newest_requests_are_dropped_and_counted(tmp_path, monkeypatch):
    monkeypatch.setattr(session_log, "IDLE_AFTER", NEVER_IDLE)
    monkeypatch.setattr(session_log, "MAX_QUEUED", 12)
    path = tmp_path / "full.mcap"
    lines = _lines(20)
    with GeoComServer(rtsceres.VirtualRTS.preset("plt300"), port=0) as server:
        with session_log.SessionLog(server, path) as log:
            request(server.port, *lines)
            wait_for(lambda: len(log._pending) + log.dropped == len(lines), "every request handed to the log")
            assert log.dropped == 8
    assert [m.message.data.split(" -> ")[0] for m in by_topic(read_mcap(path))["/geocom"]] == lines[:12]
