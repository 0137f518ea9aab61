"""Fiducial marker boards (ArUco, AprilTag) as surface textures, with the corners a detector finds.

``ArucoBoard(dictionary, markers_x, markers_y, marker_length, separation)`` is OpenCV's
``cv2.aruco.GridBoard``: `markers_x` x `markers_y` square markers of side `marker_length` (m),
`separation` (m) apart, ids ``first_id + row * markers_x + column`` (row 0 at the top), each
marker the bit pattern OpenCV's predefined `dictionary` holds for its id (``DICT_4X4_50``,
``DICT_6X6_250``, ``DICT_APRILTAG_36h11``, ...: any name of ``cv2.aruco.DICT_*``) inside a black
border of `border_bits` cells. A white `margin` (m, default: one separation) surrounds the grid,
the quiet zone a detector needs around the outer markers.

Board coordinates: (x, y) in metres from the board's top-left corner, x to the right, y down
(OpenCV's GridBoard object points, shifted by the margin); the board is `width` x `height` m.
Laid on a quad whose edges have these lengths (``Scene.add_quad(name, origin, width * right,
height * down, texture=board)``, `ArucoBoard.quad_edges`), board coordinates are metres in the
quad's plane and `ArucoBoard.corners_3d` gives every marker corner in the reference frame, in
OpenCV's corner order (top-left, top-right, bottom-right, bottom-left, as seen from the front).

As a `Texture` the board is evaluated exactly at every sample (like `Checkerboard`: no texels,
edges sharp to round-off, anti-aliased by the renderer's supersampling). The bit patterns come
from OpenCV (``cv2.aruco.generateImageMarker``), which is only needed to build a board: OpenCV
is imported when a board is made, with a message saying how to install it if it is missing.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Tuple

import numpy as np

from rtsceres.textures import Texture

__all__ = ["ArucoBoard", "aruco_module", "aruco_dictionary"]


def aruco_module():
    """``cv2.aruco`` (OpenCV 4.7 or newer, whose ArucoDetector and GridBoard classes this module
    uses); ImportError naming the package to install otherwise."""
    try:
        import cv2
    except ImportError:
        raise ImportError("marker boards need OpenCV's aruco module: pip install opencv-python-headless") from None
    aruco = getattr(cv2, "aruco", None)
    if aruco is None or not hasattr(aruco, "ArucoDetector") or not hasattr(aruco, "GridBoard"):
        raise ImportError(f"marker boards need OpenCV 4.7 or newer with its aruco module (this is OpenCV "
                          f"{cv2.__version__}): pip install --upgrade opencv-python-headless")
    return aruco


def aruco_dictionary(name: str):
    """OpenCV's predefined dictionary `name` (e.g. "DICT_4X4_50", "DICT_APRILTAG_36h11")."""
    aruco = aruco_module()
    known = sorted(n for n in dir(aruco) if n.startswith("DICT_"))
    if not isinstance(name, str) or name not in known:
        raise ValueError(f"unknown marker dictionary {name!r}; OpenCV's are: {', '.join(known)}")
    return aruco.getPredefinedDictionary(getattr(aruco, name))


def _length(value, what: str, *, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value) or value < 0 or (positive and value == 0):
        need = "a positive" if positive else "a non-negative"
        raise ValueError(f"ArucoBoard {what} must be {need} length in metres, got {value!r}")
    return float(value)


def _count(value, what: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"ArucoBoard {what} must be an integer >= {minimum}, got {value!r}")
    return int(value)


