"""KinematicModel bindings: eq. 9-12 against a numpy product chain and the spherical model."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import rtsceres

# Chains of five rigid products with ray lengths up to 10 m: a few ulps of 10.
ROUND_OFF = 1e-13


def numpy_chain(model, tool, phi, theta):
    """Eq. 10 as a plain product of 4x4 matrices built in numpy: the reference."""

    def rz(g):
        c, s = np.cos(g), np.sin(g)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def link(j, q):
        tz = np.eye(4)
        tz[2, 3] = j.d
        tx = np.eye(4)
        tx[0, 3] = j.a
        rx = np.eye(4)
        rx[1:3, 1:3] = [[np.cos(j.alpha), -np.sin(j.alpha)], [np.sin(j.alpha), np.cos(j.alpha)]]
        return tz @ rz(q + j.gamma_offset) @ tx @ rx

    j1, j2 = model.joints
    return model.base @ link(j1, phi) @ link(j2, theta) @ model.tools[tool]


def random_rigid(rng, scale):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = scale * rng.normal(size=3)
    return T


@pytest.fixture
def model():
    rng = np.random.default_rng(1)
    joints = [rtsceres.DHJoint(*(rng.uniform(-1, 1, 4) * [0.01, 3, 0.01, 3])) for _ in range(2)]
    return rtsceres.KinematicModel(
        base=random_rigid(rng, 0.01),
        joints=joints,
        tools={"edm": random_rigid(rng, 0.01), "cam": random_rigid(rng, 0.01)},
        cameras={"cam": rtsceres.CameraIntrinsics(fu=1500.0, fv=1490.0, cu=640.0, cv=480.0, skew=0.3)},
    )


def spherical():
    pi = np.pi
    T = rtsceres.Rz(pi) @ rtsceres.Ry(pi / 2) @ rtsceres.Rx(-pi / 2)
    return rtsceres.KinematicModel(
        base=rtsceres.Rx(pi),
        joints=[rtsceres.DHJoint(gamma_offset=-pi / 2, alpha=pi / 2), rtsceres.DHJoint()],
        tools={"edm": T},
    )


def test_tool_pose_matches_numpy_chain(model):
    rng = np.random.default_rng(2)
    phi, theta = rng.uniform(-7, 7, 100), rng.uniform(-7, 7, 100)
    poses = model.tool_pose("cam", phi, theta)
    assert poses.shape == (100, 4, 4)
    for i in range(100):
        np.testing.assert_allclose(poses[i], numpy_chain(model, "cam", phi[i], theta[i]), atol=ROUND_OFF)


def test_spherical_model_is_eq_91():
    m = spherical()
    phi, theta = np.meshgrid(np.linspace(0, 2 * np.pi, 13), np.linspace(0, np.pi, 7))
    R = m.tool_pose("edm", phi, theta)
    rz = Rotation.from_euler("z", -phi.ravel()[:, None]).as_matrix()
    rx = Rotation.from_euler("x", -theta.ravel()[:, None]).as_matrix()
    expected = rz @ rx
    np.testing.assert_allclose(R[..., :3, :3].reshape(-1, 3, 3), expected, atol=ROUND_OFF)
    p = m.edm_point(phi, theta, 2.0)
    ray = np.stack([np.sin(phi) * np.sin(theta), np.cos(phi) * np.sin(theta), np.cos(theta)], axis=-1)
    np.testing.assert_allclose(p, 2.0 * ray, atol=ROUND_OFF)


def test_broadcasting_shapes(model):
    assert model.edm_point(0.1, 0.2, 1.0).shape == (3,)
    assert model.tool_pose("edm", 0.1, 0.2).shape == (4, 4)
    assert model.edm_point(np.zeros((2, 1)), np.zeros(5), 1.0).shape == (2, 5, 3)
    assert model.backproject(0.1, 0.2, np.arange(4.0), 3.0, [[1.0], [2.0]]).shape == (2, 4, 3)
    assert model.tool_point("edm", [0.1, 0.2], 0.3, [[0, 0, 1.0]]).shape == (2, 3)


def test_broadcasting_reads_any_layout_like_numpy(model):
    """Strided, transposed, integer and broadcast (stride-0) arguments give numpy's broadcast of the
    same values: each element of the result is the call on the broadcast elements one by one."""
    rng = np.random.default_rng(7)
    base = rng.uniform(-3, 3, (6, 8))
    phi = base[::2, ::3]                 # (3, 3), strided
    theta = rng.uniform(0, 3, (4, 3)).T[:, :1]   # (3, 1), transposed and sliced
    d = np.broadcast_to(np.arange(1, 4), (3, 3))  # integers, stride 0 along the first dimension
    got = model.edm_point(phi, theta, d)
    bp, bt, bd = np.broadcast_arrays(phi, theta, d)
    expected = np.array([model.edm_point(float(a), float(b), float(c)) for a, b, c in
                         zip(bp.ravel(), bt.ravel(), bd.ravel())]).reshape(3, 3, 3)
    np.testing.assert_array_equal(got, expected)
    poses = model.tool_pose("edm", phi, theta)
    for idx in np.ndindex(3, 3):
        np.testing.assert_array_equal(poses[idx], model.tool_pose("edm", bp[idx], bt[idx]))
    assert model.tool_pose("edm", np.zeros((0, 2)), 1.0).shape == (0, 2, 4, 4)
    with pytest.raises(ValueError, match="NaN or Inf"):
        model.tool_pose("edm", np.array([0.1, np.nan]), 0.2)
    with pytest.raises(ValueError, match=r"phi, theta cannot be broadcast together: shapes \(2,\), \(3,\)"):
        model.tool_pose("edm", [0.1, 0.2], [0.1, 0.2, 0.3])


@pytest.mark.parametrize("n", [1, 63, 64, 65, 130])
def test_edm_points_match_numpy_chain_on_every_kernel(model, pose_kernel, n):
    """F_EDM (eq. 11) of batches around the 64-pose blocks the points are computed in, on each
    pose-kernel variant, against the numpy product of the chain's 4x4 matrices."""
    rng = np.random.default_rng(n)
    phi, theta, d = rng.uniform(-7, 7, n), rng.uniform(-7, 7, n), rng.uniform(0.0, 10.0, n)
    got = model.edm_point(phi, theta, d)
    assert got.shape == (n, 3)
    for i in range(n):
        expected = numpy_chain(model, "edm", phi[i], theta[i]) @ np.array([0.0, 0.0, d[i], 1.0])
        np.testing.assert_allclose(got[i], expected[:3], atol=ROUND_OFF)


