"""The poses of the instrument's links at a pointing (for views and recorded transforms), cut as in the URDF
(`rtsceres.files.urdf`): reference --phi--> alidade --theta--> telescope --mount--> each tool.

``link_poses(origins, phi, theta)`` gives every link's 4x4 pose in the reference frame:
alidade = O_phi Rz(phi), telescope = alidade O_theta Rz(theta), tool = telescope O_<tool>_mount;
the pose of link ``edm`` equals ``model.tool_pose("edm", phi, theta)`` (the URDF's own check).
"""

from __future__ import annotations

import math
from typing import Dict

import numpy as np

__all__ = ["link_poses", "rz", "wxyz"]


def rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def link_poses(origins: Dict[str, np.ndarray], phi: float, theta: float, root: str = "reference") -> Dict[str, np.ndarray]:
    """{link: 4x4 pose in the reference frame} at the controls (phi, theta)."""
    alidade = origins["phi"] @ rz(phi)
    telescope = alidade @ origins["theta"] @ rz(theta)
    poses = {root: np.eye(4), "alidade": alidade, "telescope": telescope}
    for joint, T in origins.items():
        if joint.endswith("_mount"):
            poses[joint[:-len("_mount")]] = telescope @ T
    return poses


def wxyz(R: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method, w >= 0)."""
    R = np.asarray(R, dtype=float)[:3, :3]
    trace = np.trace(R)
    candidates = (trace, R[0, 0], R[1, 1], R[2, 2])
    k = int(np.argmax(candidates))
    if k == 0:
        w = 0.5 * math.sqrt(max(1.0 + trace, 0.0))
        q = np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])
    else:
        i, j, m = k - 1, k % 3, (k + 1) % 3
        r = 0.5 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[m, m], 0.0))
        q = np.empty(4)
        q[1 + i] = r
        q[0] = (R[m, j] - R[j, m]) / (4 * r)
        q[1 + j] = (R[j, i] + R[i, j]) / (4 * r)
        q[1 + m] = (R[m, i] + R[i, m]) / (4 * r)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q
