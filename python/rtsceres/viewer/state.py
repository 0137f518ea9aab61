"""What the live view shows at one moment: a `ViewState` snapshot, and the `RequestLog` of the
last GeoCOM requests.

A snapshot is a frozen copy of plain numbers taken outside any lock of the instrument: the
view's thread reads the served instrument's attributes (each read of a Python attribute is atomic
under the interpreter lock) and never waits for a request; a snapshot taken between two updates
of one request may mix them for one frame, which the next frame corrects. The request path only
appends to the `RequestLog` (a bounded deque: O(1), no lock).
"""

from __future__ import annotations

import collections
import dataclasses
import time
from typing import Deque, List, Optional, Tuple

import numpy as np

__all__ = ["ViewState", "RequestLog", "REQUESTS_SHOWN"]

#: How many of the last GeoCOM requests the panel lists.
REQUESTS_SHOWN = 12


@dataclasses.dataclass(frozen=True)
class ViewState:
    """The instrument at one moment: true pointing ``phi``, ``theta`` (rad, where the motors are),
    ``time`` (s, the instrument's clock), ``lock`` (0 lost / 1 locked / 2 predicting, as
    MOT_ReadLockStatus), ``distance`` (m, the last EDM distance at this pointing, or None),
    ``image`` (the name of the newest camera image, or None) and ``requests`` (served so far)."""

    phi: float
    theta: float
    time: float = 0.0
    lock: int = 0
    distance: Optional[float] = None
    image: Optional[str] = None
    requests: int = 0


class RequestLog:
    """The last GeoCOM requests and replies a server handled: an observer for
    ``GeoComServer.observers`` (``log(request, reply)``), cheap on the request path."""

    def __init__(self, size: int = REQUESTS_SHOWN):
        self._entries: Deque[Tuple[float, bytes, bytes]] = collections.deque(maxlen=size)
        self.count = 0

    def __call__(self, request: bytes, reply: bytes) -> None:
        self._entries.append((time.monotonic(), request, reply))
        self.count += 1

    def lines(self) -> List[str]:
        """The logged requests, newest first, as "request -> reply" text lines."""
        entries = list(self._entries)
        return [f"{_text(q)} -> {_text(r)}" for _, q, r in reversed(entries)]


def _text(line: bytes) -> str:
    return line.strip(b"\r\n").decode("ascii", "replace")[:80]


def as_point(value) -> Optional[np.ndarray]:
    """A finite 3-vector as floats, else None."""
    if value is None:
        return None
    p = np.asarray(value, dtype=float).reshape(-1)
    return p if p.shape == (3,) and np.all(np.isfinite(p)) else None
