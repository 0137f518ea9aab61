"""`SessionLog`: a GeoCOM session recorded as MCAP (``rtsceres serve --log run.mcap``).

An observer of the server (``GeoComServer.observers``): after each reply it takes a snapshot of
the served instrument (`rtsceres.viewer.sources.ServedSource`, attribute reads only) and queues it
with the request; a thread of its own writes the messages (`rtsceres.files.mcap_writer`), so the
request path pays only the snapshot and a queue put. Per request, at the instrument's clock:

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

import io
import logging
import queue
import threading
from typing import Optional

import numpy as np

from rtsceres.files.mcap_writer import McapWriter
from rtsceres.viewer.sources import ServedSource

__all__ = ["SessionLog", "MAX_QUEUED"]

#: Requests that may wait for the writer; beyond, the oldest are dropped (and counted) rather
#: than slowing the server down.
MAX_QUEUED = 100_000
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
        self._queue: "queue.Queue" = queue.Queue(MAX_QUEUED)
        self.dropped = 0
        self._lock_state: Optional[int] = None
        self._thread = threading.Thread(target=self._run, name="rtsceres-session-log", daemon=True)
        self._thread.start()
        self._server = server
        server.observers.append(self)

    def __call__(self, request: bytes, reply: bytes) -> None:
        try:
            self._queue.put_nowait((request, reply, self.source(images=False)))
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                self._write(*item)
            except Exception:  # noqa: BLE001 - one bad entry is logged, the session goes on
                _log.exception("a session log entry could not be written")

    def _write(self, request: bytes, reply: bytes, state) -> None:
        w, t = self._writer, state.time
        w.geocom(t, f"{request.strip().decode('ascii', 'replace')} -> {reply.strip().decode('ascii', 'replace')}")
        w.pose(t, state.phi, state.theta)
        if state.lock != self._lock_state:
            w.lock_state(t, state.lock)
            self._lock_state = state.lock
        if state.distance is not None:
            T = np.asarray(self.source.model.tool_pose(self.source.edm, state.phi, state.theta))
            w.point(t, T[:3, 3] + state.distance * T[:3, 2])
        if _is_ok(request, reply, _TAKE_IMAGE):
            self._image(t)

    def _image(self, t: float) -> None:
        from PIL import Image

        files = self.source.served.images.files()
        if not files:
            return
        with Image.open(io.BytesIO(self.source.served.images.read(files[-1].name))) as img:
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
        self._queue.put(None)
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
