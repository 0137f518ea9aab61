"""Recording from a GeoCOM instrument, position by position, into a CSV that survives interruption.

`record_geocom` runs the protocol of `rtsceres.record` (the same positions: `protocol_positions`)
on a `GeoComRTS`, but measures one position at a time and stores, for each, the controls the
instrument *reports* after positioning. `RecordingWriter` appends every completed position to the
CSV (the journal of `rtsceres.calibration.recording_journal`: format version 2 of
`rtsceres.calibration.recording` plus header lines naming the instrument and the protocol) and
flushes it to disk before the next one, so a recording interrupted by a pulled cable, Ctrl-C,
SIGKILL or a dead server keeps every completed position. The finished file loads with
`rtsceres.Recording.load_csv`.

- ``resume=True`` continues a partial file of the same instrument and protocol: its header must
  match (`check_partial` names what differs) and every row is checked before anything is
  measured; only a half-written last position is dropped.
- ``overwrite=True`` records into a hidden temporary file beside the old one, which is replaced
  (atomically, `os.replace`) only when the new recording is complete: an interruption leaves the
  old file byte for byte as it was.
- One writer per file: `rtsceres.calibration.recording_lock.writer_lock` refuses a second one at
  once; the kernel releases the lock of a killed writer.
- The driver bounds every wait on the instrument (`rtsceres.geocom.driver`): a dead server or a
  pulled cable ends the recording with `GeoComConnectionLost`, not a hang.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import time
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from rtsceres.calibration.acquisition import check_options, protocol_controls, protocol_pixels
from rtsceres.calibration.recording import Recording
from rtsceres.calibration.recording_journal import check_partial, journal_header, protocol_fields
from rtsceres.calibration.recording_lock import writer_lock
from rtsceres.calibration.recording_format import CSV_COLUMNS_V2

__all__ = ["RecordingWriter", "protocol_positions", "record_geocom", "completed_positions", "instrument_identity"]



def protocol_positions(n_per_joint: int = 15, faces: Sequence[int] = (1,), theta_joint1: float = math.pi / 2,
                       phi_joint2: float = 0.0, joint2_range: Tuple[float, float] = (0.0, math.pi)):
    """(phi, theta, sweep, face) arrays of `rtsceres.record`'s protocol: the joint-1 sweep
    (theta_joint1, phi = 2 pi k / n), the joint-2 sweep (phi_joint2, theta over joint2_range),
    per face in the order given, face II at (phi + pi, 2 pi - theta) mod 2 pi. The very positions
    `rtsceres.record` visits (`rtsceres.calibration.acquisition.protocol_controls`), checked alike."""
    return protocol_controls(n_per_joint, theta_joint1=theta_joint1, phi_joint2=phi_joint2,
                             joint2_range=joint2_range, faces=faces)


def completed_positions(path, rows_per_position: int) -> Tuple[List[str], int, int]:
    """(header lines, byte length of the header plus the completed positions, number of completed
    positions) of a CSV written by `RecordingWriter`; a trailing partial position (or half line)
    is not counted."""
    with open(path, "rb") as f:
        data = f.read()
    lines = data.splitlines(keepends=True)
    header, offset, k = [], 0, 0
    while k < len(lines) and not lines[k].startswith(b"position,"):
        header.append(lines[k].decode("utf-8"))
        offset += len(lines[k])
        k += 1
    if k == len(lines):
        raise ValueError(f"{path}: no column line; not a recording started by rtsceres record --geocom")
    header.append(lines[k].decode("utf-8"))
    offset += len(lines[k])
    k += 1
    complete, rows, pending, expected = 0, 0, 0, 0
    for line in lines[k:]:
        if not line.endswith(b"\n"):
            break  # a half line
        fields = line.split(b",")
        if len(fields) != len(CSV_COLUMNS_V2) or fields[0] != str(complete).encode():
            break
        rows += 1
        pending += len(line)
        if rows == rows_per_position:
            complete, rows, expected = complete + 1, 0, expected + pending
            pending = 0
    return header, offset + expected, complete


class RecordingWriter:
    """Appends positions to a recording CSV, each flushed to disk when complete (see the module
    docstring).

    New file: refuses to replace an existing one unless overwrite=True (then the new recording
    goes to a temporary file that replaces the old one when the ``with`` block completes, and is
    discarded if it raises). resume=True: continues an existing file whose header matches after
    checking every row, truncating a partial last position; ``done`` is the number of positions
    already there. identity ({"name", "serial"}) and protocol (`protocol_fields`) go into the
    header; labels, the protocol's (sweep, face) per position, are checked on resumed rows.
    Another writer of the same path is refused (`RecordingLocked`).
    """

    def __init__(self, path, camera, edm_distances, pixels, cam_distance, *, zoom=None, resume: bool = False,
                 overwrite: bool = False, identity: Optional[dict] = None, protocol: Optional[dict] = None,
                 labels: Optional[Tuple[np.ndarray, np.ndarray]] = None):
        self.path = os.fspath(path)
        self._rows = len(edm_distances) + len(pixels)
        self._edm_distances = [float(d) for d in edm_distances]
        self._pixels = np.asarray(pixels, float).reshape(-1, 2)
        self._cam_distance = float(cam_distance)
        self._tmp: Optional[str] = None
        header = journal_header(camera, edm_distances, pixels, cam_distance, zoom, identity, protocol)
        self._lock = contextlib.ExitStack()
        self._lock.enter_context(writer_lock(self.path))
        try:
            self._open(header, resume, overwrite, labels)
        except BaseException:
            self._lock.close()
            raise

    def _open(self, header, resume, overwrite, labels) -> None:
        if resume and os.path.exists(self.path):
            keep, self.done = check_partial(self.path, header, self._edm_distances, self._pixels,
                                            self._cam_distance, labels)
            self._file = open(self.path, "r+b")
            self._file.truncate(keep)
            self._file.seek(keep)
            return
        if os.path.lexists(self.path) and not overwrite:
            raise FileExistsError(f"{self.path} exists; pass --resume to continue it or --overwrite to replace it")
        if os.path.lexists(self.path):  # the old recording stays whole until the new one is complete
            directory, base = os.path.split(os.path.abspath(self.path))
            fd, self._tmp = tempfile.mkstemp(prefix=f".{base}.", suffix=".tmp", dir=directory)
            self._file = os.fdopen(fd, "wb")
        else:
            self._file = open(self.path, "xb")
        self._file.write("".join(header).encode("utf-8"))
        self._sync()
        self.done = 0

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def append(self, sweep: int, face: int, phi: float, theta: float, edm_points, cam_points) -> None:
        r = repr
        i = self.done
        head = f"{i},{int(sweep)},{int(face)},{r(float(phi))},{r(float(theta))}"
        rows = []
        for d, p in zip(self._edm_distances, np.asarray(edm_points, float).reshape(-1, 3)):
            rows.append(f"{head},edm,,,{r(d)},{r(float(p[0]))},{r(float(p[1]))},{r(float(p[2]))}\n")
        for (u, v), p in zip(self._pixels, np.asarray(cam_points, float).reshape(-1, 3)):
            rows.append(f"{head},cam,{r(float(u))},{r(float(v))},{r(self._cam_distance)},"
                        f"{r(float(p[0]))},{r(float(p[1]))},{r(float(p[2]))}\n")
        if len(rows) != self._rows:
            raise ValueError(f"a position needs {self._rows} points, got {len(rows)}")
        self._file.write("".join(rows).encode("utf-8"))
        self._sync()
        self.done += 1

    def close(self, complete: bool = True) -> None:
        """Closes the file; a temporary one (overwrite) replaces the old file if `complete`, else
        it is removed and the old file stays."""
        try:
            self._file.close()
            if self._tmp is not None:
                tmp, self._tmp = self._tmp, None
                if complete:
                    with contextlib.suppress(OSError):
                        os.chmod(tmp, os.stat(self.path).st_mode & 0o7777)
                    os.replace(tmp, self.path)
                    _fsync_directory(os.path.dirname(os.path.abspath(self.path)))
                else:
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(tmp)
        finally:
            self._lock.close()

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(complete=exc_type is None)


def _fsync_directory(directory: str) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _progress_printer(stream=None) -> Callable[[int, int, float], None]:
    stream = sys.stderr if stream is None else stream

    def show(done: int, total: int, elapsed: float, fresh: int) -> None:
        width = 30
        filled = int(width * done / max(total, 1))
        left = elapsed / fresh * (total - done) if fresh else float("nan")
        eta = f"{left:.0f} s left" if math.isfinite(left) else "estimating"
        stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} positions, {eta}   ")
        if done == total:
            stream.write("\n")
        stream.flush()

    return show


def record_geocom(driver, out, n_per_joint: int = 15, *, edm_distances: Sequence[float] = (1.0, 2.0),
                  cam_distance: float = 1.0, pixel_offset: float = 1.0, faces: Sequence[int] = (1,),
                  image_grid: Optional[Tuple[int, int]] = None, theta_joint1: float = math.pi / 2,
                  phi_joint2: float = 0.0, joint2_range: Tuple[float, float] = (0.0, math.pi),
                  resume: bool = False, overwrite: bool = False, progress=True) -> Recording:
    """Record the protocol of `rtsceres.record` from `driver` (a `GeoComRTS`, or anything with
    ``position``, ``edm_point``, ``camera_points`` and ``camera``) into the CSV `out`, position by
    position (see the module docstring). The protocol's options are `rtsceres.record`'s, with the
    same meaning and checks: n_per_joint, faces, edm_distances, cam_distance, pixel_offset,
    image_grid (an nu x nv pixel grid over the whole image after the three pixels), theta_joint1,
    phi_joint2, joint2_range. The camera is the driver's (``GeoComRTS(..., camera=...)`` for a
    camera file: the driver computes the camera points with it). The controls stored are the
    readings ``driver.position`` returns after each positioning. The header names the instrument
    (`instrument_identity`) and the protocol; resume refuses a file of another one, and checks
    every row before the first measurement. progress: True (a bar with the time left on stderr),
    False, or a callable (done, total, elapsed s, positions measured in this run). Returns the
    finished `Recording`."""
    phi, theta, sweep, face = protocol_positions(n_per_joint, faces, theta_joint1, phi_joint2, joint2_range)
    ed, cam_distance, pixel_offset = check_options(edm_distances, cam_distance, pixel_offset)
    ed = [float(d) for d in ed]
    camera = driver.camera
    pixels = protocol_pixels(camera, pixel_offset, image_grid)
    protocol = protocol_fields(n_per_joint, tuple(faces), theta_joint1, phi_joint2, joint2_range, pixel_offset,
                               image_grid)
    show = _progress_printer() if progress is True else (progress or None)
    start = time.monotonic()
    with RecordingWriter(out, camera, ed, pixels, cam_distance, resume=resume, overwrite=overwrite,
                         identity=instrument_identity(driver), protocol=protocol, labels=(sweep, face)) as writer:
        first = writer.done
        for i in range(first, len(phi)):
            hz, v = driver.position(phi[i], theta[i])
            edm = np.array([driver.edm_point(d) for d in ed])
            cam = driver.camera_points(pixels[:, 0], pixels[:, 1], cam_distance)
            writer.append(int(sweep[i]), int(face[i]), hz, v, edm, cam)
            if show:
                show(i + 1, len(phi), time.monotonic() - start, i + 1 - first)
    return Recording.load_csv(out)


def instrument_identity(driver) -> dict:
    """{"name", "serial"} of `driver`: its ``identity`` (`GeoComRTS.identity`) if it has one, else
    its ``name`` (or type) and an unknown serial number."""
    identity = getattr(driver, "identity", None)
    if isinstance(identity, dict):
        return {"name": identity.get("name"), "serial": identity.get("serial")}
    return {"name": str(getattr(driver, "name", type(driver).__name__)), "serial": None}
