"""The named instruments of `VirtualRTS.preset` and the zoom levels of the "survey" preset.

Plausible values, not measurements of a particular instrument: the "survey" errors are typical of
a 1" total station's calibration certificate, the zoom table of a 30x camera zoom lens.
"""

from __future__ import annotations

import math
import types

from rtsceres._core import CameraIntrinsics
from rtsceres._validation import is_integer
from rtsceres.units import RADIANS_PER_UNIT
from rtsceres.virtual_kinematics import CameraMount

__all__ = ["PRESETS", "SURVEY_ERRORS", "survey_zooms", "default_camera"]

#: Names accepted by `VirtualRTS.preset`.
PRESETS = ("ideal", "plt300", "survey")

_ARCSEC_RAD = RADIANS_PER_UNIT["arcsec"]


def default_camera() -> CameraIntrinsics:
    """The camera of the presets and of `VirtualRTS` without `camera`."""
    # 1280 x 960 px sensor, f = 2600 px (a field of view of about 28 x 21 degrees), principal
    # point at the image centre with pixel centres at integer coordinates: (W - 1) / 2, (H - 1) / 2.
    return CameraIntrinsics(fu=2600.0, fv=2600.0, cu=639.5, cv=479.5, skew=0.0, width=1280, height=960)


#: The classic errors of the "survey" preset (radians, metres; see `VirtualRTS.preset`), read-only.
SURVEY_ERRORS = types.MappingProxyType(dict(
    collimation=12.0 * _ARCSEC_RAD,
    tilt_axis=-21.0 * _ARCSEC_RAD,
    vertical_index=17.0 * _ARCSEC_RAD,
    vertical_axis_tilt=1.5 * _ARCSEC_RAD,
    vertical_axis_tilt_direction=math.radians(63.0),
    edm_constant=2.4e-3,
    eccentricity=(0.3e-3, -0.2e-3),
    axis_offset=0.1e-3,
    camera_offset=(0.3e-3, -0.3e-3, 0.0),
    camera_rotation=(25.0 * _ARCSEC_RAD, -80.0 * _ARCSEC_RAD, 40.0 * _ARCSEC_RAD),
))

# Zoom levels of the survey preset: principal-point shift (px), the camera mount's change from
# zoom 1 (rotation vector in arc seconds, forward shift of the projection centre in mm). A zoom
# lens moves its projection centre and wobbles its principal ray as it zooms; the values are
# plausible, not measured.
_SURVEY_ZOOM_TABLE = (
    ((0.0, 0.0), (0.0, 0.0, 0.0), 0.0),
    ((1.3, -0.8), (4.0, -6.0, 10.0), 1.1),
    ((2.1, -1.9), (9.0, -11.0, 18.0), 2.3),
    ((3.4, -2.2), (13.0, -19.0, 31.0), 3.4),
    ((4.0, -3.6), (20.0, -24.0, 40.0), 4.2),
    ((5.2, -4.1), (26.0, -33.0, 52.0), 5.0),
    ((6.5, -5.0), (31.0, -40.0, 66.0), 5.6),
)


def survey_zooms(levels: int = 7):
    """The zoom levels of the "survey" preset: [(CameraIntrinsics, CameraMount or None), ...].

    1280 x 960 px at every level; focal length 2600 px * 30^((k - 1) / 6) (1x to 30x over seven
    levels: 2600 px to 78000 px); the principal point and the camera pose relative to zoom 1's
    camera (`CameraMount` with relative_to="camera": the projection centre moves forward by up to
    5.6 mm, the principal ray turns by up to ~85") change with the zoom as in
    `_SURVEY_ZOOM_TABLE`. Zoom 1 is (the default camera, None): the instrument's own camera.
    """
    if not is_integer(levels) or not 1 <= levels <= 7:
        raise ValueError(f"levels must be an integer 1 .. 7 (zoom levels of the survey preset), got {levels!r}")
    out = []
    for k in range(int(levels)):
        (du, dv), rot, forward = _SURVEY_ZOOM_TABLE[k]
        c = default_camera()
        f = c.fu * 30.0 ** (k / 6.0)
        intr = CameraIntrinsics(fu=f, fv=f, cu=c.cu + du, cv=c.cv + dv, skew=0.0, width=c.width, height=c.height)
        if k == 0:
            out.append((intr, None))
        else:
            mount = CameraMount(offset=(0.0, 0.0, forward * 1e-3),
                                rotation=tuple(float(x) * _ARCSEC_RAD for x in rot), relative_to="camera")
            out.append((intr, mount))
    return out
