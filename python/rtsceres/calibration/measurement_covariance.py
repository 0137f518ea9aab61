"""Covariances of measured points under an instrument's noise, for generalised least squares.

An instrument's errors do not hit the points of a control position independently and
isotropically, which is what ordinary least squares (and its standard deviations) assumes:

* pointing: one encoder error pair (dphi, dtheta), std ``NoiseModel.angle`` each, per API call
  at a position, shared by every point of that call. `rtsceres.record` measures a recording row's
  EDM points in one call and its camera points in another, so each (row, tool) group of points
  shares one pair and the groups are independent (also two rows at the same controls, e.g. where
  the two sweeps cross, which the refinement treats as one position);
* EDM: the distance error a + b ppm acts along the ray;
* camera: the pixel error (``NoiseModel.pixel`` on u and on v) acts across the view ray;
* coordinate noise and rounding to ``quantum`` (a uniform error, variance q^2 / 12; the camera's
  points with ``camera_quantum``, 0 where a driver computes them in full precision) are
  isotropic per point. Gross errors and angle rounding are not modelled (use a robust loss for
  the former; the latter applies to ``measure`` only).

To first order in the errors (arcseconds and millimetres against metres of lever arm) the
stacked points x = (x_1, ..., x_k) of a position have the covariance

    Sigma = sum_groups G_g diag(s_a^2, s_a^2) G_g^T + blockdiag_j(R_j S_j R_j^T + s_iso^2 I),

G_g = [dx/dphi, dx/dtheta] of the group's points, R_j the tool rotation of point j and S_j its
tool-frame covariance. With the DH chain of eq. 10 a control rotates everything after its joint
about that joint's axis (unit z_i through o_i), so dx/dq_i = z_i x (x - o_i): joint 1's axis is
the z axis of M_B Tz(d_1), joint 2's that of M_B Tz(d_1) Rz(phi + o_1) Tx(a_1) Rx(alpha_1) Tz(d_2)
(Rz(theta + o_2) leaves it in place). The EDM point (0, 0, d) moves along its unit ray u by the
distance error: S = s_d(d)^2 u u^T. The camera point l = c r(u, v), r = w / |w|,
w = K^-1 [u, v, 1] (eq. 96), moves by dl/du = c (I - r r^T) K^-1 e_1 / |w| (and e_2 for v) per
pixel, with |w| = 1 / r_z (w has z = 1), K^-1 e_1 = (1/f_u, 0, 0) and
K^-1 e_2 = (-s / (f_u f_v), 1 / f_v, 0).

These noise sources leave some directions of a position's points without any noise (two EDM
points on one ray move perpendicular to it only through the two pointing errors), so every point
gets at least an isotropic std of SINGULARITY_FLOOR times the largest std of the recording's
points: Sigma is then positive definite, and weights those directions 1 / SINGULARITY_FLOOR as
much as the noisy ones instead of infinitely.
"""

from __future__ import annotations

from typing import Dict, List, Sequence

import numpy as np

from rtsceres import _core
from rtsceres.calibration.observations import Observations
from rtsceres.common.noise import NoiseModel

__all__ = ["position_covariances", "tool_frame_covariances", "position_covariance_components", "PositionComponents",
           "NOISE_GROUPS", "SINGULARITY_FLOOR", "point_noise"]

#: Smallest isotropic std of a point, relative to the largest std of any point of the
#: recording. Small enough that GLS keeps nearly all of what the noise-free directions tell
#: (1e-3 of the noise), large enough that Sigma's condition number (1e6 in variance) keeps its
#: Cholesky factor exact to ~1e-10 relative.
SINGULARITY_FLOOR = 1e-3


def tool_frame_covariances(model, tool: str, local: np.ndarray, noise: NoiseModel) -> np.ndarray:
    """S_j (n, 3, 3) of the tool-frame points `local` (n, 3): EDM distance or camera pixel noise."""
    S = np.zeros((local.shape[0], 3, 3))
    norm = np.linalg.norm(local, axis=1)
    if tool in model.cameras:
        if noise.pixel == 0.0:
            return S
        cam = model.cameras[tool]
        r = local / norm[:, None]
        across = np.eye(3) - r[:, :, None] * r[:, None, :]
        scale = norm * r[:, 2]  # c / |w| = c r_z
        for e in (np.array([1.0 / cam.fu, 0.0, 0.0]), np.array([-cam.skew / (cam.fu * cam.fv), 1.0 / cam.fv, 0.0])):
            a = scale[:, None] * (across @ e)
            S += noise.pixel ** 2 * a[:, :, None] * a[:, None, :]
        return S
    if noise.distance == 0.0 and noise.distance_ppm == 0.0:
        return S
    if np.any(norm == 0.0):
        raise ValueError(f"an EDM point of tool {tool!r} is at the tool origin; its ray direction is undefined")
    u = local / norm[:, None]
    std = noise.distance + 1e-6 * noise.distance_ppm * norm
    return (std ** 2)[:, None, None] * u[:, :, None] * u[:, None, :]