def test_points_agree_with_poses(model):
    rng = np.random.default_rng(3)
    phi, theta, d = rng.uniform(-3, 3, 50), rng.uniform(0, 3, 50), rng.uniform(0.5, 10, 50)
    T = model.tool_pose("edm", phi, theta)
    np.testing.assert_allclose(model.edm_point(phi, theta, d), T[:, :3, 2] * d[:, None] + T[:, :3, 3], atol=ROUND_OFF)
    local = rng.normal(size=(50, 3))
    np.testing.assert_allclose(
        model.tool_point("edm", phi, theta, local), np.einsum("nij,nj->ni", T[:, :3, :3], local) + T[:, :3, 3],
        atol=ROUND_OFF,
    )
    # F_CAM (eq. 96): the ray through pixel (u, v) is K^-1 [u v 1], normalised, of length d.
    u, v = rng.uniform(0, 1280, 50), rng.uniform(0, 960, 50)
    K = model.cameras["cam"].K
    rays = np.linalg.solve(K, np.stack([u, v, np.ones(50)]))
    rays /= np.linalg.norm(rays, axis=0)
    Tc = model.tool_pose("cam", phi, theta)
    expected = np.einsum("nij,jn->ni", Tc[:, :3, :3], rays * d) + Tc[:, :3, 3]
    np.testing.assert_allclose(model.backproject(phi, theta, u, v, d), expected, atol=ROUND_OFF)
    # The camera centre is at ray length 0 whatever the pixel.
    np.testing.assert_allclose(model.backproject(phi, theta, u, v, 0.0), Tc[:, :3, 3], atol=ROUND_OFF)


