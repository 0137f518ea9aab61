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
