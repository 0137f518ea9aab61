"""The refinement's residuals and their Jacobian by the parameters (`_core.refinement_residuals`).

Checked against an independent path (the model's own forward kinematics, `tool_point`), against
central finite differences of the residuals, against Ceres's automatic differentiation of the
same residuals, and against the refinement's own start and solution.
"""

import numpy as np
import pytest

from rtsceres import VirtualRTS, _core
from rtsceres.calibration.acquisition import record
from rtsceres.calibration.optimization import observations_from_recording, refinement_residuals

#: Central-difference step (radians, metres, the sensor terms' units): the truncation error
#: h^2 |r'''| / 6 is ~1e-13 of a point's magnitude, the rounding eps |p| / h ~ 1e-10 of it.
FD_STEP = 1e-6
#: |J - J_fd| allowed per entry, relative to max(1, the column's largest entry): above the rounding
#: of the difference quotient (eps |p| / h ~ 2e-10 |p|, ~7e-9 for points at 30 m) by >10x, below
#: any derivative term that is wrong by more than a part in 1e6 of its column.
FD_TOLERANCE = 1e-7
#: Analytic and automatic derivatives are the same expressions in another order: round-off.
AUTODIFF_TOLERANCE = 1e-10
#: The residuals against the model's own forward kinematics: ~10 rounded operations on points of
#: ~1-10 m.
RESIDUAL_TOLERANCE = 1e-12
#: Relative agreement of 1/2 |r|^2 with the refinement's reported costs (round-off of a sum).
COST_TOLERANCE = 1e-9


def perturbed(model, seed=7):
    """Every parameter moved by up to 2 mm / 5 mrad."""
    rng = np.random.default_rng(seed)
    m = model.copy()

    def move(T):
        P = T.copy()
        P[:3, :3] = T[:3, :3] @ _core.euler_zyx_to_rotation(*rng.uniform(-5e-3, 5e-3, 3))
        P[:3, 3] += rng.uniform(-2e-3, 2e-3, 3)
        return P

    m.base = move(model.base)
    m.joints = [_core.DHJoint(j.d + rng.uniform(-2e-3, 2e-3), j.gamma_offset + rng.uniform(-5e-3, 5e-3),
                              j.a + rng.uniform(-2e-3, 2e-3), j.alpha + rng.uniform(-5e-3, 5e-3)) for j in model.joints]
    m.tools = {k: move(T) for k, T in model.tools.items()}
    return m


@pytest.fixture(scope="module")
def paper():
    driver = VirtualRTS.preset("plt300")
    start = perturbed(driver.truth)
    obs = observations_from_recording(record(driver))
    return start, obs


@pytest.fixture(scope="module")
def imaging():
    """The imaging preset's sensor terms seen through an image grid and EDM readings."""
    from rtsceres.reports.sensor_study import pinhole

    driver = VirtualRTS.preset("imaging")
    rec = record(driver, camera=pinhole(driver.camera), image_grid=(3, 3), edm_distances=(0.5, 1.5, 3.0))
    from rtsceres import extract

    return extract(rec), rec


def evaluate(start, obs, parameters=None, **fields):
    return _core.refinement_residuals(start, obs.phi, obs.theta, obs.tool, obs.local, obs.measured, obs.weights,
                                      parameters=parameters, **obs.solver_arguments(), **fields)


def central_differences(fn, x):
    J = np.empty((fn(x).size, x.size))
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = FD_STEP
        J[:, k] = (fn(x + e) - fn(x - e)) / (2 * FD_STEP)
    return J


def assert_columns_close(J, J_ref, tolerance):
    scale = np.maximum(1.0, np.abs(J_ref).max(axis=0))
    worst = (np.abs(J - J_ref) / scale).max(axis=0)
    assert worst.max() < tolerance, f"columns {np.flatnonzero(worst >= tolerance)} differ by up to {worst.max():.2e}"


