"""The recorder never hangs and never mixes.

- A server that dies mid-recording (SIGKILL of ``rtsceres serve``), goes silent or trickles its
  reply ends ``rtsceres record --geocom`` with one clear error within a bounded time, the
  completed positions kept.
- ``--resume`` refuses a partial file of another instrument or protocol, naming what differs, and
  a damaged row, naming its line, before anything is measured.
- ``--overwrite`` keeps the old file byte for byte until the new recording is complete.
- A second writer of one file is refused; a writer killed with SIGKILL does not block the next.
- Sizes beyond the stated bounds are refused before any work.

Servers listen on 127.0.0.1 on ports the OS picks and stop at the end of each test; every wait is
bounded by DEADLINE.
"""

import glob
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import rtsceres
from rtsceres.calibration.recording_lock import RecordingLocked, lock_path, writer_lock
from rtsceres.geocom import GeoComServer, RecordingWriter, record_geocom
from rtsceres.geocom.driver import GeoComConnectionLost, GeoComRTS
from rtsceres.geocom.recorder import completed_positions

from conftest import child_env

pytest.importorskip("geocompy")

#: Every wait of these tests: far above what each step takes on a loaded two-core machine (a
#: recorder's start ~1 s, a position ~10 ms), so that only a hang reaches it.
DEADLINE = 30.0
#: The driver's reply timeout in the silent-server tests (s), and the slack allowed beyond it for
#: the error to reach the caller (one more scheduling round on a loaded machine).
REPLY_TIMEOUT = 1
SLACK = 2.0
#: A dead server's end of file is seen on the next reply: the recorder's exit within this (s)
#: covers its clean-up, not any timeout (the driver's is 15 s, so waiting on one would fail this).
EOF_EXIT = 10.0
N_PER_JOINT = 150  # 300 positions: ~2 s of recording, long enough to be interrupted in the middle
ROWS = 2 + 3  # two EDM distances, three pixels per position


def _run(*args):
    return subprocess.Popen([sys.executable, "-m", "rtsceres", *map(str, args)], env=child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _serve(preset="plt300", *extra):
    server = _run("serve", "--preset", preset, "--tcp", "127.0.0.1:0", *extra)
    line = server.stdout.readline()
    assert line.startswith(f"serving {preset} at tcp://127.0.0.1:"), (line, server.stderr.read())
    return server, line.split()[3]


def _stop(process):
    if process.poll() is None:
        process.kill()
    process.communicate(timeout=DEADLINE)


def _wait_for_positions(path, count, process):
    start = time.monotonic()
    while True:
        assert time.monotonic() - start < DEADLINE and process.poll() is None, process.stderr.read()
        try:
            if completed_positions(path, ROWS)[2] >= count:
                return
        except (OSError, ValueError):  # not there yet
            pass
        time.sleep(0.01)


# -- a dead, silent or slow server ------------------------------------------------------------

def test_a_server_killed_mid_recording_ends_the_recorder_at_once_with_a_clear_error(tmp_path):
    out = tmp_path / "rec.csv"
    server, address = _serve()
    recorder = _run("record", "--geocom", address, "--out", out, "--n-per-joint", N_PER_JOINT)
    try:
        _wait_for_positions(out, 10, recorder)
        server.kill()  # SIGKILL: the kernel closes its sockets, the recorder reads end of file
        killed = time.monotonic()
        _, err = recorder.communicate(timeout=DEADLINE)
        took = time.monotonic() - killed
    finally:
        _stop(recorder)
        _stop(server)
    assert recorder.returncode == 2, err
    last = err.strip().splitlines()[-1]
    # end of file or a reset, as the kernel closed the server's socket with or without unread data
    assert "the instrument closed the connection" in last and "--resume" in last, err
    assert took < EOF_EXIT, took
    kept = completed_positions(out, ROWS)[2]
    assert 10 <= kept < 2 * N_PER_JOINT


class Relay:
    """A TCP relay on 127.0.0.1 in front of a GeoCOM server: passes both ways until told to go
    silent (replies are swallowed), to trickle (one byte of each reply every `interval` s) or to
    close (an orderly end of file at the next request: what geocompy alone waits on for ever)."""

    def __init__(self, upstream_port):
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.listener.getsockname()[1]}"
        self.upstream_port = upstream_port
        self.mode, self.interval = "pass", 0.0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        self.listener.settimeout(DEADLINE)
        client, _ = self.listener.accept()
        upstream = socket.create_connection(("127.0.0.1", self.upstream_port), timeout=DEADLINE)
        for s in (client, upstream):
            s.settimeout(0.05)
        try:
            while not self.stop.is_set():
                for src, dst, reply in ((client, upstream, False), (upstream, client, True)):
                    try:
                        data = src.recv(4096)
                    except socket.timeout:
                        continue
                    if not data:
                        return
                    if not reply and self.mode == "close":
                        client.shutdown(socket.SHUT_RDWR)
                        return
                    if reply and self.mode == "silent":
                        continue
                    if reply and self.mode == "trickle":
                        for k in range(len(data)):
                            if self.stop.wait(self.interval):
                                return
                            dst.sendall(data[k:k + 1])
                        continue
                    dst.sendall(data)
        finally:
            client.close()
            upstream.close()

    def close(self):
        self.stop.set()
        self.thread.join(DEADLINE)
        self.listener.close()


