"""Issue-level numbers of the refinement (paper Sec. 4.3) on the virtual instrument."""

import numpy as np
import pytest

import rtsceres

# docs/design.md "Exactness": noise-free, the refined model reproduces the instrument to 1e-9 m or better.
EXACT = 1e-9
N_RANDOM = 100
PERTURB_LENGTH, PERTURB_ANGLE = 2e-3, 5e-3  # the start perturbation, per parameter


def perturbed(model, rng):
    """Every one of the 26 parameters moved by up to 2 mm / 5 mrad."""
    def small_pose():
        return rtsceres.euler_pose_to_matrix(np.concatenate([rng.uniform(-PERTURB_ANGLE, PERTURB_ANGLE, 3),
                                                             rng.uniform(-PERTURB_LENGTH, PERTURB_LENGTH, 3)]))

    joints = [rtsceres.DHJoint(d=j.d + rng.uniform(-PERTURB_LENGTH, PERTURB_LENGTH),
                               gamma_offset=j.gamma_offset + rng.uniform(-PERTURB_ANGLE, PERTURB_ANGLE),
                               a=j.a + rng.uniform(-PERTURB_LENGTH, PERTURB_LENGTH),
                               alpha=j.alpha + rng.uniform(-PERTURB_ANGLE, PERTURB_ANGLE)) for j in model.joints]
    return rtsceres.KinematicModel(base=model.base @ small_pose(), joints=joints,
                                   tools={k: T @ small_pose() for k, T in model.tools.items()},
                                   cameras=model.cameras)


def worst_error(model, driver, grid):
    return max(rtsceres.model_errors(model, driver, *grid, method)["compound"].max for method in ("A", "B"))


@pytest.fixture(scope="module")
def grid():
    return rtsceres.evaluation_grid(36, 18)


def check_instrument(driver, rng, grid):
    recording = rtsceres.record(driver)
    geometric = rtsceres.extract(recording)
    worst = 0.0
    for start in (rtsceres.simplify(geometric), perturbed(geometric, rng)):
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
