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
"""

import os as _os

from rtsceres import _core, binding_errors as _binding_errors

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
from rtsceres.acquisition import evaluation_grid, record, record_grid
from rtsceres.axis_dynamics import AxisDynamics
from rtsceres.camera_export import camera_info_yaml, opencv_camera, save_camera_info
from rtsceres.clock import RealTimeClock, VirtualClock
from rtsceres.dh_export import dh_table_csv, dh_table_markdown, pure_dh_table_csv, pure_dh_table_markdown, save_dh_table
from rtsceres.dh_rows import transform_to_dh_rows
from rtsceres.evaluation import ErrorStats, compare, format_comparison, model_error, model_errors
from rtsceres.extraction import extract, extract_features
from rtsceres.geocom import GeoComRTS, GeoComServer
from rtsceres.instrument import AngleReading, ImagePoints, Measurement, face_of, other_face
from rtsceres.instrument_body import InstrumentBody
from rtsceres.surveying_errors import InstrumentErrors, format_instrument_errors, instrument_errors
from rtsceres.measurement_covariance import position_covariances
from rtsceres.measurement_timing import EDM_MODES, EDMMode, MeasurementTiming
from rtsceres.model_rts import ModelRTS
from rtsceres.model_io import from_json, load_model, save_model, to_json
from rtsceres.markers import ArucoBoard, CharucoBoard
from rtsceres.noise import GaussianNoise, NoiseModel
from rtsceres.optimization import optimize
from rtsceres.prisms import Prism
from rtsceres.recording import Recording
from rtsceres.lighting import Lighting
from rtsceres.rendering import RenderResult, SensorNoise, render
from rtsceres.scanning import ScanResult, scan
from rtsceres.scene import Scene, Target
from rtsceres.scene_file import load_scene, save_scene
from rtsceres.spherical_model import simplify
from rtsceres.surfaces import Surface
from rtsceres.tables import format_dh_table, format_transform_table, format_uncertainty_table
from rtsceres.textures import Checkerboard, ImageTexture
from rtsceres.tracking import LockOn, TrackingStream, track
from rtsceres.urdf import save_urdf, to_urdf
from rtsceres.virtual_kinematics import CameraMount
from rtsceres.virtual_rts import VirtualRTS
from rtsceres import zoom  # noqa: E402  (zoom levels: record_zooms, extract_zooms, ...)

__version__ = "0.1.0"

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
