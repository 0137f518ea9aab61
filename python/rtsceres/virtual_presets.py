"""The named instruments of `VirtualRTS.preset` and the zoom levels of the "survey" preset.

Plausible values, not measurements of a particular instrument: the "survey" errors are typical of
a 1" total station's calibration certificate, the zoom table of a 30x camera zoom lens.

"ideal": both tools exactly spherical (eq. 90/91): axes z and x through the origin, tool
    poses identity; camera 1280 x 960 px, f = 2600 px, c = (639.5, 479.5).
"plt300": shaped after the paper's HILTI PLT 300 (Sec. 4). Assumptions, since the paper
    publishes no physical parameters:
    - the EDM is exactly spherical (Table 4: simplified-model EDM error ~1e-17 m, i.e. the
      device driver converts angles and distance with a spherical model, Sec. 5): ideal
      axes through the origin, EDM pose identity;
    - the camera origin sits 0.3 mm from the EDM origin along -x of the tool frames (along
      the trunnion axis) and 0.3 mm along -y (-v, i.e. above the line of sight when the
      telescope is horizontal), which in the last DH frame of `truth` is Table 2's camera
      tool translation (-0.0003, 0, 0.0003) m;
    - the camera is rotated by Ry(-0.4e-3) Rx(0.12e-3) relative to the EDM (principal ray
      0.4 mrad towards -x and 0.12 mrad towards -y), chosen so that the simplified model's
      camera error at ray length 1 m (the principal point, compared with
      Rz(-phi) Rx(-theta) (0, 0, 1)) is constant and |(-0.7, -0.42, 0)| mm = 0.816 mm
      (Table 4: 8.14e-4 m). It has no roll about x_EDM: the camera x projected onto the
      plane normal to the EDM ray is exactly the spherical model's x, so the simplified
      model's method-B EDM error is round-off, as in Table 4 (3.8e-17 m);
    - intrinsics 1280 x 960 px, fu = fv = 2600 px, no skew, c = (639.5, 479.5).
"survey": a 1" total station with the classic errors at typical magnitudes (`SURVEY_ERRORS`,
    in the units of a calibration certificate): collimation 12", tilting-axis error -21",
    vertical index 17", a residual standing-axis tilt of 1.5" towards azimuth 63 deg, EDM
    constant +2.4 mm, line-of-sight eccentricity (0.3, -0.2) mm, tilting-axis offset 0.1 mm, a
    coaxial camera 0.3 mm right and 0.3 mm above the line of sight, rotated by
    (25", -80", 40") (rotation vector). With ``zooms=7`` the seven zoom levels of
    `survey_zooms` (f = 2600 px to 78000 px, each with its own principal point and camera
    mount). Noise: e.g. ``noise="survey"`` (`NoiseModel.survey`).
"""

from __future__ import annotations

import math
import types

from rtsceres._core import CameraIntrinsics, so3_exp
from rtsceres._validation import is_integer
from rtsceres.units import RADIANS_PER_UNIT
from rtsceres.virtual_kinematics import CameraMount, pose

__all__ = ["PRESETS", "SURVEY_ERRORS", "survey_zooms", "default_camera", "preset_keywords"]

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


def preset_keywords(name: str) -> dict:
    """The `VirtualRTS` constructor keywords of the preset `name` (one of `PRESETS`)."""
    if name == "ideal":
        return {}
    if name == "plt300":
        R = so3_exp([0.0, -0.4e-3, 0.0]) @ so3_exp([0.12e-3, 0.0, 0.0])
        return {"cam_pose0": pose(R, [-0.3e-3, -0.3e-3, 0.0])}
    if name == "survey":
        return dict(SURVEY_ERRORS)
    raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(map(repr, PRESETS))}")
