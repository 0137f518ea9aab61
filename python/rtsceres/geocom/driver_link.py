"""The link under geocompy's connection of `rtsceres.geocom.driver.GeoComRTS`: every wait bounded.

geocompy reads a TCP reply with ``recv`` in a loop until its line end, and ``recv`` returns
``b""`` for ever once the peer is gone. `Link` wraps the socket: end of file or a reset closes
the link, a reply must be complete within the timeout in total (from its request's sending) and
within `MAX_REPLY_BYTES`; `Port` does the same for a serial port (pyserial bounds the time of
``read_until``). ``lost`` is None, or the first reason the link closed: every later request
fails at once with it, since a late reply would answer the wrong request. The driver turns it
into `GeoComConnectionLost`.
"""

from __future__ import annotations

import socket
import time
from typing import Optional

__all__ = ["Link", "Port", "MAX_REPLY_BYTES"]

#: The longest reply the driver reads. A GeoCOM reply is one line of a few hundred characters at
#: most (the longest, an FTR_Download block, is 450 bytes as 900 hex digits plus the reply's
#: head); a peer that sends 64 KiB without a line end is not answering GeoCOM.
MAX_REPLY_BYTES = 64 * 1024


class Link:
    """The socket under geocompy's connection with its waits bounded (see the module docstring):
    `lost` is None, or why the link is closed to further requests."""

    def __init__(self, sock, timeout: float):
        self._sock = sock
        self._timeout = float(timeout)
        self._deadline = None
        self._received = 0
        self.lost: Optional[str] = None

    def _lose(self, reason: str, error: type = ConnectionError):
        if self.lost is None:
            self.lost = reason
        return error(self.lost)

    def send(self, data, *flags):
        if self.lost is not None:
            raise ConnectionError(self.lost)
        self._deadline = time.monotonic() + self._timeout  # one reply's time starts with its request
        self._received = 0
        try:
            return self._sock.send(data, *flags)
        except (BrokenPipeError, ConnectionResetError):
            raise self._lose("the instrument closed the connection (sending failed)") from None
        except OSError as exc:
            raise self._lose(f"sending failed ({exc})") from None

    def recv(self, size, *flags):
        if self.lost is not None:
            raise ConnectionError(self.lost)
        deadline = self._deadline if self._deadline is not None else time.monotonic() + self._timeout
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            raise self._lose(f"no complete reply within {self._timeout:g} s", TimeoutError)
        self._sock.settimeout(remaining)
        try:
            data = self._sock.recv(size, *flags)
        except socket.timeout:
            raise self._lose(f"no complete reply within {self._timeout:g} s", TimeoutError) from None
        except ConnectionResetError:
            raise self._lose("the instrument closed the connection (reset)") from None
        except OSError as exc:
            raise self._lose(f"receiving failed ({exc})") from None
        if not data:
            raise self._lose("the instrument closed the connection (end of file)")
        self._received += len(data)
        if self._received > MAX_REPLY_BYTES:
            raise self._lose(f"a reply of more than {MAX_REPLY_BYTES} bytes without a line end: not a GeoCOM peer")
        return data

    def __getattr__(self, name):
        return getattr(self._sock, name)


class Port:
    """The serial port under geocompy's connection: replies bounded in size, failures noted
    (pyserial bounds the time of ``read_until`` by the port's timeout)."""

    def __init__(self, port):
        object.__setattr__(self, "_port", port)
        object.__setattr__(self, "lost", None)

    def _lose(self, reason: str, error: type = ConnectionError):
        if self.lost is None:
            object.__setattr__(self, "lost", reason)
        return error(self.lost)

    def write(self, data):
        if self.lost is not None:
            raise ConnectionError(self.lost)
        try:
            return self._port.write(data)
        except Exception as exc:  # pyserial's SerialException and the OS's errors
            raise self._lose(f"writing to the serial line failed ({exc})") from None

    def read_until(self, expected=b"\n", size=None):
        if self.lost is not None:
            raise ConnectionError(self.lost)
        try:
            data = self._port.read_until(expected, MAX_REPLY_BYTES)
        except Exception as exc:
            raise self._lose(f"reading the serial line failed ({exc})") from None
        if not data.endswith(expected):
            reason = (f"a reply of {MAX_REPLY_BYTES} bytes without a line end: not a GeoCOM peer"
                      if len(data) >= MAX_REPLY_BYTES else f"no complete reply within {self._port.timeout:g} s")
            raise self._lose(reason, TimeoutError)
        return data

    def __getattr__(self, name):
        return getattr(self._port, name)

    def __setattr__(self, name, value):
        setattr(self._port, name, value)
