"""CAM procedures of the served instrument: zoom, orientation, crosshair and images.

Both camera ids (0 overview, 1 telescope) are the model's camera tool; ``CAM_SetZoomFactor``
z in {1, 2, 4, 8} selects zoom level log2(z) + 1 ("cam@zoomk" tools of a model with zoom levels).
Interior orientation (``CAM_OVC_ReadInterOrient``, what geocompy's
``get_overview_interior_orientation`` asks): principal point (cu, cv) [px], focal length
f = sqrt(fu fv) * `PIXEL_SIZE` [m], pixel size `PIXEL_SIZE` [m/px], for every camera. GeoCOM has
one focal length (square pixels, no skew); for a camera with fu != fv or a skew that is the
nearest square-pixelled camera: the geometric mean keeps the pixel's solid angle (det K) and
splits the scale error evenly, |f - fu| / fu ~ |f - fv| / fv ~ |fu - fv| / (2 f), half of what
answering fu would leave on v. A client that needs the full camera reads it from a camera file
(``rtsceres serve --camera-out``, ``rtsceres record --geocom --camera``; docs/design.md "What a
served instrument reports"). Exterior orientation (``CAM_OVC_ReadExterOrient``) at
the current controls, in the station frame: the camera centre relative to the instrument centre
(E0, N0, H0 + hi), x, y, z [m], and yaw, pitch, roll [rad] with

    R = Rz(yaw) Ry(pitch) Rx(roll)

(`rtsceres.euler_zyx_to_rotation(roll, pitch, yaw)`), whose columns are the camera axes (x along
image u, y along image v, z the principal ray) in (E, N, H). The point at ray length d on the view
ray of pixel (u, v) is then C + d R normalize([(u - cu) / fu, (v - cv) / fu, 1]).
``CAM_GetCamPos`` is that centre, ``CAM_GetCamViewingDir(d)`` d times the principal ray,
``CAM_GetCameraFoV`` 2 atan(W / 2 fu), 2 atan(H / 2 fv), ``CAM_AF_GetChipWindowSize`` the image
size W, H [px]; ``CAM_OVC_GetActCameraCentre`` / ``CAM_OAC_GetCrossHairPos`` the pixel of the EDM
point at the distance of ``CAM_OVC_SetActDistance`` (default `DEFAULT_CAMERA_DISTANCE`).
``CAM_TakeImage`` takes the camera's picture at the served pointing and zoom of the scene as it
is at the instrument's time (the frame's time stamp: `Scene.snapshot`, moving prisms where they
are then): the scene's surfaces and prism apertures rendered through the served model
(`rtsceres.render`, ``image_samples`` rays per pixel, `TAKE_IMAGE_SAMPLES` by default, black
background; what stands in front hides what is behind), with the point targets that have the look
"dot" marked as 3 x 3 white dots where the camera sees them (other point targets have no look:
they are points, not things). It is an 8-bit grayscale PNG named ``<name>_<number>.png`` after
``CAM_SetActualImageName`` (a file name: letters, digits, ``._-``, not starting with a dot, at most
64; never a path), kept in the instrument's image store (`rtsceres.geocom.image_store`: the output
directory, written atomically, or memory), never replacing an image (NA, with the reason); FTR
lists and downloads it (`rtsceres.geocom.rpc_file_transfer`). ``CAM_SetCameraProperties``' JPEG
quality sets the rays per pixel (`samples_of_quality`: standard 4, best 16). The rendering runs
outside the instrument's lock (`rtsceres.geocom.deferred`): the other clients' requests are
answered while it renders, the client that asked gets its reply when the image is stored (a
second CAM_TakeImage meanwhile answers CAM_NOT_READY, one over `TAKE_IMAGE_BUDGET` seconds
TIME_OUT and no image). Without camera intrinsics every CAM procedure answers NA.
"""

from __future__ import annotations

import math
import re
from typing import List, Tuple

import numpy as np

from rtsceres._core import CameraIntrinsics, rotation_to_euler_zyx
from rtsceres.geocom.codes import Reply
from rtsceres.geocom.codes import ReturnCode as RC
from rtsceres.geocom.deferred import DEFAULT_BUDGET, Deferred
from rtsceres.geocom.wire import ParamError
from rtsceres.geocom.reasons import refused
from rtsceres.scene.beam import line_of_sight
from rtsceres.scene.png import encode_png

