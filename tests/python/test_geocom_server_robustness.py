"""Nothing one client does stops or stalls the server: failing procedures, long (deferred) work,
connections that hold slots without requests, clients that do not read, pseudo-terminals whose
buffer is full, SIGTERM; and a fuzz loop over all of them at once (fixed seed, bounded in count
and time, 127.0.0.1 only, ports picked by the server).
"""

import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

import rtsceres
from rtsceres.geocom import ReturnCode, server as server_module
from rtsceres.geocom.deferred import Deferred
from rtsceres.geocom.instrument import ServedInstrument
from rtsceres.geocom.server import MAX_CLIENTS, GeoComServer, parse_tcp_address

from conftest import child_env, geocom_ask, geocom_connect

# Seconds a reply may take on this loaded test machine before a test calls it a stall; far above
# a request's 0.03 ms and far below the seconds of the work that must not stall it.
STALL = 1.0


def _served():
    scene = rtsceres.Scene()
    scene.add("P1", (0.0, 40.0, 0.0))
    served = ServedInstrument(rtsceres.VirtualRTS.preset("ideal", scene=scene))

    def broken(kind):
        raise [KeyError, TypeError, ZeroDivisionError, RuntimeError, AttributeError][kind % 5]("fault")
    served._table[4242] = ("TEST_Broken", "i", broken)
    return served




# --------------------------------------------------------------------------- procedures that fail


def test_a_failing_procedure_answers_and_the_tcp_client_stays_connected():
    with GeoComServer(_served(), port=0) as server, geocom_connect(server.port) as s:
        for k in range(10):
            assert geocom_ask(s, b"%%R1Q,4242,%d:%d\r\n" % (k + 1, k)) == b"%%R1P,0,%d:1\r\n" % (k + 1)
        assert geocom_ask(s, b"%R1Q,0,99:\r\n") == b"%R1P,0,99:0\r\n"


def test_a_failing_procedure_on_the_serial_line_leaves_the_server_serving(tmp_path):
    serial = pytest.importorskip("serial")
    with GeoComServer(_served(), serial=str(tmp_path / "tty")) as server:
        port = serial.Serial(server.path, timeout=5)
        try:
            for k in range(3):
                port.write(b"%%R1Q,4242,%d:%d\r\n" % (k + 1, k))
                assert port.read_until(b"\r\n") == b"%%R1P,0,%d:1\r\n" % (k + 1)
            port.write(b"%R1Q,0,9:\r\n")
            assert port.read_until(b"\r\n") == b"%R1P,0,9:0\r\n"
            assert server._thread.is_alive()
        finally:
            port.close()


# --------------------------------------------------------------------------- deferred long work


def _slow_job(served, seconds: float, log: list, budget: float = 10.0):
    """A procedure with `seconds` of work outside the lock (what CAM_TakeImage's rendering is)."""
    def handler(n):
        snapshot = served.phi  # under the lock

        def work():
            time.sleep(seconds)
            return snapshot + n

        def finish(value):
            log.append(value)
            return (float(value),)
        return Deferred(work, finish, budget=budget)
    served._table[4300] = ("TEST_Slow", "i", handler)


def test_long_work_does_not_stall_the_other_clients():
    served, log = _served(), []
    _slow_job(served, 2.0, log)
    with GeoComServer(served, port=0) as server, geocom_connect(server.port) as slow, geocom_connect(server.port) as quick:
        slow.sendall(b"%R1Q,4300,1:5\r\n%R1Q,0,2:\r\n")  # the second waits for the first: in order
        time.sleep(0.1)
        worst = 0.0
        for k in range(20):
            t = time.perf_counter()
            assert geocom_ask(quick, b"%%R1Q,2107,%d:1\r\n" % (k + 1)).startswith(b"%%R1P,0,%d:0," % (k + 1))
            worst = max(worst, time.perf_counter() - t)
            time.sleep(0.02)
        assert worst < STALL
        data = b""
        while data.count(b"\r\n") < 2:
            data += slow.recv(4096)
        assert data == b"%R1P,0,1:0,5.0\r\n%R1P,0,2:0\r\n"
        assert log == [5.0]


def test_long_work_over_its_budget_times_out_and_leaves_the_state():
    served, log = _served(), []
    _slow_job(served, 1.5, log, budget=0.3)
    assert served.handle(b"%R1Q,4300,1:1") == b"%R1P,0,1:6\r\n"  # TIME_OUT
    assert served.handle(b"%R1Q,4300,2:1") == b"%R1P,0,2:13\r\n"  # the first still runs: SYSBUSY
    time.sleep(1.5)
    assert log == []  # finish never ran for a dropped result
    _slow_job(served, 0.0, log)
    assert served.handle(b"%R1Q,4300,3:2") == b"%R1P,0,3:0,2.0\r\n"