@pytest.mark.parametrize("mode, reason", [("silent", f"no complete reply within {REPLY_TIMEOUT} s"),
                                          ("trickle", f"no complete reply within {REPLY_TIMEOUT} s"),
                                          ("close", "closed the connection (end of file)")])
def test_a_server_that_stops_answering_trickles_or_hangs_up_ends_the_recording_in_time(tmp_path, mode, reason):
    rts = rtsceres.VirtualRTS.preset("ideal")
    with GeoComServer(rts, port=0) as server:
        relay = Relay(server.port)
        try:
            driver = GeoComRTS(relay.address, timeout=REPLY_TIMEOUT)
            outcome = {}

            def go_quiet(done, total, elapsed, fresh):
                if done == 3:
                    relay.mode, relay.interval = mode, 0.3 * REPLY_TIMEOUT  # a reply takes ~10 s this way
                    outcome["quiet"] = time.monotonic()

            def record():
                try:
                    record_geocom(driver, tmp_path / "rec.csv", n_per_joint=5, progress=go_quiet)
                except Exception as exc:  # what the test checks
                    outcome["error"] = exc
                outcome["at"] = time.monotonic()

            worker = threading.Thread(target=record, daemon=True)
            worker.start()
            worker.join(DEADLINE)
            assert not worker.is_alive(), "the recording hangs"
            error = outcome.get("error")
            assert isinstance(error, GeoComConnectionLost), error
            assert reason in str(error), error
            # the link is closed: every later request fails at once, with the first reason
            before = time.monotonic()
            with pytest.raises(GeoComConnectionLost, match=reason.replace("(", r"\(").replace(")", r"\)")):
                driver.readings()
            assert time.monotonic() - before < SLACK
            driver.close()
        finally:
            relay.close()
    assert completed_positions(tmp_path / "rec.csv", ROWS)[2] == 3
    # the next request's reply is due within the timeout from its sending, in total: the error
    # comes within one timeout of the relay going quiet, however the bytes trickle
    assert outcome["at"] - outcome["quiet"] < REPLY_TIMEOUT + SLACK


def test_a_serial_server_that_goes_away_ends_the_recording_at_once(tmp_path):
    pytest.importorskip("serial")
    server = GeoComServer(rtsceres.VirtualRTS.preset("ideal"), serial=tmp_path / "tty")
    try:
        driver = GeoComRTS(server.address, timeout=REPLY_TIMEOUT)

        def hang_up(done, total, elapsed, fresh):
            if done == 3:
                server.close()  # the pseudo-terminal's both ends closed: the line is gone

        start = time.monotonic()
        with pytest.raises(GeoComConnectionLost, match="serial line failed"):
            record_geocom(driver, tmp_path / "rec.csv", n_per_joint=5, progress=hang_up)
        assert time.monotonic() - start < REPLY_TIMEOUT + SLACK
        driver.close()
    finally:
        server.close()
    assert completed_positions(tmp_path / "rec.csv", ROWS)[2] == 3


