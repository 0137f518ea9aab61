"""`GeoComServer`: one served instrument on TCP or on a serial pseudo-terminal.

One thread serves every client: a selector loop reads requests, executes them on the instrument
one at a time (`ServedInstrument`, one state for all clients) and writes the replies. With one
thread there is no hand-over of the interpreter lock between client threads on the request path
(the 5 ms switch interval that made ten clients' p99 4 ms); what a request costs is what it
takes. A procedure's long work (`rtsceres.geocom.deferred`: e.g. an image) runs in a thread of
its own, outside the state's lock: the loop answers every other client meanwhile, and that
client's later requests after it, in order.

TCP: a listening socket (127.0.0.1 unless another host is named, IPv6 literals with or without
brackets; port 0 picks a free port, ``server.port`` tells which), at most `MAX_CLIENTS`
connections at once. More wait in the listen backlog until a slot frees: a client is never cut
off with a request in flight (geocompy spins on a connection closed under a pending request).
Only requests count as activity: a client that has sent no request for `IDLE_TIMEOUT` seconds is
disconnected, and while every slot is taken and someone waits, the client longest without a
request is disconnected once that is over `EVICT_IDLE` seconds (bare LFs, blank and undecodable
lines do not count). A client that does not read its replies is not read from either once
`MAX_OUTPUT` bytes of replies wait for it, and is disconnected when it has read nothing for
`WRITE_TIMEOUT` seconds.

Serial: ``os.openpty()``; the client end (a tty in raw mode, no echo) is linked at ``path`` (an
existing file there is never replaced), so pyserial and geocompy's ``open_serial(path)`` open it
like a USB cable (baud rate, parity and DTR/RTS have no effect on a pseudo-terminal). Replies are
written whole: what the line's buffer does not take now is written when it drains; replies no
one reads are dropped whole beyond `MAX_OUTPUT` bytes waiting, as on a cable without listener.
SIGTERM, like Ctrl-C, ends ``serve_forever`` and removes the link.

Both: requests are lines ending in CR LF; a bare LF clears the receiver buffer (the protocol's
leading LF: whatever came before it, e.g. a half line of a vanished client, is dropped
unanswered); replies go back in order. A line longer than
`rtsceres.geocom.wire.MAX_LINE` bytes is answered with COM_CANT_DECODE_REQ once and discarded up to
its line end; a half line waits for its end; blank lines are never answered. Every request gets a
reply (a failing procedure: GRC_UNDEFINED). Nothing a client sends stops the server; ``close()``
(or leaving the ``with`` block) does.

What it reports is a real instrument's (`rtsceres.geocom.instrument`, docs/design.md "What a
served instrument reports"): the motors stop within the simulator's positioning tolerance of a
command, every angle reading is that true pointing plus a fresh encoder error, and distances,
coordinates and the camera are at the true pointing: a client that records the readings as its
controls gets the errors-in-variables case (controls = readings, points at the actual pointing).

Example::

    with GeoComServer(rtsceres.VirtualRTS.preset("plt300"), port=0) as server:
        ...  # connect to ("127.0.0.1", server.port)
"""

from __future__ import annotations

import collections
import logging
import os
import select
import selectors
import signal
import socket
import threading
import time
import tty
from typing import Deque, List, Optional

from rtsceres.geocom.codes import ReturnCode
from rtsceres.geocom.deferred import PendingReply
from rtsceres.geocom.instrument import ServedInstrument
from rtsceres.geocom.wire import MAX_LINE, format_reply

__all__ = ["GeoComServer", "LineBuffer", "MAX_CLIENTS", "IDLE_TIMEOUT", "EVICT_IDLE", "MAX_OUTPUT",
           "WRITE_TIMEOUT", "parse_tcp_address"]

