"""`LiveView`: a browser page that shows an instrument as it moves (viser).

The page (http://HOST:PORT/, 127.0.0.1 by default like the GeoCOM server) shows the instrument's
body turning with its axes (`rtsceres.viewer.body_view`), the scene's surfaces, prisms and
trajectories (`rtsceres.viewer.scene_view`), the EDM beam to the last measured point (or
`BEAM_LENGTH` metres long without one), the camera's frustum with its latest image, the trail of
the last `TRAIL_POINTS` measured points (yellow while locked, grey otherwise) and a panel with the
angles, the clock, the lock and the last GeoCOM requests (`rtsceres.viewer.panel`). By default
the page is drawn without shadows (`LOOKS`: ``look="shaded"`` for viser's shadowed look).

One background thread updates the page at most `rate` times a second (`DEFAULT_RATE`; while
GeoCOM requests stream in, at most `STREAMING_RATE` times, the 3D scene then at most
`STREAMING_SCENE_RATE` times) from a
snapshot of the instrument (`rtsceres.viewer.state`): nothing is done on the request path but an
append to the request log. A frame sends only what changed:

- a joint's orientation when its angle moved more than `DISPLAY_TOLERANCE` from what the page
  shows, or when it came to rest (the same angle two frames running) anywhere else than shown:
  a turning instrument moves every frame it turns by more than the tolerance, and one at rest is
  shown exactly. The beam and the camera frustum hang on the telescope's node and turn with it;
- the beam's length when the distance changed, the measured point when the distance or the
  shown pose changed;
- the panel's text when it changed, at most `PANEL_RATE` times a second (`STREAMING_PANEL_RATE`
  while requests stream in), the request listing
  only when a request came in (at most `REQUESTS_SHOWN` lines);
- the camera image when a new one is in the store (looked for every `_IMAGE_EVERY` frames).

A frame with nothing new sends nothing, not even an empty batch. viser's page draws frame after
frame for 250 ms after every batch that touches its 3D scene, and no frame for a batch of GUI
messages alone: so while requests stream in, the scene (joints, beam, point, trail, prisms, the
frustum's image) goes at most `STREAMING_SCENE_RATE` times a second and the panel in batches of
its own in between, and a stream's first updates wait a period of those rates from the frame that
saw it begin (a burst shorter than that is shown in the frame after it ends: the browser draws
while the client pauses). viser sends the changes to the page over its websocket from its own
thread.

CPU budget: the view's threads (its own and viser's) take on average at most `CPU_BUDGET` of
one core. After each frame the thread measures what its threads spent since the last frame
(``/proc/self/task/*/schedstat`` on Linux, elsewhere its own thread's time) and waits long
enough that this cost over the wait stays within the budget, never less than ``1 / rate`` and
never more than ``1 / MIN_RATE`` (`frame_period`). An idle frame costs microseconds, so the view
keeps its rate when little changes and slows down, rather than slowing the server, when much
does. ``view.period`` is the wait chosen last.

Serving::

    server = GeoComServer(instrument, port=0)
    view = LiveView.for_server(server, port=8080)   # follows the clients' requests

Any instrument from Python::

    view = LiveView(rtsceres.VirtualRTS.preset("plt300"), scene)
    view.show(phi, theta, distance=12.3)
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import threading
import time
from typing import Optional

import numpy as np

from rtsceres.viewer.body_view import BodyView
from rtsceres.viewer.panel import Panel
from rtsceres.viewer.scene_view import SceneView
from rtsceres.viewer.sources import ManualSource, ServedSource
from rtsceres.viewer.state import RequestLog, ViewState

__all__ = ["LiveView", "LOOKS", "DEFAULT_LOOK", "DEFAULT_RATE", "STREAMING_RATE", "PANEL_RATE",
           "STREAMING_PANEL_RATE", "STREAMING_SCENE_RATE", "BEAM_LENGTH", "TRAIL_POINTS", "FRUSTUM_SCALE",
           "DISPLAY_TOLERANCE", "CPU_BUDGET",
           "MIN_RATE", "frame_period"]

#: The looks of the page (`LiveView(look=...)`): "plain" (the default), lit by viser's default
#: lights and environment map but without shadows, and "shaded", viser's own look, in which the
#: default lights cast cascaded shadows of every part (three shadow maps redrawn every frame: 3 to
#: 6 % more CPU a frame drawn in a software-rendering chromium, benchmarks/bench_page_cost.py).
LOOKS = ("plain", "shaded")
DEFAULT_LOOK = "plain"
#: Frames a second the page is updated at, at most.
DEFAULT_RATE = 30.0
#: Frames a second, at most, while GeoCOM requests stream in (a request came in since the last
#: frame): an automated job moves faster than anyone can follow beyond about ten frames a second,
#: and every frame the view sends takes its share of the server's core from the client.
STREAMING_RATE = 10.0
#: Updates a second of the 3D scene (joints, beam, measured point and trail, prisms, the frustum's
#: image), at most, while GeoCOM requests stream in. viser's page draws frame after frame for
#: 250 ms after every batch that touches its scene (its client's RENDER_SETTLE_MS), whatever
#: changed: a software-rendering chromium draws six to nine frames of 60 to 100 ms of CPU for each
#: update, so ten updates a second keep it drawing without a pause (a core's worth of CPU), one a
#: second 55 to 80 % of a core, one every two seconds about 40 %. The panel's updates touch no 3D
#: state and make the page draw no frame (viser's client applies GUI-only batches without
#: rendering), so the panel keeps `STREAMING_PANEL_RATE` (benchmarks/bench_page_cost.py,
#: docs/live-view.md).
STREAMING_SCENE_RATE = 1.0
#: Length (m) of the EDM beam drawn when no distance is measured at the pointing.
BEAM_LENGTH = 20.0
#: Measured points kept in the trail.
TRAIL_POINTS = 500
#: Updates a second of the panel's text, at most (its numbers change with every request).
PANEL_RATE = 5.0
#: Updates a second of the panel's text, at most, while GeoCOM requests stream in: a browser
#: redraws its page on every update (about 80 ms of CPU a redraw in a software-rendering
#: chromium, whatever the element), and the request count read twice a second is as readable.
STREAMING_PANEL_RATE = 2.0
#: Depth (m) of the camera frustum drawn.
FRUSTUM_SCALE = 0.08
#: Least change (rad) of a joint angle that is sent while the instrument turns: it moves the end
#: of the 20 m beam by 2 mm and the 0.3 m instrument's parts by 30 um, under a pixel of the page
#: at any zoom that shows the instrument whole. An instrument at rest is shown exactly.
DISPLAY_TOLERANCE = 1e-4
#: Share of one core the view's threads (its own and viser's) take on average, at most.
CPU_BUDGET = 0.02
#: Frames a second the view keeps to whatever its frames cost (the page never freezes).
MIN_RATE = 2.0
# Frames between two looks for a new camera image (listing the store costs more than a pose).
_IMAGE_EVERY = 5
# Weight of the newest frame in the running mean of a frame's CPU cost (about ten frames).
_COST_WEIGHT = 0.1
_BEAM_COLOR = (255, 30, 30)
_LOCKED_COLOR = (255, 200, 0)
_FREE_COLOR = (150, 150, 150)

_log = logging.getLogger("rtsceres.viewer")


def frame_period(cost: float, rate: float, budget: float = CPU_BUDGET, min_rate: float = MIN_RATE) -> float:
    """Seconds from one frame to the next when a frame costs `cost` seconds of CPU: long enough
    that cost / period <= budget, at least 1 / rate, at most 1 / min_rate."""
    return min(max(1.0 / rate, cost / budget), max(1.0 / min_rate, 1.0 / rate))


class _ThreadsClock:
    """CPU seconds spent by a set of this process's threads (by native id): Linux's per-thread
    schedstat (ns on the CPU); elsewhere the calling thread's own time (`time.thread_time`)."""

    def __init__(self, tids):
        self.paths = [f"/proc/self/task/{tid}/schedstat" for tid in sorted(set(tids))]
        self.exact = all(os.path.exists(path) for path in self.paths) and bool(self.paths)

    def __call__(self) -> float:
        if not self.exact:
            return time.thread_time()
        total = 0
        for path in self.paths:
            try:
                with open(path, "rb") as f:
                    total += int(f.read().split(None, 1)[0])
            except (OSError, ValueError, IndexError):   # a thread that ended: its time is spent
                pass
        return 1e-9 * total


