"""One writer per recording: an exclusive lock beside the file, which the kernel releases.

`writer_lock(path)` holds ``fcntl.flock(LOCK_EX | LOCK_NB)`` on ``.NAME.lock`` in the recording's
directory for as long as a writer works on ``NAME``. A second writer (another ``rtsceres record
--geocom --resume`` on the same file, or a new recording with ``--overwrite``) is refused at once
with the first one's process id, instead of interleaving its positions with the first one's.

The lock belongs to an open file descriptor, not to the lock file: when the writer exits, however
it exits (an exception, Ctrl-C, SIGKILL, a power cut), the kernel drops the lock, so a stale lock
file never blocks the next run. The lock file is removed on a clean exit; one left by a killed
writer is taken over by the next. (Between opening the lock file and locking it, another writer
may have removed and re-created it: the lock is taken again until the locked file is the one at
the path, a bounded number of times.)

Where ``fcntl`` does not exist (Windows) there is no lock, and concurrent writers are the user's
to avoid.
"""

from __future__ import annotations

import contextlib
import os
from typing import Iterator

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

__all__ = ["writer_lock", "lock_path", "RecordingLocked"]

#: Attempts to lock the file at the lock path when other writers remove and re-create it
#: concurrently: each failed attempt means another writer finished in between, so a few suffice.
_ATTEMPTS = 8


class RecordingLocked(RuntimeError):
    """Another process is writing this recording."""


def lock_path(path) -> str:
    """The lock file of the recording `path`: ``.NAME.lock`` beside it."""
    target = os.path.abspath(os.fspath(path))
    directory, base = os.path.split(target)
    return os.path.join(directory, f".{base}.lock")


def _holder(fd: int) -> str:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        return ""
    return f" (pid {text})" if text.isdigit() else ""


@contextlib.contextmanager
def writer_lock(path) -> Iterator[str]:
    """Holds the recording's writer lock for the ``with`` block (see the module docstring);
    RecordingLocked at once if another process holds it. Yields the lock file's path."""
    lock = lock_path(path)
    if fcntl is None:  # pragma: no cover - Windows
        yield lock
        return
    fd = -1
    for _ in range(_ATTEMPTS):
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise RecordingLocked(
                f"{os.fspath(path)} is being written by another rtsceres recorder{holder}: wait for it to "
                "finish or stop it, then run again (two writers would mix their positions)") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # removed by a writer that finished in between: lock the new one
        fd = -1
    if fd < 0:
        raise RecordingLocked(f"{lock}: could not take the writer lock of {os.fspath(path)} in {_ATTEMPTS} attempts "
                              "(other writers keep re-creating it); try again")
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield lock
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)  # while still locked: a writer waiting on this file sees it gone
        os.close(fd)