def test_long_work_that_fails_answers_a_code():
    served = _served()

    def handler():
        def work():
            raise RuntimeError("renderer crashed")
        return Deferred(work)
    served._table[4301] = ("TEST_Crash", "", handler)
    assert served.handle(b"%R1Q,4301,1:") == b"%R1P,0,1:1\r\n"
    assert served.handle(b"%R1Q,0,2:") == b"%R1P,0,2:0\r\n"


# --------------------------------------------------------------------------- slots


def test_bare_lfs_do_not_hold_a_slot(monkeypatch):
    monkeypatch.setattr(server_module, "EVICT_IDLE", 0.5)
    with GeoComServer(_served(), port=0) as server:
        squatters = [geocom_connect(server.port) for _ in range(MAX_CLIENTS)]
        deadline = time.monotonic() + 2.0
        while server.connections < MAX_CLIENTS and time.monotonic() < deadline:
            time.sleep(0.01)
        stop = threading.Event()

        def keep_sending_lfs():
            while not stop.is_set():
                for s in squatters:
                    try:
                        s.send(b"\n")
                    except OSError:
                        pass
                time.sleep(0.05)
        feeder = threading.Thread(target=keep_sending_lfs, daemon=True)
        feeder.start()
        try:
            t = time.perf_counter()
            with geocom_connect(server.port) as newcomer:
                assert geocom_ask(newcomer, b"%R1Q,0,1:\r\n") == b"%R1P,0,1:0\r\n"
            assert time.perf_counter() - t < 0.5 + 3.0  # EVICT_IDLE and a few polls
        finally:
            stop.set()
            feeder.join()
            for s in squatters:
                s.close()


def test_a_working_client_keeps_its_slot_when_the_server_is_full(monkeypatch):
    monkeypatch.setattr(server_module, "EVICT_IDLE", 0.5)
    with GeoComServer(_served(), port=0) as server:
        workers = [geocom_connect(server.port) for _ in range(MAX_CLIENTS)]
        waiting = geocom_connect(server.port, timeout=0.2)
        waiting.sendall(b"%R1Q,0,7:\r\n")
        for _ in range(15):  # 1.5 s of requests from every worker: none idle for EVICT_IDLE
            for k, s in enumerate(workers):
                assert geocom_ask(s, b"%R1Q,0,1:\r\n") == b"%R1P,0,1:0\r\n", k
            time.sleep(0.1)
        with pytest.raises(socket.timeout):
            waiting.recv(100)  # still in the backlog
        workers[0].close()
        waiting.settimeout(5)
        assert waiting.recv(100) == b"%R1P,0,7:0\r\n"  # its request waited, answered once a slot freed
        for s in workers[1:] + [waiting]:
            s.close()


# --------------------------------------------------------------------------- slow writers


def test_a_client_that_does_not_read_is_not_read_from_and_costs_bounded_memory():
    n = 30000  # requests sent without reading: replies far beyond MAX_OUTPUT and the socket buffers
    request = b"%R1Q,2107,1:1\r\n"
    with GeoComServer(_served(), port=0) as server, geocom_connect(server.port) as hog, geocom_connect(server.port) as other:
        sender = threading.Thread(target=hog.sendall, args=(request * n,), daemon=True)
        sender.start()
        most, t0 = 0, time.monotonic()
        while time.monotonic() - t0 < 1.5:  # the hog reads nothing meanwhile
            most = max([most] + [ch.queued for ch in list(server._loop.channels.values())])
            time.sleep(0.01)
        assert geocom_ask(other, b"%R1Q,0,5:\r\n") == b"%R1P,0,5:0\r\n"  # the others are served meanwhile
        assert 0 < most <= server_module.MAX_OUTPUT + 200  # at most one reply beyond the bound
        got = b""
        hog.settimeout(10)
        while got.count(b"\r\n") < n:
            chunk = hog.recv(65536)
            assert chunk, "server closed the connection"
            got += chunk
        sender.join(5)
        replies = got.split(b"\r\n")[:-1]
        assert len(replies) == n and all(r.startswith(b"%R1P,0,1:0,") for r in replies)  # none lost


