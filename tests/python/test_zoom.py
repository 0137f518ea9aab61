"""Zoom levels (rtsceres.calibration.zoom): the instrument's zoom levels, their truth, recording, extraction,
refinement and model files."""

import numpy as np
import pytest

import rtsceres
from rtsceres import zoom as zoom_mod
from rtsceres import ModelRTS, NoiseModel, VirtualRTS
from rtsceres.calibration.acquisition import record
from rtsceres.calibration.recording import Recording
from rtsceres.calibration.zoom import zoom_tool
from conftest import EXACT, ROUND_OFF


#: See test_optimize_zooms_refines_the_plain_cam_tool_as_zoom_1: the lower bound of the variance
#: factor of the two zoom levels' joint refinement, not derived (why is said there).
ZOOM_FACTOR_LOWER = 0.3


@pytest.fixture(scope="module")
def zoom_driver():
    return VirtualRTS.preset("survey", zooms=7)


def test_optimize_zooms_refines_the_plain_cam_tool_as_zoom_1(zoom_driver):
    noisy = zoom_driver.with_noise(NoiseModel(angle_arcsec=1.0, distance_mm=1.0, pixel=0.3, seed=4))
    recs = zoom_mod.record_zooms(noisy, levels=[1, 3], pixel_offset=400)
    model = zoom_mod.extract_zooms(recs)
    refined = zoom_mod.optimize_zooms(model, recs).model
    # With noise the refinement moves zoom 1's camera; the plain "cam" follows it.
    assert np.abs(refined.tools["cam@zoom1"] - model.tools["cam@zoom1"]).max() > 1e-9
    np.testing.assert_array_equal(refined.tools["cam"], refined.tools["cam@zoom1"])
    assert refined.cameras["cam"].fu == refined.cameras["cam@zoom1"].fu
    # with the noise given (generalised least squares), the same convergence; the zoom levels'
    # recordings share their controls, so each position holds several recordings' rows
    gls = zoom_mod.optimize_zooms(model, recs, noise=noisy.noise)
    assert gls.termination == "CONVERGENCE"
    # The factor 2 cost / dof is chi^2 / dof if the noise given is the noise recorded. It cannot
    # be larger, beyond the chi^2 spread: every term of the recording's noise is in the noise
    # given, so the upper bound is 1 + 5 sd of chi^2 / dof. It is smaller here (0.68 for this
    # seed, where 5 sd is 0.24): each position holds the rows of both zoom levels' recordings,
    # and how the noise of such shared positions enters the factor is not derived here, so the
    # lower bound only says that the fit did not absorb the noise (an overfit gives ~0).
    dof = gls.num_residuals - gls.rank
    assert ZOOM_FACTOR_LOWER < gls.variance_factor < 1.0 + 5.0 * np.sqrt(2.0 / dof), (gls.variance_factor, dof)
    np.testing.assert_array_equal(gls.model.tools["cam"], gls.model.tools["cam@zoom1"])
    # without zoom 1 there is nothing to alias: "cam" keeps its start value
    only3 = zoom_mod.optimize_zooms(model, {3: recs[3]}).model
    np.testing.assert_array_equal(only3.tools["cam"], model.tools["cam"])


def test_zoom_levels_of_the_driver(zoom_driver):
    drv = zoom_driver.with_noise(None)
    assert drv.zoom_levels == 7 and drv.zoom == 1
    focal = [drv.zoom_camera(k).fu for k in range(1, 8)]
    assert focal[0] == 2600.0 and focal[-1] == pytest.approx(78000.0) and np.all(np.diff(focal) > 0)
    assert drv.tools == ("edm", "cam") + tuple(zoom_tool(k) for k in range(1, 8))
    np.testing.assert_array_equal(drv.pose("cam@zoom1", 0.3, 1.0), drv.pose("cam", 0.3, 1.0))
    assert np.linalg.norm(drv.pose("cam@zoom7", 0, 0)[:3, 3] - drv.pose("cam", 0, 0)[:3, 3]) > 1e-3
    # backproject at a zoom level is that camera; the current level is settable
    c4 = drv.zoom_camera(4)
    p = drv.backproject(0.4, 1.2, c4.cu + 10, c4.cv, 2.0, zoom=4)
    drv.zoom = 4
    assert drv.camera.fu == c4.fu
    np.testing.assert_array_equal(drv.backproject(0.4, 1.2, c4.cu + 10, c4.cv, 2.0), p)
    T = drv.pose("cam@zoom4", 0.4, 1.2)
    np.testing.assert_allclose(p, T[:3, 3] + 2.0 * T[:3, :3] @ c4.ray(c4.cu + 10, c4.cv), atol=ROUND_OFF)
    assert "zoom levels=7 (current 4)" in repr(drv)
    for bad in (0, 8, 1.5, True):
        with pytest.raises(ValueError, match="zoom"):
            drv.zoom = bad
    # the truth has one camera tool per level and reproduces every one
    model = drv.truth
    assert sorted(model.cameras) == sorted(["cam"] + [zoom_tool(k) for k in range(1, 8)])
    phi, theta = rtsceres.evaluation_grid(12, 8)
    for k in (1, 4, 7):
        c = drv.zoom_camera(k)
        got = model.backproject(phi, theta, c.cu + 50, c.cv - 30, 10.0, tool=zoom_tool(k))
        np.testing.assert_allclose(got, drv.backproject(phi, theta, c.cu + 50, c.cv - 30, 10.0, zoom=k), atol=EXACT)
    # a simulator on the model offers the same zoom levels
    sim = ModelRTS(model)
    np.testing.assert_allclose(sim.backproject(0.4, 1.2, c4.cu + 10, c4.cv, 2.0, zoom=4), p, atol=EXACT)
    assert sim.zoom_camera(7).fu == pytest.approx(78000.0)


