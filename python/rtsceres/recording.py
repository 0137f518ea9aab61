"""`Recording`: what the paper's acquisition protocol measures (Sec. 3.1.2, 3.1.10-3.1.11, 4).

Per control position i = 0..N-1 (angles in rad, lengths in m, pixels in px):

    phi (N,), theta (N,)         the controls
    sweep (N,) int               1 = joint-1 sweep, 2 = joint-2 sweep, 0 = other (e.g. an evaluation grid)
    edm_distances (De,)          EDM distances d_j (protocol: 1, 2)
    edm_points (N, De, 3)        F_EDM(phi_i, theta_i, d_j)            (eq. 11)
    pixels (Dp, 2)               pixels (u_j, v_j) (protocol: c, c + (1, 0), c + (0, 1); eq. 67
                                 with the paper's typo u_3 = c + (1, 0) corrected)
    cam_distance                 ray length of the back-projections (protocol: 1)
    cam_points (N, Dp, 3)        F_CAM(phi_i, theta_i, u_j, v_j, cam_distance)   (eq. 12, 96)
    camera                       the rtsceres.CameraIntrinsics the device API reports
    face (N,) int                1 = face I, 2 = face II (default all 1; `record(..., faces=(1, 2))`
                                 adds the face-II positions (phi + pi, 2 pi - theta) of both sweeps,
                                 keeping their sweep label)
    zoom                         the zoom level the camera points were recorded at (int >= 1), or
                                 None (an instrument without zoom levels)

Angles must lie within two turns (|phi|, |theta| <= 4 pi): larger values are degrees or gon.

Files
-----
``save_npz`` / ``load_npz``: one numpy archive with the arrays above (plus ``format_version`` and
``camera`` = [fu, fv, skew, cu, cv, width, height]); no pickles. Format version 2 adds ``face``
and ``zoom`` (0 = None); a recording with only face-I positions and no zoom is written as version 1,
which older readers understand, and version-1 archives load with face = 1, zoom = None.

``save_csv`` / ``load_csv``: a long format with one row per measured point, meant also for
recordings exported from a real instrument's SDK. Example::

    # rtsceres recording, format version: 1
    # fu: 2600.0
    # fv: 2600.0
    # skew: 0.0
    # cu: 639.5
    # cv: 479.5
    # width: 1280
    # height: 960
    # positions: 30
    # edm_distances: 1.0 2.0
    # pixels: 639.5 479.5 640.5 479.5 639.5 480.5
    # cam_distance: 1.0
    position,sweep,phi,theta,tool,u,v,d,x,y,z
    0,1,0.0,1.5707963267948966,edm,,,1.0,0.0,1.0,6.123233995736766e-17
    0,1,0.0,1.5707963267948966,edm,,,2.0,0.0,2.0,1.2246467991473532e-16
    0,1,0.0,1.5707963267948966,cam,639.5,479.5,1.0,...

Format version 2 (written when a position is in face II or a zoom level is set) has the column
line ``position,sweep,face,phi,theta,tool,u,v,d,x,y,z`` (face = 1 or 2, the same on all rows of a
position) and an optional header line ``# zoom: k``; version-1 files (no face column) load with
face = 1.

Header lines start with ``#`` and hold ``key: value`` pairs. Required: the format version line and
the camera intrinsics fu, fv, skew, cu, cv, width, height (pixels; width/height 0 = unknown).
Optional (written by ``save_csv``, checked if present, else taken from the rows): ``positions``
(N, detects truncated files), ``edm_distances``, ``pixels`` (u v pairs) and ``cam_distance``.
Other ``#`` lines are comments. Then the column line, then the rows:

    position  int, 0..N-1: the control position the row belongs to
    sweep     int 0, 1 or 2 (the same on all rows of a position)
    phi,theta control angles, rad (the same on all rows of a position)
    tool      ``edm`` or ``cam``
    u,v       pixel of a ``cam`` row (px); empty for ``edm`` rows
    d         EDM distance (edm) or ray length (cam), m
    x,y,z     the measured point in the reference frame, m (x East, y North, z Up)

Every position must have the same EDM distances and the same pixels, in the same order (the
order of the rows), and every cam row the same ray length. Floats are written with ``repr`` (the
shortest string that round-trips), so save and load are exact. Neither writer overwrites an
existing file unless ``overwrite=True``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import zipfile
from typing import Dict, List, Optional, Union

import numpy as np

from rtsceres import atomic_files
from rtsceres._core import CameraIntrinsics
from rtsceres._validation import MAX_CONTROL_ANGLE

__all__ = ["Recording", "CSV_FORMAT_VERSION", "NPZ_FORMAT_VERSION", "CSV_COLUMNS", "CSV_COLUMNS_V2", "FACES"]

#: The newest formats (older versions are read too, and written when they hold the data).
CSV_FORMAT_VERSION = 2
NPZ_FORMAT_VERSION = 2
_CSV_VERSIONS = (1, 2)
_NPZ_VERSIONS = (1, 2)
#: Column line of CSV format version 1 (face-I recordings).
CSV_COLUMNS = ("position", "sweep", "phi", "theta", "tool", "u", "v", "d", "x", "y", "z")
#: Column line of CSV format version 2 (with the face of each position).
CSV_COLUMNS_V2 = ("position", "sweep", "face", "phi", "theta", "tool", "u", "v", "d", "x", "y", "z")
_CSV_MAGIC = "rtsceres recording, format version:"
#: Camera width and height are C++ ints: larger values are refused as they are read.
MAX_IMAGE_SIZE = 2**31 - 1
#: Deflate expands its input at most ~1032-fold: the members of an .npz cannot honestly hold more.
NPZ_MAX_EXPANSION = 1100
# Integer fields longer than this are refused unparsed (int() of n digits costs O(n^2)).
_MAX_INT_DIGITS = 20
_CAMERA_KEYS = ("fu", "fv", "skew", "cu", "cv", "width", "height")
_SWEEPS = (0, 1, 2)
#: Face labels: 1 = face I, 2 = face II.
FACES = (1, 2)

PathLike = Union[str, "os.PathLike[str]"]


def _float_array(value, name: str, ndim: int, last: Optional[int] = None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"Recording.{name} must be an array of numbers") from exc
    if arr.ndim != ndim or (last is not None and arr.shape[-1] != last):
        want = {1: "(n,)", 2: f"(n, {last})", 3: f"(n, m, {last})"}[ndim]
        raise ValueError(f"Recording.{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"Recording.{name} contains NaN or Inf (first at index {tuple(int(i) for i in bad)})")
    return arr


def _int_labels(value, name: str, n: int, allowed, meaning: str, default: int) -> np.ndarray:
    """An (n,) int64 array of labels from `allowed` (None: all `default`)."""
    if value is None:
        return np.full(n, default, dtype=np.int64)
    try:
        arr = np.array(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"Recording.{name} must be an array of integers {meaning}") from exc
    if arr.shape != (n,):
        raise ValueError(f"Recording.{name} must have shape ({n},) like phi, got {arr.shape}")
    if arr.size and not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ValueError(f"Recording.{name} must hold integers {meaning}, got dtype {arr.dtype}")
    if arr.size and not np.all(np.isin(arr, allowed)):
        bad = arr[~np.isin(arr, allowed)][0]
        raise ValueError(f"Recording.{name} values must be {meaning}, got {bad!r}")
    return arr.astype(np.int64)


def _copy_camera(c: CameraIntrinsics) -> CameraIntrinsics:
    return CameraIntrinsics(fu=c.fu, fv=c.fv, cu=c.cu, cv=c.cv, skew=c.skew, width=c.width, height=c.height)


def _open_for_writing(path: PathLike, overwrite: bool, binary: bool):
    """The recording's file, written atomically (see rtsceres.atomic_files)."""
    return atomic_files.atomic_open(path, overwrite=overwrite, binary=binary, what="recording")