__all__ = ["rpcs", "camera", "zoom_tools", "nearest_focal_length", "PIXEL_SIZE", "DEFAULT_CAMERA_DISTANCE", "MAX_IMAGE_PIXELS",
           "TAKE_IMAGE_SAMPLES", "BEST_IMAGE_SAMPLES", "MAX_TAKE_IMAGE_SAMPLES", "TAKE_IMAGE_BUDGET", "check_samples",
           "samples_of_quality", "take_picture", "render_picture"]

#: Pixel size (m/px) of the served camera's sensor: the interior orientation's focal length in
#: metres is fu times this.
PIXEL_SIZE = 1.4e-6
#: Default distance (m) of the crosshair's EDM point (CAM_OVC_SetActDistance).
DEFAULT_CAMERA_DISTANCE = 10.0
#: Largest image CAM_TakeImage writes (pixels).
MAX_IMAGE_PIXELS = 4096 * 4096
#: Rays per pixel of CAM_TakeImage's rendering by default (2 x 2: anti-aliased edges at a quarter
#: of 16's cost); ``ServedInstrument.image_samples``, ``rtsceres serve --image-samples`` and
#: CAM_SetCameraProperties' quality (`samples_of_quality`) change it.
TAKE_IMAGE_SAMPLES = 4
#: Seconds CAM_TakeImage's rendering may take before it answers TIME_OUT (the image is dropped):
#: the deferred work's default, below geocompy's 15 s timeout.
TAKE_IMAGE_BUDGET = DEFAULT_BUDGET
#: Rays per pixel of CAM_SetCameraProperties' "best" JPEG quality (4 x 4).
BEST_IMAGE_SAMPLES = 16
#: Most rays per pixel CAM_TakeImage renders with (a 5 x 5 grid): bounds what one picture costs.
MAX_TAKE_IMAGE_SAMPLES = 25
_FILE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,63}")
_ZOOM_FACTORS = (1, 2, 4, 8)


def nearest_focal_length(intr: CameraIntrinsics) -> float:
    """The one focal length (px) GeoCOM's interior orientation carries: sqrt(fu fv) (module doc);
    fu itself for square pixels."""
    return float(intr.fu) if intr.fu == intr.fv else math.sqrt(float(intr.fu) * float(intr.fv))


def zoom_tools(model, cam: str) -> List[str]:
    """The model's camera tools by zoom level: "cam@zoom1", "cam@zoom2", ... if it has them, else
    [cam] if that is a camera, else none."""
    cams = model.cameras
    tools = []
    k = 1
    while f"cam@zoom{k}" in model.tools and f"cam@zoom{k}" in cams and k <= len(_ZOOM_FACTORS):
        tools.append(f"cam@zoom{k}")
        k += 1
    if not tools and cam in model.tools and cam in cams:
        tools = [cam]
    return tools


def camera(s, cam: int) -> Tuple[str, CameraIntrinsics]:
    """(tool, intrinsics) of camera id `cam` of `s` at its zoom level; NA without a camera."""
    if cam not in (0, 1):
        raise ParamError(f"camera {cam}: 0 (overview) or 1 (telescope)")
    if not s._zoom_tools:
        raise Reply(RC.NA)
    tool = s._zoom_tools[s.zoom_level - 1]
    return tool, s._model.cameras[tool]


def _camera_pose(s, cam: int) -> Tuple[np.ndarray, np.ndarray, CameraIntrinsics]:
    """(centre relative to the instrument centre, R, intrinsics) in the station frame."""
    tool, intr = camera(s, cam)
    T = np.asarray(s._model.tool_pose(tool, s.phi, s.theta))  # at the true pointing
    Ro = s._rotation()
    return Ro @ T[:3, 3], Ro @ T[:3, :3], intr


def _crosshair(s) -> Tuple[float, float]:
    """The pixel (u, v) of the EDM point at the camera distance."""
    tool, intr = camera(s, 0)
    phi, theta = s.phi, s.theta
    O, z = s._ray(phi, theta)
    p = O + s.camera_distance * z
    r = s._model.project(phi, theta, p, tool=tool)
    u, v = float(np.asarray(r.u).reshape(-1)[0]), float(np.asarray(r.v).reshape(-1)[0])
    if not (math.isfinite(u) and math.isfinite(v)):
        raise Reply(RC.NA)
    return u, v


def check_samples(samples) -> int:
    """`samples` if it is a count of rays per pixel in 1 .. `MAX_TAKE_IMAGE_SAMPLES`, else ValueError."""
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) \
            or not 1 <= samples <= MAX_TAKE_IMAGE_SAMPLES:
        raise ValueError(f"image samples must be a whole number of rays per pixel, 1 .. {MAX_TAKE_IMAGE_SAMPLES}, "
                         f"got {samples!r}")
    return int(samples)