def test_a_peer_that_sends_an_endless_line_is_refused(tmp_path):
    from rtsceres.geocom.driver_link import MAX_REPLY_BYTES, Link

    a, b = socket.socketpair()
    try:
        link = Link(a, timeout=DEADLINE)
        b.sendall(b"x" * (MAX_REPLY_BYTES + 10))
        link.send(b"%R1Q,0:\r\n")
        with pytest.raises(ConnectionError, match="without a line end"):
            for _ in range(MAX_REPLY_BYTES // 1024 + 2):  # one more chunk than the bound allows
                link.recv(1024)
        b.close()
        with pytest.raises(ConnectionError, match="without a line end"):  # the first reason stays
            link.recv(1024)
    finally:
        a.close()
        b.close()


# -- resume: same instrument, same protocol, every row checked first --------------------------

class Counting:
    """A driver that counts its positionings (a measurement starts with one)."""

    def __init__(self, driver):
        self._driver, self.positions = driver, 0

    def position(self, phi, theta):
        self.positions += 1
        return self._driver.position(phi, theta)

    def __getattr__(self, name):
        return getattr(self._driver, name)


def _interrupt_after(count):
    def show(done, total, elapsed, fresh):
        if done == count:
            raise KeyboardInterrupt

    return show


@pytest.fixture()
def partial(tmp_path):
    """(path, server, the options) of a partial recording of 3 positions (of 10) of plt300."""
    options = dict(n_per_joint=5, faces=(1,), edm_distances=(1.0, 2.0), pixel_offset=1.0)
    path = tmp_path / "rec.csv"
    with GeoComServer(rtsceres.VirtualRTS.preset("plt300"), port=0) as server:
        with GeoComRTS(server.address) as driver, pytest.raises(KeyboardInterrupt):
            record_geocom(driver, path, progress=_interrupt_after(3), **options)
        yield path, server, options


@pytest.mark.parametrize("change, field, option", [
    (dict(n_per_joint=6), "protocol.n_per_joint", "--n-per-joint"),
    (dict(faces=(1, 2)), "protocol.faces", "--faces"),
    (dict(pixel_offset=2.0), "protocol.pixel_offset", "--pixel-offset"),
    (dict(edm_distances=(1.0, 3.0)), "edm_distances", "--edm-distances"),
    (dict(image_grid=(2, 2)), "protocol.image_grid", "--image-grid"),
    (dict(joint2_range=(0.1, 3.0)), "protocol.joint2_range", "--joint2-range"),
])
def test_resume_refuses_another_protocol_naming_what_differs(partial, change, field, option):
    path, server, options = partial
    before = path.read_bytes()
    with GeoComRTS(server.address) as driver:
        counting = Counting(driver)
        with pytest.raises(ValueError) as refused:
            record_geocom(counting, path, resume=True, progress=False, **{**options, **change})
    message = str(refused.value)
    assert field in message and option in message and "--overwrite" in message, message
    assert "\n" not in message
    assert counting.positions == 0 and path.read_bytes() == before


def test_resume_refuses_another_instrument(partial, tmp_path):
    path, _, options = partial
    before = path.read_bytes()
    with GeoComServer(rtsceres.VirtualRTS.preset("survey"), port=0) as other, GeoComRTS(other.address) as driver:
        counting = Counting(driver)
        with pytest.raises(ValueError, match=r"instrument\.name .*the file has \"rtsceres plt300\", this run "
                                             r"\"rtsceres survey\""):
            record_geocom(counting, path, resume=True, progress=False, **options)
    assert counting.positions == 0 and path.read_bytes() == before


def test_the_header_names_the_instrument_and_the_protocol(partial):
    path, _, _ = partial
    header = completed_positions(path, ROWS)[0]
    assert '# instrument.name: "rtsceres plt300"\n' in header
    assert "# instrument.serial: 1\n" in header  # what the rtsceres server answers CSV_GetInstrumentNo
    assert "# protocol.n_per_joint: 5\n" in header and "# protocol.faces: 1\n" in header


def _damage(path, line_index, old, new):
    lines = path.read_text().splitlines(keepends=True)
    assert old in lines[line_index], lines[line_index]
    lines[line_index] = lines[line_index].replace(old, new, 1)
    path.write_text("".join(lines))
    return line_index + 1


@pytest.mark.parametrize("what, damage", [
    ("not a number", lambda row: (row.rsplit(",", 1)[0] + ",1.2.3\n")),
    ("not finite", lambda row: (row.rsplit(",", 1)[0] + ",nan\n")),
    ("position", lambda row: "7" + row[row.index(","):]),  # another writer's row
    ("fields", lambda row: row.rstrip("\n") + ",0\n"),
    ("sweep, face", lambda row: row.replace(",1,1,", ",2,1,", 1)),
])
def test_a_damaged_row_is_found_before_anything_is_measured(partial, what, damage):
    path, server, options = partial
    lines = path.read_text().splitlines(keepends=True)
    first_row = next(k for k, line in enumerate(lines) if line.startswith("position,")) + 1
    target = first_row + ROWS + 1  # the second row of position 1
    lines[target] = damage(lines[target])
    path.write_text("".join(lines))
    before = path.read_bytes()
    with GeoComRTS(server.address) as driver:
        counting = Counting(driver)
        with pytest.raises(ValueError) as refused:
            record_geocom(counting, path, resume=True, progress=False, **options)
    message = str(refused.value)
    assert f"line {target + 1}:" in message and what in message and "nothing was measured" in message, message
    assert counting.positions == 0 and path.read_bytes() == before


def test_resume_drops_only_what_an_interruption_leaves_and_finishes_exactly(partial):
    path, server, options = partial
    with open(path, "a") as f:  # half of a fourth position, the last line cut short
        f.write("3,1,1,0.5,1.5,edm,,,1.0,1,2,3\n3,1,1,0.5,1.5,ed")
    with GeoComRTS(server.address) as driver:
        counting = Counting(driver)
        recording = record_geocom(counting, path, resume=True, progress=False, **options)
    assert counting.positions == 10 - 3
    direct = rtsceres.record(rtsceres.VirtualRTS.preset("plt300"), n_per_joint=5)
    np.testing.assert_array_equal(recording.sweep, direct.sweep)
    np.testing.assert_allclose(recording.edm_points, direct.edm_points, rtol=0, atol=1e-6)  # 1e-6 rad wire rounding


# -- overwrite: the old file whole until the new one is complete -------------------------------

def test_a_kill_during_overwrite_leaves_the_old_file_byte_identical(tmp_path):
    out = tmp_path / "rec.csv"
    server, address = _serve()
    try:
        done = _run("record", "--geocom", address, "--out", out, "--n-per-joint", 5)
        assert done.communicate(timeout=DEADLINE) and done.returncode == 0
        old = out.read_bytes()
        recorder = _run("record", "--geocom", address, "--out", out, "--n-per-joint", N_PER_JOINT, "--overwrite")
        start = time.monotonic()
        while True:  # until the new recording holds 10 positions, in its temporary file
            assert time.monotonic() - start < DEADLINE and recorder.poll() is None, recorder.stderr.read()
            tmp = glob.glob(str(tmp_path / ".rec.csv.*.tmp"))
            try:
                if tmp and completed_positions(tmp[0], ROWS)[2] >= 10:
                    break
            except (OSError, ValueError):  # created, its header not written yet
                pass
            time.sleep(0.01)
        assert out.read_bytes() == old
        recorder.kill()
        recorder.wait(DEADLINE)
        assert out.read_bytes() == old
        # and when it completes, the new recording replaces the old one
        again = _run("record", "--geocom", address, "--out", out, "--n-per-joint", 6, "--overwrite")
        _, err = again.communicate(timeout=DEADLINE)
        assert again.returncode == 0, err
        assert rtsceres.Recording.load_csv(out).n_positions == 12
    finally:
        _stop(server)


def test_an_interrupted_overwrite_keeps_the_old_file_and_removes_its_temporary_file(partial, tmp_path):
    path, server, options = partial
    before = path.read_bytes()
    with GeoComRTS(server.address) as driver, pytest.raises(KeyboardInterrupt):
        record_geocom(driver, path, overwrite=True, progress=_interrupt_after(4), **options)
    assert path.read_bytes() == before
    assert not glob.glob(str(tmp_path / ".rec.csv.*")), os.listdir(tmp_path)


# -- one writer per file -----------------------------------------------------------------------

def test_a_second_writer_is_refused_and_the_first_is_unharmed(tmp_path):
    cam = rtsceres.VirtualRTS.preset("ideal").camera
    path = tmp_path / "rec.csv"
    args = (cam, [1.0, 2.0], [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]], 1.0)
    with RecordingWriter(path, *args) as first:
        first.append(1, 1, 0.1, 1.5, np.ones((2, 3)), np.ones((3, 3)))
        for kind in (dict(resume=True), dict(overwrite=True)):
            with pytest.raises(RecordingLocked, match=rf"another rtsceres recorder \(pid {os.getpid()}\)"):
                RecordingWriter(path, *args, **kind)
        first.append(1, 1, 0.2, 1.5, np.ones((2, 3)), np.ones((3, 3)))
    assert rtsceres.Recording.load_csv(path).n_positions == 2
    assert not os.path.exists(lock_path(path))  # removed on a clean exit
    with RecordingWriter(path, *args, resume=True) as again:  # and the lock is free again
        assert again.done == 2


