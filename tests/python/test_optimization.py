"""Refinement (paper Sec. 4.3): the optimize_points binding and rtsceres.calibration.optimization.optimize, on
synthetic models and on the virtual instrument."""

import threading
import types
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import rtsceres
from rtsceres import _core
from rtsceres.calibration.optimization import observations_from_recording, optimize
from conftest import EXACT, perturb

PI = np.pi
# Noise-free, the refined model's points match the truth to EXACT over a full grid
# (docs/design.md "Exactness").
CONVERGED_POINT_ERROR = EXACT
# Start perturbation of every parameter, like a geometric extraction's error.
START_TRANSLATION = 2e-3
START_ROTATION = 5e-3


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(b):
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(g):
    c, s = np.cos(g), np.sin(g)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def pose(R, t=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def perturb_pose(T, rng, translation, rotation):
    P = T.copy()
    P[:3, :3] = T[:3, :3] @ Rotation.from_rotvec(rng.uniform(-rotation, rotation, 3)).as_matrix()
    P[:3, 3] += rng.uniform(-translation, translation, 3)
    return P


CAMERA = _core.CameraIntrinsics(fu=1200.0, fv=1190.0, cu=640.0, cv=480.0, width=1280, height=960)


def instrument(rng):
    """The simplified PLT 300 of eq. 84-88 with mm / mrad deviations (tools next to beta = pi/2)."""
    tool = pose(rz(PI) @ ry(PI / 2) @ rx(-PI / 2))
    joints = []
    for d, o, a, al in ((0.0, -PI / 2, 0.0, PI / 2), (0.0, 0.0, 0.0, 0.0)):
        joints.append(_core.DHJoint(d + rng.uniform(-3e-3, 3e-3), o + rng.uniform(-5e-3, 5e-3),
                                    a + rng.uniform(-3e-3, 3e-3), al + rng.uniform(-5e-3, 5e-3)))
    return _core.KinematicModel(
        base=perturb_pose(pose(rx(PI)), rng, 3e-3, 5e-3),
        joints=joints,
        tools={"edm": perturb_pose(tool, rng, 3e-3, 1e-2), "cam": perturb_pose(tool, rng, 3e-3, 1e-2)},
        cameras={"cam": CAMERA},
    )


def two_sweeps(n=15):
    phi = np.concatenate([2 * PI * np.arange(n) / n, np.zeros(n)])
    theta = np.concatenate([np.full(n, PI / 2), np.linspace(0, PI, n)])
    return phi, theta


def recording_of(model, phi, theta, noise=0.0, rng=None):
    """A stand-in for rtsceres.Recording (duck-typed: only the fields optimize reads)."""
    d = np.array([1.0, 2.0])
    pixels = np.array([[CAMERA.cu, CAMERA.cv], [CAMERA.cu + 1, CAMERA.cv], [CAMERA.cu, CAMERA.cv + 1]])
    edm = model.edm_point(phi[:, None], theta[:, None], d[None, :])
    cam = model.backproject(phi[:, None], theta[:, None], pixels[None, :, 0], pixels[None, :, 1], 1.0)
    if noise:
        edm = edm + noise * rng.normal(size=edm.shape)
        cam = cam + noise * rng.normal(size=cam.shape)
    return types.SimpleNamespace(phi=phi, theta=theta, sweep=np.repeat([1, 2], len(phi) // 2), edm_distances=d,
                                 edm_points=edm, pixels=pixels, cam_distance=1.0, cam_points=cam, camera=CAMERA)


def grid_error(a, b):
    """Largest distance of EDM ray points and camera points (five pixels, 1 and 10 m) between
    two models over a full (phi, theta) grid."""
    phi, theta = np.meshgrid(2 * PI * np.arange(24) / 24, np.linspace(0, PI, 13), indexing="ij")
    phi, theta = phi.reshape(-1, 1), theta.reshape(-1, 1)
    worst = 0.0
    d = np.array([1.0, 2.0, 10.0])
    worst = max(worst, np.max(np.linalg.norm(a.edm_point(phi, theta, d) - b.edm_point(phi, theta, d), axis=-1)))
    u = np.array([CAMERA.cu, 0, 1279, 0, 1279])
    v = np.array([CAMERA.cv, 0, 0, 959, 959])
    for dist in (1.0, 10.0):
        pa = a.backproject(phi, theta, u, v, dist)
        pb = b.backproject(phi, theta, u, v, dist)
        worst = max(worst, np.max(np.linalg.norm(pa - pb, axis=-1)))
    return worst


@pytest.fixture
def case():
    rng = np.random.default_rng(3)
    truth = instrument(rng)
    start = perturb(truth, rng, length=START_TRANSLATION, angle=START_ROTATION)
    return truth, start, recording_of(truth, *two_sweeps())


def points_of(recording, method="B"):
    return observations_from_recording(recording, method=method)


# ---------------------------------------------------------------------------------------------
# The binding
# ---------------------------------------------------------------------------------------------


def test_optimize_points_recovers_the_instrument(case):
    truth, start, rec = case
    obs = points_of(rec)
    assert grid_error(start, truth) > 1e-3
    r = _core.optimize_points(start, obs.phi, obs.theta, obs.tool, obs.local, obs.measured, sensors="none")
    assert r.termination == "CONVERGENCE", r.message
    assert grid_error(r.model, truth) <= CONVERGED_POINT_ERROR
    assert isinstance(r.model, _core.KinematicModel)
    assert r.model.cameras["cam"].fu == CAMERA.fu
    assert r.num_positions == 29 and r.num_points == 150 and r.num_residuals == 450
    assert r.num_parameters == 19 and r.rank == 19  # 20 identifiable minus the EDM roll
    assert np.isfinite(r.condition)
    assert r.parameters.shape == (26,) and len(r.parameter_names) == 26
    assert r.parameter_names[:3] == ["base.alpha", "base.beta", "base.gamma"]
    assert r.parameter_names[6:10] == ["joint1.d", "joint1.gamma_offset", "joint1.a", "joint1.alpha"]
    assert r.parameter_names[-1] == "tool.edm.tz"
    assert r.standard_deviations.shape == (26,) and np.all(np.isfinite(r.standard_deviations))
    assert r.singular_values.shape == (19,) and np.all(np.diff(r.singular_values) <= 0)
    assert r.final_cost < 1e-20 < r.initial_cost
    assert r.time_s > 0 and r.solve_time_s > 0
    assert any("joint2" in h for h in r.held)
    assert "OptimizeResult CONVERGENCE" in repr(r)


@pytest.mark.parametrize("rotations", ["manifold", "euler"])
@pytest.mark.parametrize("gauge", ["fixed", "free"])
def test_every_mode_converges(case, rotations, gauge):
    truth, start, rec = case
    # Euler: wide rotation bounds, since the paper's +-pi bound cuts through the base's alpha ~ pi
    # (see test_euler_bound_at_pi_pins_the_base_rotation).
    r = optimize(start, rec, rotations=rotations, gauge=gauge, rotation_bound=2 * PI, sensors="none")
    assert grid_error(r.model, truth) <= CONVERGED_POINT_ERROR, (rotations, gauge, r)
    assert r.num_parameters == (19 if gauge == "fixed" else 26)
    assert r.rank == 19
    assert (r.standard_deviations is None) == (gauge == "free")


def test_euler_near_the_gimbal_lock_is_slower_and_worse_conditioned(case):
    truth, start, rec = case
    manifold = optimize(start, rec, sensors="none")
    euler = optimize(start, rec, rotations="euler", rotation_bound=2 * PI, sensors="none")
    assert euler.iterations > 2 * manifold.iterations
    assert euler.condition > 10 * manifold.condition


def test_euler_bound_at_pi_pins_the_base_rotation():
    rng = np.random.default_rng(19)
    truth = instrument(rng)
    truth.base = pose(rz(2e-3) @ ry(1e-3) @ rx(PI - 3e-3), truth.base[:3, 3])
    start = perturb(truth, rng, length=START_TRANSLATION, angle=START_ROTATION)
    start.base = pose(rz(2e-3) @ ry(1e-3) @ rx(PI + 2e-3), start.base[:3, 3])  # alpha = -pi + 2 mrad
    rec = recording_of(truth, *two_sweeps())
    pinned = optimize(start, rec, rotations="euler")
    assert pinned.parameters[0] == -PI
    assert grid_error(pinned.model, truth) > 1e-4
    assert grid_error(optimize(start, rec).model, truth) <= CONVERGED_POINT_ERROR


def test_method_a_uses_the_points_on_the_rays(case):
    truth, start, rec = case
    obs = points_of(rec, "A")
    assert len(obs.tool) == 30 * 3 and obs.tool[:3] == ["edm", "edm", "cam"]
    np.testing.assert_array_equal(obs.local[2], [0.0, 0.0, 1.0])
    r = optimize(start, rec, method="A", sensors="none")
    assert r.num_parameters == 16 and r.rank == 16  # the camera rotation is held: one point per position
    assert any("tool.cam.rotation" in h for h in r.held)
    phi, theta = np.meshgrid(np.linspace(0, 2 * PI, 10), np.linspace(0, PI, 7))
    for d in (1.0, 7.0):
        np.testing.assert_allclose(r.model.edm_point(phi, theta, d), truth.edm_point(phi, theta, d), atol=1e-9)
    np.testing.assert_allclose(r.model.backproject(phi, theta, CAMERA.cu, CAMERA.cv, 1.0),
                               truth.backproject(phi, theta, CAMERA.cu, CAMERA.cv, 1.0), atol=1e-9)


def test_observations_from_recording_layout(case):
    _, _, rec = case
    obs = points_of(rec)
    n = 30 * 5
    assert obs.phi.shape == (n,) and obs.local.shape == (n, 3) and obs.measured.shape == (n, 3)
    assert obs.tool[:5] == ["edm", "edm", "cam", "cam", "cam"]
    np.testing.assert_array_equal(obs.local[:2], [[0, 0, 1], [0, 0, 2]])
    np.testing.assert_allclose(obs.local[3], CAMERA.ray(CAMERA.cu + 1, CAMERA.cv))
    np.testing.assert_array_equal(obs.measured[5], rec.edm_points[1, 0])
    np.testing.assert_array_equal(obs.measured[9], rec.cam_points[1, 2])
    w = observations_from_recording(rec, tools=("edm",), tool_weights={"edm": 2.0})
    assert set(w.tool) == {"edm"} and np.all(w.weights == 2.0)


def test_optimize_accepts_a_real_recording(case):
    truth, start, rec = case
    recording = rtsceres.calibration.recording.Recording(
        phi=rec.phi, theta=rec.theta, sweep=rec.sweep, edm_distances=rec.edm_distances, edm_points=rec.edm_points,
        pixels=rec.pixels, cam_distance=rec.cam_distance, cam_points=rec.cam_points, camera=rec.camera)
    r = optimize(start, recording)
    assert grid_error(r.model, truth) <= CONVERGED_POINT_ERROR


def test_single_tool_name_and_weights(case):
    truth, start, rec = case
    obs = observations_from_recording(rec, tools=("edm",))
    r = _core.optimize_points(start, obs.phi, obs.theta, "edm", obs.local, obs.measured,
                              np.ones(len(obs.phi)), sensors="none")
    assert r.parameter_names[-6:] == [f"tool.edm.{c}" for c in ("alpha", "beta", "gamma", "tx", "ty", "tz")]
    assert len(r.parameters) == 20
    np.testing.assert_array_equal(r.model.tools["cam"], start.tools["cam"])  # not observed: unchanged


# ---------------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------------


def test_tool_and_source_names_in_any_sequence_give_the_same_fit(case):
    """The per-point names as a list (runs of shared str objects), a tuple, a numpy array of
    str (new objects, no runs) and a list of distinct but equal str: one problem, one fit."""
    _, start, rec = case
    o = points_of(rec)

    def fit(tool, source):
        return _core.optimize_points(start, o.phi, o.theta, tool, o.local, o.measured, o.weights, sensors="none",
                                     sources=source, distances=o.distance, pixels=o.pixel)

    reference = fit(list(o.tool), list(o.source))
    fresh = ["".join(list(t)) for t in o.tool]  # equal strings, each its own object
    assert len({id(t) for t in fresh}) > 2
    for tool, source in ((tuple(o.tool), tuple(o.source)), (np.array(o.tool), np.array(o.source)),
                         (fresh, ["".join(list(s)) for s in o.source])):
        r = fit(tool, source)
        np.testing.assert_array_equal(r.parameters, reference.parameters)
        assert r.final_cost == reference.final_cost


def test_bad_point_names_name_the_point(case):
    _, start, rec = case
    o = points_of(rec)

    def call(tool, source=None):
        extra = {} if source is None else {"sources": source, "distances": o.distance, "pixels": o.pixel}
        return _core.optimize_points(start, o.phi, o.theta, tool, o.local, o.measured, **extra)

    tools = list(o.tool)
    tools[5] = 3
    with pytest.raises(ValueError, match=r"tool\[5\] must be a str, got int"):
        call(tools)
    with pytest.raises(ValueError, match="tool must be a tool name or a sequence of 150 of them"):
        call(t for t in o.tool)
    sources = list(o.source)
    sources[7:9] = ["laser", "laser"]
    with pytest.raises(ValueError, match=r"sources\[7\] must be 'point', 'edm' or 'pixel', got 'laser'"):
        call(list(o.tool), sources)


def test_pixel_points_of_a_tool_without_a_camera_count_as_its_points(case):
    """optimize's solve: a tool the model has no camera for takes its pixel points as the
    tool-frame points the recording gave, the same fit as with those points' source 'point'."""
    import dataclasses

    from rtsceres.calibration.optimization import solve, solver_options

    _, with_camera, rec = case
    start = with_camera.copy()
    start.cameras = {}
    o = points_of(rec)
    assert "pixel" in o.source
    as_points = dataclasses.replace(o, source=["point" if s == "pixel" else s for s in o.source])
    opts = solver_options(None, {"sensors": "none"})
    a, b = solve(start, o, opts), solve(start, as_points, opts)
    np.testing.assert_array_equal(a.parameters, b.parameters)
    with pytest.raises(ValueError, match="camera|pixel"):
        _core.optimize_points(start, o.phi, o.theta, o.tool, o.local, o.measured, o.weights, sensors="none",
                              **o.solver_arguments())


def test_bad_input_raises_value_error(case):
    _, start, rec = case
    o = points_of(rec)
    args = [o.phi, o.theta, o.tool, o.local, o.measured]

    def call(*a, **kw):
        return _core.optimize_points(start, *a, **kw)

    with pytest.raises(ValueError, match=r"theta must have shape \(150,\)"):
        call(o.phi, o.theta[:-1], *args[2:])
    with pytest.raises(ValueError, match=r"local must have shape \(150, 3\)"):
        call(*args[:3], o.local[:, :2], o.measured)
    with pytest.raises(ValueError, match="one tool name per point"):
        call(*args[:2], ["edm"] * 3, *args[3:])
    with pytest.raises(ValueError, match="observation 0: unknown tool 'prism'; this model has tools: cam, edm"):
        call(*args[:2], "prism", *args[3:])
    bad = o.measured.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="observation 7: measured point contains NaN"):
        call(*args[:4], bad)
    with pytest.raises(ValueError, match=r"weights must have shape \(150,\)"):
        call(*args, np.ones(3))
    with pytest.raises(ValueError, match="observation 0: weight must be finite and >= 0"):
        call(*args, -np.ones(150))
    with pytest.raises(ValueError, match="rotations must be 'manifold' or 'euler'"):
        call(*args, rotations="quaternion")
    with pytest.raises(ValueError, match="gauge must be 'fixed' or 'free'"):
        call(*args, gauge="minimal")
    with pytest.raises(ValueError, match="loss must be"):
        call(*args, loss="l1")
    with pytest.raises(ValueError, match="translation_bound must be > 0"):
        call(*args, translation_bound=-1.0)
    with pytest.raises(ValueError, match="unknown parameter or group 'joint9'"):
        call(*args, constant=["joint9"])
    with pytest.raises(ValueError, match="callback must be callable"):
        call(*args, callback=3)
    with pytest.raises(ValueError, match="no points"):
        call(np.zeros(0), np.zeros(0), [], np.zeros((0, 3)), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="must be a number or an array of numbers"):
        call("abc", *args[1:])
    outside = start.copy()
    outside.joints = [_core.DHJoint(0.0, -PI / 2, 0.02, PI / 2), outside.joints[1]]
    with pytest.raises(ValueError, match=r"start model: joint1.a = 0.02 m is outside the bound \[-0.01, 0.01\] m"):
        _core.optimize_points(outside, *args)
    with pytest.raises(ValueError, match="method must be 'A'"):
        optimize(start, rec, method="C")
    with pytest.raises(ValueError, match="tools must be a subset"):
        optimize(start, rec, tools=("prism",))
    with pytest.raises(ValueError, match="recording has no field 'cam_points'"):
        optimize(start, types.SimpleNamespace(**{k: v for k, v in vars(rec).items() if k != "cam_points"}))


# ---------------------------------------------------------------------------------------------
# Callback, logging, GIL
# ---------------------------------------------------------------------------------------------


def test_callback_is_called_every_iteration_with_decreasing_cost(case):
    _, start, rec = case
    calls = []
    r = optimize(start, rec, callback=lambda it, cost: calls.append((it, cost)))
    assert [c[0] for c in calls] == list(range(r.iterations + 1))
    costs = [c[1] for c in calls]
    assert costs[0] == r.initial_cost and costs[-1] == r.final_cost
    assert all(b <= a for a, b in zip(costs, costs[1:]))
    stopped = optimize(start, rec, callback=lambda it, cost: it < 1)
    assert stopped.termination == "USER_SUCCESS" and stopped.iterations == 1


class Abort(Exception):
    pass


def test_exception_in_the_callback_propagates(case):
    _, start, rec = case

    def callback(it, cost):
        if it == 2:
            raise Abort(f"stop at {it}")

    with pytest.raises(Abort, match="stop at 2"):
        optimize(start, rec, callback=callback)
    # The solver is reusable afterwards.
    assert optimize(start, rec).termination == "CONVERGENCE"


def test_silent_unless_verbose(case, capfd):
    _, start, rec = case
    optimize(start, rec)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    optimize(start, rec, verbose=True)
    out, err = capfd.readouterr()
    assert "iter" in out and "cost" in out and "Ceres Solver Report" in out
    assert err == ""


def full_grid(truth, n_phi=60, n_theta=34):
    phi, theta = np.meshgrid(2 * PI * np.arange(n_phi) / n_phi, np.linspace(0.1, 2.3, n_theta), indexing="ij")
    return recording_of(truth, phi.reshape(-1), theta.reshape(-1))


def test_the_gil_is_released_during_the_solve(case):
    truth, start, _ = case
    rec = full_grid(truth)  # 2040 positions; automatic derivatives make the solve last
    ticks = [0]
    done = threading.Event()

    def spin():
        while not done.is_set():
            ticks[0] += 1

    thread = threading.Thread(target=spin)
    thread.start()
    try:
        before = ticks[0]
        r = optimize(start, rec, derivatives="automatic")
        during = ticks[0] - before
    finally:
        done.set()
        thread.join()
    assert r.termination == "CONVERGENCE"
    # A Python thread counts ~1e7 per second; with the GIL held it would get at most one switch
    # interval (5 ms) before the call and none during it.
    assert during > 1e4


def test_threads_can_optimize_concurrently_with_identical_results(case):
    _, start, rec = case
    serial = optimize(start, rec)
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(lambda _: optimize(start, rec), range(8)))
    for r in results:
        np.testing.assert_array_equal(r.parameters, serial.parameters)
        assert r.iterations == serial.iterations


