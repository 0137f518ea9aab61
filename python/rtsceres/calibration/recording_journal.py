"""A recording written position by position (the journal of ``rtsceres record --geocom``): its
header, which says which instrument and which protocol it holds, and the checks ``--resume``
makes on a partial one before anything is measured.

The header is CSV format version 2 of `rtsceres.calibration.recording` (camera, EDM distances,
pixels, ray length, zoom), without ``positions`` (the file grows), plus lines the reader ignores
and the resume compares::

    # instrument.name: "rtsceres plt300"      what the instrument calls itself (JSON string)
    # instrument.serial: 1                    its serial number, or unknown
    # protocol.n_per_joint: 15                the options that decide the positions, in order
    # protocol.faces: 1 2
    # protocol.theta_joint1: 1.5707963267948966
    # protocol.phi_joint2: 0.0
    # protocol.joint2_range: 0.0 3.141592653589793
    # protocol.pixel_offset: 1.0
    # protocol.image_grid: none               or NU NV

`check_partial` refuses a partial file whose header differs from this run's, naming each field
that differs and the option that sets it, and reads every row before the first new measurement:
each must be the row the protocol puts there (position index, sweep and face of the protocol's
position, the same controls on every row of a position, the tool, pixel and distance of its place
in the position, finite coordinates), and the whole kept part must load with the reader of
`Recording.load_csv`. Only what an interruption leaves is dropped: a last line without its line
end and an incomplete last position. Anything else is an error naming the line.
"""

from __future__ import annotations

import json
import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from rtsceres.calibration.recording_csv import parse_csv
from rtsceres.calibration.recording_format import CSV_COLUMNS_V2, CSV_MAGIC

__all__ = ["journal_header", "check_partial", "protocol_fields"]

_MAGIC = f"# {CSV_MAGIC} 2"
_CAMERA = ("fu", "fv", "skew", "cu", "cv", "width", "height")
#: The command-line option behind each header field, for the message saying what to change.
_OPTION = {
    "fu": "--camera", "fv": "--camera", "skew": "--camera", "cu": "--camera", "cv": "--camera",
    "width": "--camera", "height": "--camera", "zoom": "the camera's zoom",
    "edm_distances": "--edm-distances", "pixels": "--pixel-offset / --image-grid / --camera",
    "cam_distance": "--cam-distance",
    "instrument.name": "the instrument (--geocom)", "instrument.serial": "the instrument (--geocom)",
    "protocol.n_per_joint": "--n-per-joint", "protocol.faces": "--faces",
    "protocol.theta_joint1": "the joint-1 sweep's zenith (theta_joint1)",
    "protocol.phi_joint2": "the joint-2 sweep's azimuth (phi_joint2)",
    "protocol.joint2_range": "--joint2-range", "protocol.pixel_offset": "--pixel-offset",
    "protocol.image_grid": "--image-grid",
}
_REDO = "or pass --overwrite to record it anew (the old file stays whole until the new one is complete)"


def protocol_fields(n_per_joint, faces, theta_joint1, phi_joint2, joint2_range, pixel_offset, image_grid) -> dict:
    """The protocol's header values (text) of `journal_header`."""
    r = repr
    return {"n_per_joint": str(int(n_per_joint)), "faces": " ".join(str(int(f)) for f in faces),
            "theta_joint1": r(float(theta_joint1)), "phi_joint2": r(float(phi_joint2)),
            "joint2_range": " ".join(r(float(x)) for x in joint2_range), "pixel_offset": r(float(pixel_offset)),
            "image_grid": "none" if image_grid is None else " ".join(str(int(n)) for n in image_grid)}