def _decode_png(data: bytes) -> Optional[np.ndarray]:
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as img:
            return np.asarray(img.convert("RGB"))
    except (OSError, ValueError):
        return None


class LiveView:
    """A live view of `instrument` in `scene` (module docstring). host, port: where the page is
    served (port 0: a free one, ``view.port`` tells which); rate: updates a second at most;
    title: the panel's heading; streaming_rate: updates a second at most while GeoCOM requests come
    in (`STREAMING_RATE`), streaming_panel_rate: the panel's then (`STREAMING_PANEL_RATE`),
    streaming_scene_rate: the 3D scene's then (`STREAMING_SCENE_RATE`);
    cpu_budget: `CPU_BUDGET`; look: one of `LOOKS` (`DEFAULT_LOOK`). ``close()`` or the ``with``
    block's end stops it."""

    def __init__(self, instrument, scene=None, *, host: str = "127.0.0.1", port: int = 8080,
                 rate: float = DEFAULT_RATE, title: Optional[str] = None, source=None,
                 cpu_budget: float = CPU_BUDGET, streaming_rate: float = STREAMING_RATE,
                 streaming_panel_rate: float = STREAMING_PANEL_RATE,
                 streaming_scene_rate: float = STREAMING_SCENE_RATE, look: str = DEFAULT_LOOK):
        import viser

        if not (isinstance(rate, (int, float)) and 0.0 < rate <= 240.0):
            raise ValueError(f"rate must be a number of updates a second in (0, 240], got {rate!r}")
        for name, value in (("streaming_rate", streaming_rate), ("streaming_panel_rate", streaming_panel_rate),
                            ("streaming_scene_rate", streaming_scene_rate)):
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and 0.0 < value <= 240.0):
                raise ValueError(f"{name} must be a number of updates a second in (0, 240], got {value!r}")
        if isinstance(cpu_budget, bool) or not (isinstance(cpu_budget, (int, float)) and 0.0 < cpu_budget <= 1.0):
            raise ValueError(f"cpu_budget must be a share of one core in (0, 1], got {cpu_budget!r}")
        if not isinstance(look, str) or look not in LOOKS:
            raise ValueError(f"look must be one of {', '.join(map(repr, LOOKS))}, got {look!r}")
        self.look = look
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"port must be an integer 0 .. 65535 (0: any free port), got {port!r}")
        self.source = source if source is not None else ManualSource(instrument)
        if scene is None:
            scene = getattr(instrument, "scene", None)
        self.requests = RequestLog()
        self.rate = float(rate)
        self.streaming_rate = float(streaming_rate)
        self.streaming_panel_rate = float(streaming_panel_rate)
        self.streaming_scene_rate = float(streaming_scene_rate)
        self.streaming = False   # whether a request came in since the frame before the last
        self.cpu_budget = float(cpu_budget)
        self.period = 1.0 / self.rate
        self.frames = 0   # frames looked at
        self.sent = 0     # frames that sent something to the page
        before = {t.native_id for t in threading.enumerate()}
        with contextlib.redirect_stdout(io.StringIO()):   # viser prints a banner; the caller says the address
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self._viser_threads = [t.native_id for t in threading.enumerate() if t.native_id not in before]
        try:
            self._build(scene, title or getattr(instrument, "name", "instrument"))
        except BaseException:
            with contextlib.redirect_stdout(io.StringIO()):
                self.server.stop()
            raise
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rtsceres-viewer", daemon=True)
        self._thread.start()   # returns once the thread runs: its native id is known
        self._clock = _ThreadsClock([self._thread.native_id, *self._viser_threads])

    @classmethod
    def for_server(cls, server, **options) -> "LiveView":
        """A view of what a `GeoComServer` serves, following its clients' requests."""
        served = server.instrument
        view = cls(served, served.scene, source=ServedSource(served), **options)
        server.observers.append(view.requests)
        return view

    # -- building --------------------------------------------------------------------------------

    def _build(self, scene, title: str) -> None:
        api = self.server.scene
        api.set_up_direction("+z")
        # No share button: sharing opens a tunnel through viser's servers, and the view stays local.
        self.server.gui.configure_theme(show_share_button=False, control_width="medium")
        shadows = self.look == "shaded"
        if not shadows:   # viser's default lights cast cascaded shadows: three more passes a frame
            api.configure_default_lights(enabled=True, cast_shadow=False)
        shadow = {"cast_shadow": shadows, "receive_shadow": shadows}
        model, self.edm, self.cam = self.source.model, self.source.edm, self.source.cam
        self.model = model
        self.body = BodyView(api, model, shadows=shadows)
        self.scene_view = SceneView(api, scene, shadows=shadows) if scene is not None else None
        paths = self.body.paths
        self.beam = None
        if self.edm in paths:   # along the EDM link's z axis, turning with the telescope
            self.beam = api.add_line_segments(f"{paths[self.edm]}/beam", self._beam_points(BEAM_LENGTH),
                                              colors=_BEAM_COLOR, thickness=2.0, thickness_units="screen")
        self.point = api.add_icosphere("/measured_point", radius=0.02, color=_BEAM_COLOR, visible=False, **shadow)
        self.trail = api.add_point_cloud("/trail", np.zeros((1, 3), np.float32), colors=_LOCKED_COLOR,
                                         point_size=0.02, visible=False)
        self.frustum = None
        camera = model.cameras.get(self.cam)
        fov = 0.0 if camera is None else 2.0 * np.arctan2(0.5 * camera.height, camera.fv)
        if camera is not None and self.cam in paths:   # on the camera link: z along the principal ray
            self.frustum = api.add_camera_frustum(f"{paths[self.cam]}/frustum", fov=float(fov),
                                                  aspect=float(camera.width) / float(camera.height),
                                                  scale=FRUSTUM_SCALE, color=(40, 80, 220), thickness=1.5,
                                                  thickness_units="screen", **shadow)
        self.panel = Panel(self.server.gui, title)
        self._trail = np.zeros((0, 3))
        self._trail_locked = np.zeros(0, dtype=bool)
        self._last: Optional[ViewState] = None
        self._shown = [0.0, 0.5 * np.pi]   # the joint angles the page shows (BodyView starts there)
        self._pose = None                  # the pose the measured point was put at
        self._distance = None              # the distance the beam shows (None: BEAM_LENGTH)
        self._panel_due = 0.0
        self._panel_sent = -np.inf         # when the panel was last sent (monotonic s)
        self._defer_streams = True         # a stream's first updates wait a period (False: the A of a bench)
        self._scene_due = 0.0
        self._clock_shown = None           # the clock the moving prisms are shown at
        self._looked = -_IMAGE_EVERY       # the frame that last looked for a new camera image
        self.scene_sent = 0   # frames that sent something of the 3D scene (each makes the page draw)
        self._panel_key = None
        self._requests_listed = -1
        self._requests_seen = 0
        self._image_name: Optional[str] = None
        self._point = None
        self.image: Optional[np.ndarray] = None  # the camera image shown, as the page got it

    # -- the update thread -----------------------------------------------------------------------

    @property
    def host(self) -> str:
        return self.server.get_host()

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.host
        return f"http://{'[' + host + ']' if ':' in host else host}:{self.port}/"

    def show(self, phi: float, theta: float, **state) -> None:
        """Set the pose of an instrument driven from Python (`ManualSource.show`)."""
        if not isinstance(self.source, ManualSource):
            raise ValueError("this view follows a served instrument: move it through its GeoCOM clients")
        self.source.show(phi, theta, **state)

    def _run(self) -> None:
        clock = _ThreadsClock([threading.get_native_id(), *self._viser_threads])
        if not clock.exact:
            clock = time.thread_time   # this thread's own time: what this thread can measure
        cost, spent = 0.0, clock()
        while not self._stop.wait(self.period):
            try:
                self.update()
            except Exception:  # noqa: BLE001 - a failing frame is logged; the next one tries again
                _log.exception("a live view update failed")
            # What the view's threads spent since the last frame: this frame's work and what viser
            # did sending the last one.
            now = clock()
            cost, spent = cost + _COST_WEIGHT * ((now - spent) - cost), now
            self.period = frame_period(cost, self.frame_rate(), self.cpu_budget)

    def frame_rate(self) -> float:
        """Frames a second the view keeps to at most now: `rate`, or `streaming_rate` if lower
        while GeoCOM requests stream in (a request came in since the frame before)."""
        return min(self.rate, self.streaming_rate) if self.streaming else self.rate

    def panel_rate(self) -> float:
        """Panel updates a second at most now: `PANEL_RATE`, or `streaming_panel_rate` if lower
        while GeoCOM requests stream in."""
        return min(PANEL_RATE, self.streaming_panel_rate) if self.streaming else PANEL_RATE

    def scene_rate(self) -> float:
        """3D scene updates a second at most now: the frame rate, or `streaming_scene_rate` if
        lower while GeoCOM requests stream in."""
        return min(self.frame_rate(), self.streaming_scene_rate) if self.streaming else self.frame_rate()

    def update(self) -> None:
        """One frame: take a snapshot and send what changed (the thread calls this). The 3D scene
        is sent at most `scene_rate()` times a second, the panel at most `panel_rate()` times, each
        in a batch of its own when only one of them is due (a batch with the panel alone makes the
        page draw no frame)."""
        self.frames += 1
        was_streaming = self.streaming
        self.streaming = self.requests.count != self._requests_seen
        self._requests_seen = self.requests.count
        now = time.monotonic()
        if self.streaming and not was_streaming and self._defer_streams:
            # A stream of requests begins: its first scene and panel updates wait a period of their
            # streaming rates, so a burst shorter than that is shown once it ends (at rest, in the
            # frame after), and the browser draws while the client pauses, not while it is served.
            self._scene_due = now + 1.0 / self.scene_rate() - 0.5 / self.frame_rate()
            self._panel_due = max(self._panel_due, now + 1.0 / self.panel_rate())
        elif was_streaming and not self.streaming:   # it ended: the panel at its rate at rest again
            self._panel_due = min(self._panel_due, self._panel_sent + 1.0 / self.panel_rate())
        scene_due = not self.streaming or now >= self._scene_due
        look = scene_due and self.frames - self._looked >= _IMAGE_EVERY
        state = self.source(images=look)
        image = None
        if look:
            self._looked = self.frames
            image = self._new_image(state)
        # The last snapshot is kept in every frame, sent or not: a joint at rest (the same angle
        # two frames running) is then seen in the first frame the scene is due.
        last, self._last = self._last, state
        joints, point, beam, clock = (None, None), False, False, False
        if scene_due:
            joints = self._joints_to_send(state, last)
            if joints[0] is not None or joints[1] is not None:
                self._shown = [a if a is not None else b for a, b in zip(joints, self._shown)]
            pose = tuple(self._shown)
            point = state.distance is not None and (pose != self._pose or state.distance != self._distance)
            beam = state.distance != self._distance
            clock = bool(self.scene_view is not None and self.scene_view.moving and state.time != self._clock_shown)
        scene = joints != (None, None) or point or beam or clock or image is not None
        key = (state.phi, state.theta, state.time, state.lock, state.distance, state.requests)
        panel = key != self._panel_key and now >= self._panel_due
        if not (scene or panel):
            return   # nothing to send: not even an empty batch
        self.sent += 1
        if scene:
            self.scene_sent += 1
            # Due again 1 / scene_rate() later, less half a frame: the frame that comes then is in time.
            self._scene_due = now + 1.0 / self.scene_rate() - 0.5 / self.frame_rate()
        with self.server.atomic():
            if joints != (None, None):
                self.body.update(*joints)
            if clock:
                self._clock_shown = state.time
                self.scene_view.update(state.time)
            if beam:
                self._distance = state.distance
                if self.beam is not None:
                    self.beam.points = self._beam_points(BEAM_LENGTH if state.distance is None else state.distance)
            if point:
                self._update_point(state, pose)
            if image is not None:
                self._show_image(image)
            if panel:
                listing = None
                if self.requests.count != self._requests_listed:
                    self._requests_listed = self.requests.count
                    listing = self.requests.lines()
                self.panel.update(state, listing)
                self._panel_key, self._panel_due, self._panel_sent = key, now + 1.0 / self.panel_rate(), now

    def _joints_to_send(self, state: ViewState, last: Optional[ViewState]):
        """(phi or None, theta or None): the joint angles this frame sends (module docstring)."""
        out = []
        for angle, shown, previous in ((state.phi, self._shown[0], None if last is None else last.phi),
                                       (state.theta, self._shown[1], None if last is None else last.theta)):
            if angle == shown:
                out.append(None)
            elif abs(angle - shown) > DISPLAY_TOLERANCE or angle == previous:   # far, or at rest: exact
                out.append(angle)
            else:
                out.append(None)
        return tuple(out)

    @staticmethod
    def _beam_points(length: float) -> np.ndarray:
        return np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, length]]], dtype=np.float32)

    def _update_point(self, state: ViewState, pose) -> None:
        """The measured point `state.distance` along the beam at the shown pose, and the trail."""
        self._pose = pose
        T = self.body.poses(*pose)[self.edm]
        end = T[:3, 3] + state.distance * T[:3, 2]
        if self._point is None or not np.allclose(self._point, end):
            self._point = end
            self.point.position, self.point.visible = end, True
            self._trail = np.vstack([self._trail, end])[-TRAIL_POINTS:]
            self._trail_locked = np.append(self._trail_locked, state.lock == 1)[-TRAIL_POINTS:]
            colours = np.where(self._trail_locked[:, None], _LOCKED_COLOR, _FREE_COLOR).astype(np.uint8)
            self.trail.points, self.trail.colors = self._trail.astype(np.float32), colours
            self.trail.visible = True

    def _new_image(self, state: ViewState) -> Optional[np.ndarray]:
        """The camera image of `state` decoded if it is not the one shown yet, else None."""
        if state.image is None or state.image == self._image_name:
            return None
        try:
            image = _decode_png(self.source.image(state.image))
        except (OSError, KeyError, ValueError):
            return None
        self._image_name = state.image
        return image

    def _show_image(self, image: np.ndarray) -> None:
        self.image = image
        self.panel.show_image(image)
        if self.frustum is not None:
            self.frustum.image = image

    # -- life ------------------------------------------------------------------------------------

    def cpu_time(self) -> float:
        """CPU seconds the view's threads (its update thread and viser's) have used so far, on
        Linux (elsewhere NaN: no other thread's time is at hand)."""
        return self._clock() if self._clock.exact else float("nan")

    def close(self) -> None:
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(5.0)
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()

    def __enter__(self) -> "LiveView":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"LiveView({self.url})"