@dataclasses.dataclass(eq=False)
class Recording:
    """Measurements of the acquisition protocol at N control positions (see the module docstring).

    All arrays are copied to float64 (sweep and face to int64) and validated: consistent shapes,
    finite values, angles within two turns, sweep values in {0, 1, 2}, face values in {1, 2},
    cam_distance > 0, a CameraIntrinsics camera, zoom None or an integer >= 1.
    """

    phi: np.ndarray
    theta: np.ndarray
    sweep: np.ndarray
    edm_distances: np.ndarray
    edm_points: np.ndarray
    pixels: np.ndarray
    cam_distance: float
    cam_points: np.ndarray
    camera: CameraIntrinsics
    face: Optional[np.ndarray] = None
    zoom: Optional[int] = None

    def __post_init__(self):
        self.phi = _float_array(self.phi, "phi", 1)
        self.theta = _float_array(self.theta, "theta", 1)
        for key in ("phi", "theta"):
            arr = getattr(self, key)
            if arr.size and float(np.max(np.abs(arr))) > MAX_CONTROL_ANGLE:
                raise ValueError(
                    f"Recording.{key} has an angle of {float(np.max(np.abs(arr))):.6g} rad, more than two turns "
                    "(4 pi): degrees or gon passed as radians? convert with rtsceres.units.to_radians(x, 'deg')"
                )
        n = self.phi.shape[0]
        if self.theta.shape != (n,):
            raise ValueError(f"Recording.theta has {self.theta.shape[0]} values but phi has {n}")
        self.sweep = _int_labels(self.sweep, "sweep", n, _SWEEPS,
                                 "1 (joint-1 sweep), 2 (joint-2 sweep) or 0 (other)", default=0)
        self.face = _int_labels(self.face, "face", n, FACES, "1 (face I) or 2 (face II)", default=1)
        if self.zoom is not None:
            if isinstance(self.zoom, bool) or not isinstance(self.zoom, (int, np.integer)) or self.zoom < 1:
                raise ValueError(f"Recording.zoom must be None or an integer zoom level >= 1, got {self.zoom!r}")
            self.zoom = int(self.zoom)
        self.edm_distances = _float_array(self.edm_distances, "edm_distances", 1)
        # the rules record() holds its own recordings to, so that a file cannot bring in less
        if np.any(self.edm_distances <= 0.0):
            raise ValueError(f"Recording.edm_distances must be distances > 0 m (an EDM measures forward), got "
                             f"{self.edm_distances.tolist()}")
        if np.unique(self.edm_distances).size != self.edm_distances.size:
            raise ValueError(f"Recording.edm_distances must be distinct, got {self.edm_distances.tolist()}")
        self.edm_points = _float_array(self.edm_points, "edm_points", 3, 3)
        de = self.edm_distances.shape[0]
        if self.edm_points.shape[:2] != (n, de):
            raise ValueError(
                f"Recording.edm_points must have shape (N, De, 3) = ({n}, {de}, 3) for {n} positions and "
                f"{de} EDM distances, got {self.edm_points.shape}"
            )
        self.pixels = _float_array(self.pixels, "pixels", 2, 2)
        self.cam_points = _float_array(self.cam_points, "cam_points", 3, 3)
        dp = self.pixels.shape[0]
        if self.cam_points.shape[:2] != (n, dp):
            raise ValueError(
                f"Recording.cam_points must have shape (N, Dp, 3) = ({n}, {dp}, 3) for {n} positions and "
                f"{dp} pixels, got {self.cam_points.shape}"
            )
        try:
            cd = float(self.cam_distance)
        except (TypeError, ValueError):
            raise ValueError(f"Recording.cam_distance must be a number, got {self.cam_distance!r}") from None
        if not math.isfinite(cd) or cd <= 0.0:
            raise ValueError(f"Recording.cam_distance must be a finite ray length > 0 m, got {cd}")
        self.cam_distance = cd
        if not isinstance(self.camera, CameraIntrinsics):
            raise ValueError(f"Recording.camera must be an rtsceres.CameraIntrinsics, got {type(self.camera).__name__}")
        self.camera = _copy_camera(self.camera)

    # -- access ----------------------------------------------------------------------------------

    @property
    def n_positions(self) -> int:
        """N, the number of control positions."""
        return int(self.phi.shape[0])

    def __len__(self) -> int:
        return self.n_positions

    def sweep_indices(self, k: int, face: Optional[int] = None) -> np.ndarray:
        """Indices of the positions of sweep k (1: joint 1, 2: joint 2, 0: other), of one face
        (1, 2) or of both (None)."""
        if k not in _SWEEPS:
            raise ValueError(f"sweep must be 1 (joint 1), 2 (joint 2) or 0 (other), got {k!r}")
        mask = self.sweep == k
        if face is not None:
            if face not in FACES:
                raise ValueError(f"face must be 1, 2 or None, got {face!r}")
            mask &= self.face == face
        return np.flatnonzero(mask)

    @property
    def faces(self) -> tuple:
        """The faces present, e.g. (1,) or (1, 2)."""
        return tuple(int(f) for f in np.unique(self.face))

    def face_one(self) -> "Recording":
        """The face-I positions: what the geometric extraction (`rtsceres.extract`) needs, since
        each of its sweeps must hold the other control fixed. The refinement
        (`rtsceres.optimize`) takes the whole recording, both faces."""
        return self.select(self.face == 1)

    def select(self, mask) -> "Recording":
        """The sub-recording of the positions in `mask` (a boolean mask of length N or indices)."""
        m = np.asarray(mask)
        n = self.n_positions
        if m.dtype == bool:
            if m.shape != (n,):
                raise ValueError(f"a boolean mask must have shape ({n},), got {m.shape}")
            idx = np.flatnonzero(m)
        elif m.size == 0 or np.issubdtype(m.dtype, np.integer):
            idx = m.astype(np.int64).reshape(-1)
            if idx.size and (idx.min() < -n or idx.max() >= n):
                raise ValueError(f"indices must be in [-{n}, {n}), got range [{idx.min()}, {idx.max()}]")
        else:
            raise ValueError(f"mask must be a boolean mask or integer indices, got dtype {m.dtype}")
        return Recording(
            phi=self.phi[idx],
            theta=self.theta[idx],
            sweep=self.sweep[idx],
            edm_distances=self.edm_distances,
            edm_points=self.edm_points[idx],
            pixels=self.pixels,
            cam_distance=self.cam_distance,
            cam_points=self.cam_points[idx],
            camera=self.camera,
            face=self.face[idx],
            zoom=self.zoom,
        )

    def __repr__(self) -> str:
        counts = ", ".join(f"sweep {k}: {int(np.sum(self.sweep == k))}" for k in _SWEEPS if np.any(self.sweep == k))
        if np.any(self.face == 2):
            counts += f"; face II: {int(np.sum(self.face == 2))}"
        zoom = f", zoom={self.zoom}" if self.zoom is not None else ""
        return (
            f"Recording({self.n_positions} positions ({counts or 'none'}){zoom}, "
            f"edm_distances={self.edm_distances.tolist()}, pixels={self.pixels.tolist()}, "
            f"cam_distance={self.cam_distance!r}, camera={self.camera!r})"
        )

    # -- npz -------------------------------------------------------------------------------------

    def save_npz(self, path: PathLike, overwrite: bool = False) -> None:
        """Write a numpy archive at `path` exactly (the name is used as given; no suffix added)."""
        c = self.camera
        extra = {}
        if self._needs_version_2():
            extra = dict(face=self.face, zoom=np.int64(0 if self.zoom is None else self.zoom))
        with _open_for_writing(path, overwrite, binary=True) as f:
            np.savez(
                f,
                format_version=np.int64(2 if extra else 1),
                **extra,
                phi=self.phi,
                theta=self.theta,
                sweep=self.sweep,
                edm_distances=self.edm_distances,
                edm_points=self.edm_points,
                pixels=self.pixels,
                cam_distance=np.float64(self.cam_distance),
                cam_points=self.cam_points,
                camera=np.array([c.fu, c.fv, c.skew, c.cu, c.cv, c.width, c.height], dtype=float),
            )

    @classmethod
    def load_npz(cls, path: PathLike) -> "Recording":
        """Read a `save_npz` archive; ValueError names what is missing or malformed."""
        name = os.fspath(path)
        try:
            archive = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
            raise ValueError(f"{name} is not a readable rtsceres .npz recording ({exc})") from None
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ValueError(f"{name} holds a single numpy array, not an rtsceres .npz recording")
        try:
            _check_npz_members(archive.zip, name)
        except (zipfile.BadZipFile, EOFError, OSError) as exc:
            archive.close()
            raise ValueError(f"{name}: a field could not be read ({exc}); truncated or malformed archive") from None
        except ValueError:
            archive.close()
            raise
        try:
            with archive as z:
                data = {k: z[k] for k in z.files}
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
            raise ValueError(f"{name}: a field could not be read ({exc}); truncated or malformed archive") from None
        fields = ("format_version", "phi", "theta", "sweep", "edm_distances", "edm_points", "pixels",
                  "cam_distance", "cam_points", "camera")
        missing = [k for k in fields if k not in data]
        if missing:
            raise ValueError(f"{name}: missing field(s) {', '.join(missing)}; not an rtsceres .npz recording")
        version = data["format_version"]
        if version.shape != () or version.dtype.kind not in "iu" or int(version) not in _NPZ_VERSIONS:
            raise ValueError(
                f"{name}: format_version {version.tolist()!r} is not supported (this reader knows versions "
                f"{', '.join(map(str, _NPZ_VERSIONS))})"
            )
        face, zoom = None, None
        if int(version) >= 2:
            missing = [k for k in ("face", "zoom") if k not in data]
            if missing:
                raise ValueError(f"{name}: format version 2 needs the field(s) {', '.join(missing)}")
            if data["face"].dtype.kind not in "iu":
                raise ValueError(f"{name}: field face must hold integers 1, 2, got dtype {data['face'].dtype}")
            z = data["zoom"]
            if z.shape != () or z.dtype.kind not in "iu" or int(z) < 0:
                raise ValueError(f"{name}: field zoom must be an integer scalar >= 0 (0 = no zoom level)")
            face, zoom = data["face"], (int(z) or None)
        cam = data["camera"]
        if cam.shape != (7,) or cam.dtype.kind not in "fiu" or not np.all(np.isfinite(cam)):
            raise ValueError(f"{name}: field camera must be 7 finite numbers [fu, fv, skew, cu, cv, width, height]")
        if data["cam_distance"].shape != () or data["cam_distance"].dtype.kind not in "fiu":
            raise ValueError(f"{name}: field cam_distance must be a scalar")
        camera = _camera_from_values(dict(zip(_CAMERA_KEYS, cam.tolist())), name)
        try:
            return cls(
                phi=data["phi"],
                theta=data["theta"],
                sweep=data["sweep"],
                edm_distances=data["edm_distances"],
                edm_points=data["edm_points"],
                pixels=data["pixels"],
                cam_distance=float(data["cam_distance"]),
                cam_points=data["cam_points"],
                camera=camera,
                face=face,
                zoom=zoom,
            )
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None

    def _needs_version_2(self) -> bool:
        return bool(np.any(self.face != 1)) or self.zoom is not None

    # -- csv -------------------------------------------------------------------------------------

    def save_csv(self, path: PathLike, overwrite: bool = False) -> None:
        """Write the long CSV format of the module docstring (exact floats via repr)."""
        r = repr
        c = self.camera
        v2 = self._needs_version_2()
        lines: List[str] = [f"# {_CSV_MAGIC} {2 if v2 else 1}"]
        lines += [f"# {k}: {r(float(getattr(c, k)))}" for k in ("fu", "fv", "skew", "cu", "cv")]
        lines += [f"# width: {int(c.width)}", f"# height: {int(c.height)}"]
        lines.append(f"# positions: {self.n_positions}")
        lines.append("# edm_distances: " + " ".join(r(float(d)) for d in self.edm_distances))
        lines.append("# pixels: " + " ".join(r(float(x)) for x in self.pixels.reshape(-1)))
        lines.append(f"# cam_distance: {r(self.cam_distance)}")
        if self.zoom is not None:
            lines.append(f"# zoom: {self.zoom}")
        lines.append(",".join(CSV_COLUMNS_V2 if v2 else CSV_COLUMNS))
        cd = r(self.cam_distance)
        for i in range(self.n_positions):
            face = f",{int(self.face[i])}" if v2 else ""
            head = f"{i},{int(self.sweep[i])}{face},{r(float(self.phi[i]))},{r(float(self.theta[i]))}"
            for j, d in enumerate(self.edm_distances):
                x, y, z = (r(float(v)) for v in self.edm_points[i, j])
                lines.append(f"{head},edm,,,{r(float(d))},{x},{y},{z}")
            for j, (u, v) in enumerate(self.pixels):
                x, y, z = (r(float(w)) for w in self.cam_points[i, j])
                lines.append(f"{head},cam,{r(float(u))},{r(float(v))},{cd},{x},{y},{z}")
        text = "\n".join(lines) + "\n"
        with _open_for_writing(path, overwrite, binary=False) as f:
            f.write(text)

    @classmethod
    def load_csv(cls, path: PathLike) -> "Recording":
        """Read the long CSV format; ValueError names the offending line and field."""
        name = os.fspath(path)
        try:
            # utf-8-sig: spreadsheets start their CSV files with a byte-order mark
            with open(path, "r", encoding="utf-8-sig") as f:
                text = f.read()
        except UnicodeDecodeError as exc:
            raise ValueError(f"{name} is not a UTF-8 text file ({exc})") from None
        except IsADirectoryError:
            raise ValueError(f"{name} is a directory, not a recording CSV file") from None
        return _parse_csv(text, name)