def _pointing_and_point_covariance(model, tools, phi, theta, local, nm):
    """(dx/d(phi, theta) (n, 3, 2), R_j S_j R_j^T (n, 3, 3)) of every point: the control Jacobian
    the pointing errors act through, and the EDM / pixel covariance turned into the reference frame."""
    n = phi.shape[0]
    pointing = np.zeros((n, 3, 2))
    point_cov = np.zeros((n, 3, 3))
    for tool in sorted(set(tools)):
        idx = np.flatnonzero(np.array([t == tool for t in tools]))
        if tool not in model.tools:
            raise ValueError(f"observations use tool {tool!r}, which the model lacks; it has {sorted(model.tools)}")
        pointing[idx] = model.point_control_jacobian(tool, phi[idx], theta[idx], local[idx])
        S = tool_frame_covariances(model, tool, local[idx], nm)
        R = model.tool_pose(tool, phi[idx], theta[idx])[:, :3, :3]
        point_cov[idx] = R @ S @ np.swapaxes(R, 1, 2)
    return pointing, point_cov


def _isotropic_variance(model, tools, nm) -> np.ndarray:
    """(n,) variance (m^2) of each point's isotropic noise: coordinate noise plus the rounding of its
    tool's coordinates, q^2 / 12 (NoiseModel.tool_quantum)."""
    q = {tool: nm.tool_quantum(tool in model.cameras) for tool in set(tools)}
    return nm.coordinate ** 2 + np.array([q[t] for t in tools], dtype=float) ** 2 / 12.0


def _floored_isotropic(model, tools, nm, pointing, point_cov) -> np.ndarray:
    """(n,) isotropic variance of each point (`_isotropic_variance`), raised to the floor: at least
    SINGULARITY_FLOOR^2 of the largest point variance of the recording, per coordinate."""
    isotropic = _isotropic_variance(model, tools, nm)
    largest = max(np.trace(point_cov, axis1=1, axis2=2).max(), nm.angle ** 2 * np.sum(pointing ** 2, axis=(1, 2)).max(),
                  3 * isotropic.max())
    if largest == 0.0:
        raise ValueError("the noise model has no noise that reaches the points (angle, distance, pixel, coordinate "
                         "and quantum are all 0)")
    return np.maximum(isotropic, (SINGULARITY_FLOOR ** 2) * largest / 3.0)


def _inputs(observations, noise):
    """(noise model, phi, theta, tools, local, rows) of `observations`, checked: what both
    covariance builders read."""
    nm = NoiseModel.coerce(noise)
    if nm is None:
        raise ValueError("noise is None: there is no covariance to build; pass the instrument's NoiseModel")
    if not isinstance(observations, Observations):
        raise TypeError("observations must be rtsceres.calibration.optimization.Observations, "
                        f"got {type(observations).__name__}")
    phi = np.asarray(observations.phi, dtype=float)
    if phi.shape[0] == 0:
        raise ValueError("observations are empty; there are no points to build covariances for")
    return (nm, phi, np.asarray(observations.theta, dtype=float), list(observations.tool),
            np.asarray(observations.local, dtype=float), np.asarray(observations.row, dtype=np.int64))


