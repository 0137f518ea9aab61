"""The loop end to end: VirtualRTS -> GeoComServer -> geocompy -> GeoComRTS -> record -> extract ->
optimize gives the model of the direct route (record -> extract -> optimize on the VirtualRTS),
over TCP and over the serial pseudo-terminal; and the incremental recording's resume."""

import math
import os

import numpy as np
import pytest

import rtsceres
from rtsceres.geocom import GeoComError, GeoComRTS, GeoComServer, RecordingWriter, protocol_positions, record_geocom
from rtsceres.geocom.recorder import completed_positions

pytest.importorskip("geocompy")
pytest.importorskip("serial")

# The acceptance bound of the loop (m over the evaluation grid, noise-free): both routes record
# exact data of one instrument, at controls 1e-6 rad apart, so the models agree to the round-off of
# extraction and refinement (observed ~1e-12 m).
LOOP_TOLERANCE = 1e-9
# Points recorded at the reported controls are F_EDM / F_CAM there, to the wire's 15 decimals and
# the DH model against the physical kinematics.
POINT_TOLERANCE = 1e-12


def _model(recording):
    return rtsceres.optimize(rtsceres.extract(recording), recording).model


def _max_error(model, reference):
    errors = rtsceres.model_errors(model, rtsceres.ModelRTS(reference), *rtsceres.evaluation_grid(), "B")
    return max(e.max for e in errors.values())


def test_protocol_positions_are_those_of_record():
    rts = rtsceres.VirtualRTS.preset("ideal")
    for faces in ((1,), (1, 2)):
        direct = rtsceres.record(rts, n_per_joint=7, faces=faces)
        phi, theta, sweep, face = protocol_positions(7, faces)
        np.testing.assert_array_equal(phi, direct.phi)
        np.testing.assert_array_equal(theta, direct.theta)
        np.testing.assert_array_equal(sweep, direct.sweep)
        np.testing.assert_array_equal(face, direct.face)


@pytest.mark.parametrize("transport, preset, faces", [("tcp", "survey", (1, 2)), ("serial", "plt300", (1,))])
def test_loop_gives_the_direct_route_model(transport, preset, faces, tmp_path):
    rts = rtsceres.VirtualRTS.preset(preset)
    direct_recording = rtsceres.record(rts, faces=faces)
    direct = _model(direct_recording)
    where = dict(port=0) if transport == "tcp" else dict(serial=str(tmp_path / "rts"))
    with GeoComServer(rts, **where) as server, GeoComRTS(server.address) as driver:
        recording = record_geocom(driver, tmp_path / "rec.csv", faces=faces, progress=False)
        # the contrast: rtsceres.record on the same driver stores the commanded controls, which the
        # instrument reached only to geocompy's 6 decimals
        commanded = rtsceres.record(driver, n_per_joint=5)
        # measure_edm at a position visited before, after a positioning elsewhere, goes back there
        first = driver.measure_edm(0.4, 1.1, 2.0)
        driver.position(2.0, 1.9)
        np.testing.assert_array_equal(driver.measure_edm(0.4, 1.1, 2.0), first)
        np.testing.assert_allclose(first, rts.measure_edm(*driver.pointing, 2.0), rtol=0, atol=POINT_TOLERANCE)
    # the controls are the reported ones: within the client's rounding of the protocol's
    assert np.max(np.abs(recording.phi - direct_recording.phi)) <= 0.5e-6 + 1e-15
    assert np.max(np.abs(recording.phi - direct_recording.phi)) > 0.0
    # every point is the instrument's at its reported controls
    np.testing.assert_allclose(recording.edm_points, rts.measure_edm(recording.phi[:, None], recording.theta[:, None],
                                                                     recording.edm_distances[None, :]),
                               rtol=0, atol=POINT_TOLERANCE)
    model = _model(recording)
    assert _max_error(model, direct) <= LOOP_TOLERANCE
    assert _max_error(rtsceres.extract(commanded), direct) > 100 * LOOP_TOLERANCE


def test_instruments_without_motors_or_camera_get_clear_errors():
    truth = rtsceres.VirtualRTS.preset("ideal").truth
    bare = rtsceres.KinematicModel(base=truth.base, joints=truth.joints, tools={"edm": truth.tools["edm"]})
    with GeoComServer(bare, port=0, motorized=False) as server, GeoComRTS(server.address) as driver:
        assert driver.capabilities == {"motorized": False, "atr": False}
        with pytest.raises(GeoComError, match="no motors"):
            driver.position(0.0, 1.0)
        with pytest.raises(GeoComError, match="interior orientation.*NA.*camera"):
            driver.camera
        # what a manual instrument still does: angles and hand-distance coordinates
        hz, v = driver.readings()
        assert abs(v - math.pi / 2) <= POINT_TOLERANCE
        np.testing.assert_allclose(driver.edm_point(3.0), truth.edm_point(hz, v, 3.0), atol=POINT_TOLERANCE)


def test_resume_drops_a_partial_position_and_continues(tmp_path):
    cam = rtsceres.VirtualRTS.preset("ideal").camera
    path = tmp_path / "rec.csv"
    args = (cam, [1.0, 2.0], [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]], 1.0)
    rng = np.random.default_rng(5)
    positions = [(1, 1, rng.random(), rng.random(), rng.random((2, 3)), rng.random((3, 3))) for _ in range(4)]
    with RecordingWriter(path, *args) as w:
        for p in positions[:2]:
            w.append(*p)
    with open(path, "a") as f:  # an interrupted third position: two whole rows and half a row
        f.write("2,1,1,0.5,0.5,edm,,,1.0,1,2,3\n2,1,1,0.5,0.5,edm,,,2.0,1,2,3\n2,1,1,0.5,0.5,ca")
    assert completed_positions(path, 5)[2] == 2
    with pytest.raises(FileExistsError):
        RecordingWriter(path, *args)
    with pytest.raises(ValueError, match="header"):
        RecordingWriter(path, cam, [1.0, 3.0], *args[2:], resume=True)
    with RecordingWriter(path, *args, resume=True) as w:
        assert w.done == 2
        for p in positions[2:]:
            w.append(*p)
    recording = rtsceres.Recording.load_csv(path)
    assert recording.n_positions == 4
    np.testing.assert_array_equal(recording.edm_points, np.array([p[4] for p in positions]))
    np.testing.assert_array_equal(recording.cam_points, np.array([p[5] for p in positions]))
    np.testing.assert_array_equal(recording.phi, [p[2] for p in positions])