def test_two_recorders_on_one_file_the_second_refused(tmp_path):
    out = tmp_path / "rec.csv"
    server, address = _serve("plt300", "--real-time")  # motors at a real instrument's pace: seconds a position
    try:
        first = _run("record", "--geocom", address, "--out", out, "--n-per-joint", N_PER_JOINT)
        _wait_for_positions(out, 1, first)
        second = _run("record", "--geocom", address, "--out", out, "--n-per-joint", N_PER_JOINT, "--resume")
        _, err = second.communicate(timeout=DEADLINE)
        assert first.poll() is None  # the first was writing all along
        assert second.returncode == 2 and f"(pid {first.pid})" in err, err
        assert len(err.strip().splitlines()) == 1, err
        first.send_signal(signal.SIGINT)
        _, err = first.communicate(timeout=DEADLINE)
        assert first.returncode == 130, err
    finally:
        _stop(server)
    # the first recorder's positions, none of the second's: the file resumes cleanly
    kept = completed_positions(out, ROWS)[2]
    assert kept >= 1 and rtsceres.Recording.load_csv(out).n_positions == kept


HOLDER = """
import sys, time
from rtsceres.calibration.recording_lock import writer_lock
with writer_lock(sys.argv[1]):
    print("locked", flush=True)
    time.sleep(60)
"""