def test_paper_problem_has_eq99_parameters_and_model_residuals(paper):
    start, obs = paper
    out = evaluate(start, obs, rotations="euler", gauge="free", sensors="none")
    names = ["base." + n for n in ("alpha", "beta", "gamma", "tx", "ty", "tz")]
    names += [f"joint{k}.{n}" for k in (1, 2) for n in ("d", "gamma_offset", "a", "alpha")]
    names += [f"tool.{t}.{n}" for t in ("cam", "edm") for n in ("alpha", "beta", "gamma", "tx", "ty", "tz")]
    assert out["parameter_names"] == names
    x = list(_core.matrix_to_euler_pose(start.base))
    for j in start.joints:
        x += [j.d, j.gamma_offset, j.a, j.alpha]
    for t in ("cam", "edm"):
        x += list(_core.matrix_to_euler_pose(start.tools[t]))
    np.testing.assert_allclose(out["parameters"], x, rtol=0, atol=1e-15)
    # Independent of the cost function: the model's own chain.
    model_points = np.array([start.tool_point(t, p, q, loc) for t, p, q, loc in
                             zip(obs.tool, obs.phi, obs.theta, obs.local)])
    np.testing.assert_allclose(out["residuals"], (model_points - obs.measured).ravel(), rtol=0,
                               atol=RESIDUAL_TOLERANCE)
    assert out["jacobian"].shape == (3 * len(obs), 26)


@pytest.mark.parametrize("rotations, gauge", [("euler", "free"), ("manifold", "fixed"), ("manifold", "free")])
def test_jacobian_matches_central_differences(paper, rotations, gauge):
    start, obs = paper
    fields = dict(rotations=rotations, gauge=gauge, sensors="none")
    out = evaluate(start, obs, **fields)
    J_fd = central_differences(lambda x: evaluate(start, obs, x, **fields)["residuals"], out["parameters"])
    assert_columns_close(out["jacobian"], J_fd, FD_TOLERANCE)


def test_sensor_terms_jacobian_matches_central_differences_and_autodiff(imaging):
    start, rec = imaging
    out = refinement_residuals(start, rec, edm_cyclic_wavelength=1.5)
    names = out["parameter_names"]
    assert any(n.startswith("camera.cam.k") for n in names) and "edm.scale_ppm" in names
    assert any(n.startswith("encoder.") for n in names)
    J_fd = central_differences(
        lambda x: refinement_residuals(start, rec, edm_cyclic_wavelength=1.5, parameters=x)["residuals"],
        out["parameters"])
    assert_columns_close(out["jacobian"], J_fd, FD_TOLERANCE)
    auto = refinement_residuals(start, rec, edm_cyclic_wavelength=1.5, derivatives="automatic")
    assert auto["parameter_names"] == names
    # The automatic path inverts the readings with one more Newton step: round-off apart.
    np.testing.assert_allclose(auto["residuals"], out["residuals"], rtol=0, atol=RESIDUAL_TOLERANCE)
    assert_columns_close(auto["jacobian"], out["jacobian"], AUTODIFF_TOLERANCE)


def test_costs_and_gradient_match_the_refinement(paper):
    start, obs = paper
    fields = dict(rotations="euler", gauge="free", sensors="none")
    result = _core.optimize_points(start, obs.phi, obs.theta, obs.tool, obs.local, obs.measured, obs.weights,
                                   **obs.solver_arguments(), **fields)
    at_start = evaluate(start, obs, **fields)
    assert 0.5 * at_start["residuals"] @ at_start["residuals"] == pytest.approx(result.initial_cost, rel=COST_TOLERANCE)
    # With Euler angles the solver's coordinates are the table's: the result's parameters.
    at_end = evaluate(start, obs, np.asarray(result.parameters), **fields)
    r, J = at_end["residuals"], at_end["jacobian"]
    assert 0.5 * r @ r == pytest.approx(result.final_cost, rel=COST_TOLERANCE, abs=1e-30)
    # The solution is a stationary point: J^T r ~ 0 against the gradient's scale at the start.
    gradient_start = np.abs(at_start["jacobian"].T @ at_start["residuals"]).max()
    assert np.abs(J.T @ r).max() < 1e-9 * gradient_start
    # The same from the refined model itself as the start of the same problem.
    again = evaluate(result.model, obs, **fields)
    assert 0.5 * again["residuals"] @ again["residuals"] == pytest.approx(result.final_cost, rel=1e-6, abs=1e-24)


def test_bad_parameters_are_refused_by_name(paper):
    start, obs = paper
    out = evaluate(start, obs, rotations="euler", gauge="free", sensors="none")
    with pytest.raises(ValueError, match="parameters must hold 26 values"):
        evaluate(start, obs, out["parameters"][:-1], rotations="euler", gauge="free", sensors="none")
    bad = out["parameters"].copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="NaN or Inf"):
        evaluate(start, obs, bad, rotations="euler", gauge="free", sensors="none")
    with pytest.raises(ValueError, match="parameters must have shape"):
        evaluate(start, obs, np.zeros((2, 13)), rotations="euler", gauge="free", sensors="none")
