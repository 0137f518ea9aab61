"""Bindings of the elementary transforms and Euler angles against scipy's Rotation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import rtsceres
from conftest import ROUND_OFF

angles = st.floats(-np.pi, np.pi, allow_nan=False)


@given(alpha=angles, beta=st.floats(-np.pi / 2, np.pi / 2), gamma=angles)
@settings(derandomize=True, max_examples=300)
def test_euler_matrix_matches_scipy(alpha, beta, gamma):
    # Eq. 83: R = Rz(gamma) Ry(beta) Rx(alpha) is scipy's intrinsic "ZYX" with (gamma, beta, alpha).
    expected = Rotation.from_euler("ZYX", [gamma, beta, alpha]).as_matrix()
    np.testing.assert_allclose(rtsceres.euler_zyx_to_rotation(alpha, beta, gamma), expected, atol=ROUND_OFF)


@given(st.integers(0, 2**32 - 1))
@settings(derandomize=True, max_examples=300)
def test_euler_angles_match_scipy_away_from_gimbal_lock(seed):
    R = Rotation.random(random_state=seed)
    gamma, beta, alpha = R.as_euler("ZYX")
    if abs(abs(beta) - np.pi / 2) < 1e-3:
        return
    np.testing.assert_allclose(rtsceres.rotation_to_euler_zyx(R.as_matrix()), [alpha, beta, gamma], atol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("offset", [0.0, 1e-14, 1e-10, 1e-6, 6.2e-3])
def test_euler_round_trip_at_gimbal_lock(sign, offset):
    # The paper's tool rotations: beta = 1.5646, within 6.2e-3 of pi/2 (Table 2).
    R = Rotation.from_euler("ZYX", [3.2103, sign * (np.pi / 2 - offset), -1.5020]).as_matrix()
    alpha, beta, gamma = rtsceres.rotation_to_euler_zyx(R)
    np.testing.assert_allclose(rtsceres.euler_zyx_to_rotation(alpha, beta, gamma), R, atol=ROUND_OFF)


def test_elementary_transforms_match_scipy():
    a = 0.83
    for axis, fn in (("x", rtsceres.Rx), ("y", rtsceres.Ry), ("z", rtsceres.Rz)):
        T = fn(a)
        np.testing.assert_allclose(T[:3, :3], Rotation.from_euler(axis, a).as_matrix(), atol=ROUND_OFF)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(rtsceres.Tx(2.0)[:3, 3], [2, 0, 0])
    np.testing.assert_array_equal(rtsceres.Ty(2.0)[:3, 3], [0, 2, 0])
    np.testing.assert_array_equal(rtsceres.Tz(2.0)[:3, 3], [0, 0, 2])


def test_dh_link_is_the_product_of_eq_3_to_7():
    d, g, a, al = 0.1, -0.7, 0.02, 1.3
    expected = rtsceres.Tz(d) @ rtsceres.Rz(g) @ rtsceres.Tx(a) @ rtsceres.Rx(al)
    np.testing.assert_allclose(rtsceres.dh_link(d=d, gamma=g, a=a, alpha=al), expected, atol=ROUND_OFF)


def test_rigid_inverse_and_euler_pose_round_trip():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYX", [0.3, -0.2, 1.1]).as_matrix()
    T[:3, 3] = [0.1, -2.0, 3.0]
    np.testing.assert_allclose(rtsceres.rigid_inverse(T), np.linalg.inv(T), atol=1e-14)
    pose = rtsceres.matrix_to_euler_pose(T)
    np.testing.assert_allclose(pose, [1.1, -0.2, 0.3, 0.1, -2.0, 3.0], atol=1e-14)
    np.testing.assert_allclose(rtsceres.euler_pose_to_matrix(pose), T, atol=ROUND_OFF)


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.eye(3), "shape \\(4, 4\\)"),
        (np.diag([1.0, 1.0, 2.0, 1.0]), "not rigid"),
        (np.diag([-1.0, 1.0, 1.0, 1.0]), "not rigid"),
        (np.full((4, 4), np.nan), "NaN or Inf"),
        ("eye", "number"),
    ],
)
def test_bad_transforms_raise_value_error(bad, message):
    with pytest.raises(ValueError, match=message):
        rtsceres.rigid_inverse(bad)
    with pytest.raises(ValueError, match=message):
        rtsceres.matrix_to_euler_pose(bad)


def test_bad_euler_inputs():
    with pytest.raises(ValueError, match="shape \\(6,\\)"):
        rtsceres.euler_pose_to_matrix([1, 2, 3])
    with pytest.raises(ValueError, match="NaN"):
        rtsceres.euler_pose_to_matrix([np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="not rigid"):
        rtsceres.rotation_to_euler_zyx(2 * np.eye(3))


# ---- SO(3) rotation vectors (so3_exp / so3_log) -------------------------------------------------

# The angles where a naive Log loses the axis: sin t ~ 0 near the identity and near a half turn.
CRITICAL_ANGLES = [0.0, 1e-300, 1e-12, 1e-6, 1e-3, 0.5, np.pi / 2, 3.0, np.pi - 1e-6, np.pi - 1e-12, np.pi]


def closed_form_rotation(n, t):
    """Rodrigues written out: R = cos t I + sin t [n]x + (1 - cos t) n n^T, n a unit axis."""
    K = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    return np.cos(t) * np.eye(3) + np.sin(t) * K + (1.0 - np.cos(t)) * np.outer(n, n)


def random_axes(count, seed):
    v = np.random.default_rng(seed).normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@given(st.integers(0, 2**32 - 1))
@settings(derandomize=True, max_examples=200)
def test_so3_exp_and_log_match_scipy(seed):
    R = Rotation.random(random_state=seed)
    np.testing.assert_allclose(rtsceres.so3_exp(R.as_rotvec()), R.as_matrix(), atol=ROUND_OFF)
    np.testing.assert_allclose(rtsceres.so3_log(R.as_matrix()), R.as_rotvec(), atol=ROUND_OFF)


@pytest.mark.parametrize("t", CRITICAL_ANGLES)
def test_so3_exp_and_log_are_exact_near_the_identity_and_the_half_turn(t):
    for n in random_axes(20, seed=5):
        R = closed_form_rotation(n, t)
        np.testing.assert_allclose(rtsceres.so3_exp(t * n), R, atol=ROUND_OFF)
        w = rtsceres.so3_log(R)
        if t == np.pi:  # w and -w are the same half turn
            w = w if w @ n >= 0 else -w
        np.testing.assert_allclose(w, t * n, atol=ROUND_OFF)


def test_so3_log_of_elementary_rotations():
    for t in CRITICAL_ANGLES[:-1]:
        np.testing.assert_allclose(rtsceres.so3_log(rtsceres.Rx(t)[:3, :3]), [t, 0, 0], atol=ROUND_OFF)
        np.testing.assert_allclose(rtsceres.so3_log(rtsceres.Ry(-t)[:3, :3]), [0, -t, 0], atol=ROUND_OFF)
        np.testing.assert_allclose(rtsceres.so3_log(rtsceres.Rz(t)[:3, :3]), [0, 0, t], atol=ROUND_OFF)


def test_so3_batches_and_rejects_non_rotations():
    w = np.random.default_rng(6).normal(size=(4, 5, 3))
    R = rtsceres.so3_exp(w)
    assert R.shape == (4, 5, 3, 3) and rtsceres.so3_exp([0.1, 0.2, 0.3]).shape == (3, 3)
    np.testing.assert_allclose(R[2, 3], Rotation.from_rotvec(w[2, 3]).as_matrix(), atol=ROUND_OFF)
    assert rtsceres.so3_log(R).shape == (4, 5, 3)
    with pytest.raises(ValueError, match="not a proper rotation"):
        rtsceres.so3_log(2.0 * np.eye(3))
    with pytest.raises(ValueError, match="not a proper rotation"):
        rtsceres.so3_log(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="shape"):
        rtsceres.so3_exp(np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        rtsceres.so3_exp([np.nan, 0.0, 0.0])


# ---- the EDM frame's roll (eq. 79) -------------------------------------------------------------


def test_edm_x_axis_is_the_camera_x_projected_normal_to_the_ray():
    rng = np.random.default_rng(7)
    z = random_axes(50, seed=8)
    xc = rng.normal(size=(50, 3))
    x = rtsceres.edm_x_axis(xc, z)
    # Independent: remove the ray component by least squares, x = xc - z (z^+ xc).
    expected = np.array([c - np.linalg.lstsq(r[:, None], c, rcond=None)[0][0] * r for c, r in zip(xc, z)])
    np.testing.assert_allclose(x, expected / np.linalg.norm(expected, axis=1, keepdims=True), atol=ROUND_OFF)
    assert rtsceres.edm_x_axis(xc[0], z).shape == (50, 3)
    with pytest.raises(ValueError, match="parallel to the EDM ray"):
        rtsceres.edm_x_axis(z[0] * 2.0, z[0])


def test_edm_frame_from_camera_keeps_origin_and_ray_and_takes_the_cameras_roll():
    rng = np.random.default_rng(9)
    edm = np.eye(4)
    edm[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    edm[:3, 3] = [0.01, -0.02, 0.03]
    cam = np.eye(4)
    # A camera whose x axis is the EDM's y turned 0.3 rad towards the ray: the frame takes its x
    # as the EDM y axis, the EDM x as -y.
    cam[:3, :3] = edm[:3, :3] @ Rotation.from_euler("x", -0.3).as_matrix() @ Rotation.from_euler("z", np.pi / 2).as_matrix()
    out = rtsceres.edm_frame_from_camera(edm, cam)
    assert rtsceres.is_rigid(out)
    np.testing.assert_allclose(out[:3, 2:], edm[:3, 2:], atol=ROUND_OFF)
    np.testing.assert_allclose(out[:3, 0], edm[:3, 1], atol=ROUND_OFF)
    np.testing.assert_allclose(out[:3, 1], -edm[:3, 0], atol=ROUND_OFF)