@dataclasses.dataclass(frozen=True)
class ArucoBoard(Texture):
    """A grid board of ArUco / AprilTag markers (module docstring)."""

    dictionary: str
    markers_x: int
    markers_y: int
    marker_length: float
    separation: float
    margin: float = None
    first_id: int = 0
    border_bits: int = 1
    dark: float = 0.0
    light: float = 1.0
    #: The markers' cells, (M, n, n) bool (True: light), n = bits + 2 border_bits; from OpenCV.
    cells: np.ndarray = dataclasses.field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731 (frozen)
        set_("markers_x", _count(self.markers_x, "markers_x", 1))
        set_("markers_y", _count(self.markers_y, "markers_y", 1))
        set_("first_id", _count(self.first_id, "first_id", 0))
        set_("border_bits", _count(self.border_bits, "border_bits", 1))
        set_("marker_length", _length(self.marker_length, "marker_length", positive=True))
        set_("separation", _length(self.separation, "separation", positive=False))
        set_("margin", self.separation if self.margin is None else _length(self.margin, "margin", positive=False))
        for name in ("dark", "light"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not 0.0 <= value <= 1.0:
                raise ValueError(f"ArucoBoard {name} must be a grey level in [0, 1], got {value!r}")
            set_(name, float(value))
        dictionary = aruco_dictionary(self.dictionary)
        count = self.markers_x * self.markers_y
        available = dictionary.bytesList.shape[0]
        if self.first_id + count > available:
            raise ValueError(f"ArucoBoard needs ids {self.first_id} .. {self.first_id + count - 1}, but "
                             f"{self.dictionary} has {available} markers (ids 0 .. {available - 1}); use fewer "
                             "markers, a smaller first_id or a larger dictionary")
        n = dictionary.markerSize + 2 * self.border_bits
        aruco = aruco_module()
        cells = np.stack([aruco.generateImageMarker(dictionary, int(i), n, borderBits=self.border_bits) > 127
                          for i in self.ids])
        cells.setflags(write=False)
        set_("cells", cells)

    # -- geometry -----------------------------------------------------------------------------

    @property
    def ids(self) -> np.ndarray:
        """The marker ids, row by row from the top-left (OpenCV's GridBoard order)."""
        return np.arange(self.first_id, self.first_id + self.markers_x * self.markers_y)

    @property
    def pitch(self) -> float:
        """Distance (m) between the top-left corners of neighbouring markers."""
        return self.marker_length + self.separation

    @property
    def width(self) -> float:
        """Board width (m), margins included."""
        return 2 * self.margin + self.markers_x * self.marker_length + (self.markers_x - 1) * self.separation

    @property
    def height(self) -> float:
        """Board height (m), margins included."""
        return 2 * self.margin + self.markers_y * self.marker_length + (self.markers_y - 1) * self.separation

    def opencv_board(self):
        """The same board as OpenCV's ``cv2.aruco.GridBoard`` (its object points lack the margin)."""
        aruco = aruco_module()
        return aruco.GridBoard((self.markers_x, self.markers_y), self.marker_length, self.separation,
                               aruco_dictionary(self.dictionary), self.ids.reshape(-1, 1).astype(np.int32))

    def marker_corners(self) -> np.ndarray:
        """(M, 4, 2) board coordinates (m, x right, y down from the top-left corner) of every
        marker's corners, in OpenCV's order: OpenCV's GridBoard object points plus the margin."""
        points = np.array(self.opencv_board().getObjPoints(), dtype=float)[:, :, :2]
        return points + self.margin

    def quad_edges(self, right, down) -> Tuple[np.ndarray, np.ndarray]:
        """(u_edge, v_edge) of the quad that shows the board at its size: `right` and `down`
        (directions in the board's plane, normalised here) scaled by width and height."""
        r, d = (np.asarray(x, dtype=float) for x in (right, down))
        if r.shape != (3,) or d.shape != (3,) or not (np.linalg.norm(r) > 0 and np.linalg.norm(d) > 0):
            raise ValueError("right and down must be non-zero 3-vectors in the board's plane")
        return self.width * r / np.linalg.norm(r), self.height * d / np.linalg.norm(d)

    def corners_3d(self, origin, u_edge, v_edge) -> np.ndarray:
        """(M, 4, 3) reference-frame corners of the markers on the quad origin + s u_edge +
        t v_edge that shows the board (s = x / width, t = y / height)."""
        o, a, b = (np.asarray(x, dtype=float) for x in (origin, u_edge, v_edge))
        st = self.marker_corners() / np.array([self.width, self.height])
        return o + st[..., :1] * a + st[..., 1:] * b

    # -- texture ------------------------------------------------------------------------------

    def lookup(self, s, t):
        x = np.asarray(s, dtype=float) * self.width - self.margin
        y = np.asarray(t, dtype=float) * self.height - self.margin
        column, row = np.floor(x / self.pitch), np.floor(y / self.pitch)
        lx, ly = x - column * self.pitch, y - row * self.pitch       # within the marker's pitch cell
        inside = ((column >= 0) & (column < self.markers_x) & (row >= 0) & (row < self.markers_y)
                  & (lx < self.marker_length) & (ly < self.marker_length))
        n = self.cells.shape[1]
        marker = np.where(inside, row * self.markers_x + column, 0).astype(np.intp)
        i = np.clip(np.floor(ly / self.marker_length * n), 0, n - 1).astype(np.intp)
        j = np.clip(np.floor(lx / self.marker_length * n), 0, n - 1).astype(np.intp)
        light = ~inside | self.cells[marker, i, j]
        return np.where(light, self.light, self.dark)