def samples_of_quality(quality: int, current: int) -> int:
    """Rays per pixel after CAM_SetCameraProperties with JPEG quality `quality`
    (CAM_JPEG_COMPR_QUALITY_TYPE): 0 standard -> `TAKE_IMAGE_SAMPLES`, 1 best ->
    `BEST_IMAGE_SAMPLES`, any other value (2 ignore) keeps the `current` setting."""
    return {0: TAKE_IMAGE_SAMPLES, 1: BEST_IMAGE_SAMPLES}.get(int(quality), current)


def take_picture(s, tool: str, t: float) -> np.ndarray:
    """The 8-bit picture camera `tool` of `s` takes at its true pointing of the scene as it is at
    time `t` (module docstring): moving prisms where they are then, surfaces in front of what they
    hide, point targets with a look as dots where the camera sees them."""
    return render_picture(s._model, s.phi, s.theta, s.scene.snapshot(t), tool, t, s.image_samples)


def render_picture(model, phi: float, theta: float, scene, tool: str, t: float, samples: int) -> np.ndarray:
    """`take_picture` from its inputs alone (model, pointing, the scene at time `t`, rays per
    pixel): what the deferred work of CAM_TakeImage runs outside the instrument's lock."""
    intr = model.cameras[tool]
    w, h = int(intr.width), int(intr.height)
    if scene.surfaces:
        from rtsceres.scene.rendering import render

        image = render(model, phi, theta, scene, tool=tool, samples=samples).to_uint(8)
    else:
        image = np.zeros((h, w), dtype=np.uint8)
    dotted = [x for x in scene if x.look == "dot"]
    if dotted:
        points = np.array([x.at(t) if x.moving else x.xyz for x in dotted])
        centre = np.asarray(model.tool_pose(tool, phi, theta))[:3, 3]
        seen = line_of_sight(scene, centre, points)
        r = model.project(phi, theta, points, tool=tool)
        for u, v, ok, clear in zip(np.atleast_1d(r.u), np.atleast_1d(r.v), np.atleast_1d(r.visible), seen):
            if ok and clear:
                iu, iv = int(round(float(u))), int(round(float(v)))
                image[max(iv - 1, 0):iv + 2, max(iu - 1, 0):iu + 2] = 255
    return image


def _take_image(s, cam: int) -> Deferred:
    """CAM_TakeImage: the checks and a snapshot of what the picture needs under the instrument's
    lock; the rendering and encoding outside it (`rtsceres.geocom.deferred`: the other clients
    are answered meanwhile; a second image while one renders answers CAM_NOT_READY); storing the
    image and counting it under the lock again."""
    tool, intr = camera(s, cam)
    w, h = int(intr.width), int(intr.height)
    if w <= 0 or h <= 0 or w * h > MAX_IMAGE_PIXELS:
        raise refused(RC.NA, f"the camera's image size {w} x {h} is not one CAM_TakeImage renders "
                             f"(1 .. {MAX_IMAGE_PIXELS} pixels)")
    name = f"{s.image_name}_{s.image_number}.png"   # a checked file name, never a path
    _check_free(s, name)
    t = s._motion.time.now   # the frame's time stamp: the scene as it is now
    model, phi, theta = s._model.copy(), s.phi, s.theta   # the work's own copy: no shared state
    scene, samples, number = s.scene.snapshot(t), s.image_samples, s.image_number

    def work() -> bytes:
        return encode_png(render_picture(model, phi, theta, scene, tool, t, samples))

    def finish(data: bytes):
        _check_free(s, name)   # taken meanwhile by another name setting and image: never replaced
        try:
            s.images.add(name, data)   # atomic in a directory: a client never reads half an image
        except OSError as exc:
            raise refused(RC.NA, f"cannot store {name!r}: {exc}") from None
        if s.image_number == number:   # a client that set another number meanwhile keeps it
            s.image_number += 1
        return ()

    return Deferred(work, finish, budget=TAKE_IMAGE_BUDGET, busy_rc=RC.CAM_NOT_READY)


def _check_free(s, name: str) -> None:
    if name in {f.name for f in s.images.files(name)}:
        raise refused(RC.NA, f"an image {name!r} exists already; images are never replaced "
                             "(CAM_SetActualImageName picks another name or number)")


