"""rtsceres: forward-kinematics models of robotic total stations.

The C++ core (``rtsceres._core``) holds the geometric kernel, the Denavit-Hartenberg model,
the geometric extraction and the Ceres refinement; the virtual instrument, acquisition and
evaluation live in Python. Units: radians and metres; pixels in images.
"""

from rtsceres._core import (
    RIGID_TOLERANCE,
    CameraIntrinsics,
    DHJoint,
    KinematicModel,
    Rx,
    Ry,
    Rz,
    Tx,
    Ty,
    Tz,
    dh_link,
    euler_pose_to_matrix,
    euler_zyx_to_rotation,
    is_rigid,
    matrix_to_euler_pose,
    rigid_inverse,
    rotation_to_euler_zyx,
)

__version__ = "0.1.0"

__all__ = [
    "RIGID_TOLERANCE",
    "CameraIntrinsics",
    "DHJoint",
    "KinematicModel",
    "Rx",
    "Ry",
    "Rz",
    "Tx",
    "Ty",
    "Tz",
    "dh_link",
    "euler_pose_to_matrix",
    "euler_zyx_to_rotation",
    "is_rigid",
    "matrix_to_euler_pose",
    "rigid_inverse",
    "rotation_to_euler_zyx",
]