def position_covariances(model, observations: Mapping[str, object], noise) -> List[np.ndarray]:
    """One (3k, 3k) covariance (m^2) per control position of `observations` (the dict of
    `rtsceres.calibration.optimization.observations_from_recording`), in the order `optimize_points` expects
    for ``position_covariances``: positions by first appearance among the points of positive
    weight, each with its k such points in order. `noise`: a NoiseModel, GaussianNoise or
    "survey"; `model` (2 joints, e.g. the start of the refinement) supplies the geometry."""
    nm, phi, theta, tools, local, rows = _inputs(observations, noise)
    weights = np.asarray(observations.weights, dtype=float)
    n = phi.shape[0]

    pointing, point_cov = _pointing_and_point_covariance(model, tools, phi, theta, local, nm)
    point_cov += _floored_isotropic(model, tools, nm, pointing, point_cov)[:, None, None] * np.eye(3)

    # The positions in the order optimize_points forms them (the C++ core owns that order).
    members_of = [list(members) for members in _core.group_positions(phi, theta, weights)]
    # Positions of the same layout (which of their points share a pointing) are assembled together.
    layouts: Dict[tuple, List[int]] = {}
    for p, members in enumerate(members_of):
        labels: Dict[tuple, int] = {}
        layout = tuple(labels.setdefault((rows[i], tools[i]), len(labels)) for i in members)
        layouts.setdefault(layout, []).append(p)
    covariances: List[np.ndarray] = [None] * len(members_of)  # type: ignore[list-item]
    for layout, which in layouts.items():
        idx = np.array([members_of[p] for p in which])  # (P, k)
        k = idx.shape[1]
        C = np.zeros((len(which), k, 3, k, 3))
        C[:, np.arange(k), :, np.arange(k), :] = np.swapaxes(point_cov[idx], 0, 1)  # the diagonal blocks
        G = pointing[idx]  # (P, k, 3, 2)
        label = np.array(layout)
        # One pointing error pair per group: sigma_a^2 G_a G_b^T between points a, b of a group.
        same = (label[:, None] == label[None, :]).astype(float)  # (k, k)
        C += nm.angle ** 2 * np.einsum("ab,paic,pbjc->paibj", same, G, G)
        C = C.reshape(len(which), 3 * k, 3 * k)
        C = 0.5 * (C + np.swapaxes(C, 1, 2))
        for p, Cp in zip(which, C):
            covariances[p] = Cp
    return covariances


#: The noise groups of `position_covariance_components`, the order they are reported in: the
#: pointing (encoder) errors of the control readings, the EDM distance error, the camera's pixel
#: error, the isotropic point noise (coordinate noise and output rounding, q^2 / 12) and the
#: numerical floor (SINGULARITY_FLOOR), which is not noise of the instrument.
NOISE_GROUPS = ("angle", "edm", "pixel", "coordinate", "floor")


class PositionComponents:
    """The covariance of one control position's stacked points (3k) by noise group:
    Sigma = sum_g F_g F_g^T + diag(v_coordinate + v_floor), with `factors` {"angle", "edm", "pixel":
    F_g (3k, c_g)} and `isotropic` {"coordinate", "floor": variance v (3k,) of each coordinate,
    m^2; the three of a point are equal}."""

    __slots__ = ("factors", "isotropic")

    def __init__(self, factors: Dict[str, np.ndarray], isotropic: Dict[str, float]):
        self.factors = factors
        self.isotropic = isotropic

    @property
    def size(self) -> int:
        return next(iter(self.factors.values())).shape[0]

    def matrix(self, groups: Sequence[str] = NOISE_GROUPS) -> np.ndarray:
        """Sum of the components of `groups` (all: the position's covariance)."""
        C = np.zeros((self.size, self.size))
        for g in groups:
            if g in self.factors:
                F = self.factors[g]
                C += F @ F.T
            else:
                C += np.diag(self.isotropic[g])
        return C