def test_a_writer_killed_with_sigkill_does_not_block_the_next(tmp_path):
    path = tmp_path / "rec.csv"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(path)], env=child_env(), stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline() == "locked\n"
        with pytest.raises(RecordingLocked, match=rf"pid {holder.pid}"):
            with writer_lock(path):
                pass
        holder.send_signal(signal.SIGKILL)
        holder.wait(DEADLINE)
    finally:
        _stop(holder)
    assert os.path.exists(lock_path(path))  # left behind by the killed writer, and no obstacle:
    with writer_lock(path):
        pass


# -- sizes checked before work -----------------------------------------------------------------

@pytest.mark.parametrize("kwargs, match", [
    (dict(n_per_joint=2**31), "MAX_N_PER_JOINT"),
    (dict(n_per_joint=10**12), "MAX_N_PER_JOINT"),
    (dict(image_grid=(10**5, 10**5)), "MAX_OUTPUT_BYTES"),
    (dict(edm_distances=np.linspace(1.0, 2.0, 10**6), n_per_joint=10**5), "MAX_OUTPUT_BYTES"),
])
def test_huge_protocols_are_refused_before_any_work(kwargs, match):
    rts = rtsceres.VirtualRTS.preset("ideal")
    start = time.monotonic()
    with pytest.raises(ValueError, match=match):
        rtsceres.record(rts, **kwargs)
    assert time.monotonic() - start < SLACK  # nothing was allocated or measured


def test_record_geocom_refuses_a_huge_protocol_before_touching_the_driver(tmp_path):
    class Untouchable:
        def __getattr__(self, name):
            raise AssertionError(f"the driver was used ({name}) before the sizes were checked")

    with pytest.raises(ValueError, match="MAX_N_PER_JOINT"):
        record_geocom(Untouchable(), tmp_path / "rec.csv", n_per_joint=2**31)
    assert not (tmp_path / "rec.csv").exists()


def test_an_evaluation_grid_beyond_the_memory_bound_is_refused():
    with pytest.raises(ValueError, match="MAX_OUTPUT_BYTES"):
        rtsceres.calibration.acquisition.evaluation_grid(10**6, 10**6)


def test_resume_refuses_a_file_that_does_not_identify_its_instrument_and_protocol(partial):
    path, server, options = partial
    text = path.read_text()
    path.write_text("".join(line for line in text.splitlines(keepends=True)
                            if not line.startswith(("# instrument.", "# protocol."))))  # as rtsceres wrote before
    before = path.read_bytes()
    with GeoComRTS(server.address) as driver:
        counting = Counting(driver)
        with pytest.raises(ValueError, match="does not say which instrument and protocol.*--overwrite"):
            record_geocom(counting, path, resume=True, progress=False, **options)
    assert counting.positions == 0 and path.read_bytes() == before