#: Most TCP clients served at once.
MAX_CLIENTS = 32
#: Seconds without a request after which a TCP client is disconnected.
IDLE_TIMEOUT = 600.0
#: Seconds without a request after which a client gives up its slot to one waiting for it, while
#: every slot is taken: longer than any pause of a working client between two requests of a job.
EVICT_IDLE = 10.0
#: Bytes of replies that may wait for a client that does not read: a thousand replies.
MAX_OUTPUT = 256 * 1024
#: Seconds a TCP client with replies waiting may read nothing before it is disconnected.
WRITE_TIMEOUT = 30.0
# Bytes read at a time.
_CHUNK = 65536
# Poll interval (s) of the loop's housekeeping (timeouts, slots), i.e. how fast close() takes effect.
_POLL = 0.1
# Least interval (s) between two housekeeping passes while requests keep the loop busy: the
# timeouts are seconds, and a pass over every client per request would be on the request path.
_HOUSEKEEPING = 0.02

_log = logging.getLogger("rtsceres.geocom")


def parse_tcp_address(text: str):
    """(host, port) of "HOST:PORT", "[IPv6]:PORT" or ":PORT" (host 127.0.0.1); ValueError naming
    the text otherwise."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{text!r}: expected HOST:PORT, e.g. 127.0.0.1:1212 or [::1]:1212 (port 0: any free one)")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise ValueError(f"{text!r}: an IPv6 address goes in brackets, e.g. [::1]:{port}")
    return host or "127.0.0.1", int(port)


class LineBuffer:
    """Splits a byte stream into request lines; over-long lines become ``None`` (to be answered
    with COM_CANT_DECODE_REQ once) and are discarded up to their end."""

    def __init__(self, limit: int = MAX_LINE):
        self._limit = limit
        self._pending = bytearray()
        self._discarding = False

    def feed(self, data: bytes) -> List[Optional[bytes]]:
        if not self._pending and not self._discarding and data.endswith(b"\n") \
                and data.find(b"\n") == len(data) - 1 and len(data) <= self._limit + 1:
            return [data[:-1]]   # the common case: one whole line, nothing held
        out: List[Optional[bytes]] = []
        start = 0
        while True:
            end = data.find(b"\n", start)
            if end < 0:
                break
            piece = data[start:end]
            if self._discarding:
                self._discarding = False
            elif len(self._pending) + len(piece) > self._limit + 1:  # + 1: the CR
                out.append(None)
            else:
                out.append(bytes(self._pending) + piece)
            self._pending.clear()
            start = end + 1
        rest = data[start:]
        if not self._discarding:
            if len(self._pending) + len(rest) > self._limit + 1:
                out.append(None)
                self._discarding = True
                self._pending.clear()
            else:
                self._pending += rest
        return out


def _is_request(line: bytes) -> bool:
    return line.lstrip(b"\n\r").startswith(b"%R1Q,")


class _Poller:
    """What the loop waits on: ``select.epoll`` where there is one (Linux), with the interface of
    `selectors` (EVENT_READ / EVENT_WRITE, one data object per file); `selectors` elsewhere.
    ``select`` returns (data, events) pairs. epoll directly saves selectors' per-event wrapping,
    a few microseconds of every request."""

    def __init__(self):
        self._epoll = getattr(select, "epoll", None)
        if self._epoll is not None:
            self._epoll = self._epoll()
            self._data: dict = {}   # fd -> (data, registered events)
        else:
            self._selector = selectors.DefaultSelector()

    @staticmethod
    def _fd(target) -> int:
        return target if isinstance(target, int) else target.fileno()

    @staticmethod
    def _mask(events: int) -> int:
        return (select.EPOLLIN if events & selectors.EVENT_READ else 0) | \
            (select.EPOLLOUT if events & selectors.EVENT_WRITE else 0)

    def register(self, target, events: int, data) -> None:
        if self._epoll is None:
            self._selector.register(target, events, data)
            return
        fd = self._fd(target)
        self._epoll.register(fd, self._mask(events))
        self._data[fd] = (data, events)

    def modify(self, target, events: int, data) -> None:
        if self._epoll is None:
            self._selector.modify(target, events, data)
            return
        fd = self._fd(target)
        self._epoll.modify(fd, self._mask(events))
        self._data[fd] = (data, events)

    def unregister(self, target) -> None:
        if self._epoll is None:
            self._selector.unregister(target)
            return
        fd = self._fd(target)
        if self._data.pop(fd, None) is None:
            raise KeyError(fd)
        self._epoll.unregister(fd)

    def select(self, timeout: float):
        if self._epoll is None:
            return [(key.data, events) for key, events in self._selector.select(timeout)]
        ready = []
        for fd, mask in self._epoll.poll(timeout):
            entry = self._data.get(fd)
            if entry is None:
                continue
            # as selectors does: a hang-up or error wakes whatever the file waits for
            events = (selectors.EVENT_WRITE if mask & ~select.EPOLLIN else 0) | \
                (selectors.EVENT_READ if mask & ~select.EPOLLOUT else 0)
            events &= entry[1]
            if events:
                ready.append((entry[0], events))
        return ready

    def close(self) -> None:
        if self._epoll is None:
            self._selector.close()
        else:
            self._epoll.close()
            self._data.clear()


class _Channel:
    """One client: a TCP connection or the serial line's master end, its input lines waiting, its
    replies waiting (whole, in order) and what it has done when."""

    def __init__(self, fd: int, sock: Optional[socket.socket], serial: bool = False):
        self.fd, self.sock, self.serial = fd, sock, serial
        self.buffer = LineBuffer()
        self.lines: Deque[Optional[bytes]] = collections.deque()
        self.out: Deque[bytes] = collections.deque()
        self.head = 0  # bytes of out[0] already written
        self.queued = 0  # bytes waiting in out
        self.busy = False  # a deferred reply is being worked on
        self.pending = b""  # its request line, for the observers
        self.events = selectors.EVENT_READ  # what the selector waits for on it (registered so)
        now = time.monotonic()
        self.last_request = self.last_write = now
        self.closed = False

    def read(self) -> bytes:
        return self.sock.recv(_CHUNK) if self.sock is not None else os.read(self.fd, _CHUNK)

    def write(self, data) -> int:
        return self.sock.send(data) if self.sock is not None else os.write(self.fd, data)

    def push(self, reply: bytes) -> None:
        if self.serial and self.queued + len(reply) > MAX_OUTPUT:
            return  # nobody reads the line: this reply is lost, whole, as on a cable
        self.out.append(reply)
        self.queued += len(reply)

    def flush(self) -> None:
        """Write what the peer takes now; a partly written reply stays at the front."""
        out = self.out
        if len(out) == 1 and not self.head and self.sock is not None:  # the common case: one reply
            head = out[0]
            try:
                n = self.sock.send(head)
            except (BlockingIOError, InterruptedError):
                return
            if n == len(head):
                self.last_write = time.monotonic()
                out.clear()
                self.queued = 0
                return
            if n <= 0:
                return
            self.last_write = time.monotonic()
            self.head = n
            return
        while out:
            head = self.out[0]
            try:
                n = self.write(memoryview(head)[self.head:] if self.head else head)
            except (BlockingIOError, InterruptedError):
                return
            if n <= 0:
                return
            self.last_write = time.monotonic()
            self.head += n
            if self.head < len(head):
                return
            self.out.popleft()
            self.queued -= len(head)
            self.head = 0


class _Loop:
    """The selector loop of one server (module docstring)."""

    def __init__(self, instrument: ServedInstrument, stop: threading.Event, *, listener=None, serial_fd=None):
        self.instrument, self._stop = instrument, stop
        self.observers: List = []  # callables (request line, reply line), GeoComServer.observers
        self.selector = _Poller()
        self.listener = listener
        self.channels: dict = {}
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._done: Deque = collections.deque()  # (channel, reply) of finished deferred work
        self._touched: dict = {}  # fd -> channel with replies or events to update this round
        self._last_housekeeping = 0.0
        self.selector.register(self._wake_r, selectors.EVENT_READ, "wake")
        if listener is not None:
            listener.setblocking(False)
            self.selector.register(listener, selectors.EVENT_READ, "listen")
            self._listening = True
        if serial_fd is not None:
            ch = _Channel(serial_fd, None, serial=True)
            self.channels[serial_fd] = ch
            self.selector.register(serial_fd, selectors.EVENT_READ, ch)

    @property
    def connections(self) -> int:
        return sum(1 for ch in self.channels.values() if not ch.serial)

    # -- the loop --------------------------------------------------------------------------------

    def serve(self) -> None:
        try:
            while not self._stop.is_set():
                self.round(_POLL)
        except Exception:  # a fault of the server itself: logged, the server ends cleanly
            _log.exception("the GeoCOM server's loop failed")
        finally:
            for ch in list(self.channels.values()):
                if not ch.serial:
                    self._close(ch)
            self.selector.close()
            self._wake_r.close()
            self._wake_w.close()

    def round(self, timeout: float) -> None:
        """One round: wait up to `timeout` s for events, answer what came, then write the replies."""
        for data, events in self.selector.select(timeout):
            if type(data) is _Channel:
                if events & selectors.EVENT_WRITE and not data.closed:
                    self._write(data)
                if events & selectors.EVENT_READ and not data.closed:
                    self._read(data)
            elif data == "wake":
                self._drain_wake()
            else:
                self._accept()
        self._send_replies()
        now = time.monotonic()
        if now - self._last_housekeeping >= _HOUSEKEEPING:
            self._last_housekeeping = now
            self._housekeeping()

    def wake(self) -> None:
        try:
            self._wake_w.send(b"x")
        except OSError:  # full (a wake-up is pending anyway) or closed
            pass

    def _drain_wake(self) -> None:
        try:
            while self._wake_r.recv(4096):
                pass
        except (BlockingIOError, OSError):
            pass
        while self._done:
            ch, reply = self._done.popleft()
            if ch.closed:
                continue
            ch.busy = False
            ch.push(reply)
            self._notify(ch.pending, reply)
            self._process(ch)
            self._update(ch)

    def _accept(self) -> None:
        if self.connections >= MAX_CLIENTS and not self._evict():
            self._pause_listening()
            return
        try:
            sock, _ = self.listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return
        try:
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            sock.close()
            return
        ch = _Channel(sock.fileno(), sock)
        self.channels[ch.fd] = ch
        self.selector.register(sock, selectors.EVENT_READ, ch)

    def _pause_listening(self) -> None:
        if self._listening:
            self.selector.unregister(self.listener)
            self._listening = False

    def _resume_listening(self) -> None:
        if not self._listening and self.listener is not None:
            self.selector.register(self.listener, selectors.EVENT_READ, "listen")
            self._listening = True

    def _evict(self) -> bool:
        """Free the slot of the TCP client longest without a request, if that is over EVICT_IDLE
        and nothing of it is in flight."""
        now = time.monotonic()
        idle = [ch for ch in self.channels.values() if not ch.serial and not ch.busy and not ch.out and not ch.lines]
        if not idle:
            return False
        oldest = min(idle, key=lambda ch: ch.last_request)
        if now - oldest.last_request <= EVICT_IDLE:
            return False
        self._close(oldest)
        return True

    def _read(self, ch: _Channel) -> None:
        try:
            data = ch.read()
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            if ch.serial:
                return  # no client on the line right now (EIO): the slave end stays ours
            self._close(ch)
            return
        if not data:
            if not ch.serial:
                self._close(ch)
            return
        ch.lines.extend(ch.buffer.feed(data))
        self._process(ch)
        self._update(ch)

    def _process(self, ch: _Channel) -> None:
        """Answer the channel's waiting lines, in order, until one is deferred. (The request path:
        the checks are inlined, since each call here is a share of what a request costs.)"""
        lines, begin, observers = ch.lines, self.instrument.begin, self.observers
        while lines and not ch.busy and not ch.closed:
            if not ch.serial and ch.queued > MAX_OUTPUT:
                return  # the client does not read: neither do we, until it does
            line = lines.popleft()
            if line is None:
                ch.push(format_reply(ReturnCode.COM_CANT_DECODE_REQ, 0, 0))
                continue
            if not line.endswith(b"\r"):
                continue  # a bare LF clears the receiver buffer: what came before it is no request
            if line.startswith(b"%R1Q,") or _is_request(line):
                ch.last_request = time.monotonic()
            try:
                reply = begin(line)
            except Exception:  # ServedInstrument.begin answers every request itself: belt and braces
                _log.exception("a request failed outside its procedure: %r", line[:80])
                reply = format_reply(0, 0, ReturnCode.UNDEFINED)
            if type(reply) is bytes:
                ch.push(reply)
                if observers:
                    self._notify(line, reply)
            elif isinstance(reply, PendingReply):
                ch.busy, ch.pending = True, line
                self._start(ch, reply)

    def _notify(self, line: bytes, reply: bytes) -> None:
        """Hand a request and its reply to the observers (after the reply is queued): an observer
        must return at once (e.g. append to a deque); one that raises is logged, never the client's."""
        for observer in self.observers:
            try:
                observer(line, reply)
            except Exception:  # noqa: BLE001 - an observer's fault must not break the server
                _log.exception("a GeoCOM observer failed")

    def _start(self, ch: _Channel, pending: PendingReply) -> None:
        def run():
            try:
                reply = pending.run()
            except Exception:
                _log.exception("deferred work failed")
                reply = pending.instrument.reply(pending.request, ReturnCode.UNDEFINED)
            self._done.append((ch, reply))
            self.wake()
        try:
            threading.Thread(target=run, name="geocom-pending", daemon=True).start()
        except RuntimeError:
            ch.busy = False
            ch.push(pending.instrument.reply(pending.request, ReturnCode.SYSBUSY))

    def _write(self, ch: _Channel) -> None:
        try:
            ch.flush()
        except OSError:
            if ch.serial:
                ch.out.clear()  # no one on the line: the replies are lost, as on a cable
                ch.queued = ch.head = 0
            else:
                self._close(ch)
                return
        self._process(ch)  # lines held back while the client did not read
        self._update(ch)

    def _update(self, ch: _Channel) -> None:
        """After this round of events: the channel's replies go out and it waits for what it
        needs (`_send_replies`)."""
        self._touched[ch.fd] = ch

    def _send_replies(self) -> None:
        """Write the replies of this round, once every ready client's requests have been answered:
        no reply wakes its client (which may take the core) while others wait to be read."""
        touched, self._touched = self._touched, {}
        for ch in touched.values():
            self._select(ch)

    def _select(self, ch: _Channel) -> None:
        """Select what the channel waits for: input unless busy or backed up, output if any."""
        if ch.closed:
            return
        if ch.out:
            self._write_now(ch)
            if ch.closed:
                return
        events = 0
        if not ch.busy and (ch.serial or ch.queued <= MAX_OUTPUT):
            events |= selectors.EVENT_READ
        if ch.out:
            events |= selectors.EVENT_WRITE
        if events == ch.events:
            return  # as registered: no system call on the request path
        target = ch.sock if ch.sock is not None else ch.fd
        if events and ch.events:
            self.selector.modify(target, events, ch)
        elif events:
            self.selector.register(target, events, ch)
        else:
            self.selector.unregister(target)
        ch.events = events

    def _write_now(self, ch: _Channel) -> None:
        try:
            ch.flush()
        except OSError:
            if ch.serial:
                ch.out.clear()
                ch.queued = ch.head = 0
            else:
                self._close(ch)

    def _housekeeping(self) -> None:
        now = time.monotonic()
        for ch in list(self.channels.values()):
            if ch.serial or ch.busy:
                continue
            if ch.out and now - ch.last_write > WRITE_TIMEOUT:
                self._close(ch)  # replies waiting, nothing read for WRITE_TIMEOUT
            elif not ch.out and now - ch.last_request > IDLE_TIMEOUT:
                self._close(ch)
        if self.listener is not None and not self._listening:
            if self.connections < MAX_CLIENTS:
                self._resume_listening()
            else:
                try:
                    waiting = bool(select_readable(self.listener))
                except OSError:
                    waiting = False
                if waiting and self._evict():
                    self._resume_listening()

    def _close(self, ch: _Channel) -> None:
        if ch.closed:
            return
        ch.closed = True
        self.channels.pop(ch.fd, None)
        if ch.events:
            try:
                self.selector.unregister(ch.sock if ch.sock is not None else ch.fd)
            except (KeyError, ValueError):
                pass
        ch.events = 0
        if ch.sock is not None:
            try:
                ch.sock.close()
            except OSError:
                pass


