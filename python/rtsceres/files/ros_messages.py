"""ROS 2 messages of a recorded run, built from numpy: joint states, transforms, images with
their camera_info, EDM points, point clouds, the lock state and GeoCOM request lines.

The types are the standard ROS 2 (Humble) ones, from rosbags' type store (its definitions are
ROS's own .msg files), so every ROS 2 tool and Foxglove decode them without extra schemas:

=====================  ==============================  =============================================
topic (default)        type                            content
=====================  ==============================  =============================================
/joint_states          sensor_msgs/msg/JointState      phi, theta (rad): the URDF's joint values
/tf, /tf_static        tf2_msgs/msg/TFMessage          the URDF's links (`rtsceres.files.urdf`)
/camera/image          sensor_msgs/msg/Image           mono8 or rgb8 camera images
/camera/camera_info    sensor_msgs/msg/CameraInfo      K, P, D (plumb_bob) of the camera model
/edm/point             geometry_msgs/msg/PointStamped  a measured point (reference frame, m)
/scan                  sensor_msgs/msg/PointCloud2     x, y, z, intensity (float32) of a scan
/lock_state            std_msgs/msg/UInt8              0 lost, 1 locked, 2 predicting (MOT_ReadLockStatus)
/geocom                std_msgs/msg/String             "request -> reply" lines of a GeoCOM session
=====================  ==============================  =============================================

Stamps are the instrument's clock (s) as builtin_interfaces/Time (integer nanoseconds).
"""

from __future__ import annotations

import functools
from typing import Dict, Iterable, Tuple

import numpy as np

from rtsceres.files.link_poses import wxyz

__all__ = ["typestore", "stamp", "joint_state", "tf_message", "image", "camera_info", "point_stamped",
           "point_cloud", "uint8", "string", "JOINT_NAMES", "REFERENCE_FRAME"]

#: The joint names of the URDF: the controls.
JOINT_NAMES = ("phi", "theta")
#: The frame points are given in: the URDF's root link, the instrument's reference frame.
REFERENCE_FRAME = "reference"


@functools.lru_cache(maxsize=1)
def typestore():
    """rosbags' store of the ROS 2 Humble message types (needs ``pip install rosbags``)."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ImportError("recorded runs in MCAP need rosbags and mcap: pip install 'rtsceres[mcap]'") from None
    return get_typestore(Stores.ROS2_HUMBLE)


def _type(name: str):
    return typestore().types[name]


def nanoseconds(t: float) -> int:
    return int(round(float(t) * 1e9))


def stamp(t: float):
    ns = nanoseconds(t)
    if ns < 0:
        raise ValueError(f"a stamp must not be negative, got {t!r} s")
    return _type("builtin_interfaces/msg/Time")(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(t: float, frame: str):
    return _type("std_msgs/msg/Header")(stamp=stamp(t), frame_id=frame)


def joint_state(t: float, phi: float, theta: float):
    return _type("sensor_msgs/msg/JointState")(header=_header(t, ""), name=list(JOINT_NAMES),
                                                position=np.array([phi, theta], dtype=np.float64),
                                                velocity=np.zeros(0), effort=np.zeros(0))


def _transform(t: float, parent: str, child: str, T: np.ndarray):
    g = _type
    q = wxyz(T[:3, :3])
    transform = g("geometry_msgs/msg/Transform")(
        translation=g("geometry_msgs/msg/Vector3")(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
        rotation=g("geometry_msgs/msg/Quaternion")(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])))
    return g("geometry_msgs/msg/TransformStamped")(header=_header(t, parent), child_frame_id=child, transform=transform)


def tf_message(t: float, transforms: Iterable[Tuple[str, str, np.ndarray]]):
    """A TFMessage of (parent, child, 4x4 parent_T_child) transforms."""
    return _type("tf2_msgs/msg/TFMessage")(transforms=[_transform(t, p, c, T) for p, c, T in transforms])


def image(t: float, pixels: np.ndarray, frame: str):
    """mono8 (H, W) or rgb8 (H, W, 3) uint8 pixels."""
    a = np.ascontiguousarray(pixels)
    if a.dtype != np.uint8 or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3):
        raise ValueError(f"an image is (H, W) or (H, W, 3) uint8, got {a.dtype} {a.shape}")
    channels = 1 if a.ndim == 2 else 3
    return _type("sensor_msgs/msg/Image")(header=_header(t, frame), height=a.shape[0], width=a.shape[1],
                                           encoding="mono8" if channels == 1 else "rgb8", is_bigendian=0,
                                           step=a.shape[1] * channels, data=a.reshape(-1).copy())


def camera_info(t: float, camera, frame: str):
    """The pinhole K, P = [K | 0] and OpenCV's five distortion terms (plumb_bob) of `camera`."""
    K = np.array([[camera.fu, camera.skew, camera.cu], [0.0, camera.fv, camera.cv], [0.0, 0.0, 1.0]])
    P = np.hstack([K, np.zeros((3, 1))])
    roi = _type("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return _type("sensor_msgs/msg/CameraInfo")(
        header=_header(t, frame), height=int(camera.height), width=int(camera.width), distortion_model="plumb_bob",
        d=np.asarray(camera.distortion, dtype=np.float64).copy(), k=K.reshape(-1), r=np.eye(3).reshape(-1),
        p=P.reshape(-1), binning_x=0, binning_y=0, roi=roi)


def point_stamped(t: float, xyz, frame: str = REFERENCE_FRAME):
    x, y, z = (float(v) for v in np.asarray(xyz, dtype=float).reshape(3))
    return _type("geometry_msgs/msg/PointStamped")(header=_header(t, frame),
                                                   point=_type("geometry_msgs/msg/Point")(x=x, y=y, z=z))


def point_cloud(t: float, points: np.ndarray, intensity=None, frame: str = REFERENCE_FRAME):
    """An unorganised PointCloud2 of N points: float32 x, y, z, intensity (0 without)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    i = np.zeros(len(p)) if intensity is None else np.asarray(intensity, dtype=np.float64).reshape(-1)
    if i.shape != (len(p),):
        raise ValueError(f"intensity must have one value per point ({len(p)}), got {i.shape}")
    data = np.column_stack([p, i]).astype("<f4")
    field = _type("sensor_msgs/msg/PointField")
    fields = [field(name=n, offset=4 * k, datatype=field.FLOAT32, count=1) for k, n in enumerate("xyz")]
    fields.append(field(name="intensity", offset=12, datatype=field.FLOAT32, count=1))
    return _type("sensor_msgs/msg/PointCloud2")(header=_header(t, frame), height=1, width=len(p), fields=fields,
                                                 is_bigendian=False, point_step=16, row_step=16 * len(p),
                                                 data=np.frombuffer(data.tobytes(), dtype=np.uint8).copy(),
                                                 is_dense=True)


def uint8(value: int):
    return _type("std_msgs/msg/UInt8")(data=int(value))


def string(text: str):
    return _type("std_msgs/msg/String")(data=str(text))


def cloud_points(msg) -> Dict[str, np.ndarray]:
    """The float32 fields of a PointCloud2 written by `point_cloud`, as {name: (N,) float64}."""
    raw = np.frombuffer(bytes(msg.data), dtype="<f4").reshape(-1, msg.point_step // 4)
    return {f.name: raw[:, f.offset // 4].astype(np.float64) for f in msg.fields}
