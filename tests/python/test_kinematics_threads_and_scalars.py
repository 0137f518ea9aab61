"""KinematicModel.tool_pose split over threads and the one-pose / one-point fast paths of the
binding: the same bits as one thread and as the batched call, against the numpy product chain,
and the same checks and messages as the general path."""

import threading

import numpy as np
import pytest

import rtsceres
from test_kinematic_model import ROUND_OFF, numpy_chain, random_rigid

# A batch is split only from 2 x 32,768 poses (kinematic_model.cpp, kMinPosesPerThread): this one
# splits in two or three ranges that end inside a kernel block of 64 poses.
N_SPLIT = 3 * 32_768 + 37


@pytest.fixture
def model():
    rng = np.random.default_rng(21)
    joints = [rtsceres.DHJoint(*(rng.uniform(-1, 1, 4) * [0.01, 3, 0.01, 3])) for _ in range(2)]
    return rtsceres.KinematicModel(base=random_rigid(rng, 0.01), joints=joints,
                                   tools={"edm": random_rigid(rng, 0.01), "cam": random_rigid(rng, 0.01)})


def test_poses_are_the_same_bits_whatever_the_thread_count(model, pose_kernel):
    rng = np.random.default_rng(22)
    phi, theta = rng.uniform(-7, 7, N_SPLIT), rng.uniform(-7, 7, N_SPLIT)
    one = model.tool_pose("cam", phi, theta, threads=1)
    for threads in (2, 3, 0, -1):
        np.testing.assert_array_equal(model.tool_pose("cam", phi, theta, threads=threads), one, err_msg=str(threads))
        out = np.full((N_SPLIT, 4, 4), np.nan)  # 12 MB: streamed, as a reused buffer is
        model.tool_pose("cam", phi, theta, out=out, threads=threads)
        np.testing.assert_array_equal(out, one, err_msg=str(threads))
    # and the scalar reference, around every range boundary and at random
    checks = np.r_[0, N_SPLIT - 1, np.arange(32_700, 32_800), np.arange(49_130, 49_190),
                   np.arange(65_500, 65_600), rng.choice(N_SPLIT, 100, replace=False)]
    for i in checks:
        np.testing.assert_allclose(one[i], numpy_chain(model, "cam", phi[i], theta[i]), rtol=0, atol=ROUND_OFF)


def test_threads_read_broadcast_and_strided_angles(model):
    rng = np.random.default_rng(23)
    strided = rng.uniform(-7, 7, 2 * N_SPLIT)[::2]  # copied before the split
    expected = model.tool_pose("edm", np.ascontiguousarray(strided), np.full(N_SPLIT, 0.4), threads=1)
    for threads in (1, 2):
        np.testing.assert_array_equal(model.tool_pose("edm", strided, 0.4, threads=threads), expected)


@pytest.mark.parametrize("bad", [0, 32_767, 49_152, 49_153, 65_536, N_SPLIT - 1])
@pytest.mark.parametrize("joint", [1, 2])
def test_the_first_bad_angle_is_named_whatever_the_thread_count(model, bad, joint):
    phi, theta = np.full(N_SPLIT, 0.3), np.full(N_SPLIT, 0.2)
    (phi if joint == 1 else theta)[bad] = np.nan
    # later bad angles of either joint, in the ranges of other threads: the first one is named
    phi[max(bad + 1, N_SPLIT - 1):] = np.inf
    theta[max(bad + 1, 70_000):] = -np.inf
    for threads in (1, 2, 3):
        with pytest.raises(ValueError, match=f"control angle {joint} of pose {bad} is NaN or Inf"):
            model.tool_pose("edm", phi, theta, threads=threads)


def test_one_pose_is_the_batched_pose_bit_for_bit(model):
    phi, theta = np.array([0.1, -2.5, 6.9]), np.array([0.2, 1.1, -4.0])
    batch = model.tool_pose("cam", phi, theta)
    for i in range(3):
        p, t = float(phi[i]), float(theta[i])
        for args in ((p, t), (np.float64(p), np.float64(t)), (np.array(p), np.array(t)), (p, np.array(t))):
            pose = model.tool_pose("cam", *args)
            assert pose.shape == (4, 4) and pose.dtype == np.float64 and pose.flags.c_contiguous
            np.testing.assert_array_equal(pose, batch[i])
        np.testing.assert_allclose(batch[i], numpy_chain(model, "cam", p, t), rtol=0, atol=ROUND_OFF)
    # the general path takes what the fast path does not: an int, a float32, a 1-element list
    np.testing.assert_array_equal(model.tool_pose("cam", 1, 0.2), model.tool_pose("cam", [1.0], [0.2])[0])
    np.testing.assert_array_equal(model.tool_pose("cam", np.float32(0.5), 0.25),
                                  model.tool_pose("cam", np.array([np.float32(0.5)]), [0.25])[0])
    assert model.tool_pose("cam", [0.1], 0.2).shape == (1, 4, 4)


