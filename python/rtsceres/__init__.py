"""rtsceres: forward-kinematics models of robotic total stations.

The C++ core (``rtsceres._core``) holds the geometric kernel, the Denavit-Hartenberg model,
the geometric extraction and the Ceres refinement; the virtual instrument, acquisition and
evaluation live in Python. Units: radians and metres; pixels in images.

Workflow (paper Sec. 3-4)::

    driver = rtsceres.VirtualRTS.preset("plt300")     # or your instrument's API
    recording = rtsceres.record(driver)                # the paper's acquisition protocol
    model = rtsceres.extract(recording)                # geometric DH extraction (C++)
    simple = rtsceres.simplify(model)                  # the spherical model of Sec. 4.1
    rtsceres.model_errors(model, driver, *rtsceres.evaluation_grid())

The sub-packages, one concept each (lower layers never import higher ones): `common` (shared
helpers), `scene` (the world the sensors see), `motion` (time, axes, tracking), `instrument`
(the device API and the simulators), `calibration` (protocol, recordings, extraction,
refinement, evaluation), `files` (model files, URDF, tables), `reports`, `geocom` (server and
driver) and `cli`.
"""

import os as _os

from rtsceres import _core
from rtsceres.common import binding_errors as _binding_errors

if not _os.environ.get("RTSCERES_RAW_BINDINGS"):
    _binding_errors.install(_core)  # before any module binds a name of _core

from rtsceres._core import (
    RIGID_TOLERANCE,
    CameraIntrinsics,
    Circle2D,
    Circle3D,
    DHJoint,
    EdmError,
    EncoderError,
    EncoderHarmonic,
    ExtractionResult,
    KinematicModel,
    LineConstellation,
    OptimizeOptions,
    OptimizeResult,
    PlaneFit,
    Rx,
    Ry,
    Rz,
    Tx,
    Ty,
    Tz,
    available_pose_kernels,
    correct_normal_sign,
    dh_link,
    edm_frame_from_camera,
    edm_x_axis,
    euler_pose_to_matrix,
    euler_zyx_to_rotation,
    fit_circle_2d,
    fit_circle_3d,
    fit_plane,
    is_rigid,
    kabsch,
    line_constellation,
    matrix_to_euler_pose,
    oriented_circle_3d,
    pose_kernel,
    rigid_inverse,
    rotation_to_euler_zyx,
    set_pose_kernel,
    so3_exp,
    so3_log,
)
from rtsceres.calibration import (ErrorStats, Recording, compare, evaluation_grid, extract, extract_features,
                                  format_comparison, model_error, model_errors, optimize, position_covariances, record,
                                  record_grid, simplify, zoom)
from rtsceres.common.noise import GaussianNoise, NoiseModel
from rtsceres.files import (InstrumentBody, camera_info_yaml, dh_table_csv, dh_table_markdown, format_dh_table,
                            format_transform_table, format_uncertainty_table, from_json, load_model, opencv_camera,
                            pure_dh_table_csv, pure_dh_table_markdown, save_camera_info, save_dh_table, save_model,
                            save_urdf, to_json, to_urdf, transform_to_dh_rows)
from rtsceres.geocom import GeoComRTS, GeoComServer
from rtsceres.instrument import (AngleReading, CameraMount, ImagePoints, InstrumentErrors, Measurement, ModelRTS,
                                 TargetHidden, VirtualRTS, face_of, format_instrument_errors, instrument_errors, other_face)
from rtsceres.motion import (EDM_MODES, AxisDynamics, EDMMode, LockOn, MeasurementTiming, RealTimeClock, TrackingStream,
                             VirtualClock, track)
from rtsceres.scene import (ArucoBoard, CharucoBoard, Checkerboard, ImageTexture, Lighting, Prism, RenderResult,
                            ScanResult, Scene, SensorNoise, Surface, Target, load_scene, render, save_scene, scan)
from rtsceres._moved import install as _install_moved_modules
from rtsceres._version import __version__

_install_moved_modules(__name__)  # rtsceres.<old module> still imports, with a DeprecationWarning

__all__ = [
    "AngleReading",
    "AxisDynamics",
    "EDMMode",
    "EDM_MODES",
    "LockOn",
    "MeasurementTiming",
    "RealTimeClock",
    "TrackingStream",
    "VirtualClock",
    "track",
    "CameraIntrinsics",
    "CameraMount",
    "Circle2D",
    "Circle3D",
    "DHJoint",
    "EdmError",
    "EncoderError",
    "EncoderHarmonic",
    "ErrorStats",
    "ExtractionResult",
    "GaussianNoise",
    "GeoComRTS",
    "GeoComServer",
    "ImagePoints",
    "InstrumentBody",
    "InstrumentErrors",
    "KinematicModel",
    "LineConstellation",
    "Measurement",
    "TargetHidden",
    "ModelRTS",
    "NoiseModel",
    "OptimizeOptions",
    "OptimizeResult",
    "PlaneFit",
    "RIGID_TOLERANCE",
    "Recording",
    "Rx",
    "Ry",
    "Rz",
    "Scene",
    "Lighting",
    "RenderResult",
    "ScanResult",
    "SensorNoise",
    "Surface",
    "ArucoBoard",
    "CharucoBoard",
    "Prism",
    "Checkerboard",
    "ImageTexture",
    "render",
    "scan",
    "load_scene",
    "save_scene",
    "Target",
    "Tx",
    "Ty",
    "Tz",
    "VirtualRTS",
    "available_pose_kernels",
    "camera_info_yaml",
    "compare",
    "correct_normal_sign",
    "dh_link",
    "dh_table_csv",
    "dh_table_markdown",
    "edm_frame_from_camera",
    "edm_x_axis",
    "euler_pose_to_matrix",
    "euler_zyx_to_rotation",
    "evaluation_grid",
    "extract",
    "extract_features",
    "face_of",
    "fit_circle_2d",
    "fit_circle_3d",
    "fit_plane",
    "format_comparison",
    "format_dh_table",
    "format_instrument_errors",
    "format_transform_table",
    "format_uncertainty_table",
    "from_json",
    "instrument_errors",
    "is_rigid",
    "kabsch",
    "line_constellation",
    "load_model",
    "matrix_to_euler_pose",
    "model_error",
    "model_errors",
    "optimize",
    "opencv_camera",
    "oriented_circle_3d",
    "other_face",
    "pose_kernel",
    "position_covariances",
    "record",
    "record_grid",
    "rigid_inverse",
    "rotation_to_euler_zyx",
    "pure_dh_table_csv",
    "pure_dh_table_markdown",
    "save_camera_info",
    "save_dh_table",
    "save_model",
    "save_urdf",
    "set_pose_kernel",
    "simplify",
    "so3_exp",
    "so3_log",
    "to_json",
    "to_urdf",
    "transform_to_dh_rows",
    "zoom",
]