def position_covariance_components(model, observations: Observations, noise) -> List[PositionComponents]:
    """The covariances of `position_covariances`, position by position (same order), split by noise
    group (NOISE_GROUPS) as factors: for the statistics of a fit (redundancy and variance component
    of each group, `rtsceres.calibration.statistics`). Their sum is `position_covariances` to
    round-off."""
    nm, phi, theta, tools, local, rows = _inputs(observations, noise)
    n = phi.shape[0]
    pointing = np.zeros((n, 3, 2))
    edm = np.zeros((n, 3))  # s_d(d) R u: the EDM error's displacement per unit error
    pixel = np.zeros((n, 3, 2))  # s_px R dl/du, s_px R dl/dv
    is_camera = np.zeros(n, dtype=bool)
    for tool in sorted(set(tools)):
        idx = np.flatnonzero(np.array([t == tool for t in tools]))
        if tool not in model.tools:
            raise ValueError(f"observations use tool {tool!r}, which the model lacks; it has {sorted(model.tools)}")
        pointing[idx] = model.point_control_jacobian(tool, phi[idx], theta[idx], local[idx])
        R = model.tool_pose(tool, phi[idx], theta[idx])[:, :3, :3]
        norm = np.linalg.norm(local[idx], axis=1)
        if tool in model.cameras:
            is_camera[idx] = True
            cam = model.cameras[tool]
            r = local[idx] / norm[:, None]
            across = np.eye(3) - r[:, :, None] * r[:, None, :]
            scale = norm * r[:, 2]
            for c, e in enumerate((np.array([1.0 / cam.fu, 0.0, 0.0]),
                                   np.array([-cam.skew / (cam.fu * cam.fv), 1.0 / cam.fv, 0.0]))):
                a = nm.pixel * scale[:, None] * (across @ e)
                pixel[idx, :, c] = np.einsum("pij,pj->pi", R, a)
        elif nm.distance != 0.0 or nm.distance_ppm != 0.0:
            if np.any(norm == 0.0):
                raise ValueError(f"an EDM point of tool {tool!r} is at the tool origin; its ray direction is undefined")
            std = nm.distance + 1e-6 * nm.distance_ppm * norm
            edm[idx] = std[:, None] * np.einsum("pij,pj->pi", R, local[idx] / norm[:, None])
    isotropic = _isotropic_variance(model, tools, nm)
    point_trace = np.sum(edm ** 2, axis=1) + np.sum(pixel ** 2, axis=(1, 2))
    largest = max(point_trace.max(), nm.angle ** 2 * np.sum(pointing ** 2, axis=(1, 2)).max(), 3 * isotropic.max())
    if largest == 0.0:
        raise ValueError("the noise model has no noise that reaches the points (angle, distance, pixel, coordinate "
                         "and quantum are all 0)")
    floor = np.maximum(0.0, (SINGULARITY_FLOOR ** 2) * largest / 3.0 - isotropic)

    members_of = [list(members) for members in _core.group_positions(phi, theta, observations.weights)]
    out: List[PositionComponents] = []
    for members in members_of:
        k = len(members)
        labels: Dict[tuple, int] = {}
        label = [labels.setdefault((rows[i], tools[i]), len(labels)) for i in members]
        F_angle = np.zeros((3 * k, 2 * len(labels)))
        F_edm = np.zeros((3 * k, k))
        F_pixel = np.zeros((3 * k, 2 * k))
        for a, i in enumerate(members):
            F_angle[3 * a:3 * a + 3, 2 * label[a]:2 * label[a] + 2] = nm.angle * pointing[i]
            F_edm[3 * a:3 * a + 3, a] = edm[i]
            F_pixel[3 * a:3 * a + 3, 2 * a:2 * a + 2] = pixel[i]
        keep_edm = np.any(F_edm != 0.0, axis=0)
        keep_pixel = np.any(F_pixel != 0.0, axis=0)
        out.append(PositionComponents({"angle": F_angle, "edm": F_edm[:, keep_edm], "pixel": F_pixel[:, keep_pixel]},
                                      {"coordinate": np.repeat(isotropic[members], 3),
                                       "floor": np.repeat(floor[members], 3)}))
    return out


def point_noise(model, observations: Observations, noise):
    """(G (n, 3, 2), B (n, 3, 3)): per point, the pointing factor sigma_a dx/d(phi, theta), shared
    by the points of its recording row and tool, and the point's own covariance (EDM or pixel
    noise, isotropic noise, SINGULARITY_FLOOR): Sigma_p = blockdiag(B_i) + sum_g G_g G_g^T, the
    covariances of `position_covariances` in factored form."""
    nm = NoiseModel.coerce(noise)
    if nm is None:
        raise ValueError("noise is None: there is no covariance to build; pass the instrument's NoiseModel")
    phi = np.asarray(observations.phi, dtype=float)
    theta = np.asarray(observations.theta, dtype=float)
    tools: Sequence[str] = list(observations.tool)
    local = np.asarray(observations.local, dtype=float)
    n = phi.shape[0]
    pointing, point_cov = _pointing_and_point_covariance(model, tools, phi, theta, local, nm)
    isotropic = _floored_isotropic(model, tools, nm, pointing, point_cov)
    return nm.angle * pointing, point_cov + isotropic[:, None, None] * np.eye(3)