def test_one_pose_returns_a_new_array_or_the_callers_buffer(model):
    a, b = model.tool_pose("edm", 0.1, 0.2), model.tool_pose("edm", 0.1, 0.2)
    assert a is not b and not np.shares_memory(a, b)
    out = np.full((4, 4), np.nan)
    result = model.tool_pose("edm", 0.1, 0.2, out=out)
    assert result is out or np.shares_memory(result, out)
    np.testing.assert_array_equal(out, a)
    with pytest.raises(ValueError, match="shape \\(4, 4\\), got \\(1, 4, 4\\)"):
        model.tool_pose("edm", 0.1, 0.2, out=np.empty((1, 4, 4)))
    with pytest.raises(ValueError, match="float64"):
        model.tool_pose("edm", 0.1, 0.2, out=np.empty((4, 4), dtype=np.float32))
    with pytest.raises(ValueError, match="float64"):
        model.tool_pose("edm", 0.1, 0.2, out=[[0.0] * 4] * 4)
    with pytest.raises(ValueError, match="C-contiguous"):
        model.tool_pose("edm", 0.1, 0.2, out=np.empty((4, 4)).T)
    frozen = np.empty((4, 4))
    frozen.flags.writeable = False
    with pytest.raises(ValueError, match="writeable"):
        model.tool_pose("edm", 0.1, 0.2, out=frozen)


@pytest.mark.parametrize("phi, theta, joint", [(np.nan, 0.2, 1), (0.1, np.inf, 2), (np.array(-np.inf), 0.2, 1)])
def test_one_pose_rejects_non_finite_angles_as_a_batch_does(model, phi, theta, joint):
    for args in ((phi, theta), (np.atleast_1d(phi), np.atleast_1d(theta))):
        with pytest.raises(ValueError, match=f"control angle {joint} of pose 0 is NaN or Inf"):
            model.tool_pose("edm", *args)


def test_one_pose_checks_the_tool_and_the_model(model):
    with pytest.raises(ValueError, match="unknown tool 'laser'; this model has tools: cam, edm"):
        model.tool_pose("laser", 0.1, 0.2)
    three = rtsceres.KinematicModel(base=np.eye(4), joints=[rtsceres.DHJoint()] * 3, tools={"edm": np.eye(4)})
    with pytest.raises(ValueError, match="needs a 2-joint model; this model has 3 joints"):
        three.tool_pose("edm", 0.1, 0.2)
    with pytest.raises(TypeError):
        model.tool_pose(3, 0.1, 0.2)


def test_one_pose_applies_the_encoder_errors(model):
    m = model.copy()
    m.encoders = [rtsceres.EncoderError([rtsceres.EncoderHarmonic(1, cos_coefficient=1e-4, sin_coefficient=-2e-5)]),
                  rtsceres.EncoderError([rtsceres.EncoderHarmonic(2, cos_coefficient=-1e-5, sin_coefficient=2e-6)])]
    np.testing.assert_array_equal(m.tool_pose("edm", 0.1, 0.2), m.tool_pose("edm", [0.1], [0.2])[0])
    psi = m.true_controls(0.1, 0.2)
    np.testing.assert_allclose(m.tool_pose("edm", 0.1, 0.2), numpy_chain(m, "edm", float(psi[0]), float(psi[1])),
                               rtol=0, atol=ROUND_OFF)


def test_one_edm_point_is_the_batched_point_bit_for_bit(model):
    m = model.copy()
    m.edm = rtsceres.EdmError(scale_ppm=30.0, cyclic_wavelength=1.5, cyclic_cos=5e-4)
    phi, theta, d = np.array([0.1, 3.0]), np.array([0.2, -1.0]), np.array([5.0, 120.5])
    batch = m.edm_point(phi, theta, d)
    for i in range(2):
        for args in ((float(phi[i]), float(theta[i]), float(d[i])), (np.array(phi[i]), theta[i], np.float64(d[i]))):
            point = m.edm_point(*args)
            assert point.shape == (3,)
            np.testing.assert_array_equal(point, batch[i])
    assert m.edm_point(0.1, 0.2, 5).shape == (3,)  # an int distance: the general path


@pytest.mark.parametrize("args, message", [((np.nan, 0.2, 1.0), "phi contains NaN or Inf; pass finite values"),
                                           ((0.1, -np.inf, 1.0), "theta contains NaN or Inf; pass finite values"),
                                           ((0.1, 0.2, np.inf), "d contains NaN or Inf; pass finite values"),
                                           ((np.nan, 0.2, np.nan), "phi contains NaN")])
def test_one_edm_point_rejects_non_finite_values_as_a_batch_does(model, args, message):
    for form in (args, tuple(np.atleast_1d(a) for a in args)):
        with pytest.raises(ValueError, match=message):
            model.edm_point(*form)
    with pytest.raises(ValueError, match="unknown tool 'laser'"):
        model.edm_point(0.1, 0.2, 1.0, tool="laser")


def test_a_split_batch_computes_on_the_model_it_was_called_with(model):
    """Threads read a copy of the model taken when the call starts: another Python thread that
    swaps the tool meanwhile gives a batch of the old tool or of the new one, never a mix."""
    rng = np.random.default_rng(24)
    phi, theta = rng.uniform(-7, 7, N_SPLIT), rng.uniform(-7, 7, N_SPLIT)
    tools = [model.tools["edm"], random_rigid(np.random.default_rng(25), 0.01)]
    expected = []
    for T in tools:
        model.set_tool("edm", T)
        expected.append(model.tool_pose("edm", phi, theta, threads=1))
    stop = threading.Event()

    def swap():
        k = 0
        while not stop.is_set():
            model.set_tool("edm", tools[k % 2])
            k += 1

    writer = threading.Thread(target=swap)
    writer.start()
    try:
        for _ in range(6):
            got = model.tool_pose("edm", phi, theta, threads=2)
            assert any(np.array_equal(got, e) for e in expected)
    finally:
        stop.set()
        writer.join()
