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

Live view (``--viewer``): the one-client rate with and without a `rtsceres.viewer.LiveView` of the
server (in the server's process, 30 frames a second; the panel's request count changes with every
request), the two servers measured in alternation, median of the repeats: the instrument at rest
without a browser and with a headless chromium showing the page (when Debian's chromium and
playwright are there), then the instrument turning under velocity control on the wall clock (a
new pose every frame) with the browser. The browser renders in software (SwiftShader) on the same
cores as server and client, so its rows are an upper bound of what a browser with a GPU costs.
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
                   viewer: bool = False, turning: bool = False) -> None:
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

            view = LiveView.for_server(server, port=0)
        s = socket.create_connection(("127.0.0.1", server.port))
        s.sendall(setup)
        data = b""
        while data.count(b"\r\n") < setup.count(b"\r\n"):
            data += s.recv(4096)
        s.close()
        conn.send((server.port, server.instrument.scene.ray_scene().triangle_count if triangles else 0)
                  + ((view.url,) if view is not None else ()))
        conn.recv()  # wait for the end
        if view is not None:
            print(f"    (the view sent {view.frames} frames)")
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
    parser.add_argument("--requests", type=int, default=20000, help="requests per client and repeat")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--triangles", type=int, default=100000, help="triangles of the one-world scene (0: skip)")
    parser.add_argument("--viewer", action="store_true", help="only the live view's rows: the rate with and without it")
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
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


def _browser(url: str):
    """A headless chromium showing `url` (playwright, the system browser), or None without one."""
    chromium = "/usr/bin/chromium"
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    if not os.path.isfile(chromium):
        return None
    p = sync_playwright().start()
    browser = p.chromium.launch(executable_path=chromium, headless=True,
                                args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    page.goto(url)
    page.wait_for_selector("canvas", timeout=60000)
    time.sleep(3.0)  # the scene arrives and is drawn

    def close():
        browser.close()
        p.stop()
    return close


def _alternating(args, ports: dict) -> dict:
    """{label: (rates, latencies)} of one client on each port in turn, per repeat."""
    rates = {label: [] for label in ports}
    lat = {label: [] for label in ports}
    for _ in range(args.repeats):
        for label, port in ports.items():
            t = time.perf_counter()
            latencies = _client(port, args.requests)
            rates[label].append(args.requests / (time.perf_counter() - t))
            lat[label].append(latencies)
    return {label: (rates[label], np.concatenate(lat[label])) for label in ports}


def _viewer_pair(args, stages, turning: bool) -> None:
    held = SETUPS["held distance (TMC_DoMeasure 1)"]
    plain, plain_stop, (plain_port, _) = _start(_geocom_server, 0, held, False, turning)
    viewed, viewed_stop, (viewed_port, _, url) = _start(_geocom_server, 0, held, True, turning)
    ports = {"without the view": plain_port, "with the live view": viewed_port}
    for stage in stages:
        close_browser = None
        if "chromium" in stage:
            close_browser = _browser(url)
            if close_browser is None:
                print("  (no chromium or playwright: the rows with a browser are left out)")
                break
        results = _alternating(args, ports)
        print(f"  {stage}:")
        for label, (rates, lat) in results.items():
            _stats(f"rtsceres GeoComServer {label}", rates, lat)
        cost = 1.0 - statistics.median(results["with the live view"][0]) / statistics.median(
            results["without the view"][0])
        print(f"  the live view costs the client {100 * cost:.1f} % of its request rate (goal: under 10 %)")
        if close_browser:
            close_browser()
    for conn, proc in ((plain_stop, plain), (viewed_stop, viewed)):
        conn.send(None)
        proc.join(10)


def _viewer_rows(args) -> None:
    print(f"\nlive view: 1 client, {args.requests} requests x {args.repeats}, the two servers in alternation")
    _viewer_pair(args, ("instrument at rest, no browser on the page",
                        "instrument at rest, a headless chromium showing the page"), turning=False)
    _viewer_pair(args, ("instrument turning (velocity control, real-time clock), a headless chromium showing "
                        "the page",), turning=True)


if __name__ == "__main__":
    main()
