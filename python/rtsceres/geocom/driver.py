"""`GeoComRTS`: the device and instrument API of rtsceres on any GeoCOM instrument, via geocompy.

Connect with an address: ``GeoComRTS("tcp://192.168.0.1:1212")`` (a TS/MS over Wi-Fi or a
GeoCOM server) or ``GeoComRTS("serial:/dev/ttyUSB0", speed=115200)`` (cable, Bluetooth serial,
``rtsceres serve --serial``). geocompy (``pip install rtsceres[geocom]``) does the protocol.

Controls: geocompy sends commanded angles with 6 decimals and motors stop within a tolerance, so
the controls of a position are the Hz, V the instrument *reports* after positioning
(``position(phi, theta) -> (hz, v)``), never the commanded ones. `record_geocom` records those.
On the rtsceres server (`rtsceres.geocom.instrument`) that reading is the true pointing (where
the motors stopped, within the simulator's positioning tolerance of the command) plus one draw of
the encoder noise, while the points below are at the true pointing: a recording from a noisy
served instrument is the errors-in-variables case, controls = readings, points at the actual
pointing, as from a real instrument (docs/design.md "What a served instrument reports").

EDM points: F_EDM(phi, theta, d) is the instrument's own reduction, not the spherical formula on
its angles. On connecting (``setup=True``) the driver sets the station to the origin and both
heights to zero; a point is then ``TMC_SetHandDist(d)`` + ``TMC_GetCoordinate`` at the position.
Why: the spherical formula E = d sin V sin Hz ... is the ideal instrument; an instrument that
corrects its angles (collimation, tilting axis, compensator) or whose EDM ray is eccentric
reduces its measurements with its own calibration, and the coordinate RPC is where that reduction
is visible. On the rtsceres server the coordinate is the model's true EDM ray at the true
pointing, so the noise-free loop is exact. (The orientation is left alone: it turns readings and
coordinates together, so the model is recorded in the oriented frame, consistently.)

Camera: back-projection from the camera RPCs, in full double precision (the driver keeps the
instrument's default of 15 decimals). The intrinsics: ``camera=`` (a `CameraIntrinsics`, e.g.
from the camera file ``rtsceres serve --camera-out`` writes, `rtsceres.files.camera_file`) if
given, else the interior orientation (principal point [px], focal length [m], pixel size [m/px]:
fu = fv = f / pixel size, no skew, no distortion) with the image size from
``CAM_AF_GetChipWindowSize``. GeoCOM's interior orientation has one focal length: for a camera
with fu != fv or a skew the rtsceres server answers the nearest square-pixelled camera
(f = sqrt(fu fv)), so without the camera file the recorded camera points carry a scale error of
about |fu - fv| / (2 f) per image axis (and the skew's shear); the camera file removes it. The
exterior orientation at the position: centre C relative to the instrument centre and yaw, pitch,
roll with R = Rz(yaw) Ry(pitch) Rx(roll), the columns of R the camera axes (x along u, y along v,
z the principal ray) in the station frame (E, N, H). The point at ray length d on pixel (u, v):
C + d R ray(u, v), ray the camera's unit view ray (K^-1 [u, v, 1] undistorted, normalised).
This is the exterior-orientation convention of the rtsceres server; a Leica instrument's own
convention for CAM_OVC_ReadExterOrient is not published: check it on your instrument (record a
few back-projections of targets with known coordinates) before trusting camera recordings.

Instruments without motors, ATR or camera get a clear `GeoComError` on the first request that
needs them (``capabilities`` tells in advance).

The link: every wait is bounded. geocompy reads a TCP reply with ``recv`` in a loop until the line
end, and ``recv`` returns ``b""`` for ever once the peer is gone (a server killed, an instrument
switched off): the driver puts `rtsceres.geocom.driver_link.Link` under it, which turns end of
file into a `GeoComConnectionLost`, bounds each reply to ``timeout`` seconds in total (not per
chunk: a peer that trickles bytes cannot stretch it) and to `MAX_REPLY_BYTES`. A serial line is
read by pyserial's ``read_until``, bounded by the same total timeout; `driver_link.Port` bounds
its size and notes a failure. After a lost connection or a reply that did not come in time, the link is closed to
further requests (a late reply would answer the wrong request): every later request fails at once
with the first reason, and `identity` names what is known of the instrument.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

from rtsceres._core import CameraIntrinsics, euler_zyx_to_rotation
from rtsceres.geocom.driver_link import MAX_REPLY_BYTES, Link, Port
from rtsceres.instrument.api import ImagePoints, Measurement

__all__ = ["GeoComRTS", "GeoComError", "GeoComConnectionLost", "parse_address", "MAX_REPLY_BYTES"]

_TWO_PI = 2.0 * math.pi


class GeoComError(RuntimeError):
    """A GeoCOM request failed: the RPC's name, its return code and what to do."""