def test_model_properties_validate():
    m = spherical()
    with pytest.raises(ValueError, match="not rigid"):
        m.base = np.diag([1.0, 1.0, 1.0 + 1e-6, 1.0])
    with pytest.raises(ValueError, match="not rigid"):
        m.set_tool("edm", np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="belong to no tool"):
        m.cameras = {"cam": rtsceres.CameraIntrinsics(fu=1, fv=1, cu=0, cv=0)}
    with pytest.raises(ValueError, match="positive"):
        rtsceres.CameraIntrinsics(fu=-1.0, fv=1.0, cu=0, cv=0)
    with pytest.raises(ValueError, match="at least one joint"):
        rtsceres.KinematicModel(base=np.eye(4), joints=[], tools={})


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda m: m.edm_point(np.nan, 0.1, 1.0), "phi contains NaN"),
        (lambda m: m.edm_point(0.1, 0.2, np.inf), "d contains NaN"),
        (lambda m: m.edm_point([0.1, 0.2], [0.1, 0.2, 0.3], 1.0), "cannot be broadcast"),
        (lambda m: m.edm_point("north", 0.2, 1.0), "phi must be a number"),
        (lambda m: m.tool_pose("laser", 0.1, 0.2), "unknown tool 'laser'; this model has tools: edm"),
        (lambda m: m.backproject(0.1, 0.2, 1.0, 1.0, 1.0, tool="edm"), "no camera intrinsics"),
        (lambda m: m.tool_point("edm", 0.1, 0.2, [1.0, 2.0]), "shape \\(..., 3\\)"),
    ],
)
def test_bad_inputs_raise_value_error(call, message):
    with pytest.raises(ValueError, match=message):
        call(spherical())


def test_library_spherical_model_is_eq_91():
    m = rtsceres.KinematicModel.spherical()
    assert sorted(m.tools) == ["cam", "edm"] and m.cameras["cam"].fu == 2600.0
    phi, theta = np.meshgrid(np.linspace(-3, 9, 9), np.linspace(0, np.pi, 5))
    expected = (Rotation.from_euler("z", -phi.ravel()[:, None]).as_matrix()
                @ Rotation.from_euler("x", -theta.ravel()[:, None]).as_matrix())
    for tool in ("edm", "cam"):
        T = m.tool_pose(tool, phi.ravel(), theta.ravel())
        np.testing.assert_allclose(T[:, :3, :3], expected, atol=ROUND_OFF)
        np.testing.assert_allclose(T[:, :3, 3], 0.0, atol=ROUND_OFF)


def test_tool_pose_into_a_callers_buffer(model):
    phi, theta = np.linspace(0, 6, 7), np.linspace(0, 3, 7)
    out = np.full((7, 4, 4), np.nan)
    result = model.tool_pose("edm", phi, theta, out=out)
    assert result is out or np.shares_memory(result, out)
    np.testing.assert_array_equal(out, model.tool_pose("edm", phi, theta))
    with pytest.raises(ValueError, match="shape \\(7, 4, 4\\)"):
        model.tool_pose("edm", phi, theta, out=np.empty((6, 4, 4)))
    with pytest.raises(ValueError, match="float64"):
        model.tool_pose("edm", phi, theta, out=np.empty((7, 4, 4), dtype=np.float32))
    with pytest.raises(ValueError, match="C-contiguous"):
        model.tool_pose("edm", phi, theta, out=np.empty((4, 4, 7)).transpose(2, 0, 1))


def test_every_pose_kernel_matches_numpy_chain(model, pose_kernel):
    assert rtsceres.pose_kernel() == pose_kernel
    rng = np.random.default_rng(11)
    # 70 000 poses: 9 MB of output, beyond the streaming threshold of a reused buffer.
    n = 70_000
    phi, theta = rng.uniform(-7, 7, n), rng.uniform(-7, 7, n)
    fresh = model.tool_pose("cam", phi, theta)
    # An output that starts 8 bytes past an allocation: the streaming stores peel to alignment.
    out = np.frombuffer(bytearray(8 + 16 * n * 8), offset=8, count=16 * n).reshape(n, 4, 4)
    model.tool_pose("cam", phi, theta, out=out)
    np.testing.assert_array_equal(out, fresh)  # same arithmetic, other stores
    for i in rng.choice(n, 200, replace=False):
        np.testing.assert_allclose(fresh[i], numpy_chain(model, "cam", phi[i], theta[i]), rtol=0, atol=ROUND_OFF)
    np.testing.assert_array_equal(fresh[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (n, 4)))
    assert not np.signbit(fresh[:, 3]).any()