def test_record_extract_and_refine_every_zoom(zoom_driver, tmp_path):
    recs = zoom_mod.record_zooms(zoom_driver)
    assert sorted(recs) == list(range(1, 8)) and recs[5].zoom == 5
    assert recs[5].camera.fu == zoom_driver.zoom_camera(5).fu
    model = zoom_mod.extract_zooms(recs)
    phi, theta = rtsceres.evaluation_grid(12, 8)
    for k in range(1, 8):
        grid = rtsceres.record_grid(zoom_driver, phi, theta, zoom=k)
        calc = model.backproject(phi[:, None], theta[:, None], grid.pixels[None, :, 0], grid.pixels[None, :, 1],
                                 grid.cam_distance, tool=zoom_tool(k))
        assert np.abs(calc - grid.cam_points).max() <= EXACT, k
    np.testing.assert_array_equal(model.tools["cam"], model.tools["cam@zoom1"])
    result = zoom_mod.optimize_zooms(model, recs)
    assert result.termination == "CONVERGENCE" and result.final_cost < 1e-20
    # the zoom tools survive the model file
    path = tmp_path / "zooms.json"
    rtsceres.save_model(model, path)
    back = rtsceres.load_model(path)
    assert sorted(back.tools) == sorted(model.tools) and back.cameras["cam@zoom7"].fu == pytest.approx(78000.0)
    np.testing.assert_allclose(back.tools["cam@zoom6"], model.tools["cam@zoom6"], atol=ROUND_OFF)
    # recordings at a zoom level keep it in their files
    recs[3].save_csv(tmp_path / "z3.csv")
    recs[3].save_npz(tmp_path / "z3.npz")
    assert Recording.load_csv(tmp_path / "z3.csv").zoom == 3 and Recording.load_npz(tmp_path / "z3.npz").zoom == 3
    # wrong combinations
    with pytest.raises(ValueError, match="recorded at zoom 3"):
        zoom_mod.extract_zooms({2: recs[3]})
    with pytest.raises(ValueError, match="zoom level 2 does not exist; this instrument has levels 1 .. 1"):
        record(VirtualRTS.preset("ideal"), zoom=2)

    class NoZoom:  # a duck-typed instrument without zoom levels
        camera = zoom_driver.camera
        measure_edm = zoom_driver.measure_edm
        backproject = zoom_driver.backproject

    with pytest.raises(ValueError, match="no zoom levels"):
        record(NoZoom(), zoom=2)
    with pytest.raises(ValueError, match="zoom level 9 does not exist"):
        record(zoom_driver, zoom=9)


def test_zoom_constructor_validation():
    cam = rtsceres.CameraIntrinsics(fu=3000.0, fv=3000.0, cu=639.5, cv=479.5, width=1280, height=960)
    drv = VirtualRTS(zooms=[cam, (cam, rtsceres.Tx(1e-3))])
    assert drv.zoom_levels == 2 and drv.pose("cam@zoom2", 0, 0)[0, 3] == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="zooms\\[0\\], not also as camera"):
        VirtualRTS(camera=cam, zooms=[cam])
    with pytest.raises(ValueError, match="given twice"):
        VirtualRTS(cam_pose0=np.eye(4), zooms=[(cam, np.eye(4))])
    with pytest.raises(ValueError, match="CameraIntrinsics"):
        VirtualRTS(zooms=[("1280x960", None)])
    with pytest.raises(ValueError, match="empty"):
        VirtualRTS(zooms=[])
    with pytest.raises(ValueError, match="levels must be an integer 1 .. 7"):
        VirtualRTS.preset("survey", zooms=9)
    assert zoom_mod.zoom_level("cam@zoom12") == 12 and zoom_mod.zoom_level("cam") is None
    with pytest.raises(ValueError, match="zoom level"):
        zoom_tool(0)
