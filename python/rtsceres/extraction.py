"""Geometric extraction of a KinematicModel from a protocol Recording (paper Sec. 3.1).

The geometry lives in C++ (``rtsceres._core.extract_protocol``); this module only selects the
two joint sweeps of a :class:`~rtsceres.recording.Recording` and hands them over.
"""

from __future__ import annotations

import numpy as np

from rtsceres import _core


def _sweep(recording, joint: int):
    # The protocol's sweeps are face I; face-II positions of a two-face recording serve the
    # refinement, not the geometric construction.
    mask = (np.asarray(recording.sweep) == joint) & (np.asarray(getattr(recording, "face", 1)) == 1)
    if not mask.any():
        raise ValueError(
            f"the recording has no joint-{joint} sweep (no positions with sweep == {joint}); "
            "record it with rtsceres.record(driver)"
        )
    controls = np.stack([np.asarray(recording.phi)[mask], np.asarray(recording.theta)[mask]], axis=-1)
    return controls, np.asarray(recording.edm_points)[mask], np.asarray(recording.cam_points)[mask]


def extract_features(recording, *, camera_axes: str = "exact", edm_tool: str = "edm", cam_tool: str = "cam"):
    """The whole geometric workflow of Sec. 3.1 with its intermediate features.

    Circle features of both joint sweeps (eq. 13-32) from the EDM points at the first distance,
    the line constellation of the axes (eq. 33-42), DH frames (eq. 43-50, with eq. 49's a_i
    measured along x_{i+1}), the base by Kabsch (eq. 51-61), and the camera and EDM tool frames
    (eq. 62-82) fitted over all positions of both sweeps.

    ``camera_axes="exact"`` (default) uses the reported intrinsics so that the camera frame is
    exact to round-off; ``"paper"`` reproduces eq. 68-72, whose fixed ray length tilts the
    camera axes by atan(1/f)/2 ~ 1/(2f) rad.

    Returns an ``ExtractionResult`` with ``model``, ``circle1``, ``circle2``, ``constellation``.
    """
    c1, e1, k1 = _sweep(recording, 1)
    c2, e2, k2 = _sweep(recording, 2)
    return _core.extract_protocol(
        joint1_controls=c1, joint1_edm=e1, joint1_cam=k1,
        joint2_controls=c2, joint2_edm=e2, joint2_cam=k2,
        edm_distances=list(np.asarray(recording.edm_distances, dtype=float)),
        pixels=np.asarray(recording.pixels, dtype=float).reshape(-1, 2),
        cam_distance=float(recording.cam_distance), camera=recording.camera,
        camera_axes=camera_axes, edm_tool=edm_tool, cam_tool=cam_tool,
    )


def extract(recording, *, camera_axes: str = "exact", edm_tool: str = "edm", cam_tool: str = "cam"):
    """The KinematicModel extracted from a protocol recording; see :func:`extract_features`."""
    return extract_features(recording, camera_axes=camera_axes, edm_tool=edm_tool, cam_tool=cam_tool).model
