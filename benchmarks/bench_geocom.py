"""GeoCOM server speed: requests/s and latency of TMC_GetSimpleMea over localhost TCP.

Run: .venv/bin/python benchmarks/bench_geocom.py [--requests 20000] [--repeats 5]

The server (`rtsceres.GeoComServer` on the plt300 preset, a prism in the beam, a distance
measured with TMC_DoMeasure so that every reply carries Hz, V and the slope distance) runs in its
own process; clients send one request and wait for its reply before the next, as GeoCOM clients
do. Measured:
- one client on one connection: requests/s (median over repeats) and p50 / p99 latency;
- ten concurrent clients (ten processes, one connection each): total requests/s and latency;
- ten paced clients: ten processes that together offer half of what one connection gets
  answered (each sends at 1/20 of the one-client rate, with a fixed-seed random phase), i.e.
  half a core's worth of GeoCOM work: the latency a client sees while others are served, without
  queueing at saturation. Goal: p99 < 1 ms (on an otherwise idle machine);
- baseline, same run: a trivial TCP server that answers every line with a fixed reply of the same
  length (the transport and client floor); the ratio says what the GeoCOM work costs on top;
- geocompy as the client (one connection): what a geocompy user sees;
- the server path in process (`ServedInstrument.handle`, no transport): microseconds per request
  of TMC_GetSimpleMea, TMC_GetAngle5 and CSV_GetInstrumentNo, the median over repeats of the
  fastest of several timings (what the request costs the server's core, without the scheduler).
Goal: >= 5000 requests/s on one connection, p99 < 2 ms (a real instrument takes 10 ms to seconds).

One world (``--triangles``, default 100000): the same request on a scene of a mesh of that many
triangles behind the prism, where every reply makes the ray queries of the EDM (and of the ATR):
tracking (TMC_DoMeasure 2: a beam cast per request) in prism mode, in reflectorless mode on the
mesh, and locked on the prism (AUT_LockIn: the ATR-corrected beam). Goal: p50 < 1 ms.

Live view (``--viewer``; 2000 requests x 24 repeats unless given): the one-client rate with and
without a `rtsceres.viewer.LiveView` of the server (in the server's process; 30 frames a second
at most, 10 while requests stream in, the 3D scene then once a second and the panel twice; the
panel's request count changes with every request; its plain look, without shadows), and with the
view as it was before the scene had a streaming rate of its own (the scene in every frame, 10 a
second: `BEFORE`), the A of an A/B in the same run. Every repeat runs the client once
on each server, back to back (the order reversed every other repeat: ABBA; each run starts once
the servers are quiet and a browser has drawn what the last run sent: `BROWSER_QUIET_SHARE`); a row's cost is the median over the repeats of the paired cost
1 - rate(with) / rate(without) of that repeat's two runs, printed with its quartiles (a slow
stretch of the machine slows both runs of a pair and drops out of its ratio). Each row
also gives the CPU time per request of the server's process (all its threads: the view's cost to
the server itself, whatever the browser does), of the view's own threads in it
(`LiveView.cpu_time`, measured directly: the steadiest of these numbers on a shared machine),
of the client, the frames the view looked at and sent (and how many with the 3D scene: each
makes viser's page draw for 250 ms), and in a stage with a browser the CPU the
browser's processes used (share of one core, per frame the views sent, and during and after
each server's runs: what a view's page takes from the client's cores). The stages, first
with the instrument at rest, then turning under velocity control on the wall clock (a new pose
every frame):
- two servers without a view, measured alike: what two servers of equal cost differ by here,
  the noise floor of the rate costs below;
- no browser on the page: what the view's own frames cost;
- a headless chromium showing both views' pages (when Debian's chromium and playwright are there;
  a page draws when its view sends, so each page draws while its own server is measured): the
  browser renders in software (SwiftShader) on the same cores as server and client, so this row
  adds the browser's rendering to the view's cost, an upper bound of what a browser with a GPU
  costs;
- chromium pinned to core 1, both servers and the client to core 0 (sched_setaffinity on every
  thread, the same for both servers): the browser's rendering no longer takes the server's or
  the client's core, so this row is the view's cost with a browser on the page without the
  software renderer's CPU (client and server share one core, so the rates themselves differ
  from the other rows').
Session log: ``rtsceres serve --log run.mcap`` against the same ``rtsceres serve`` without a log
(two processes of this checkout, a prism 40 m north, in alternation). The log writes once the
server pauses (`rtsceres.viewer.session_log`), so its server's CPU per request is counted until
it is quiet again after each run: the rate is what the client sees, the CPU what the log costs.
Goal: the view costs the client under 10 % of its rate.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import socket
import socketserver
import statistics
import threading
import time

import numpy as np
from timing import cpu_description

REQUEST = b"%R1Q,2108,1:0,1\r\n"
#: Seed of the paced clients' phases (client c uses PACING_SEED + c): the same schedule every run.
PACING_SEED = 20240
#: Fraction of the one-client rate the ten paced clients offer together: half a core's worth.
PACED_LOAD = 0.5


#: Set-up requests of the one-world runs: ATR onto the prism, then the measuring mode.
SETUPS = {
    "held distance (TMC_DoMeasure 1)": b"%R1Q,9027,1:0.0,1.5707963267948966,0,1,0\r\n%R1Q,2008,2:1,1\r\n",
    "tracking, prism": b"%R1Q,9027,1:0.0,1.5707963267948966,0,1,0\r\n%R1Q,2008,2:2,1\r\n",
    "tracking, reflectorless on the mesh": b"%R1Q,9027,1:0.05,1.5707963267948966,0,0,0\r\n%R1Q,17021,2:1\r\n"
                                           b"%R1Q,2008,3:2,1\r\n",
    "locked on the prism (AUT_LockIn)": b"%R1Q,18007,1:1\r\n%R1Q,9027,2:0.0,1.5707963267948966,0,1,0\r\n"
                                        b"%R1Q,9013,3:\r\n",
}


def _mesh(triangles: int):
    """A wavy wall of about `triangles` triangles 60 m north, 40 m wide and high."""
    n = max(2, int(np.ceil(np.sqrt(triangles / 2.0))) + 1)
    x, z = np.meshgrid(np.linspace(-20.0, 20.0, n), np.linspace(-20.0, 20.0, n))
    y = 60.0 + 0.5 * np.sin(x) * np.cos(z)
    vertices = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=-1)
    k = np.arange(n * n).reshape(n, n)[:-1, :-1].ravel()
    triangles_ = np.concatenate([np.stack([k, k + 1, k + n], -1), np.stack([k + 1, k + n + 1, k + n], -1)])
    return vertices, triangles_


def _geocom_server(conn, triangles: int = 0, setup: bytes = SETUPS["held distance (TMC_DoMeasure 1)"],
                   viewer=False, turning: bool = False) -> None:
    """A GeoCOM server in this process until `conn` says stop; viewer: True (a LiveView of it) or
    a dict of LiveView options (a view made with them; a key starting with "_" sets that attribute
    of the view once made)."""
    import rtsceres
    from rtsceres.geocom import GeoComServer

    scene = rtsceres.Scene()
    if triangles:
        scene.add_mesh("terrain", *_mesh(triangles))
        scene.add_prism("P1", (0.0, 40.0, 0.0), 0.062)
    else:
        scene.add("P1", (0.0, 40.0, 0.0))
    rts = rtsceres.VirtualRTS.preset("plt300", scene=scene)
    if turning:  # motors on the wall clock, turning: the view draws a new pose every frame
        rts = rts.with_time(dynamics=rtsceres.AxisDynamics.typical(), clock="real-time")
        setup = TURNING
    with GeoComServer(rts, port=0) as server:
        view = None
        if viewer:
            from rtsceres.viewer.live_view import LiveView

            options = dict(viewer) if isinstance(viewer, dict) else {}
            attributes = {k: options.pop(k) for k in list(options) if k.startswith("_")}
            view = LiveView.for_server(server, port=0, **options)
            for name, value in attributes.items():   # the A's internals (`BEFORE`)
                setattr(view, name, value)
        s = socket.create_connection(("127.0.0.1", server.port))
        s.sendall(setup)
        data = b""
        while data.count(b"\r\n") < setup.count(b"\r\n"):
            data += s.recv(4096)
        s.close()
        conn.send((server.port, server.instrument.scene.ray_scene().triangle_count if triangles else 0)
                  + ((view.url,) if view is not None else ()))
        while conn.recv() == "view cpu":  # until the end: the view's threads' CPU seconds and frames
            conn.send((view.cpu_time(), view.frames, view.sent, view.scene_sent) if view is not None
                      else (0.0, 0, 0, 0))
        if view is not None:
            print(f"    (the view sent {view.sent} frames of the {view.frames} it looked at, "
                  f"{view.scene_sent} of them with the 3D scene)")
            view.close()


def _echo_server(conn, reply: bytes) -> None:
    class Handler(socketserver.BaseRequestHandler):
        def handle(self):
            self.request.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            pending = b""
            while True:
                data = self.request.recv(65536)
                if not data:
                    return
                pending += data
                n = pending.count(b"\n")
                if n:
                    pending = pending[pending.rindex(b"\n") + 1:]
                    self.request.sendall(reply * n)

    class Server(socketserver.ThreadingTCPServer):
        daemon_threads = True
        allow_reuse_address = True

    with Server(("127.0.0.1", 0), Handler) as server:
        threading.Thread(target=server.serve_forever, daemon=True).start()
        conn.send(server.server_address[1])
        conn.recv()


def _client(port: int, n: int, out=None):
    s = socket.create_connection(("127.0.0.1", port))
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    latencies = np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        t = clock()
        s.sendall(REQUEST)
        data = s.recv(4096)
        while not data.endswith(b"\r\n"):
            data += s.recv(4096)
        latencies[k] = clock() - t
    s.close()
    if out is not None:
        out.send(latencies)
    return latencies


def _paced_client(port: int, n: int, interval: float, seed: int, out=None):
    """`_client` sending one request every `interval` s (from a random phase), never two at once."""
    rng = np.random.default_rng(seed)
    s = socket.create_connection(("127.0.0.1", port))
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    latencies = np.empty(n)
    clock = time.perf_counter
    next_send = clock() + rng.uniform(0.0, interval)
    for k in range(n):
        wait = next_send - clock()
        if wait > 0.0:
            time.sleep(wait)  # one timed sleep: a client that polls would take the cores it measures
        t = clock()
        s.sendall(REQUEST)
        data = s.recv(4096)
        while not data.endswith(b"\r\n"):
            data += s.recv(4096)
        latencies[k] = clock() - t
        next_send += interval
    s.close()
    if out is not None:
        out.send(latencies)
    return latencies


def _concurrent(port: int, clients: int, n: int, interval: float = 0.0):
    pipes, procs = [], []
    start = time.perf_counter()
    for c in range(clients):
        a, b = mp.Pipe()
        if interval > 0.0:
            p = mp.Process(target=_paced_client, args=(port, n, interval, PACING_SEED + c, b))
        else:
            p = mp.Process(target=_client, args=(port, n, b))
        p.start()
        pipes.append(a)
        procs.append(p)
    latencies = np.concatenate([a.recv() for a in pipes])
    wall = time.perf_counter() - start
    for p in procs:
        p.join()
    return clients * n / wall, latencies


def _start(target, *args):
    a, b = mp.Pipe()
    p = mp.Process(target=target, args=(b, *args), daemon=True)
    p.start()
    return p, a, a.recv()


def _stats(label: str, rates, latencies) -> None:
    rate = statistics.median(rates)
    p50, p99 = np.percentile(latencies, [50, 99]) * 1e3
    print(f"  {label:38s} {rate:9.0f} req/s   p50 {p50:6.3f} ms   p99 {p99:6.3f} ms")


IN_PROCESS = {"TMC_GetSimpleMea": b"%R1Q,2108,1:0,1", "TMC_GetAngle5": b"%R1Q,2107,1:0",
              "CSV_GetInstrumentNo": b"%R1Q,5003,1:"}


def _in_process(repeats: int, n: int = 5000) -> None:
    """Microseconds per request of the server path alone (`ServedInstrument.handle`)."""
    import timeit

    import rtsceres
    from rtsceres.geocom.instrument import ServedInstrument

    scene = rtsceres.Scene()
    scene.add("P1", (0.0, 40.0, 0.0))
    s = ServedInstrument(rtsceres.VirtualRTS.preset("plt300", scene=scene))
    for line in SETUPS["held distance (TMC_DoMeasure 1)"].split(b"\r\n")[:-1]:
        s.handle(line)
    print("\nserver path in process (ServedInstrument.handle, no transport)")
    for label, line in IN_PROCESS.items():
        best = [min(timeit.repeat(lambda: s.handle(line), number=n, repeat=5)) / n for _ in range(repeats)]
        print(f"  {label:38s} {statistics.median(best) * 1e6:7.1f} us per request")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--requests", type=int, default=None,
                        help=f"requests per client and repeat (20000; --viewer: {VIEWER_REQUESTS})")
    parser.add_argument("--repeats", type=int, default=None, help=f"5 (--viewer: {VIEWER_REPEATS})")
    parser.add_argument("--triangles", type=int, default=100000, help="triangles of the one-world scene (0: skip)")
    parser.add_argument("--viewer", action="store_true", help="only the live view's rows: the rate with and without it")
    args = parser.parse_args()
    if args.requests is None:
        args.requests = VIEWER_REQUESTS if args.viewer else 20000
    if args.repeats is None:
        args.repeats = VIEWER_REPEATS if args.viewer else 5
    print(f"machine: {cpu_description()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, {platform.system()} {platform.release()}, "
          f"load average {os.getloadavg()[0]:.1f} (other processes on the cores lengthen the tail)")
    print(f"{args.requests} requests per client, median of {args.repeats} repeats, TMC_GetSimpleMea\n")
    if args.viewer:
        _viewer_rows(args)
        return

    server, stop, (port, _) = _start(_geocom_server)
    probe = socket.create_connection(("127.0.0.1", port))
    probe.sendall(REQUEST)
    reply = probe.recv(4096)
    probe.close()
    print(f"reply: {reply!r}\n")
    echo, echo_stop, echo_port = _start(_echo_server, reply)

    results = {}
    for label, p in (("rtsceres GeoComServer", port), ("baseline: fixed-reply TCP server", echo_port)):
        rates, lat = [], []
        for _ in range(args.repeats):
            t = time.perf_counter()
            latencies = _client(p, args.requests)
            rates.append(args.requests / (time.perf_counter() - t))
            lat.append(latencies)
        results[label] = statistics.median(rates)
        _stats(f"{label}, 1 client", rates, np.concatenate(lat))
    print(f"  GeoCOM work on top of the transport: {results['baseline: fixed-reply TCP server'] / results['rtsceres GeoComServer']:.2f}x the baseline's time per request\n")

    for label, p in (("rtsceres GeoComServer", port), ("baseline: fixed-reply TCP server", echo_port)):
        rates, lat = [], []
        for _ in range(args.repeats):
            rate, latencies = _concurrent(p, 10, args.requests // 10)
            rates.append(rate)
            lat.append(latencies)
        _stats(f"{label}, 10 clients", rates, np.concatenate(lat))

    interval = 10 / (PACED_LOAD * results["rtsceres GeoComServer"])  # each client's period (s)
    for label, p in (("rtsceres GeoComServer", port), ("baseline: fixed-reply TCP server", echo_port)):
        rates, lat = [], []
        n = max(int(2.0 / interval), 50)  # about 2 s per repeat
        for _ in range(args.repeats):
            rate, latencies = _concurrent(p, 10, n, interval)
            rates.append(rate)
            lat.append(latencies)
        _stats(f"{label}, 10 paced clients", rates, np.concatenate(lat))

    try:
        from geocompy.communication import open_socket
        from geocompy.geo import GeoCom
    except ImportError:
        print("\n(geocompy not installed: pip install rtsceres[geocom] for the client-side number)")
    else:
        with open_socket("127.0.0.1", port, "tcp", timeout=5) as conn:
            tps = GeoCom(conn)
            n = max(args.requests // 4, 100)
            rates, lat = [], []
            for _ in range(args.repeats):
                latencies = np.empty(n)
                t0 = time.perf_counter()
                for k in range(n):
                    t = time.perf_counter()
                    tps.tmc.get_simple_measurement()
                    latencies[k] = time.perf_counter() - t
                rates.append(n / (time.perf_counter() - t0))
                lat.append(latencies)
            print()
            _stats("geocompy client, 1 connection", rates, np.concatenate(lat))
    for conn, proc in ((stop, server), (echo_stop, echo)):
        conn.send(None)
        proc.join(5)
    _in_process(args.repeats)
    if args.triangles:
        print(f"\none world: TMC_GetSimpleMea on a scene of {args.triangles} triangles, 1 client, "
              f"{args.requests // 10} requests x {args.repeats}")
        for label, setup in SETUPS.items():
            proc, stop, (port, count) = _start(_geocom_server, args.triangles, setup)
            probe = socket.create_connection(("127.0.0.1", port))
            probe.sendall(REQUEST)
            reply = probe.recv(4096)
            probe.close()
            rates, lat = [], []
            for _ in range(args.repeats):
                t = time.perf_counter()
                latencies = _client(port, max(args.requests // 10, 100))
                rates.append(len(latencies) / (time.perf_counter() - t))
                lat.append(latencies)
            _stats(f"{label} ({count} triangles)", rates, np.concatenate(lat))
            print(f"    reply {reply!r}")
            stop.send(None)
            proc.join(5)


#: The turning instrument of the live view's last rows: velocity control at 0.2 rad/s in Hz.
TURNING = b"%R1Q,6001,1:1\r\n%R1Q,6004,2:0.2,0.0\r\n"


def _browser(*urls: str):
    """A headless chromium showing each of `urls` on a page of its own (playwright, the system
    browser): (close, pids) where pids() lists the browser's processes (chromium's and
    playwright's driver), or None without one. A page draws on demand, when its view sends."""
    chromium = "/usr/bin/chromium"
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    if not os.path.isfile(chromium):
        return None
    before = set(_children(os.getpid()))
    p = sync_playwright().start()
    browser = p.chromium.launch(executable_path=chromium, headless=True,
                                args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
    for url in urls:
        page = browser.new_page(viewport={"width": 1000, "height": 700})
        page.goto(url)
        page.wait_for_selector("canvas", timeout=60000)
    time.sleep(3.0)  # the scene arrives and is drawn

    def close():
        browser.close()
        p.stop()

    def pids():
        return [pid for pid in _children(os.getpid()) if pid not in before]
    # ... and SwiftShader compiles its shaders: 10 to 20 s of its worker threads after a load, no
    # frame drawn meanwhile (the first runs measured would get that). Quiet: a second under
    # BROWSER_QUIET_SHARE of a core.
    deadline, spent = time.perf_counter() + BROWSER_LOAD_TIMEOUT, _cpu(pids())
    while time.perf_counter() < deadline:
        time.sleep(1.0)
        now = _cpu(pids())
        if now - spent < BROWSER_QUIET_SHARE:
            break
        spent = now
    return close, pids


def _children(pid: int):
    """The process ids of `pid`'s descendants (/proc)."""
    out, todo = [], [pid]
    while todo:
        parent = todo.pop()
        try:
            with open(f"/proc/{parent}/task/{parent}/children") as f:
                kids = [int(k) for k in f.read().split()]
        except OSError:
            kids = []
        out.extend(kids)
        todo.extend(kids)
    return out


def _cpu(pids) -> float:
    """CPU seconds (user + system, all threads) the processes `pids` have used so far (/proc)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])
        except (OSError, IndexError, ValueError):  # a process that ended meanwhile
            pass
    return total / tick


def _threads_cpu(pid: int) -> float:
    """CPU seconds of the threads `pid` runs now (/proc/PID/task/*/schedstat, ns: finer than the
    10 ms ticks of /proc/PID/stat; the servers' threads live as long as the server)."""
    total = 0
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return 0.0
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/schedstat") as f:
                total += int(f.read().split()[0])
        except (OSError, IndexError, ValueError):  # a thread that ended meanwhile
            pass
    return 1e-9 * total


#: A server is quiet once its threads use less than this share of a core over QUIET_WINDOW s.
QUIET_SHARE = 0.05
QUIET_WINDOW = 0.1


#: A browser is done drawing once its processes use less than this share of a core over
#: QUIET_WINDOW s (an idle page of the view takes 10 to 18 % in a software-rendering chromium).
BROWSER_QUIET_SHARE = 0.3
#: Seconds a run waits for the browser at most (a page that never settles does not stop the run).
BROWSER_QUIET_TIMEOUT = 3.0
#: Seconds the browser is given at most, once its pages are loaded, to compile what it draws.
BROWSER_LOAD_TIMEOUT = 60.0


def _wait_quiet(pids, timeout: float = 120.0, share: float = QUIET_SHARE, cpu=None) -> None:
    """Until the processes `pids` are quiet (`share` of a core), at most `timeout` seconds."""
    cpu = cpu or (lambda: sum(_threads_cpu(pid) for pid in pids))
    deadline = time.perf_counter() + timeout
    spent = cpu()
    while time.perf_counter() < deadline:
        time.sleep(QUIET_WINDOW)
        now = cpu()
        if now - spent < share * QUIET_WINDOW:
            return
        spent = now


def _pin(pids, cpus) -> int:
    """Every thread of the processes `pids` onto `cpus` (threads they start later inherit it);
    returns the number of threads pinned."""
    n = 0
    for pid in pids:
        try:
            tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
        except OSError:
            continue
        for tid in tids:
            try:
                os.sched_setaffinity(tid, cpus)
                n += 1
            except OSError:  # a thread that ended meanwhile
                pass
    return n


def _alternating(args, servers: dict, browser_pids=None) -> dict:
    """{label: (rates, latencies, server CPU s per request, client CPU s per request, view CPU s
    per request, frames the view looked at, sent, and sent with the 3D scene)} of one client on
    each server (label: (port, pid, pipe to ask for its view's CPU or None)) in turn, per repeat:
    rates[k] of every server come from repeat k, its runs back to back (the order reversed every other repeat: ABBA), so
    that rates[k] / rates[k] of two servers is a ratio measured within seconds; with
    browser_pids, also {"browser": CPU seconds per wall second} of the browser's processes over
    the whole run, {"browser s": CPU seconds} and {"browser per run": {label: (CPU s during a run
    of that server, CPU s after it until the browser was quiet)}}, means over the repeats."""
    rates = {label: [] for label in servers}
    lat = {label: [] for label in servers}
    server_cpu = {label: 0.0 for label in servers}
    client_cpu = {label: 0.0 for label in servers}
    view_cpu = {label: 0.0 for label in servers}
    browser_run = {label: 0.0 for label in servers}     # browser CPU s during each server's runs
    browser_after = {label: 0.0 for label in servers}   # ... and after them, until it was quiet

    def view_stats(conn):
        if conn is None:
            return 0.0, 0, 0, 0
        conn.send("view cpu")
        return conn.recv()
    pids = [pid for _, pid, _ in servers.values()]
    start = {label: view_stats(conn) for label, (_, _, conn) in servers.items()}
    b0, w0 = (_cpu(browser_pids()), time.perf_counter()) if browser_pids else (0.0, 0.0)
    _wait_quiet(pids)   # what a server defers (a log's writing) is done before the first run
    for k in range(args.repeats):
        order = list(servers.items())
        for label, (port, pid, conn) in (order if k % 2 == 0 else order[::-1]):  # ABBA: no side always first
            v0, c0, t0 = view_stats(conn)[0], _threads_cpu(pid), time.thread_time()
            r0 = _cpu(browser_pids()) if browser_pids else 0.0
            t = time.perf_counter()
            latencies = _client(port, args.requests)
            rates[label].append(args.requests / (time.perf_counter() - t))
            client_done = time.thread_time()
            _wait_quiet(pids)   # the server's CPU per request includes what it deferred; the next run
            #                     starts on quiet servers, and once the browser drew what the last sent:
            if browser_pids:    # frames it draws late would slow the next server's run
                ran = _cpu(browser_pids()) - r0   # the browser during the run: on the client's cores
                _wait_quiet(None, BROWSER_QUIET_TIMEOUT, BROWSER_QUIET_SHARE, lambda: _cpu(browser_pids()))
                browser_run[label] += ran
                browser_after[label] += _cpu(browser_pids()) - r0 - ran
            server_cpu[label] += _threads_cpu(pid) - c0
            client_cpu[label] += client_done - t0
            view_cpu[label] += view_stats(conn)[0] - v0
            lat[label].append(latencies)
    n = args.repeats * args.requests
    out = {}
    for label, (_, _, conn) in servers.items():
        end = view_stats(conn)
        out[label] = (rates[label], np.concatenate(lat[label]), server_cpu[label] / n, client_cpu[label] / n,
                      view_cpu[label] / n, tuple(end[i] - start[label][i] for i in (1, 2, 3)))
    if browser_pids:
        spent = _cpu(browser_pids()) - b0
        out["browser"] = spent / (time.perf_counter() - w0)
        out["browser s"] = spent
        out["browser per run"] = {label: (browser_run[label] / args.repeats, browser_after[label] / args.repeats)
                                  for label in servers}
    return out


#: Quartiles of the paired costs printed beside their median: the spread of a row's cost.
SPREAD = (25, 75)


def paired_cost(plain_rates, other_rates):
    """(median, lower quartile, upper quartile, mean) of the paired rate costs
    1 - other[k] / plain[k] (repeat k's runs of the two servers, back to back): a slow stretch of
    the machine lowers both of a pair and drops out of its ratio, which the ratio of the two
    medians keeps. The mean beside the median: a cost that comes in lumps (a browser's redraw
    now and then) shows in the mean even where most runs miss it."""
    costs = 1.0 - np.asarray(other_rates, float) / np.asarray(plain_rates, float)
    lo, hi = np.percentile(costs, SPREAD)
    return float(np.median(costs)), float(lo), float(hi), float(np.mean(costs))


def _cost_rows(results: dict, plain: str, others, what) -> None:
    """The rows of one stage: rate, latency and CPU per request of every server, and the cost of
    each of `others` (labels; `what`: what each is, for the cost's line) against `plain`."""
    if isinstance(others, str):
        others, what = (others,), (what,)
    for label in (plain, *others):
        rates, lat, server_cpu, client_cpu, view_cpu, (looked, sent, scene) = results[label]
        rate = statistics.median(rates)
        p50, p99 = np.percentile(lat, [50, 99]) * 1e3
        print(f"  {label:34s} {rate:7.0f} req/s   p50 {p50:6.3f} ms   p99 {p99:6.3f} ms   "
              f"CPU per request: server {server_cpu * 1e6:5.1f} us"
              + (f" (the view's threads {view_cpu * 1e6:4.1f})" if view_cpu else "")
              + f", client {client_cpu * 1e6:5.1f} us"
              + (f"; the view sent {sent} of {looked} frames ({scene} with the 3D scene)" if looked else ""))
    for label, name in zip(others, what):
        cost, lo, hi, mean = paired_cost(results[plain][0], results[label][0])
        extra = results[label][2] - results[plain][2]
        print(f"  {name} costs the client {100 * cost:.1f} % of its request rate (quartiles "
              f"{100 * lo:.1f} .. {100 * hi:.1f} %, mean {100 * mean:.1f} %, {len(results[label][0])} pairs; "
              "goal: under 10 %); "
              f"the server process {extra * 1e6:+.1f} us CPU per request ({100 * extra / results[plain][2]:+.1f} %)")
    if "browser" in results:
        sent = sum(results[label][5][1] for label in others)
        scene = sum(results[label][5][2] for label in others)
        per_frame = (f", {1e3 * results['browser s'] / sent:.1f} ms of CPU per frame the views sent, "
                     f"{1e3 * results['browser s'] / max(scene, 1):.1f} ms per frame with the 3D scene" if sent else "")
        print(f"  the browser used {100 * results['browser']:.0f} % of a core meanwhile{per_frame}")
        for label in (plain, *others):
            during, after = results["browser per run"][label]
            print(f"    the browser's CPU per run of {label}: {1e3 * during:.0f} ms during the run, "
                  f"{1e3 * after:.0f} ms after it until quiet (/proc ticks, 10 ms)")


def _noise_floor(args, turning: bool) -> None:
    """Two servers without a view, measured as a stage's pair is: what two servers of equal cost
    differ by on this machine, the noise floor of the rate costs that follow."""
    held = SETUPS["held distance (TMC_DoMeasure 1)"]
    first, first_stop, (first_port, _) = _start(_geocom_server, 0, held, False, turning)
    second, second_stop, (second_port, _) = _start(_geocom_server, 0, held, False, turning)
    try:
        results = _alternating(args, {"without the view": (first_port, first.pid, None),
                                      "a second one, alike": (second_port, second.pid, None)})
        print(f"  instrument {'turning' if turning else 'at rest'}, no browser, two servers without the view "
              "(the noise floor of the rows that follow):")
        _cost_rows(results, "without the view", "a second one, alike", "a second server without a view")
    finally:
        for conn, proc in ((first_stop, first), (second_stop, second)):
            conn.send(None)
            proc.join(10)


#: The view as it was before the 3D scene had a streaming rate of its own (the scene sent in every
#: frame, 10 a second while requests stream in; `rtsceres.viewer.live_view.STREAMING_SCENE_RATE`)
#: and before a stream's first updates waited a period (`_defer_streams`), the A of the A/B in
#: every stage.
BEFORE = {"streaming_scene_rate": 10.0, "_defer_streams": False}


def _viewer_pair(args, stages, turning: bool) -> None:
    """Stages of three servers (without a view, with the view as it was before (`BEFORE`), with
    the view): a stage with "chromium" in its name has the browser on both views' pages, one with
    "pinned" runs the browser on core 1 and the servers and the client on core 0."""
    held = SETUPS["held distance (TMC_DoMeasure 1)"]
    plain, plain_stop, (plain_port, _) = _start(_geocom_server, 0, held, False, turning)
    before, before_stop, (before_port, _, before_url) = _start(_geocom_server, 0, held, BEFORE, turning)
    viewed, viewed_stop, (viewed_port, _, url) = _start(_geocom_server, 0, held, True, turning)
    servers = {"without the view": (plain_port, plain.pid, None),
               "view, scene at 10/s (A)": (before_port, before.pid, before_stop),
               "with the live view": (viewed_port, viewed.pid, viewed_stop)}
    everywhere = set(range(os.cpu_count() or 1))
    for stage in stages:
        browser = None
        if "chromium" in stage:
            browser = _browser(before_url, url)
            if browser is None:
                print("  (no chromium or playwright: the rows with a browser are left out)")
                break
        pinned = "pinned" in stage
        if pinned:
            if len(everywhere) < 2 or not hasattr(os, "sched_setaffinity"):
                print("  (fewer than 2 cores or no sched_setaffinity: the pinned rows are left out)")
                browser[0]()
                break
            _pin(browser[1](), {1})
            _pin([plain.pid, before.pid, viewed.pid], {0})
            os.sched_setaffinity(0, {0})  # the client: this thread
        try:
            results = _alternating(args, servers, browser[1] if browser else None)
        finally:
            if pinned:
                os.sched_setaffinity(0, everywhere)
                _pin([plain.pid, before.pid, viewed.pid], everywhere)
        print(f"  {stage}:")
        _cost_rows(results, "without the view", ("view, scene at 10/s (A)", "with the live view"),
                   ("the view with its scene at 10 a second (before)", "the live view"))
        if browser:
            browser[0]()
    for conn, proc in ((plain_stop, plain), (before_stop, before), (viewed_stop, viewed)):
        conn.send(None)
        proc.join(10)


def _serve(*options):
    """``rtsceres serve`` (this checkout's) in a process of its own: (process, port)."""
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [os.path.join(root, "python"),
                                                                     os.environ.get("PYTHONPATH")])))
    proc = subprocess.Popen([sys.executable, "-m", "rtsceres", "serve", *options], stdout=subprocess.PIPE,
                            text=True, env=env)
    for line in proc.stdout:
        if line.startswith("serving "):
            return proc, int(line.split(" at ")[1].split()[0].rsplit(":", 1)[1])
    raise RuntimeError(f"rtsceres serve {' '.join(options)} did not start (exit code {proc.wait()})")


def _session_log_rows(args) -> None:
    """`rtsceres serve --log run.mcap` against the same serve without a log, in alternation."""
    import signal
    import tempfile

    try:
        import rosbags  # noqa: F401 - what --log needs
    except ImportError:
        print("\n(rosbags not installed: the session log's rows are left out; pip install .[mcap])")
        return
    with tempfile.TemporaryDirectory() as tmp:
        scene = os.path.join(tmp, "scene.json")
        with open(scene, "w") as f:
            f.write('{"targets": [{"name": "P1", "xyz": [0.0, 40.0, 0.0]}]}')
        log = os.path.join(tmp, "run.mcap")
        common = ("--preset", "plt300", "--scene", scene, "--tcp", "127.0.0.1:0")
        plain, plain_port = _serve(*common)
        logged, logged_port = _serve(*common, "--log", log)
        try:
            for port in (plain_port, logged_port):
                _client_setup(port, SETUPS["held distance (TMC_DoMeasure 1)"])
            servers = {"without a log": (plain_port, plain.pid, None),
                       "with --log run.mcap": (logged_port, logged.pid, None)}
            results = _alternating(args, servers)
            print(f"\nsession log: rtsceres serve --log run.mcap against serve, 1 client, {args.requests} requests x "
                  f"{args.repeats}, in alternation")
            _cost_rows(results, "without a log", "with --log run.mcap", "the session log")
        finally:
            for proc in (plain, logged):
                proc.send_signal(signal.SIGTERM)
            t = time.perf_counter()
            for proc in (plain, logged):
                proc.communicate(timeout=300)
        print(f"  the log: {os.path.getsize(log) / 1e6:.1f} MB, written in {time.perf_counter() - t:.1f} s "
              f"when the server stopped")


def _client_setup(port: int, setup: bytes) -> None:
    s = socket.create_connection(("127.0.0.1", port))
    s.sendall(setup)
    data = b""
    while data.count(b"\r\n") < setup.count(b"\r\n"):
        data += s.recv(4096)
    s.close()


#: Requests per run and repeats of --viewer unless given: many short runs, each repeat's runs
#: back to back, so that a repeat's ratio sees the machine in one state.
VIEWER_REQUESTS, VIEWER_REPEATS = 2000, 24


def _viewer_rows(args) -> None:
    print(f"\nlive view: 1 client, {args.requests} requests x {args.repeats}, the servers in alternation "
          "(ABBA); a cost is the median of the repeats' paired costs, with their quartiles")
    _noise_floor(args, turning=False)
    _viewer_pair(args, ("instrument at rest, no browser on the page",
                        "instrument at rest, a headless chromium showing the page",
                        "instrument at rest, chromium pinned to core 1, servers and client to core 0"),
                 turning=False)
    _noise_floor(args, turning=True)
    _viewer_pair(args, ("instrument turning (velocity control, real-time clock), no browser on the page",
                        "instrument turning, a headless chromium showing the page",
                        "instrument turning, chromium pinned to core 1, servers and client to core 0"),
                 turning=True)
    _session_log_rows(args)


if __name__ == "__main__":
    main()