def journal_header(camera, edm_distances, pixels, cam_distance, zoom=None, identity: Optional[dict] = None,
                   protocol: Optional[dict] = None) -> List[str]:
    """The header lines (each ending in a line end) of a journal; `identity` {"name", "serial"}
    and `protocol` (`protocol_fields`) add their lines when given."""
    r = repr
    lines = [_MAGIC]
    lines += [f"# {k}: {r(float(getattr(camera, k)))}" for k in ("fu", "fv", "skew", "cu", "cv")]
    lines += [f"# width: {int(camera.width)}", f"# height: {int(camera.height)}"]
    lines.append("# edm_distances: " + " ".join(r(float(d)) for d in edm_distances))
    lines.append("# pixels: " + " ".join(r(float(x)) for x in np.asarray(pixels, float).reshape(-1)))
    lines.append(f"# cam_distance: {r(float(cam_distance))}")
    if zoom is not None:
        lines.append(f"# zoom: {int(zoom)}")
    if identity is not None:
        lines.append(f"# instrument.name: {json.dumps(str(identity.get('name') or 'unknown'))}")
        serial = identity.get("serial")
        lines.append(f"# instrument.serial: {'unknown' if serial is None else int(serial)}")
    if protocol is not None:
        lines += [f"# protocol.{k}: {v}" for k, v in protocol.items()]
    lines.append(",".join(CSV_COLUMNS_V2))
    return [line + "\n" for line in lines]


def _fields(header: Sequence[str]) -> Dict[str, str]:
    out = {}
    for line in header:
        body = line.strip()
        if body.startswith("#") and ":" in body and not body[1:].strip().startswith(CSV_MAGIC):
            key, _, value = body[1:].partition(":")
            out.setdefault(key.strip(), value.strip())
    return out


def _differences(path: str, old: Sequence[str], new: Sequence[str]) -> str:
    if not old or old[0].strip() != _MAGIC:
        return (f"{path} is not a recording started by rtsceres record --geocom (its first line is not "
                f"{_MAGIC!r}); choose another --out, {_REDO}")
    a, b = _fields(old), _fields(new)
    if any(k.startswith(("instrument.", "protocol.")) for k in b) and not any(
            k.startswith(("instrument.", "protocol.")) for k in a):
        return (f"{path}: its header does not say which instrument and protocol it holds (it was started by an "
                f"older rtsceres), so it cannot be continued safely; {_REDO}")
    keys = list(dict.fromkeys([*a, *b]))
    differ = [k for k in keys if a.get(k) != b.get(k)]
    if not differ:
        return (f"{path}: its header differs from this recording's in its layout (the column line?); {_REDO}")
    shown = "; ".join(f"{k} ({_OPTION.get(k, 'header field')}): the file has {a.get(k, 'none')}, this run "
                      f"{b.get(k, 'none')}" for k in differ[:4]) + ("; ..." if len(differ) > 4 else "")
    return (f"{path}: its header differs from this run's, it holds another instrument or protocol: {shown}. "
            f"Resume with the options and instrument the file was recorded with, {_REDO}")


def _damaged(path: str, lineno: int, what: str) -> ValueError:
    return ValueError(f"{path}, line {lineno}: {what}; the partial recording is damaged there (nothing was "
                      f"measured): repair that line, cut the file before it to re-measure from there, {_REDO}")


