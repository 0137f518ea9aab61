"""What the live view's page costs a software-rendering browser to draw, per 3D scene update the view sends.

Run: PYTHONPATH=python .venv/bin/python benchmarks/bench_page_cost.py [--frames 30] [--repeats 5]
     [--variants default,shaded,...]

Debian's headless chromium (playwright, /usr/bin/chromium, the launch flags and viewport of
`bench_geocom.py --viewer`: WebGL in SwiftShader) shows, one page at a time, the page of a
`rtsceres.viewer.LiveView` of its own per variant, on a plt300 `VirtualRTS` in the scene of
bench_geocom (one point target 40 m north; no GeoCOM server). In each repeat, for every variant
in turn (the order reversed every other repeat), a fresh page loads the view and settles
(`LOAD_WAIT`, then until the browser is quiet: `LOAD_QUIET`, `LOAD_TIMEOUT`), its idle cost is
measured (`IDLE_WINDOW`: viser's page redraws once a second),
then a thread turns the instrument at 0.2 rad/s in Hz (`view.show` every 5 ms) while GeoCOM
requests stream in (five logged per pose: the view keeps its streaming rates, as while a client
is served) until the view has sent `--frames` frames with the 3D scene ("frames sent" below:
the panel's own updates, in batches without the scene, make the page draw nothing), and the
browser is given time to draw what it got (its CPU back under `QUIET_SHARE` of a core). Measured
over that stretch: the CPU of all the browser's processes (/proc, user + system) per frame sent,
the frames the page drew (clears of the canvas's own framebuffer, counted in the page: one per
render of three.js, checked against its renderer's calls) per frame sent, the CPU per frame
drawn, and the browser's share of a core.
Printed: medians over the repeats (quartiles beside the first), and each variant's paired ratio
to the first. CPU per frame is far less sensitive to the machine's load than a request rate.

viser's page renders on demand, but for 250 ms after every batch that touches its scene (its
client's RENDER_SETTLE_MS), frame after frame, and once a second (its heartbeat); nothing else
of the page asks for frames (its R3F invalidations traced in the page: the messages, the settle
window, the heartbeat and one DPR change). A software renderer draws about six frames in each
250 ms, and at 10 updates a second without a pause, as many frames as its CPU allows, whatever a
frame costs. So the CPU per frame sent changes little with the cost of a frame drawn; what a
variant saves shows in the CPU per frame drawn (and in how many it draws); what cuts the
browser's CPU is fewer scene updates (``streaming_scene_rate``).

Variants (`VARIANTS`; `default` is the view as it is):
- ``default``: ``LiveView(...)``; ``shaded``: ``LiveView(..., look="shaded")``, viser's own look
  (its default lights casting cascaded shadows of every node);
- ``shaded-no-shadows``, ``shaded-no-envmap``, ``shaded-toon``, ``shaded-no-beam``,
  ``shaded-no-frustum``, ``shaded-no-panel``, ``default-toon``, ``default-no-envmap``,
  ``default-no-panel``: one thing off or changed after the view is built, to see what a frame's
  cost is made of;
- ``default-dpr-half``: the page opened with viser's ``?fixedDpr=0.5`` (a quarter of the pixels;
  the view cannot set this for a browser), for scale;
- ``default-streaming-4``, ``-2``, ``-1``: ``streaming_rate`` 4, 2, 1 frames a second;
- ``default-scene-10``, ``-2``, ``-0.5``: ``streaming_scene_rate`` 10 (the scene in every
  frame, as before it had a rate of its own), 2, 0.5 updates a second;
- ``viser-empty``: a bare viser page (one empty node turning 10 times a second, no lights, no
  environment map, no panel): the floor of what a frame of viser's page costs.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import threading
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_geocom import _children, _cpu  # noqa: E402  (the same /proc readings as bench_geocom)

#: bench_geocom's chromium: the system browser, WebGL on SwiftShader, and its page size.
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
VIEWPORT = {"width": 1000, "height": 700}
#: The browser has drawn what a view sent once its processes use less than this share of a core
#: over QUIET_WINDOW s (all pages idle: their heartbeats, a few % of a core).
QUIET_SHARE = 0.15
QUIET_WINDOW = 0.2
#: Seconds at most to wait for that (a page that never settles does not stop the run).
QUIET_TIMEOUT = 5.0
#: After a page's load: quiet once the browser used under QUIET_SHARE of a core for LOAD_QUIET s,
#: at most LOAD_TIMEOUT s. SwiftShader compiles the page's shaders on its worker threads for 10 to
#: 20 s after a load (more on a loaded machine), drawing no frame meanwhile: measured with the
#: turning, that work came out as CPU per frame sent.
LOAD_QUIET, LOAD_TIMEOUT = 1.0, 60.0
#: Seconds a page is given to load and draw its scene before it is measured, and the seconds
#: its idle cost (the heartbeat redraws of viser's page) is measured over.
LOAD_WAIT, IDLE_WINDOW = 8.0, 3.0
#: Hz turning speed (rad/s) of the instrument, as bench_geocom's TURNING.
TURN_RATE = 0.2
#: Counts the frames the page draws: clears of the canvas's own framebuffer (three.js clears it
#: once per render; shadow maps and other passes clear framebuffers of their own).
COUNT_FRAMES = """(() => {
  window.__rtsFrames = 0;
  for (const C of [WebGL2RenderingContext, WebGLRenderingContext]) {
    const P = C.prototype, bind = P.bindFramebuffer, clear = P.clear;
    P.bindFramebuffer = function (target, fb) { this.__rtsFb = fb; return bind.call(this, target, fb); };
    P.clear = function (mask) { if (!this.__rtsFb) window.__rtsFrames += 1; return clear.call(this, mask); };
  }
})();"""


class _BareViser:
    """viser's page with nothing of the view's in it (one empty frame node, turning; no lights'
    shadows, no environment map, no panel): the floor of what a frame of viser's page costs.
    Quacks like the parts of a LiveView the measurement uses."""

    def __init__(self):
        import contextlib
        import io

        import viser

        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        self.server.scene.set_up_direction("+z")
        self.server.scene.configure_default_lights(enabled=False, cast_shadow=False)
        self.server.scene.configure_environment_map(None)
        self.node = self.server.scene.add_frame("/turning", show_axes=False)
        self.url = f"http://127.0.0.1:{self.server.get_port()}/"
        self.sent = self.scene_sent = 0
        self._stop = threading.Event()
        self._phi = None
        threading.Thread(target=self._run, daemon=True).start()

    def show(self, phi, theta, **_):
        self._phi = phi

    def requests(self, *_):
        pass

    def _run(self):   # 10 frames a second, as the view while requests stream in
        shown = None
        while not self._stop.wait(0.1):
            if self._phi is not None and self._phi != shown:
                shown = self._phi
                self.node.wxyz = (math.cos(0.5 * shown), 0.0, 0.0, math.sin(0.5 * shown))
                self.sent += 1
                self.scene_sent += 1

    def close(self):
        import contextlib
        import io

        self._stop.set()
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()


def _scene():
    import rtsceres

    scene = rtsceres.Scene()
    scene.add("P1", (0.0, 40.0, 0.0))
    return scene


def _tweak(view, **off):
    """Changes to a built view's page: shadows=False (the default lights cast none), envmap=False
    (no environment map), toon=True (toon materials), beam=False, frustum=False (hidden),
    panel=False (the panel's text never updated)."""
    api = view.server.scene
    if off.get("shadows") is False:
        api.configure_default_lights(enabled=True, cast_shadow=False)
    if off.get("envmap") is False:
        api.configure_environment_map(None)
    if off.get("panel") is False:
        view.panel.update = lambda *args, **kwargs: None
    for name, handle in list(api._handle_from_node_name.items()):
        if off.get("toon") and hasattr(handle, "material"):
            handle.material = "toon3"
        if off.get("beam") is False and name.endswith("/beam"):
            handle.visible = False
        if off.get("frustum") is False and name.endswith("/frustum"):
            handle.visible = False


#: name: (LiveView options, `_tweak` changes, the page address's query).
VARIANTS = {
    "default": ({}, None, ""),
    "shaded": ({"look": "shaded"}, None, ""),
    "shaded-no-shadows": ({"look": "shaded"}, {"shadows": False}, ""),
    "shaded-no-envmap": ({"look": "shaded"}, {"envmap": False}, ""),
    "shaded-toon": ({"look": "shaded"}, {"toon": True}, ""),
    "shaded-no-beam": ({"look": "shaded"}, {"beam": False}, ""),
    "shaded-no-frustum": ({"look": "shaded"}, {"frustum": False}, ""),
    "shaded-no-panel": ({"look": "shaded"}, {"panel": False}, ""),
    "default-toon": ({}, {"toon": True}, ""),
    "default-no-envmap": ({}, {"envmap": False}, ""),
    "default-no-panel": ({}, {"panel": False}, ""),
    "default-dpr-half": ({}, None, "?fixedDpr=0.5"),
    "viser-empty": (None, None, ""),
    "default-streaming-4": ({"streaming_rate": 4.0}, None, ""),
    "default-streaming-2": ({"streaming_rate": 2.0}, None, ""),
    "default-streaming-1": ({"streaming_rate": 1.0}, None, ""),
    "default-scene-10": ({"streaming_scene_rate": 10.0}, None, ""),
    "default-scene-2": ({"streaming_scene_rate": 2.0}, None, ""),
    "default-scene-0.5": ({"streaming_scene_rate": 0.5}, None, ""),
}


class _Turner:
    """Turns a view's instrument and streams requests into its log while `on` is set."""

    def __init__(self, view):
        self.view, self.on, self.stop = view, threading.Event(), threading.Event()
        self.phi = 0.0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        last = time.perf_counter()
        while not self.stop.is_set():
            if not self.on.wait(0.05):
                last = time.perf_counter()
                continue
            now = time.perf_counter()
            self.phi = (self.phi + TURN_RATE * (now - last)) % (2 * np.pi)
            last = now
            self.view.show(self.phi, 0.5 * np.pi, time=now)
            for _ in range(5):
                self.view.requests(b"%R1Q,2108:0,1", b"%R1P,0,0:0,0.0,1.5707963,0.0")
                time.sleep(0.001)


def _wait_quiet(pids, timeout=QUIET_TIMEOUT, window=QUIET_WINDOW):
    deadline = time.perf_counter() + timeout
    spent = _cpu(pids())
    while time.perf_counter() < deadline:
        time.sleep(window)
        now = _cpu(pids())
        if now - spent < QUIET_SHARE * window:
            return
        spent = now


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=30,
                        help="frames with the 3D scene the view sends per measurement (30)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats, each variant once in each (5)")
    parser.add_argument("--variants", default="default,shaded", help=f"comma-separated, of {', '.join(VARIANTS)}")
    args = parser.parse_args()
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in names if v not in VARIANTS]
    if unknown:
        parser.error(f"unknown variant(s) {unknown}; choose from {', '.join(VARIANTS)}")
    if not os.path.isfile(CHROMIUM):
        sys.exit(f"no chromium at {CHROMIUM} (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    import rtsceres
    from rtsceres.viewer import LiveView

    print(f"{platform.machine()} {platform.system()} {platform.release()}, Python {platform.python_version()}, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the start")
    views, turners = {}, {}
    for name in names:
        options, off, _ = VARIANTS[name]
        if options is None:
            view = _BareViser()
        else:
            view = LiveView(rtsceres.VirtualRTS.preset("plt300", scene=_scene()), port=0, **options)
        if off:
            _tweak(view, **off)
        views[name], turners[name] = view, _Turner(view)
    before = set(_children(os.getpid()))
    p = sync_playwright().start()
    browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)

    def pids():
        return [pid for pid in _children(os.getpid()) if pid not in before]

    print(f"one page at a time in one headless chromium (SwiftShader, {VIEWPORT['width']}x{VIEWPORT['height']}); "
          f"each measurement: the instrument turning at {TURN_RATE} rad/s with requests streaming in, "
          f"{args.frames} frames sent, then the browser's drawing of them; {args.repeats} repeats, "
          "each variant once per repeat (order reversed every other repeat)")
    per_frame = {name: [] for name in names}
    raf_per_frame = {name: [] for name in names}
    per_raf = {name: [] for name in names}
    shares = {name: [] for name in names}
    idle = {name: [] for name in names}
    try:
        for k in range(args.repeats):
            for name in (names if k % 2 == 0 else names[::-1]):
                view, turner = views[name], turners[name]
                page = browser.new_page(viewport=VIEWPORT)
                try:
                    page.add_init_script(COUNT_FRAMES)
                    page.goto(view.url + VARIANTS[name][2])
                    page.wait_for_selector("canvas", timeout=60000)
                    time.sleep(LOAD_WAIT)  # the scene arrives, its shaders compile, it is drawn
                    _wait_quiet(pids, LOAD_TIMEOUT, LOAD_QUIET)
                    c0, t0 = _cpu(pids()), time.perf_counter()
                    time.sleep(IDLE_WINDOW)
                    idle[name].append((_cpu(pids()) - c0) / (time.perf_counter() - t0))
                    r0 = page.evaluate("window.__rtsFrames")
                    s0, c0, t0 = view.scene_sent, _cpu(pids()), time.perf_counter()
                    turner.on.set()
                    while view.scene_sent < s0 + args.frames:
                        time.sleep(0.01)
                    turner.on.clear()
                    sent = view.scene_sent - s0
                    _wait_quiet(pids)
                    spent, wall = _cpu(pids()) - c0, time.perf_counter() - t0
                    raf = page.evaluate("window.__rtsFrames") - r0
                finally:
                    page.close()
                per_frame[name].append(spent / sent)
                raf_per_frame[name].append(raf / sent)
                per_raf[name].append(spent / max(raf, 1))
                shares[name].append(spent / wall)
        print(f"\n{'variant':20s} {'CPU ms per frame sent':>30s} {'frames drawn per frame sent':>28s} "
              f"{'CPU ms per frame drawn':>23s} {'browser, share of a core':>25s} {'idle page':>10s}")
        for name in names:
            q = np.percentile(per_frame[name], [25, 75]) * 1e3
            print(f"{name:20s} {1e3 * statistics.median(per_frame[name]):8.1f} ({q[0]:6.1f} .. {q[1]:6.1f})"
                  f"{statistics.median(raf_per_frame[name]):22.1f} {1e3 * statistics.median(per_raf[name]):23.1f}"
                  f" {100 * statistics.median(shares[name]):23.0f} % {100 * statistics.median(idle[name]):8.0f} %")
        base = names[0]
        for name in names[1:]:
            ratio = [b / a for a, b in zip(per_frame[base], per_frame[name])]
            drawn = [b / a for a, b in zip(per_raf[base], per_raf[name])]
            print(f"  {name} / {base}: CPU per frame sent {statistics.median(ratio):.2f}, per frame drawn "
                  f"{statistics.median(drawn):.2f} (medians of the repeats' paired ratios)")
        print(f"load average {os.getloadavg()[0]:.2f} at the end")
    finally:
        browser.close()
        p.stop()
        for name in names:
            turners[name].stop.set()
            views[name].close()


if __name__ == "__main__":
    main()