def _check_npz_members(archive: zipfile.ZipFile, name: str) -> None:
    """Refuses an archive whose members declare more data than the file can hold, before any is
    loaded (numpy allocates a member's declared shape first): every member's declared array
    must fit in its stored size, and the stored sizes together in what deflate can expand the
    file to. So the memory and time of loading are bounded by the file's size."""
    budget = NPZ_MAX_EXPANSION * max(os.path.getsize(archive.filename), 1) if archive.filename else None
    total = 0
    for info in archive.infolist():
        total += info.file_size
        if budget is not None and total > budget:
            raise ValueError(f"{name}: the archive's members claim {total} bytes, more than a file of its size can "
                             "hold; damaged or malicious archive")
        if not info.filename.endswith(".npy"):
            continue
        field = info.filename[:-4]
        with archive.open(info) as member:
            try:
                version = np.lib.format.read_magic(member)
                header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                          else np.lib.format.read_array_header_2_0)(member)
            except ValueError as exc:
                raise ValueError(f"{name}: field {field} has no readable numpy header ({exc})") from None
        shape, _, dtype = header
        if dtype.hasobject:
            raise ValueError(f"{name}: field {field} holds Python objects; an rtsceres recording holds numbers")
        declared = math.prod(shape) * dtype.itemsize
        if declared > info.file_size:
            raise ValueError(f"{name}: field {field} declares shape {shape} ({declared} bytes) but stores "
                             f"{info.file_size} bytes; truncated or malformed archive")