def _zoom_index(s, zoom: int) -> int:
    """The index of zoom factor `zoom` among the camera's; IVPARAM if it has no such zoom."""
    if zoom not in _ZOOM_FACTORS or _ZOOM_FACTORS.index(zoom) >= len(s._zoom_tools):
        raise ParamError(f"zoom {zoom}: this camera has {_ZOOM_FACTORS[:len(s._zoom_tools)]}")
    return _ZOOM_FACTORS.index(zoom)


def rpcs(s) -> dict:
    """{RPC number: (name, parameter signature, handler)} of the CAM procedures on the
    `ServedInstrument` s."""

    def set_zoom(cam, zoom):
        camera(s, cam)
        s.zoom_level = _zoom_index(s, zoom) + 1
        return ()

    def get_zoom(cam):
        camera(s, cam)
        return (_ZOOM_FACTORS[s.zoom_level - 1],)

    def cam_pos(cam):
        c, _, _ = _camera_pose(s, cam)
        return tuple(float(x) for x in c)

    def cam_dir(cam, dist):
        if not 0.0 < abs(dist) <= 1e5:
            raise ParamError("viewing distance 0 .. 100 km")
        _, R, _ = _camera_pose(s, cam)
        return tuple(float(x) for x in dist * R[:, 2])

    def cam_fov(cam, zoom):
        k = _zoom_index(s, zoom)
        camera(s, cam)
        intr = s._model.cameras[s._zoom_tools[k]]
        if intr.width <= 0 or intr.height <= 0:
            raise Reply(RC.NA)
        return 2.0 * math.atan(intr.width / (2.0 * intr.fu)), 2.0 * math.atan(intr.height / (2.0 * intr.fv))

    def inter_orient(calibrated):
        _, intr = camera(s, 0)
        return float(intr.cu), float(intr.cv), nearest_focal_length(intr) * PIXEL_SIZE, PIXEL_SIZE

    def exter_orient(calibrated):
        c, R, _ = _camera_pose(s, 0)
        roll, pitch, yaw = (float(x) for x in rotation_to_euler_zyx(R))
        return float(c[0]), float(c[1]), float(c[2]), yaw, pitch, roll

    def chip_size(cam):
        _, intr = camera(s, cam)
        return float(intr.width), float(intr.height)

    def set_image_name(cam, name, number):
        camera(s, cam)
        if _FILE_NAME.fullmatch(name) is None or not 0 <= number <= 999999:
            raise ParamError("an image name is a file name (letters, digits, ._-; at most 64), never a path")
        s.image_name, s.image_number = name, number
        return ()

    def take_image(cam):
        return _take_image(s, cam)

    def camera_ready(cam):
        camera(s, cam)
        return ()

    def camera_properties(cam, resolution, compression, quality):
        camera(s, cam)
        if resolution not in (0, 3, 4, 5) or not 0 <= quality <= 100 or compression not in (0, 1):
            raise ParamError("camera properties: resolution 0, 3, 4 or 5; compression 0/1; quality 0 .. 100")
        s.image_samples = samples_of_quality(quality, s.image_samples)
        return ()

    def set_cam_distance(dist, face1):
        if not 0.0 < dist <= 1e5:
            raise ParamError("distance 0 .. 100 km")
        s.camera_distance = dist
        return ()

    def crosshair_int():
        u, v = _crosshair(s)
        return int(round(u)), int(round(v))

    return {
        23608: ("CAM_SetZoomFactor", "ii", set_zoom),
        23609: ("CAM_GetZoomFactor", "i", get_zoom),
        23611: ("CAM_GetCamPos", "i", cam_pos),
        23613: ("CAM_GetCamViewingDir", "if", cam_dir),
        23619: ("CAM_GetCameraFoV", "ii", cam_fov),
        23602: ("CAM_OVC_ReadInterOrient", "b", inter_orient),
        23603: ("CAM_OVC_ReadExterOrient", "b", exter_orient),
        23624: ("CAM_OVC_GetActCameraCentre", "", lambda: _crosshair(s)),
        23625: ("CAM_OVC_SetActDistance", "fb", set_cam_distance),
        23671: ("CAM_OAC_GetCrossHairPos", "", crosshair_int),
        23668: ("CAM_AF_GetChipWindowSize", "i", chip_size),
        23622: ("CAM_SetActualImageName", "isi", set_image_name),
        23623: ("CAM_TakeImage", "i", take_image),
        23627: ("CAM_IsCameraReady", "i", camera_ready),
        23633: ("CAM_SetCameraProperties", "iiii", camera_properties),
    }
