"""The refinement's normal equations from moments (PositionCost::AddGram) under each instruction-set
variant of its kernels (the Gram update and the moments' row products, chosen with the pose kernel):
every variant reaches the solution of the per-point problem, which Ceres solves from the rows
themselves (a robust loss that no residual reaches keeps every point its own residual block,
without moments), and the variants agree with each other to round-off.
"""

import numpy as np
import pytest

import rtsceres
from rtsceres import VirtualRTS
from rtsceres.reports.sensor_study import pinhole

CYCLIC_WAVELENGTH = 1.5
IMAGE_GRID = (3, 3)
EDM_DISTANCES = tuple(np.linspace(0.5, 3.0, 6))
COORDINATE_NOISE = 20e-6  # m: a real minimum, not a zero residual
# Both solves stop where a step no longer lowers the cost (function tolerance): the parameters
# agree far inside their noise (as in test_sensor_refinement's grouped vs per-point check).
PARAMETER_TOLERANCE_IN_SIGMA = 1e-4
# The cost at the minimum is flat to second order: the solver's tolerance, not round-off, bounds it.
COST_RTOL = 1e-9
# Standard deviations come from the Gram matrix at the solution: round-off of ~1e5 products per
# entry and the solver's tolerance on where the solution is.
STD_RTOL = 1e-6


@pytest.fixture(scope="module")
def problem():
    drv = VirtualRTS.preset("imaging").with_noise(rtsceres.NoiseModel(coordinate=COORDINATE_NOISE, seed=11))
    rec = rtsceres.record(drv, camera=pinhole(drv.camera), image_grid=IMAGE_GRID, edm_distances=EDM_DISTANCES)
    start = rtsceres.extract(rec.face_one())
    per_point = rtsceres.optimize(start, rec, edm_cyclic_wavelength=CYCLIC_WAVELENGTH, loss="huber", loss_scale=1e3)
    assert per_point.termination == "CONVERGENCE", per_point.message
    return start, rec, per_point


def _assert_same_solution(result, reference):
    assert result.termination == "CONVERGENCE", result.message
    assert list(result.parameter_names) == list(reference.parameter_names)
    std = np.asarray(reference.standard_deviations)
    free = std > 0
    delta = np.abs(np.asarray(result.parameters) - np.asarray(reference.parameters))
    assert np.all(delta[free] <= PARAMETER_TOLERANCE_IN_SIGMA * std[free])
    assert result.final_cost == pytest.approx(reference.final_cost, rel=COST_RTOL)
    np.testing.assert_allclose(result.standard_deviations, std, rtol=STD_RTOL, atol=0)


def test_each_kernel_variant_solves_the_per_point_problem(problem, pose_kernel):
    start, rec, per_point = problem
    grouped = rtsceres.optimize(start, rec, edm_cyclic_wavelength=CYCLIC_WAVELENGTH)
    # The sensor terms are estimated (lens, encoders, EDM): every column kind of the moments.
    estimated = [e["name"] for e in grouped.identification if e["estimated"]]
    assert any(n.startswith("camera.") for n in estimated) and any(n.startswith("edm.") for n in estimated)
    assert any("encoder" in n or n.startswith(("hz.", "v.")) for n in estimated), estimated
    _assert_same_solution(grouped, per_point)


def test_kernel_variants_agree_with_the_generic_one(problem, pose_kernel):
    start, rec, _ = problem
    mine = rtsceres.optimize(start, rec, edm_cyclic_wavelength=CYCLIC_WAVELENGTH)
    rtsceres.set_pose_kernel("generic")
    try:
        generic = rtsceres.optimize(start, rec, edm_cyclic_wavelength=CYCLIC_WAVELENGTH)
    finally:
        rtsceres.set_pose_kernel(pose_kernel)
    _assert_same_solution(mine, generic)
    assert mine.iterations == generic.iterations