# ---------------------------------------------------------------------------------------------
# CSV parsing
# ---------------------------------------------------------------------------------------------


def _camera_from_values(values: Dict[str, float], where: str) -> CameraIntrinsics:
    for k in ("width", "height"):
        if values[k] != int(values[k]) or not 0 <= values[k] <= MAX_IMAGE_SIZE:
            raise ValueError(f"{where}: camera {k} must be an integer number of pixels in 0..{MAX_IMAGE_SIZE}, "
                             f"got {values[k]!r}")
    try:
        return CameraIntrinsics(
            fu=values["fu"], fv=values["fv"], cu=values["cu"], cv=values["cv"], skew=values["skew"],
            width=int(values["width"]), height=int(values["height"]),
        )
    except ValueError as exc:
        raise ValueError(f"{where}: invalid camera intrinsics: {exc}") from None


def _parse_float(text: str, where: str, field: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: field {field} = {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: field {field} = {text!r} is not finite")
    return value


def _parse_int(text: str, where: str, field: str) -> int:
    text = text.strip()
    if len(text) > _MAX_INT_DIGITS:  # int() of a long digit string costs time quadratic in its length
        raise ValueError(f"{where}: field {field} = {text[:20]!r}... is not an integer of at most {_MAX_INT_DIGITS} digits")
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"{where}: field {field} = {text!r} is not an integer") from None


def _unquoted(cell: str) -> str:
    """A CSV cell without surrounding white space and the double quotes a spreadsheet may add."""
    cell = cell.strip()
    if len(cell) >= 2 and cell[0] == cell[-1] == '"':
        cell = cell[1:-1].strip()
    return cell


def _parse_csv(text: str, name: str) -> Recording:
    if not text.strip():
        raise ValueError(f"{name} is empty; expected an rtsceres recording CSV (see rtsceres.recording)")
    header: Dict[str, tuple] = {}  # key -> (value text, line number)
    version_line = None
    columns_line = None
    rows = []  # (line number, fields)
    all_lines = text.splitlines()
    n_lines = len(all_lines)
    for lineno, raw in enumerate(all_lines, start=1):
        line = raw.strip()
        if line.startswith(("#", '"#')) or not line.strip(","):
            # A spreadsheet splits a header line at its commas, pads every line with empty cells
            # to the width of the table and may quote text cells: join the cells back.
            cells = [_unquoted(c) for c in line.split(",")]
            while cells and not cells[-1]:
                cells.pop()
            line = ", ".join(cells)
        if not line:
            continue
        if line.startswith("#"):
            if columns_line is not None:
                continue  # comments between rows are allowed
            body = line[1:].strip()
            if body.startswith(_CSV_MAGIC):
                version_line = (body[len(_CSV_MAGIC):].strip(), lineno)
            elif ":" in body:
                key, _, value = body.partition(":")
                key = key.strip()
                if key in header:
                    raise ValueError(
                        f"{name}, line {lineno}: header key {key!r} repeated (first on line {header[key][1]})"
                    )
                header[key] = (value.strip(), lineno)
            continue
        if columns_line is None:
            columns = tuple(_unquoted(c) for c in line.split(","))
            version = version_line[0] if version_line is not None else None
            expected = {"1": [CSV_COLUMNS], "2": [CSV_COLUMNS_V2]}.get(version, [CSV_COLUMNS, CSV_COLUMNS_V2])
            if columns not in expected:
                raise ValueError(
                    f"{name}, line {lineno}: expected the column line "
                    f"{' or '.join(repr(','.join(c)) for c in expected)}, got {line!r}"
                )
            columns_line = lineno
            continue
        fields = [_unquoted(c) for c in line.split(",")]
        if len(fields) != len(columns):
            raise ValueError(
                f"{name}, line {lineno}: {len(fields)} fields, expected {len(columns)} ({','.join(columns)}); "
                "truncated or malformed row"
            )
        rows.append((lineno, fields))
        if lineno == n_lines and not text.endswith("\n"):
            raise ValueError(
                f"{name}, line {lineno}: the last row is not terminated by a newline; truncated file? "
                "(add a final newline if the file is complete)"
            )

    if version_line is None:
        raise ValueError(f"{name}: missing the header line '# {_CSV_MAGIC} {CSV_FORMAT_VERSION}'")
    if version_line[0] not in {str(v) for v in _CSV_VERSIONS}:
        raise ValueError(
            f"{name}, line {version_line[1]}: format version {version_line[0]!r} is not supported "
            f"(this reader knows versions {', '.join(map(str, _CSV_VERSIONS))})"
        )
    cam_values = {}
    for k in _CAMERA_KEYS:
        if k not in header:
            raise ValueError(
                f"{name}: missing the camera header line '# {k}: <value>' (need {', '.join(_CAMERA_KEYS)})"
            )
        value, lineno = header[k]
        cam_values[k] = _parse_float(value, f"{name}, line {lineno}", k)
    camera = _camera_from_values(cam_values, name)
    if columns_line is None:
        raise ValueError(f"{name}: missing the column line {','.join(CSV_COLUMNS)!r}; truncated file?")

    def header_floats(key):
        if key not in header:
            return None
        value, lineno = header[key]
        return [_parse_float(t, f"{name}, line {lineno}", key) for t in value.split()]

    h_edm = header_floats("edm_distances")
    h_pix = header_floats("pixels")
    if h_pix is not None and len(h_pix) % 2:
        raise ValueError(f"{name}, line {header['pixels'][1]}: pixels must be u v pairs, got {len(h_pix)} numbers")
    h_cd = header_floats("cam_distance")
    if h_cd is not None and len(h_cd) != 1:
        raise ValueError(f"{name}, line {header['cam_distance'][1]}: cam_distance must be one number")
    h_n = None
    if "positions" in header:
        value, lineno = header["positions"]
        h_n = _parse_int(value, f"{name}, line {lineno}", "positions")

    # group rows by position
    col = {c: k for k, c in enumerate(columns)} if columns_line is not None else {}
    has_face = "face" in col
    positions: Dict[int, dict] = {}
    for lineno, f in rows:
        where = f"{name}, line {lineno}"

        def field(key):
            return f[col[key]]

        i = _parse_int(field("position"), where, "position")
        if i < 0:
            raise ValueError(f"{where}: field position = {i} must be >= 0")
        # every position has a row, so an index beyond the row count (or the announced count) is
        # an error found here, before any work in proportion to the index
        limit = h_n if h_n is not None else len(rows)
        if i >= limit:
            source = f"the header's {h_n} positions" if h_n is not None else f"the file's {len(rows)} data rows"
            raise ValueError(f"{where}: field position = {i} is beyond {source}; positions are numbered 0..N-1")
        sweep = _parse_int(field("sweep"), where, "sweep")
        if sweep not in _SWEEPS:
            raise ValueError(f"{where}: field sweep = {sweep} must be 0, 1 or 2")
        face = 1
        if has_face:
            face = _parse_int(field("face"), where, "face")
            if face not in FACES:
                raise ValueError(f"{where}: field face = {face} must be 1 (face I) or 2 (face II)")
        phi = _parse_float(field("phi"), where, "phi")
        theta = _parse_float(field("theta"), where, "theta")
        tool = field("tool")
        d = _parse_float(field("d"), where, "d")
        xyz = [_parse_float(field(k), where, k) for k in "xyz"]
        p = positions.setdefault(
            i, {"sweep": sweep, "face": face, "phi": phi, "theta": theta, "line": lineno, "edm": [], "cam": []}
        )
        if (p["sweep"], p["face"], p["phi"], p["theta"]) != (sweep, face, phi, theta):
            what = "sweep/face/phi/theta" if has_face else "sweep/phi/theta"
            raise ValueError(f"{where}: {what} differ from the first row of position {i} (line {p['line']})")
        if tool == "edm":
            if field("u") or field("v"):
                raise ValueError(f"{where}: fields u, v must be empty on an edm row")
            p["edm"].append((d, xyz, lineno))
        elif tool == "cam":
            u = _parse_float(field("u"), where, "u")
            v = _parse_float(field("v"), where, "v")
            p["cam"].append((u, v, d, xyz, lineno))
        else:
            raise ValueError(f"{where}: field tool = {tool!r} must be 'edm' or 'cam'")

    n = len(positions)
    if h_n is not None and h_n != n:
        raise ValueError(f"{name}: the header announces {h_n} positions but the file has {n}; truncated file?")
    if sorted(positions) != list(range(n)):
        missing = [k for k in range(n) if k not in positions][:5]  # bounded by the row count
        raise ValueError(f"{name}: positions must be numbered 0..{n - 1}; missing {missing[:5]}")
    if n == 0 and (h_edm is None or h_pix is None or h_cd is None):
        raise ValueError(
            f"{name}: no data rows, and the header lacks edm_distances/pixels/cam_distance; empty or truncated file"
        )

    first = positions[0] if n else None
    edm_distances = h_edm if h_edm is not None else [e[0] for e in first["edm"]]
    pixels = (
        [h_pix[k : k + 2] for k in range(0, len(h_pix), 2)]
        if h_pix is not None
        else [[c[0], c[1]] for c in first["cam"]]
    )
    if h_cd is not None:
        cam_distance = h_cd[0]
    elif first["cam"]:
        cam_distance = first["cam"][0][2]
    else:
        cam_distance = 1.0  # no camera rows anywhere: the value is irrelevant

    zoom = None
    if "zoom" in header:
        value, lineno = header["zoom"]
        zoom = _parse_int(value, f"{name}, line {lineno}", "zoom")
        if zoom < 1:
            raise ValueError(f"{name}, line {lineno}: zoom = {zoom} must be a zoom level >= 1")
    phi, theta, sweep = np.empty(n), np.empty(n), np.empty(n, dtype=np.int64)
    face = np.ones(n, dtype=np.int64)
    edm_points = np.empty((n, len(edm_distances), 3))
    cam_points = np.empty((n, len(pixels), 3))
    for i in range(n):
        p = positions[i]
        phi[i], theta[i], sweep[i], face[i] = p["phi"], p["theta"], p["sweep"], p["face"]
        ds = [e[0] for e in p["edm"]]
        if ds != list(edm_distances):
            raise ValueError(
                f"{name}, line {p['line']}: position {i} has EDM distances {ds}, expected {list(edm_distances)} "
                "(every position needs the same distances in the same order)"
            )
        uv = [[c[0], c[1]] for c in p["cam"]]
        if uv != [list(q) for q in pixels]:
            raise ValueError(
                f"{name}, line {p['line']}: position {i} has pixels {uv}, expected {[list(q) for q in pixels]} "
                "(every position needs the same pixels in the same order)"
            )
        for c in p["cam"]:
            if c[2] != cam_distance:
                raise ValueError(
                    f"{name}, line {c[4]}: field d = {c[2]!r} on a cam row differs from the ray length {cam_distance!r}"
                )
        for j, e in enumerate(p["edm"]):
            edm_points[i, j] = e[1]
        for j, c in enumerate(p["cam"]):
            cam_points[i, j] = c[3]
    try:
        return Recording(
            phi=phi, theta=theta, sweep=sweep, edm_distances=np.array(edm_distances, dtype=float),
            edm_points=edm_points, pixels=np.array(pixels, dtype=float).reshape(-1, 2), cam_distance=cam_distance,
            cam_points=cam_points, camera=camera, face=face, zoom=zoom,
        )
    except ValueError as exc:
        raise ValueError(f"{name}: {exc}") from None
