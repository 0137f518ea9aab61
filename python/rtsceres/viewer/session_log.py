"""`SessionLog`: a GeoCOM session recorded as MCAP (``rtsceres serve --log run.mcap``).

An observer of the server (``GeoComServer.observers``): after each reply it takes a snapshot of
the served instrument (`rtsceres.viewer.sources.ServedSource.values`, attribute reads only) and
appends it with the request to a deque; a thread of its own writes the messages
(`rtsceres.files.mcap_writer`), so the request path pays only the snapshot and an append.

Writing a request's messages takes a few hundred microseconds of Python (the ROS 2 messages,
their CDR, the MCAP records), several times what the request itself costs, and a thread of the
server's process holds the interpreter lock while it works. So the writer waits until the server
pauses: it writes what waits once no request has come in for `IDLE_AFTER` seconds, stops as soon
as one comes in again, and lets the server's thread in after every request it wrote. A client
that never pauses lets `WRITE_BACKLOG` requests wait, then the writer writes while serving (and
the server slows down); beyond `MAX_QUEUED` waiting requests the newest are dropped (and
counted in ``dropped``) rather than the server slowed further. Closing writes whatever waits.
Per request, at the instrument's clock:

- /geocom: the "request -> reply" line;
- /joint_states and /tf: the pointing (true axes, the URDF's joint values) after the request;
- /lock_state: on every change of the lock (MOT_ReadLockStatus codes);
- /edm/point: the measured point when the request left a measured distance at the pointing
  (along the EDM ray at the true pointing, reference frame);
- /camera/image with /camera/camera_info: each image CAM_TakeImage made (mono8).

The file is written atomically when the log is closed (the server stopped): a session ends as a
complete MCAP file or leaves the target as it was.
"""

from __future__ import annotations

import collections
import io
import logging
import threading
import time
from typing import Deque, Optional

import numpy as np

from rtsceres.files.mcap_writer import McapWriter
from rtsceres.viewer.sources import ServedSource

__all__ = ["SessionLog", "MAX_QUEUED", "WRITE_BACKLOG", "IDLE_AFTER"]

#: Requests that may wait for the writer (a few hundred bytes each); beyond, the newest are
#: dropped (and counted) rather than slowing the server down further.
MAX_QUEUED = 100_000
#: Requests waiting beyond which the writer writes while the server is busy: a few seconds of a
#: client that never pauses, a few MB.
WRITE_BACKLOG = 20_000
#: Seconds without a request after which the server counts as paused and the writer writes:
#: longer than a client's think time between two requests of a burst (~0.1 ms on loopback).
IDLE_AFTER = 0.05
# The RPC whose OK reply means a new camera image.
_TAKE_IMAGE = b"23623"
_log = logging.getLogger("rtsceres.viewer")


class SessionLog:
    """Records what a `GeoComServer` serves into `path` (module docstring)."""

    def __init__(self, server, path, *, overwrite: bool = False):
        self.source = ServedSource(server.instrument)
        model = self.source.model
        self.camera = model.cameras.get(self.source.cam)
        self._writer = McapWriter(path, overwrite=overwrite, model=model, camera_frame=self.source.cam)
        self._pending: Deque[tuple] = collections.deque()
        self.dropped = 0
        self.written = 0
        self._last_request = time.monotonic()
        self._lock_state: Optional[int] = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rtsceres-session-log", daemon=True)
        self._thread.start()
        self._server = server
        server.observers.append(self)

    def __call__(self, request: bytes, reply: bytes) -> None:
        if len(self._pending) >= MAX_QUEUED:
            self.dropped += 1
            return
        # The image's name now: by the time it is written the store may hold newer ones.
        image = self._newest_image() if _TAKE_IMAGE in request and _is_ok(request, reply, _TAKE_IMAGE) else None
        self._pending.append((request, reply, self.source.values(), image))
        self._last_request = time.monotonic()

    def _busy(self) -> bool:
        """Whether the server is serving (a request came in within IDLE_AFTER) and the backlog
        may wait."""
        return time.monotonic() - self._last_request < IDLE_AFTER and len(self._pending) < WRITE_BACKLOG

    def _run(self) -> None:
        while True:
            stopping = self._stop.wait(IDLE_AFTER)
            while self._pending and (stopping or not self._busy()):
                try:
                    self._write(*self._pending.popleft())
                except Exception:  # noqa: BLE001 - one bad entry is logged, the session goes on
                    _log.exception("a session log entry could not be written")
                self.written += 1
                time.sleep(0)   # hands the interpreter lock to a request that came in meanwhile
            if stopping:
                return

    def _write(self, request: bytes, reply: bytes, values: tuple, image: Optional[str] = None) -> None:
        """One request's messages; values: `ServedSource.values` after it."""
        phi, theta, t, lock, distance, _ = values
        w = self._writer
        w.geocom(t, f"{request.strip().decode('ascii', 'replace')} -> {reply.strip().decode('ascii', 'replace')}")
        w.pose(t, phi, theta)
        if lock != self._lock_state:
            w.lock_state(t, lock)
            self._lock_state = lock
        if distance is not None:
            T = np.asarray(self.source.model.tool_pose(self.source.edm, phi, theta))
            w.point(t, T[:3, 3] + distance * T[:3, 2])
        if image is not None:
            self._image(t, image)

    def _newest_image(self) -> Optional[str]:
        try:
            files = self.source.served.images.files()
        except (RuntimeError, OSError):
            return None
        return files[-1].name if files else None

    def _image(self, t: float, name: str) -> None:
        from PIL import Image

        try:
            data = self.source.served.images.read(name)
        except (KeyError, OSError, ValueError):
            _log.warning("the image %s left the store before it was logged", name)
            return
        with Image.open(io.BytesIO(data)) as img:
            pixels = np.asarray(img.convert("L"))
        self._writer.image(t, pixels, self.camera)

    def close(self) -> None:
        """Stop observing, write what is queued and move the file into place."""
        if self._writer is None:
            return
        try:
            self._server.observers.remove(self)
        except ValueError:
            pass
        self._stop.set()
        self._thread.join()
        writer, self._writer = self._writer, None
        writer.close()

    def __enter__(self) -> "SessionLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _is_ok(request: bytes, reply: bytes, rpc: bytes) -> bool:
    """Whether `request` calls `rpc` and its reply's return code is 0 (GRC_OK)."""
    head = request.lstrip(b"\n\r").split(b":", 1)[0]
    if not head.startswith(b"%R1Q,") or head[5:].split(b",")[0] != rpc:
        return False
    code = reply.strip().split(b":", 1)[-1].split(b",")[0]
    return code == b"0"
