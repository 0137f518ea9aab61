"""The package's runs as MCAP (`rtsceres.files.mcap_writer`): a tracking stream, a calibration
recording and a scan.

- ``tracking_to_mcap(stream, path, model=)``: per sample at its time t: /joint_states (the axes,
  noise-free: the URDF's joint values), /tf (with a model), /lock_state, the measured point on
  /edm/point while locked, and the prism's true position on /target/point.
- ``recording_to_mcap(recording, path, model=)``: per control position k (at t = k seconds: a
  recording keeps no times): /joint_states and /tf at the controls, each EDM point on
  /edm/point, the position's camera points as a cloud on /camera/points; the camera's
  camera_info once at t = 0.
- ``scan_to_mcap(scan, path)``: the scan's valid points and intensities as one PointCloud2 on
  /scan.
"""

from __future__ import annotations

import numpy as np

from rtsceres.files.mcap_writer import McapWriter

__all__ = ["tracking_to_mcap", "recording_to_mcap", "scan_to_mcap"]


def tracking_to_mcap(stream, path, *, model=None, overwrite: bool = False) -> str:
    with McapWriter(path, overwrite=overwrite, model=model) as w:
        for k in range(len(stream)):
            t = float(stream.t[k])
            w.pose(t, float(stream.axis_phi[k]), float(stream.axis_theta[k]))
            w.lock_state(t, int(stream.state[k]))
            if stream.locked[k] and np.all(np.isfinite(stream.point[k])):
                w.point(t, stream.point[k])
            w.point(t, stream.target_xyz[k], topic="/target/point")
    return str(path)


def recording_to_mcap(recording, path, *, model=None, overwrite: bool = False) -> str:
    with McapWriter(path, overwrite=overwrite, model=model) as w:
        w.camera_info(0.0, recording.camera)
        for k in range(recording.n_positions):
            t = float(k)
            w.pose(t, float(recording.phi[k]), float(recording.theta[k]))
            for p in recording.edm_points[k]:
                w.point(t, p)
            w.cloud(t, recording.cam_points[k], topic="/camera/points")
    return str(path)


def scan_to_mcap(scan, path, *, t: float = 0.0, overwrite: bool = False) -> str:
    valid = scan.valid
    with McapWriter(path, overwrite=overwrite) as w:
        w.cloud(t, scan.points[valid], scan.intensity[valid])
    return str(path)