def test_pose_kernels_agree_to_round_off(model):
    rng = np.random.default_rng(12)
    phi, theta = rng.uniform(-7, 7, 5000), rng.uniform(-7, 7, 5000)
    poses = {}
    try:
        for name in rtsceres.available_pose_kernels():
            rtsceres.set_pose_kernel(name)
            poses[name] = model.tool_pose("edm", phi, theta)
    finally:
        rtsceres.set_pose_kernel("auto")
    for name, p in poses.items():
        np.testing.assert_allclose(p, poses["generic"], rtol=0, atol=ROUND_OFF, err_msg=name)


def test_set_pose_kernel_rejects_unknown_names():
    best = rtsceres.pose_kernel()
    with pytest.raises(ValueError, match="pose kernel 'neon9' is unknown.*choose one of: auto, generic"):
        rtsceres.set_pose_kernel("neon9")
    assert rtsceres.pose_kernel() == best == rtsceres.available_pose_kernels()[-1]


def test_flange_pose_is_the_chain_without_tool(model):
    rng = np.random.default_rng(4)
    phi, theta = rng.uniform(-7, 7, 40), rng.uniform(-7, 7, 40)
    F = model.flange_pose(phi, theta)
    assert F.shape == (40, 4, 4) and model.flange_pose(0.1, 0.2).shape == (4, 4)
    for i in range(40):
        expected = numpy_chain(model, "cam", phi[i], theta[i]) @ np.linalg.inv(model.tools["cam"])
        np.testing.assert_allclose(F[i], expected, atol=ROUND_OFF)


# Central differences of points up to 10 m: truncation h^2 |x'''| / 6 ~ 1e-11 m, round-off
# eps |x| / h ~ 1e-9 m.
DIFFERENCE_STEP = 1e-6
DIFFERENCE_TOLERANCE = 1e-8


def test_point_control_jacobian_matches_central_differences(model):
    rng = np.random.default_rng(5)
    phi, theta = rng.uniform(-3, 3, 30), rng.uniform(-3, 3, 30)
    local = rng.normal(size=(30, 3)) * [1.0, 1.0, 3.0]
    h = DIFFERENCE_STEP
    for tool in ("edm", "cam"):
        G = model.point_control_jacobian(tool, phi, theta, local)
        assert G.shape == (30, 3, 2)
        d_phi = (model.tool_point(tool, phi + h, theta, local) - model.tool_point(tool, phi - h, theta, local)) / (2 * h)
        d_theta = (model.tool_point(tool, phi, theta + h, local) - model.tool_point(tool, phi, theta - h, local)) / (2 * h)
        np.testing.assert_allclose(G[..., 0], d_phi, rtol=0, atol=DIFFERENCE_TOLERANCE)
        np.testing.assert_allclose(G[..., 1], d_theta, rtol=0, atol=DIFFERENCE_TOLERANCE)
    assert model.point_control_jacobian("edm", 0.1, [0.2, 0.3], [0.0, 0.0, 1.0]).shape == (2, 3, 2)


def test_point_control_jacobian_of_the_spherical_model_is_analytic():
    # x = d (sin phi sin theta, cos phi sin theta, cos theta) (eq. 91).
    m = spherical()
    phi, theta, d = 0.7, 1.2, 2.5
    G = m.point_control_jacobian("edm", phi, theta, [0.0, 0.0, d])
    expected = d * np.array([[np.cos(phi) * np.sin(theta), np.sin(phi) * np.cos(theta)],
                             [-np.sin(phi) * np.sin(theta), np.cos(phi) * np.cos(theta)],
                             [0.0, -np.sin(theta)]])
    np.testing.assert_allclose(G, expected, atol=ROUND_OFF)