def test_a_full_pseudo_terminal_gets_whole_replies(tmp_path):
    serial = pytest.importorskip("serial")
    with GeoComServer(_served(), serial=str(tmp_path / "tty")) as server:
        port = serial.Serial(server.path, timeout=5)
        try:
            n = 3000  # replies of ~40 bytes: far more than a pseudo-terminal's buffer holds
            port.write(b"".join(b"%%R1Q,2107,%d:1\r\n" % (k % 65535 + 1) for k in range(n)))
            time.sleep(1.0)  # the server writes until the line is full, then waits for it to drain
            lines = []
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline:
                line = port.read_until(b"\r\n")
                if not line:
                    break
                lines.append(line)
                if len(lines) == n:
                    break
            assert lines, "nothing read"
            for line in lines:  # every reply whole: none cut in the middle
                assert line.startswith(b"%R1P,0,") and line.endswith(b"\r\n") and line.count(b"%R1P") == 1, line
            trids = [int(line.split(b",")[2].split(b":")[0]) for line in lines]
            assert trids == sorted(trids) and len(set(trids)) == len(trids)  # in order, whole replies dropped at most
        finally:
            port.close()


# --------------------------------------------------------------------------- start-up and signals


def test_tcp_addresses_with_ipv6_brackets():
    assert parse_tcp_address("[::1]:0") == ("::1", 0)
    assert parse_tcp_address("127.0.0.1:1212") == ("127.0.0.1", 1212)
    assert parse_tcp_address(":7") == ("127.0.0.1", 7)
    for bad in ("::1:0", "host", "h:70000", "[::1]"):
        with pytest.raises(ValueError, match="HOST:PORT|brackets"):
            parse_tcp_address(bad)
    if not socket.has_ipv6:
        pytest.skip("no IPv6")
    try:
        server = GeoComServer(_served(), host="::1", port=0)
    except OSError:
        pytest.skip("no IPv6 loopback here")
    with server:
        assert server.address == f"tcp://[::1]:{server.port}"
        with socket.create_connection(("::1", server.port), timeout=5) as s:
            assert geocom_ask(s, b"%R1Q,0,1:\r\n") == b"%R1P,0,1:0\r\n"


def test_sigterm_removes_the_serial_link(tmp_path):
    link = tmp_path / "ttyGeoCOM"
    env = child_env()
    proc = subprocess.Popen([sys.executable, "-m", "rtsceres", "serve", "--preset", "ideal", "--serial", str(link)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)
    try:
        line = proc.stdout.readline()
        assert "serving" in line, line + proc.stderr.read()
        assert os.path.islink(link)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert not os.path.lexists(link)
    assert "Traceback" not in err


# --------------------------------------------------------------------------- fuzz


def test_fuzz_the_server_with_faults_squatters_and_slow_readers(monkeypatch):
    """Bounded: at most FUZZ_ROUNDS actions or FUZZ_SECONDS; a witness client must be answered
    within STALL throughout, and the server serves afterwards."""
    FUZZ_ROUNDS, FUZZ_SECONDS = 400, 8.0  # enough to mix every kind of client many times over
    monkeypatch.setattr(server_module, "EVICT_IDLE", 0.3)
    rng = random.Random(20240)
    served, log = _served(), []
    _slow_job(served, 0.2, log, budget=0.1)
    lines = [b"%R1Q,4242,1:3\r\n", b"%R1Q,4300,1:1\r\n", b"%R1Q,2107,1:1\r\n", b"%R1Q,9027,1:1e308,1,0,0,0\r\n",
             b"\n", b"junk\r\n", b"%R1Q,2108,1:0,1,9,9,9\r\n", b"%R1Q,0,1:" + b"9" * 3000 + b"\r\n",
             b"%R1Q,2107", b'%R1Q,5004,1:"\\x22"\r\n', b"\x00\xff\r\n", b"%R1Q,9028,1:\r\n"]
    with GeoComServer(served, port=0) as server, geocom_connect(server.port) as witness:
        socks = []
        t0, worst = time.monotonic(), 0.0
        for k in range(FUZZ_ROUNDS):
            if time.monotonic() - t0 > FUZZ_SECONDS:
                break
            action = rng.random()
            if action < 0.3 and len(socks) < MAX_CLIENTS + 8:
                try:
                    socks.append(geocom_connect(server.port, timeout=0.05))
                except OSError:
                    pass
            elif action < 0.45 and socks:
                socks.pop(rng.randrange(len(socks))).close()
            elif socks:
                s = rng.choice(socks)
                try:
                    s.setblocking(False)
                    s.send(b"".join(rng.choice(lines) for _ in range(rng.randrange(1, 20))))
                except OSError:
                    pass
            if k % 10 == 0:
                t = time.perf_counter()
                assert geocom_ask(witness, b"%R1Q,0,2:\r\n") == b"%R1P,0,2:0\r\n"
                worst = max(worst, time.perf_counter() - t)
        for s in socks:
            s.close()
        assert worst < STALL
        assert server._thread.is_alive()
        assert geocom_ask(witness, b"%R1Q,0,3:\r\n") == b"%R1P,0,3:0\r\n"