def select_readable(sock) -> list:
    return select.select([sock], [], [], 0)[0]


class GeoComServer:
    """Serve `instrument` (a `rtsceres.VirtualRTS`, `rtsceres.ModelRTS`, `rtsceres.KinematicModel` or
    a `ServedInstrument`) over GeoCOM, in a background thread.

    TCP: ``GeoComServer(instrument, host="127.0.0.1", port=0)``; serial: ``GeoComServer(instrument,
    serial=PATH)``. Keywords scene, output_dir, motorized, atr as for `ServedInstrument`. Starts at
    once; ``close()`` or the ``with`` block's end stops it. ``address`` is ``"tcp://host:port"`` or
    ``"serial:PATH"`` (what ``rtsceres record --geocom`` takes). ``observers``: a list of callables
    ``f(request_line, reply_line)`` (bytes) called in the server's thread after each reply is
    queued (a live view, a session log); each must return at once.
    """

    def __init__(self, instrument, *, host: str = "127.0.0.1", port: Optional[int] = None,
                 serial: Optional[str] = None, scene=None, output_dir=None, motorized: bool = True,
                 atr: bool = True):
        if isinstance(instrument, ServedInstrument):
            self.instrument = instrument
        else:
            self.instrument = ServedInstrument(instrument, scene=scene, output_dir=output_dir, motorized=motorized,
                                               atr=atr)
        if (port is None) == (serial is None):
            raise ValueError("pass either port= (TCP; 0 picks a free port) or serial=PATH, not both or neither")
        self._listener: Optional[socket.socket] = None
        self._serial_fds: tuple = ()
        self.path: Optional[str] = None
        self._stop = threading.Event()
        if port is not None:
            if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
                raise ValueError(f"port must be an integer 0 .. 65535 (0: any free port), got {port!r}")
            host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
            family = socket.AF_INET6 if ":" in host else socket.AF_INET
            self._listener = socket.create_server((host, port), family=family, backlog=MAX_CLIENTS)
            self.host, self.port = self._listener.getsockname()[:2]
            self._loop = _Loop(self.instrument, self._stop, listener=self._listener)
        else:
            self.path = os.path.abspath(os.fspath(serial))
            if os.path.lexists(self.path):
                raise FileExistsError(f"{self.path} exists; the serial line's link needs a free path")
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            self._tty = os.ttyname(slave)
            try:
                os.symlink(self._tty, self.path)
            except OSError:
                os.close(master)
                os.close(slave)
                raise
            self._serial_fds = (master, slave)  # the slave stays open: no EIO when a client closes
            self.host, self.port = None, None
            self._loop = _Loop(self.instrument, self._stop, serial_fd=master)
        self.observers = self._loop.observers
        self._thread = threading.Thread(target=self._loop.serve, name="geocom-server", daemon=True)
        self._thread.start()

    @property
    def address(self) -> str:
        if self._listener is not None:
            host = f"[{self.host}]" if ":" in self.host else self.host
            return f"tcp://{host}:{self.port}"
        return f"serial:{self.path}"

    @property
    def connections(self) -> int:
        """TCP clients connected now."""
        return self._loop.connections

    def serve_forever(self) -> None:
        """Block until interrupted (Ctrl-C, or SIGTERM, which raises KeyboardInterrupt here) or
        closed, then close (removing the serial line's link)."""
        previous = None
        if threading.current_thread() is threading.main_thread():
            def terminate(signum, frame):
                raise KeyboardInterrupt(f"signal {signum}")
            previous = signal.signal(signal.SIGTERM, terminate)
        try:
            while self._thread.is_alive():
                self._thread.join(0.5)
        finally:
            self.close()
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)

    def close(self) -> None:
        if self._stop.is_set():
            return
        self._stop.set()
        self._loop.wake()
        self._thread.join(5 * _POLL + 1.0)
        if self._listener is not None:
            self._listener.close()
        else:
            try:
                if os.path.islink(self.path) and os.readlink(self.path) == self._tty:
                    os.unlink(self.path)  # our own link only
            finally:
                for fd in self._serial_fds:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
        self._thread.join(2.0)

    def __enter__(self) -> "GeoComServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"GeoComServer({self.instrument.name} at {self.address})"