class GeoComConnectionLost(GeoComError, ConnectionError):
    """The link to the instrument is gone (end of file, a reset, no reply in time): no request
    after it is sent."""


def _hex_block(value: str) -> bytes:
    """An FTR block: hex digits in single quotes (or double, or none)."""
    if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
        value = value[1:-1]
    return bytes.fromhex(value)


def parse_address(address: str) -> Tuple[str, object]:
    """("tcp", (host, port)) or ("serial", path) of "tcp://HOST:PORT" / "serial:PATH"."""
    if not isinstance(address, str):
        raise ValueError(f"a GeoCOM address is a string tcp://HOST:PORT or serial:PATH, got {address!r}")
    if address.startswith("tcp://"):
        host, sep, port = address[6:].rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"{address!r}: expected tcp://HOST:PORT with a port 1 .. 65535")
        return "tcp", (host.strip("[]"), int(port))
    if address.startswith("serial:") and len(address) > 7:
        return "serial", address[7:]
    raise ValueError(f"{address!r}: a GeoCOM address is tcp://HOST:PORT or serial:PATH (e.g. serial:/dev/ttyUSB0)")


class GeoComRTS:
    """A GeoCOM instrument behind the rtsceres driver API (see the module docstring).

    address: "tcp://HOST:PORT" or "serial:PATH"; speed: baud rate of a serial line; timeout: s per
    request; checksum: CRC on every request (geocompy's ``checksum=True``); setup: station at the
    origin and heights zero (needed for `measure_edm`); logger: passed to geocompy; camera: the
    full intrinsics of the camera at its current zoom (`CameraIntrinsics`; default: the interior
    orientation, which has one focal length and no skew or distortion); its image size, if known,
    must be the instrument's.
    """

    def __init__(self, address: str, *, speed: int = 115200, timeout: int = 15, checksum: bool = False,
                 setup: bool = True, logger=None, camera: Optional[CameraIntrinsics] = None):
        if camera is not None and not isinstance(camera, CameraIntrinsics):
            raise ValueError(f"camera must be an rtsceres.CameraIntrinsics (e.g. rtsceres.files.camera_file."
                             f"load_camera(path)), got {type(camera).__name__}")
        try:
            from geocompy.communication import open_serial, open_socket
            from geocompy.geo import GeoCom
        except ImportError:  # pragma: no cover - the optional dependency
            raise ImportError("GeoComRTS needs geocompy and pyserial: pip install rtsceres[geocom]") from None
        kind, where = parse_address(address)
        self.address = address
        if not (isinstance(timeout, (int, float)) and not isinstance(timeout, bool) and 0 < timeout < 3600):
            raise ValueError(f"timeout = {timeout!r}: seconds per request, a number in (0, 3600)")
        if kind == "tcp":
            self._conn = open_socket(where[0], where[1], "tcp", timeout=max(1, math.ceil(timeout)))
            self._conn.socket = self._link = Link(self._conn.socket, timeout)
        else:
            self._conn = open_serial(where, speed=speed, timeout=max(1, math.ceil(timeout)))
            self._conn._port = self._link = Port(self._conn._port)
        self.name = "the instrument"
        self.serial_number: Optional[int] = None
        try:
            self._tps = GeoCom(self._conn, checksum=checksum, logger=logger)
            self._tps.precision = 15
            self._check(self._tps.com.set_double_precision(15), "set the double precision to 15 decimals")
            name = self._tps.csv.get_instrument_name()
            self._check_link("read the instrument's name")
            self.name = name.params or "unknown"
            serial = self._tps.csv.get_serial_number()
            self._check_link("read the serial number")
            self.serial_number = int(serial.params) if serial.error.value == 0 and serial.params is not None else None
            config = self._tps.csv.get_instrument_configuration()
            flags = str(config.params[1]) if config.params else ""
            self.capabilities = {"motorized": "MOTORIZED" in flags, "atr": "ATR" in flags}
            if setup:
                from geocompy.data import Coordinate

                self._check(self._tps.tmc.set_station(Coordinate(0.0, 0.0, 0.0), 0.0), "set the station")
                self._check(self._tps.tmc.set_target_height(0.0), "set the target height")
        except BaseException:
            self._conn.close()
            raise
        self._given_camera = camera
        self._camera: Optional[CameraIntrinsics] = None
        self._pointing: Optional[Tuple[float, float]] = None
        self._commanded: Optional[Tuple[float, float]] = None  # the last (phi, theta) asked for

    # -- plumbing --------------------------------------------------------------------------------

    @property
    def geocom(self):
        """The geocompy ``GeoCom`` object, for everything else the instrument offers."""
        return self._tps

    @property
    def identity(self) -> dict:
        """What the instrument says it is: name, serial number (None if it does not tell), the
        address it was reached at: the recorder writes it into a recording's header."""
        return {"name": self.name, "serial": self.serial_number, "address": self.address}

    def _check_link(self, what: str) -> None:
        if self._link.lost is not None:
            raise GeoComConnectionLost(f"{self.name} at {self.address}: could not {what}: {self._link.lost}; "
                                       "check that the instrument is on and reachable")

    def _check(self, response, what: str, hint: str = ""):
        self._check_link(what)
        code = response.error
        if code.value != 0:
            name = getattr(code, "name", str(code))
            if name in ("COM_PROC_UNAVAIL", "NA"):
                hint = hint or "the instrument does not offer it"
            raise GeoComError(f"{self.name}: could not {what}: {response.rpcname} answered {name} ({code.value})"
                              + (f"; {hint}" if hint else ""))
        return response.params

    def _need(self, capability: str, what: str) -> None:
        if not self.capabilities.get(capability, False):
            raise GeoComError(
                f"{self.name} reports no {'motors' if capability == 'motorized' else 'ATR'}: cannot {what}. "
                + ("Record from a motorised total station (or turn it by hand and use readings())."
                   if capability == "motorized" else "Aim by hand, or use an instrument with ATR.")
            )

    def close(self) -> None:
        try:
            self._conn.close()
        except OSError:
            pass  # the peer is gone already
        if isinstance(self._link, Link):
            self._link._sock.close()  # geocompy leaves a socket whose peer is gone open

    def __enter__(self) -> "GeoComRTS":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"GeoComRTS({self.name} at {self.address})"

    # -- angles and positioning ----------------------------------------------------------------

    def readings(self) -> Tuple[float, float]:
        """The instrument's Hz, V now (rad)."""
        hz, v = self._check(self._tps.tmc.get_angle(), "read the angles")
        return float(hz), float(v)

    def position(self, phi: float, theta: float, *, atr: bool = False) -> Tuple[float, float]:
        """Turn to (phi, theta) and return the Hz, V the instrument reports there: the controls."""
        self._need("motorized", "turn the telescope")
        if atr:
            self._need("atr", "position with ATR")
        for name, x in (("phi", phi), ("theta", theta)):
            if not math.isfinite(float(x)) or abs(float(x)) > 4 * math.pi:
                raise ValueError(f"{name} = {x!r}: a finite angle in radians within two turns")
        self._commanded = None
        key = (float(phi), float(theta))
        phi, theta = float(phi) % _TWO_PI, float(theta) % _TWO_PI
        self._check(self._tps.aut.turn_to(phi, theta, atrmode="TARGET" if atr else "POSITION"),
                    f"turn to Hz {phi:.6f}, V {theta:.6f} rad",
                    "no prism in the ATR field" if atr else "")
        self._pointing = self.readings()
        self._commanded = None if atr else key
        return self._pointing

    def turn_to(self, phi, theta) -> None:
        """Turn to (phi, theta) (rad); ``pointing`` holds the reported controls."""
        self.position(phi, theta)

    @property
    def pointing(self) -> Tuple[float, float]:
        """The controls (Hz, V) the instrument reported after the last positioning."""
        if self._pointing is None:
            self._pointing = self.readings()
        return self._pointing

    @property
    def face(self) -> int:
        """1 (face I) or 2 (face II), as the instrument reports it."""
        return 1 if self._check(self._tps.tmc.get_face(), "read the face").value == 0 else 2

    def change_face(self) -> None:
        self._need("motorized", "change the face")
        self._commanded = None
        self._check(self._tps.aut.change_face(), "change the face")
        self._pointing = self.readings()

    # -- measurements ----------------------------------------------------------------------------

    def measure(self, target=None, *, atr: bool = False) -> Measurement:
        """Measure angles and distance where the telescope points (a real instrument knows no scene
        names: aim first, or pass atr=True to let the ATR find the prism near the line of sight).
        `target` is a label noted in the result."""
        if atr:
            self._need("atr", "aim with ATR")
            self._commanded = None
            self._check(self._tps.aut.fine_adjust(0.02, 0.02), "aim with ATR", "no prism in the ATR field")
        self._check(self._tps.tmc.do_measurement(), "measure the distance")
        hz, v, d = self._check(self._tps.tmc.get_simple_measurement(), "measure the distance",
                               "no target in the beam")
        self._pointing = (float(hz), float(v))
        return Measurement(float(hz), float(v), float(d), 1 if float(v) < math.pi else 2, target)

    def edm_point(self, d: float) -> np.ndarray:
        """F_EDM at the current position and distance d (m): hand distance + coordinate RPC."""
        if not (math.isfinite(float(d)) and float(d) >= 0.0):
            raise ValueError(f"d = {d!r}: a distance in metres >= 0")
        self._check(self._tps.tmc.set_manual_distance(float(d), 0.0), f"set the hand distance {d} m")
        params = self._check(self._tps.tmc.get_coordinate(), "read the coordinate")
        c = params[0]
        return np.array([c.x, c.y, c.z])

    def measure_edm(self, phi, theta, d) -> np.ndarray:
        """F_EDM (eq. 11) at the positions (phi, theta) (broadcast with d, like the simulators).
        Each distinct position is visited once; the point is at the *reported* controls, within
        the client's rounding (1e-6 rad) of the requested ones: record with `record_geocom`,
        which stores the reported controls."""
        phi_b, theta_b, d_b = np.broadcast_arrays(np.asarray(phi, float), np.asarray(theta, float),
                                                  np.asarray(d, float))
        out = np.empty(d_b.shape + (3,))
        for idx in np.ndindex(d_b.shape):
            key = (float(phi_b[idx]), float(theta_b[idx]))
            if self._commanded != key:
                self.position(*key)
            out[idx] = self.edm_point(float(d_b[idx]))
        return out

    # -- camera ----------------------------------------------------------------------------------

    @property
    def camera(self) -> CameraIntrinsics:
        """The camera intrinsics (cached): the ``camera`` given, checked against the instrument's
        image size, else from the interior orientation and the image size."""
        if self._camera is None:
            given = self._given_camera
            if given is not None:
                width, height = self._check(self._tps.cam.get_sensor_size(), "read the image size")
                if given.width > 0 and (int(given.width), int(given.height)) != (int(width), int(height)):
                    raise GeoComError(
                        f"{self.name}: the camera given is {given.width} x {given.height} px, the instrument's "
                        f"image is {int(width)} x {int(height)} px: a camera file of another instrument or zoom?"
                    )
                self._camera = CameraIntrinsics(fu=given.fu, fv=given.fv, cu=given.cu, cv=given.cv, skew=given.skew,
                                                width=int(width), height=int(height), distortion=given.distortion)
                return self._camera
            cu, cv, f, pixel = self._check(self._tps.cam.get_overview_interior_orientation(),
                                           "read the camera's interior orientation",
                                           "an instrument without an (imaging) camera licence")
            if not (pixel > 0.0 and f > 0.0):
                raise GeoComError(f"{self.name}: interior orientation with focal length {f} m, pixel size {pixel} m")
            width, height = self._check(self._tps.cam.get_sensor_size(), "read the image size")
            fu = f / pixel
            self._camera = CameraIntrinsics(fu=fu, fv=fu, cu=cu, cv=cv, skew=0.0, width=int(width),
                                            height=int(height))
        return self._camera

    def camera_pose(self) -> Tuple[np.ndarray, np.ndarray]:
        """(centre C (3,), rotation R (3, 3)) of the camera now, from the exterior orientation."""
        c, yaw, pitch, roll = self._check(self._tps.cam.get_overview_exterior_orientation(),
                                          "read the camera's exterior orientation")
        return np.array([c.x, c.y, c.z]), np.asarray(euler_zyx_to_rotation(float(roll), float(pitch), float(yaw)))

    def _rays(self, u, v) -> np.ndarray:
        """Unit view rays (..., 3) of pixels (u, v) in the camera frame: K^-1 [u, v, 1] (skew
        included), undistorted when the camera has lens distortion, normalised."""
        cam = self.camera
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        if np.any(np.asarray(cam.distortion) != 0.0):
            rays = [np.asarray(cam.ray(float(a), float(b))) for a, b in zip(u.ravel(), v.ravel())]
            return np.array(rays, dtype=float).reshape(u.shape + (3,))
        y = (v - cam.cv) / cam.fv
        x = (u - cam.cu - cam.skew * y) / cam.fu
        ray = np.stack([x, y, np.ones_like(x)], axis=-1)
        return ray / np.linalg.norm(ray, axis=-1, keepdims=True)

    def camera_points(self, u, v, d) -> np.ndarray:
        """F_CAM at the current position: pixels (u, v), ray lengths d, broadcast; (..., 3)."""
        C, R = self.camera_pose()
        u_b, v_b, d_b = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float), np.asarray(d, float))
        return C + d_b[..., None] * (self._rays(u_b, v_b) @ R.T)

    def backproject(self, phi, theta, u, v, d) -> np.ndarray:
        """F_CAM (eq. 12) at the positions (phi, theta), broadcast with u, v, d (see measure_edm
        on the controls)."""
        p, t, u_b, v_b, d_b = np.broadcast_arrays(*(np.asarray(x, float) for x in (phi, theta, u, v, d)))
        out = np.empty(d_b.shape + (3,))
        for idx in np.ndindex(d_b.shape):
            key = (float(p[idx]), float(t[idx]))
            if self._commanded != key:
                self.position(*key)
            out[idx] = self.camera_points(u_b[idx], v_b[idx], d_b[idx])
        return out

    def image_points(self, points, names=None) -> ImagePoints:
        """Pixels of known points (N, 3) (station frame) in the camera now: the inverse of
        back-projection through the reported orientation. Points behind the camera or outside
        the image are left out. (A real instrument does not find targets in its images for you.)"""
        P = np.asarray(points, dtype=float).reshape(-1, 3)
        names = tuple(names) if names is not None else tuple(str(k) for k in range(len(P)))
        cam = self.camera
        C, R = self.camera_pose()
        local = (P - C) @ R
        front = local[:, 2] > 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = local[:, 0] / local[:, 2], local[:, 1] / local[:, 2]
            if np.any(np.asarray(cam.distortion) != 0.0):
                xy = np.array([cam.distort(a, b) if ok else (np.nan, np.nan) for a, b, ok in zip(x, y, front)])
                x, y = xy[:, 0].reshape(x.shape), xy[:, 1].reshape(y.shape)
            uv = np.stack([cam.fu * x + cam.skew * y + cam.cu, cam.fv * y + cam.cv], -1)
        ok = front & (uv[:, 0] >= -0.5) & (uv[:, 0] <= cam.width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= cam.height - 0.5)
        return ImagePoints(tuple(n for n, k in zip(names, ok) if k), uv[ok], np.linalg.norm(P - C, axis=1)[ok])

    def image(self, name: str = "image", number: int = 0, *, camera: int = 0, block_size: int = 450,
              device: int = 1, file_type: int = 200, delete: bool = False) -> bytes:
        """Take a picture with camera `camera` (0 overview, 1 telescope) and download it over GeoCOM's
        file transfer, as from a real imaging instrument: ``CAM_SetActualImageName(name, number)``,
        ``CAM_TakeImage``, ``FTR_SetupList`` / ``FTR_List`` to find the new file (the entry named
        ``<name>_<number>.*``, else the newest), ``FTR_SetupDownload`` in blocks of `block_size`
        bytes (at most 450, the protocol's limit) and ``FTR_Download`` of every block, then
        ``FTR_Delete`` of it if `delete`. Returns the file's bytes (a PNG from the rtsceres server,
        typically a JPEG from an instrument); `device` and `file_type` are FTR's (1 memory card,
        200 a file by name)."""
        if not 1 <= int(block_size) <= 450:
            raise ValueError(f"block_size must be 1 .. 450 bytes (FTR_MAX_BLOCKSIZE), got {block_size!r}")
        from geocompy.geo.gcdata import Camera

        cam = Camera.TELESCOPIC if camera == 1 else Camera.OVERVIEW
        self._check(self._tps.cam.set_actual_image_name(name, int(number), cam), f"name the image {name!r}")
        self._check(self._tps.cam.take_image(cam), "take an image")
        filename = self._find_file(f"{name}_{int(number)}.", device, file_type)
        blocks = self._check(self._tps.request(23303, [device, file_type, filename, int(block_size)], int),
                             f"set up the download of {filename!r}")
        try:
            data = bytearray()
            for block in range(1, int(blocks) + 1):
                value = self._check(self._tps.request(23304, [block], _hex_block),
                                    f"download block {block} of {filename!r}")
                if not 0 < len(value) <= int(block_size):
                    raise GeoComError(f"{self.name}: block {block} of {filename!r} has {len(value)} bytes, "
                                      f"not 1 .. {int(block_size)}")
                data += value
        finally:
            self._tps.request(23305)   # FTR_AbortDownload: end the download, whatever happened
        if delete:
            from geocompy.data import Byte

            self._check(self._tps.request(23309, [device, file_type, Byte(0), Byte(0), Byte(0), filename], int),
                        f"delete {filename!r}")
        return bytes(data)

    def _find_file(self, prefix: str, device: int, file_type: int) -> str:
        """The name of the listed file that starts with `prefix`, else the newest one."""
        self._check(self._tps.request(23306, [device, file_type, ""]), "set up the file listing")
        entries = []
        try:
            following = False
            for _ in range(10000):   # bounded: a listing ends with its last entry
                r = self._tps.ftr.list(following)
                last, filename, _, modified = self._check(r, "list the files")
                if filename:
                    entries.append((modified, filename))
                if last:
                    break
                following = True
        finally:
            self._tps.request(23308)   # FTR_AbortList
        named = [f for _, f in entries if f.startswith(prefix)]
        if named:
            return named[-1]
        if not entries:
            raise GeoComError(f"{self.name}: the image was taken but no file is listed")
        return max(entries)[1]

    @property
    def zoom(self) -> int:
        """The camera's zoom factor (1, 2, 4 or 8)."""
        return int(self._check(self._tps.cam.get_zoom(), "read the zoom").value)

    @zoom.setter
    def zoom(self, factor: int) -> None:
        names = {1: "X1", 2: "X2", 4: "X4", 8: "X8"}
        if factor not in names:
            raise ValueError(f"zoom factor {factor!r}: GeoCOM cameras zoom 1, 2, 4 or 8")
        self._check(self._tps.cam.set_zoom(names[factor]), f"set the zoom to {factor}")
        self._camera = None
        self._given_camera = None  # the camera given was the previous zoom's