# ---------------------------------------------------------------------------------------------
# Robust loss and standard deviations
# ---------------------------------------------------------------------------------------------


def test_robust_losses_resist_gross_outliers():
    rng = np.random.default_rng(10)
    truth = instrument(rng)
    start = perturb(truth, rng, length=START_TRANSLATION, angle=START_ROTATION)
    rec = recording_of(truth, *two_sweeps(), noise=1e-5, rng=rng)
    for points in (rec.edm_points, rec.cam_points):  # 5 % of the points 2 cm off
        flat = points.reshape(-1, 3)
        bad = rng.choice(len(flat), size=max(1, len(flat) // 20), replace=False)
        flat[bad] += 0.02 * rng.normal(size=(len(bad), 3))

    def error(model):  # on the protocol's own points, which noisy data determines well
        obs = points_of(recording_of(truth, *two_sweeps()))
        pts = [model.tool_point(t, p, q, x) for t, p, q, x in zip(obs.tool, obs.phi, obs.theta, obs.local)]
        return np.max(np.linalg.norm(np.array(pts) - obs.measured, axis=1))

    plain = error(optimize(start, rec).model)
    huber = error(optimize(start, rec, loss="huber", loss_scale=1e-4).model)
    cauchy = error(optimize(start, rec, loss="cauchy", loss_scale=1e-4).model)
    assert plain > 1e-4
    assert huber < plain / 10 and cauchy < plain / 10


#: The free parameters with a standard deviation in the z test below: 26 less joint1.d and
#: joint1.gamma_offset and joint 2's four, while the rank is 19 (the EDM's two free rotation
#: directions show in all three of its Euler angles).
Z2_FREE_PARAMETERS = 20
#: The band of mean(z^2) over 12 seeds: 1 - 0.4 .. 1 + 0.6, about 2 (below) and 3 (above) of its
#: measured standard error 0.19 (the test explains it); z^2 is skewed to the right.
Z2_BAND = (0.6, 1.6)


def test_standard_deviations_are_consistent_with_the_noise():
    """(estimate - truth) / std ~ N(0, 1): the noise-free solution from the same start is the
    truth in the fixed gauge (same held parameters); 12 seeds x 20 free parameters.

    sigma = 1e-6 m keeps the problem linear over a few standard deviations also for the camera's
    Euler alpha and gamma next to the gimbal lock (their deviations are ~cos(beta)^-1 larger)."""
    sigma = 1e-6
    z = []
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        truth = instrument(rng)
        start = perturb(truth, rng, length=START_TRANSLATION, angle=START_ROTATION)
        exact = optimize(start, recording_of(truth, *two_sweeps()), sensors="none").parameters
        r = optimize(start, recording_of(truth, *two_sweeps(), noise=sigma, rng=rng), sensors="none")
        free = r.standard_deviations > 0
        # 26 - joint1.d, joint1.gamma_offset - joint2 (4); the EDM's two free rotation directions
        # show in all three of its Euler angles.
        assert free.sum() == Z2_FREE_PARAMETERS
        diff = np.remainder(r.parameters - exact + PI, 2 * PI) - PI  # angles modulo 2 pi
        z.append(diff[free] / r.standard_deviations[free])
        # The residual variance estimates sigma^2 (3 x 150 residuals, 431 degrees of freedom).
        s = np.sqrt(2 * r.final_cost / (r.num_residuals - r.num_parameters))
        assert 0.8 * sigma < s < 1.2 * sigma
    per_seed = np.array([np.sum(zs**2) for zs in z])  # S_s: independent across seeds
    z = np.concatenate(z)
    # mean(z^2) over the N_SEEDS x N_FREE values has expectation 1 whatever their correlation.
    # Its spread depends on the correlation of the N_FREE z of one seed (the parameters'
    # estimates are correlated, 20 standard deviations from rank 19, and the result exposes no
    # covariance to decorrelate them): between sqrt(2 / 240) = 0.091 (independent) and
    # sqrt(2 / 12) = 0.41 (fully correlated). The seeds' sums S_s are independent, so their
    # sample spread measures it: the standard error of mean(z^2) is sd(S_s) / (N_FREE sqrt(12)),
    # ~0.19 here. Checked: that this spread lies between the two cases (half the first, twice the
    # second: the sample sd of 12 normal values is within a factor 2 of the truth with
    # probability 0.994, chi^2 with 11 degrees of freedom), and that mean(z^2) lies within Z2_BAND of 1, which is 2 to 3 of those standard
    # errors; |z| beyond 5 has probability ~6e-7 per value.
    n_seeds, n_free = len(per_seed), Z2_FREE_PARAMETERS
    spread = np.std(per_seed, ddof=1) / (n_free * np.sqrt(n_seeds))
    assert 0.5 * np.sqrt(2.0 / (n_seeds * n_free)) < spread < 2.0 * np.sqrt(2.0 / n_seeds), spread
    assert Z2_BAND[0] < np.mean(z**2) < Z2_BAND[1], np.mean(z**2)
    assert np.max(np.abs(z)) < 5.0
    assert abs(np.mean(z)) < 0.3


# --------------------------------------------------------------------------------------------
# on the virtual instrument: exact from simplified and perturbed starts on presets and random
# instruments, at the noise floor with noise
# --------------------------------------------------------------------------------------------

N_RANDOM = 100


def worst_error(model, driver, grid):
    return max(rtsceres.model_errors(model, driver, *grid, method)["compound"].max for method in ("A", "B"))


@pytest.fixture(scope="module")
def grid():
    return rtsceres.evaluation_grid(36, 18)


def check_instrument(driver, rng, grid):
    recording = rtsceres.record(driver)
    geometric = rtsceres.extract(recording)
    worst = 0.0
    for start in (rtsceres.simplify(geometric), perturb(geometric, rng, length=START_TRANSLATION, angle=START_ROTATION)):
        result = rtsceres.optimize(start, recording)
        worst = max(worst, worst_error(result.model, driver, grid))
    return worst


@pytest.mark.parametrize("preset", ["ideal", "plt300"])
def test_presets_converge_from_simplified_and_perturbed_starts(preset, grid):
    assert check_instrument(rtsceres.VirtualRTS.preset(preset), np.random.default_rng(1), grid) <= EXACT


def test_random_instruments_converge_from_simplified_and_perturbed_starts(grid):
    rng = np.random.default_rng(2)
    worst = max(check_instrument(rtsceres.VirtualRTS.random(seed), rng, grid) for seed in range(N_RANDOM))
    assert worst <= EXACT, f"worst point error {worst:.3g} m over {N_RANDOM} instruments"


def test_with_noise_the_refined_model_is_at_the_noise_floor(grid):
    # Per point: 5e-6 rad of pointing noise is 5e-6 m at 1 m; the EDM adds 2e-5 m along the ray.
    noise = rtsceres.GaussianNoise(angle=5e-6, distance=2e-5, pixel=0.05, seed=3)
    driver = rtsceres.VirtualRTS.random(0, noise=noise)
    clean = driver.with_noise(None)
    phi, theta = rtsceres.evaluation_grid()
    geometric = rtsceres.extract(rtsceres.record(driver))
    refined = rtsceres.optimize(geometric, rtsceres.record_grid(driver, phi, theta)).model
    for method, noise_floor in (("A", noise.angle * 1.0), ("B", None)):
        e_geo = rtsceres.model_errors(geometric, clean, *grid, method)["compound"].mean
        e_opt = rtsceres.model_errors(refined, clean, *grid, method)["compound"].mean
        assert e_opt < e_geo / 5, (method, e_geo, e_opt)
        if noise_floor is not None:
            # 1260 positions average the noise down: below one measurement's noise.
            assert e_opt < noise_floor


def test_held_d1_does_not_push_the_base_out_of_its_bound(grid):
    # The fixed gauge holds d_1; a start with d_1 = 8 mm must not force the bounded base
    # translation along z_1 beyond the paper's 1 cm when the instrument itself is within it.
    driver = rtsceres.VirtualRTS.random(19)
    recording = rtsceres.record(driver)
    start = rtsceres.extract(recording)
    joints = start.joints
    shift = 8e-3 - joints[0].d
    joints[0].d = 8e-3
    start.joints = joints
    start.base = start.base @ rtsceres.Tz(-shift)  # the same instrument, another gauge
    result = rtsceres.optimize(start, recording)
    assert result.model.joints[0].d == 0.0
    assert worst_error(result.model, driver, grid) <= EXACT


def test_group_positions_is_the_order_of_the_residual_blocks():
    # Positions by first appearance among the points of positive weight, each with its points in
    # order: written out independently with a dict (insertion-ordered) here.
    rng = np.random.default_rng(11)
    grid = rng.uniform(0.0, 2 * PI, (6, 2))
    which = rng.integers(0, 6, 40)
    weights = rng.choice([0.0, 1.0, 2.5], 40)
    phi, theta = grid[which, 0], grid[which, 1]
    expected = {}
    for i in np.flatnonzero(weights > 0):
        expected.setdefault((phi[i], theta[i]), []).append(i)
    groups = _core.group_positions(phi, theta, weights)
    assert [list(g) for g in groups] == list(expected.values())
    assert [list(g) for g in _core.group_positions(phi, theta)] == [
        list(np.flatnonzero(which == w)) for w in dict.fromkeys(which)]
    with pytest.raises(ValueError, match="NaN"):
        _core.group_positions([0.0, np.nan], [0.0, 0.0])
    with pytest.raises(ValueError, match="theta"):
        _core.group_positions([0.0, 1.0], [0.0])


def test_group_positions_agrees_with_the_positions_optimize_counts(case):
    _, start, recording = case
    obs = observations_from_recording(recording)
    result = optimize(start, recording)
    assert len(_core.group_positions(obs.phi, obs.theta, obs.weights)) == result.num_positions


def test_optimize_options_hold_the_cores_defaults_and_take_strings_for_enums():
    o = rtsceres.OptimizeOptions()
    # The defaults documented in optimize.hpp: the paper's bounds (1 cm, pi), LM limits.
    assert (o.rotations, o.gauge, o.derivatives, o.loss, o.covariance) == ("manifold", "fixed", "analytic", "none", "qr")
    assert (o.translation_bound, o.rotation_bound, o.max_iterations) == (1e-2, PI, 100)
    assert o.position_covariances == [] and o.callback is None and o.constant == []
    o.gauge = "free"
    assert o.gauge == "free" and rtsceres.OptimizeOptions().gauge == "fixed"
    changed = o.replace(rotations="euler", constant=["joint1"])
    assert (changed.rotations, changed.gauge, changed.constant, o.rotations) == ("euler", "free", ["joint1"], "manifold")
    with pytest.raises(ValueError, match="gauge must be 'fixed' or 'free'"):
        o.gauge = "loose"
    with pytest.raises(TypeError, match="unknown option 'gauges'"):
        rtsceres.OptimizeOptions(gauges="free")
    with pytest.raises(ValueError, match="callback must be callable"):
        o.callback = 3


def test_optimize_takes_options_as_a_class_or_as_keywords(case):
    _, start, recording = case
    by_keywords = optimize(start, recording, rotations="euler", max_iterations=5)
    by_class = optimize(start, recording, options=rtsceres.OptimizeOptions(rotations="euler", max_iterations=5))
    mixed = optimize(start, recording, options=rtsceres.OptimizeOptions(rotations="euler"), max_iterations=5)
    for r in (by_class, mixed):
        np.testing.assert_array_equal(r.parameters, by_keywords.parameters)
    assert by_keywords.iterations <= 5
    with pytest.raises(TypeError, match="OptimizeOptions"):
        optimize(start, recording, options={"gauge": "free"})