def _number(text: bytes, path: str, lineno: int, field: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise _damaged(path, lineno, f"field {field} = {text[:40]!r} is not a number") from None
    if not math.isfinite(value):
        raise _damaged(path, lineno, f"field {field} = {text[:40]!r} is not finite")
    return value


def check_partial(path: str, header: Sequence[str], edm_distances: Sequence[float], pixels, cam_distance: float,
                  labels: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> Tuple[int, int]:
    """(byte length to keep, completed positions) of the partial journal at `path`, checked
    against this run's `header` (`journal_header`), layout and, if given, the protocol's
    (sweep, face) labels per position; ValueError saying what differs or which line is damaged
    (see the module docstring)."""
    with open(path, "rb") as f:
        data = f.read()
    lines = data.splitlines(keepends=True)
    k = 0
    while k < len(lines) and not lines[k].startswith(b"position,"):
        k += 1
    if k == len(lines):
        raise ValueError(f"{path}: no column line; not a recording started by rtsceres record --geocom; "
                         f"choose another --out, {_REDO}")
    try:
        old = [line.decode("utf-8") for line in lines[:k + 1]]
    except UnicodeDecodeError:
        raise ValueError(f"{path}: its header is not UTF-8 text; not a recording of rtsceres record --geocom; "
                         f"{_REDO}") from None
    if old != list(header):
        raise ValueError(_differences(path, old, header))
    layout = [(b"edm", b"", b"", float(d)) for d in edm_distances]
    layout += [(b"cam", float(u), float(v), float(cam_distance)) for u, v in np.asarray(pixels, float).reshape(-1, 2)]
    per = len(layout)
    offset = sum(len(line) for line in lines[:k + 1])
    keep, done, controls, read = offset, 0, None, offset
    rows = lines[k + 1:]
    if rows and not rows[-1].endswith(b"\n"):
        rows = rows[:-1]  # a half line: what an interruption leaves
    n_positions = None if labels is None else len(labels[0])
    for r, line in enumerate(rows):
        lineno = k + 2 + r
        i, j = divmod(r, per)
        read += len(line)
        fields = line.rstrip(b"\r\n").split(b",")
        if len(fields) != len(CSV_COLUMNS_V2):
            raise _damaged(path, lineno, f"{len(fields)} fields, expected {len(CSV_COLUMNS_V2)}")
        if fields[0] != str(i).encode():
            raise _damaged(path, lineno, f"field position = {fields[0][:20]!r}, expected {i} (row {j + 1} of "
                                         f"{per} of position {i})")
        if n_positions is not None and i >= n_positions:
            raise ValueError(f"{path} holds more than the {n_positions} positions of this protocol; "
                             f"a recording of another protocol? {_REDO}")
        sweep_face = (fields[1], fields[2])
        if labels is not None:
            want = (str(int(labels[0][i])).encode(), str(int(labels[1][i])).encode())
            if sweep_face != want:
                raise _damaged(path, lineno, f"sweep, face = {sweep_face[0]!r}, {sweep_face[1]!r}; the protocol's "
                                             f"position {i} is sweep {want[0].decode()}, face {want[1].decode()}")
        phi = _number(fields[3], path, lineno, "phi")
        theta = _number(fields[4], path, lineno, "theta")
        if j == 0:
            controls = (sweep_face, phi, theta)
        elif (sweep_face, phi, theta) != controls:
            raise _damaged(path, lineno, f"sweep/face/phi/theta differ from the first row of position {i}")
        tool, u, v, d = layout[j]
        if fields[5] != tool:
            raise _damaged(path, lineno, f"field tool = {fields[5][:20]!r}, expected {tool.decode()} (row {j + 1} "
                                         f"of {per} of a position)")
        if tool == b"edm":
            if fields[6] or fields[7]:
                raise _damaged(path, lineno, "fields u, v must be empty on an edm row")
        elif (_number(fields[6], path, lineno, "u"), _number(fields[7], path, lineno, "v")) != (u, v):
            raise _damaged(path, lineno, f"pixel ({fields[6]!r}, {fields[7]!r}) is not the header's ({u!r}, {v!r})")
        if _number(fields[8], path, lineno, "d") != d:
            raise _damaged(path, lineno, f"field d = {fields[8][:40]!r}, expected {d!r}")
        for name, text in zip("xyz", fields[9:12]):
            _number(text, path, lineno, name)
        if j == per - 1:
            done += 1
            keep = read
    # the kept part must be what Recording.load_csv reads: the same reader, once, before measuring
    try:
        parse_csv(data[:keep].decode("utf-8"), path)
    except ValueError as exc:
        raise ValueError(f"{exc}; the partial recording cannot be continued, {_REDO}") from None
    return keep, done
