"""`McapWriter`: a recorded run as one MCAP file of ROS 2 messages (`rtsceres.files.ros_messages`).

MCAP with ROS 2 encoding: each type's schema is its ``ros2msg`` definition (with the types it
uses, ROS's own text), each message CDR, as ``ros2 bag`` records it; Foxglove, ``ros2 bag play``
(rosbag2's MCAP storage), rosbags and mcap-ros2-support open it. Log and publish times are the
message stamps (the instrument's clock).

Atomic like every output of the package (`rtsceres.common.atomic_files`): the file appears
complete at ``close()`` (or at the ``with`` block's end), or not at all; an error inside the
block leaves the target untouched.

``transforms(t, phi, theta)`` writes the links of the URDF at a pointing on /tf (the fixed tool
mounts once, on /tf_static), as ``robot_state_publisher`` would from /joint_states.
"""

from __future__ import annotations

import contextlib
from typing import Dict, Optional

import numpy as np

from rtsceres.common.atomic_files import atomic_open
from rtsceres.files import ros_messages as ros
from rtsceres.files.link_poses import link_poses
from rtsceres.files.urdf import joint_origins

__all__ = ["McapWriter", "TOPICS"]

#: The default topic of each kind of message, and its type.
TOPICS: Dict[str, tuple] = {
    "joint_states": ("/joint_states", "sensor_msgs/msg/JointState"),
    "tf": ("/tf", "tf2_msgs/msg/TFMessage"),
    "tf_static": ("/tf_static", "tf2_msgs/msg/TFMessage"),
    "image": ("/camera/image", "sensor_msgs/msg/Image"),
    "camera_info": ("/camera/camera_info", "sensor_msgs/msg/CameraInfo"),
    "point": ("/edm/point", "geometry_msgs/msg/PointStamped"),
    "cloud": ("/scan", "sensor_msgs/msg/PointCloud2"),
    "lock": ("/lock_state", "std_msgs/msg/UInt8"),
    "geocom": ("/geocom", "std_msgs/msg/String"),
}


class McapWriter:
    """Writes one MCAP file (module docstring). model: the KinematicModel whose links
    ``transforms`` writes (None: no transforms); camera_frame: the frame of images and
    camera_info (the camera tool's link)."""

    def __init__(self, path, *, overwrite: bool = False, model=None, camera_frame: str = "cam"):
        try:
            from mcap.writer import CompressionType, Writer
        except ImportError:
            raise ImportError("recorded runs in MCAP need mcap and rosbags: pip install 'rtsceres[mcap]'") from None
        store = ros.typestore()
        self._store = store
        self._stack = contextlib.ExitStack()
        self._file = self._stack.enter_context(atomic_open(path, overwrite=overwrite, binary=True, what="MCAP run"))
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="rtsceres")
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self._sequence = 0
        self.path = path
        self.camera_frame = camera_frame
        self._origins = joint_origins(model) if model is not None else None
        self._static_written = False
        self.messages = 0

    def write(self, topic: str, typename: str, message, t: float) -> None:
        """Write one message on `topic` of ROS 2 type `typename` at time t (s)."""
        channel = self._channels.get(topic)
        if channel is None:
            schema = self._schemas.get(typename)
            if schema is None:
                text, _ = self._store.generate_msgdef(typename, ros_version=2)
                schema = self._writer.register_schema(name=typename, encoding="ros2msg",
                                                      data=text.encode())
                self._schemas[typename] = schema
            channel = self._writer.register_channel(topic=topic, message_encoding="cdr", schema_id=schema)
            self._channels[topic] = channel
        ns = ros.nanoseconds(t)
        self._writer.add_message(channel_id=channel, log_time=ns, publish_time=ns, sequence=self._sequence,
                                 data=bytes(self._store.serialize_cdr(message, typename)))
        self._sequence += 1
        self.messages += 1

    def _kind(self, kind: str, message, t: float, topic: Optional[str] = None) -> None:
        default, typename = TOPICS[kind]
        self.write(topic or default, typename, message, t)

    # -- the standard messages -------------------------------------------------------------------

    def joint_state(self, t: float, phi: float, theta: float) -> None:
        self._kind("joint_states", ros.joint_state(t, phi, theta), t)

    def transforms(self, t: float, phi: float, theta: float) -> None:
        """The URDF's links at (phi, theta): reference -> alidade -> telescope on /tf, the tool
        mounts on /tf_static (once)."""
        if self._origins is None:
            raise ValueError("this writer has no model: pass model= to write transforms")
        poses = link_poses(self._origins, phi, theta)
        moving = [(ros.REFERENCE_FRAME, "alidade", poses["alidade"]),
                  ("alidade", "telescope", np.linalg.inv(poses["alidade"]) @ poses["telescope"])]
        self._kind("tf", ros.tf_message(t, moving), t)
        if not self._static_written:
            mounts = [("telescope", joint[:-len("_mount")], T) for joint, T in sorted(self._origins.items())
                      if joint.endswith("_mount")]
            self._kind("tf_static", ros.tf_message(t, mounts), t)
            self._static_written = True

    def pose(self, t: float, phi: float, theta: float) -> None:
        """Joint state and, with a model, the transforms at (phi, theta)."""
        self.joint_state(t, phi, theta)
        if self._origins is not None:
            self.transforms(t, phi, theta)

    def image(self, t: float, pixels: np.ndarray, camera=None) -> None:
        """A camera image, with the camera's camera_info when given."""
        self._kind("image", ros.image(t, pixels, self.camera_frame), t)
        if camera is not None:
            self._kind("camera_info", ros.camera_info(t, camera, self.camera_frame), t)

    def camera_info(self, t: float, camera) -> None:
        self._kind("camera_info", ros.camera_info(t, camera, self.camera_frame), t)

    def point(self, t: float, xyz, topic: Optional[str] = None) -> None:
        self._kind("point", ros.point_stamped(t, xyz), t, topic)

    def cloud(self, t: float, points, intensity=None, topic: Optional[str] = None) -> None:
        self._kind("cloud", ros.point_cloud(t, points, intensity), t, topic)

    def lock_state(self, t: float, state: int) -> None:
        self._kind("lock", ros.uint8(state), t)

    def geocom(self, t: float, line: str) -> None:
        self._kind("geocom", ros.string(line), t)

    # -- life ------------------------------------------------------------------------------------

    def close(self) -> None:
        """Finish the file and move it into place (atomically)."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        writer.finish()
        self._stack.close()

    def abort(self) -> None:
        """Drop the file: the target stays as it was."""
        if self._writer is None:
            return
        self._writer = None
        self._stack.__exit__(RuntimeError, RuntimeError("MCAP writing aborted"), None)

    def __enter__(self) -> "McapWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self._writer = None
            self._stack.__exit__(exc_type, exc, tb)
