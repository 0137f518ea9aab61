"""Recorded runs in MCAP: a tracking stream, a calibration recording, a scan and a GeoCOM session,
read back with the `mcap` library (mcap-ros2-support's decoder, independent of the writer's
rosbags serialiser) and with rosbags' own rosbag2 reader; types and values checked against numpy
computations from the runs themselves."""

import math
import socket

import numpy as np
import pytest

import rtsceres
from rtsceres.files.link_poses import link_poses
from rtsceres.files.mcap_reader import by_topic, read_mcap
from rtsceres.files.mcap_runs import recording_to_mcap, scan_to_mcap, tracking_to_mcap
from rtsceres.files.mcap_writer import McapWriter
from rtsceres.files.ros_messages import cloud_points
from rtsceres.files.urdf import joint_origins

mcap_reader = pytest.importorskip("mcap.reader", reason="MCAP runs need mcap (pip install .[mcap])")
mcap_ros2 = pytest.importorskip("mcap_ros2.decoder", reason="the independent decoder is mcap-ros2-support")
rosbag2 = pytest.importorskip("rosbags.rosbag2", reason="MCAP runs need rosbags (pip install .[mcap])")

#: Float64 fields (stamps, joint positions, points) are written and read as IEEE doubles: exact.
EXACT = 0.0
#: A PointCloud2 carries float32 coordinates: relative round-off 2^-24 = 6e-8 of coordinates up to
#: ~25 m in these runs: 1.5e-6 m; 2e-6 m keeps a margin.
FLOAT32_TOL = 2e-6
#: Quaternion -> rotation matrix of a unit quaternion made from the matrix: a few ulps.
ROTATION_TOL = 1e-12


def decoded_with_mcap(path):
    """[(topic, schema name, log time ns, decoded message)] via mcap + mcap-ros2-support."""
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2.DecoderFactory()])
        return [(c.topic, s.name, m.log_time, d) for s, c, m, d in reader.iter_decoded_messages(log_time_order=True)]


def read_with_rosbags(path):
    """{topic: [(time ns, message)]} via rosbags' rosbag2 reader (it opens a bare .mcap file)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    out = {}
    with rosbag2.Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for connection, t, raw in reader.messages():
            out.setdefault(connection.topic, []).append((t, store.deserialize_cdr(raw, connection.msgtype)))
    return out, types


def quaternion_matrix(q):
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.fixture(scope="module")
def tracking_run():
    scene = rtsceres.Scene()
    scene.add_prism("walker", lambda t: (3.0 * math.cos(0.05 * t), 20.0, 0.5 + 0.01 * t), 0.06)
    rts = rtsceres.VirtualRTS.preset("plt300", scene=scene).with_time(dynamics=rtsceres.AxisDynamics.typical())
    from rtsceres.motion.tracking import track

    return rts, track(rts, "walker", 3.0, rate=10.0)


def test_a_tracking_stream_round_trips_with_mcap_and_rosbags(tmp_path, tracking_run):
    rts, stream = tracking_run
    path = tmp_path / "track.mcap"
    tracking_to_mcap(stream, path, model=rts.truth)
    n = len(stream)
    assert n >= 20 and stream.locked.any()

    messages = decoded_with_mcap(path)
    topics = {}
    for topic, schema, t, msg in messages:
        topics.setdefault(topic, []).append((schema, t, msg))
    assert {s for s, _, _ in topics["/joint_states"]} == {"sensor_msgs/msg/JointState"}
    assert {s for s, _, _ in topics["/tf"]} == {"tf2_msgs/msg/TFMessage"}
    assert {s for s, _, _ in topics["/edm/point"]} == {"geometry_msgs/msg/PointStamped"}
    assert {s for s, _, _ in topics["/lock_state"]} == {"std_msgs/msg/UInt8"}
    joints = topics["/joint_states"]
    assert len(joints) == n
    np.testing.assert_array_equal([t for _, t, _ in joints], np.round(stream.t * 1e9).astype(np.int64))
    np.testing.assert_array_equal([list(m.position) for _, _, m in joints],
                                  np.column_stack([stream.axis_phi, stream.axis_theta]))
    assert all(list(m.name) == ["phi", "theta"] for _, _, m in joints)
    np.testing.assert_array_equal([m.data for _, _, m in topics["/lock_state"]], stream.state)
    locked = stream.locked & np.all(np.isfinite(stream.point), axis=1)
    points = np.array([[m.point.x, m.point.y, m.point.z] for _, _, m in topics["/edm/point"]])
    np.testing.assert_array_equal(points, stream.point[locked])

    # The transforms compose to the EDM tool's pose of the model (eq. 10), computed independently.
    static = {t.child_frame_id: t for _, _, m in topics["/tf_static"] for t in m.transforms}
    assert set(static) == {"edm", "cam"}
    k = n // 2
    tf = {t.child_frame_id: t for t in topics["/tf"][k][2].transforms}

    def matrix(ts):
        T = np.eye(4)
        T[:3, :3] = quaternion_matrix(ts.transform.rotation)
        v = ts.transform.translation
        T[:3, 3] = v.x, v.y, v.z
        return T

    assert tf["alidade"].header.frame_id == "reference" and tf["telescope"].header.frame_id == "alidade"
    composed = matrix(tf["alidade"]) @ matrix(tf["telescope"]) @ matrix(static["edm"])
    expected = np.asarray(rts.truth.tool_pose("edm", stream.axis_phi[k], stream.axis_theta[k]))
    np.testing.assert_allclose(composed, expected, atol=ROTATION_TOL)

    # rosbags reads the same file, with the same types and values.
    rb, types = read_with_rosbags(path)
    assert types["/joint_states"] == "sensor_msgs/msg/JointState" and types["/scan" if "/scan" in types else "/tf"]
    np.testing.assert_array_equal(np.array([m.position for _, m in rb["/joint_states"]]),
                                  np.column_stack([stream.axis_phi, stream.axis_theta]))
    np.testing.assert_array_equal(np.array([[m.point.x, m.point.y, m.point.z] for _, m in rb["/target/point"]]),
                                  stream.target_xyz)
    # The package's own reader agrees.
    own = by_topic(read_mcap(path))
    assert [m.typename for m in own["/lock_state"]] == ["std_msgs/msg/UInt8"] * n


def test_a_recording_round_trips_with_camera_info_and_clouds(tmp_path):
    rts = rtsceres.VirtualRTS.preset("plt300")
    recording = rtsceres.record(rts, n_per_joint=3)
    csv = tmp_path / "rec.csv"
    recording.save_csv(csv)
    path = tmp_path / "rec.mcap"
    recording_to_mcap(rtsceres.Recording.load_csv(csv), path, model=rts.truth)
    rb, types = read_with_rosbags(path)
    assert types["/camera/camera_info"] == "sensor_msgs/msg/CameraInfo"
    assert types["/camera/points"] == "sensor_msgs/msg/PointCloud2"
    (_, info), = rb["/camera/camera_info"]
    c = recording.camera
    np.testing.assert_array_equal(info.k.reshape(3, 3), [[c.fu, c.skew, c.cu], [0, c.fv, c.cv], [0, 0, 1]])
    assert (info.width, info.height) == (c.width, c.height) and info.distortion_model == "plumb_bob"
    np.testing.assert_array_equal(np.array([m.position for _, m in rb["/joint_states"]]),
                                  np.column_stack([recording.phi, recording.theta]))
    points = np.array([[m.point.x, m.point.y, m.point.z] for _, m in rb["/edm/point"]])
    np.testing.assert_array_equal(points, recording.edm_points.reshape(-1, 3))
    clouds = [cloud_points(m) for _, m in rb["/camera/points"]]
    assert len(clouds) == recording.n_positions
    for k, cloud in enumerate(clouds):
        xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]])
        np.testing.assert_allclose(xyz, recording.cam_points[k], atol=FLOAT32_TOL, rtol=0)


def test_a_scan_round_trips_as_point_cloud2(tmp_path):
    scene = rtsceres.Scene()
    scene.add_quad("wall", (-2.0, 10.0, 2.0), (4.0, 0.0, 0.0), (0.0, 0.0, -4.0), reflectivity=0.7)
    rts = rtsceres.VirtualRTS.preset("plt300", scene=scene)
    phi, theta = np.meshgrid(np.linspace(-0.35, 0.35, 9), np.linspace(1.45, 1.7, 7))
    from rtsceres.scene.scanning import scan

    result = scan(rts.truth, phi, theta, scene)
    valid = result.valid
    assert valid.sum() > 20 and (~valid).sum() > 0  # some rays miss the wall: they are left out
    path = tmp_path / "scan.mcap"
    scan_to_mcap(result, path, t=2.5)
    messages = decoded_with_mcap(path)
    assert [(topic, schema, t) for topic, schema, t, _ in messages] == [("/scan", "sensor_msgs/msg/PointCloud2",
                                                                          2_500_000_000)]
    msg = messages[0][3]
    assert [f.name for f in msg.fields] == ["x", "y", "z", "intensity"] and msg.width == valid.sum()
    raw = np.frombuffer(bytes(msg.data), dtype="<f4").reshape(-1, 4)
    # Independent: every point lies on the wall's plane y = 10 and on its EDM ray.
    np.testing.assert_allclose(raw[:, 1], 10.0, atol=FLOAT32_TOL * 10)
    np.testing.assert_allclose(raw[:, :3], result.points[valid], atol=FLOAT32_TOL * 10, rtol=0)
    np.testing.assert_allclose(raw[:, 3], result.intensity[valid], atol=1e-7)


def test_writes_are_atomic_and_refuse_to_replace(tmp_path):
    path = tmp_path / "run.mcap"
    with pytest.raises(RuntimeError):
        with McapWriter(path) as w:
            w.joint_state(0.0, 0.1, 0.2)
            raise RuntimeError("the run failed")
    assert not path.exists() and list(tmp_path.iterdir()) == []  # no file, no temporary left
    with McapWriter(path) as w:
        w.joint_state(0.0, 0.1, 0.2)
    with pytest.raises(FileExistsError):
        McapWriter(path)
    assert [m.message.position.tolist() for m in read_mcap(path)] == [[0.1, 0.2]]


def test_a_geocom_session_log_records_requests_points_and_images(tmp_path):
    from rtsceres.geocom.server import GeoComServer
    from rtsceres.viewer.session_log import SessionLog

    scene = rtsceres.Scene()
    scene.add_quad("wall", (-2.0, 8.0, 2.0), (4.0, 0.0, 0.0), (0.0, 0.0, -4.0),
                   texture=rtsceres.Checkerboard(8, 6), reflectivity=0.8)
    rts = rtsceres.VirtualRTS.preset("plt300", scene=scene)
    path = tmp_path / "session.mcap"
    with GeoComServer(rts, port=0) as server:
        log = SessionLog(server, path)
        with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
            f = s.makefile("rwb")

            def request(line):
                f.write(line.encode() + b"\r\n")
                f.flush()
                return f.readline().decode().strip()

            assert request("%R1Q,17021:1").endswith(":0")                # BAP_SetTargetType: reflectorless
            assert request("%R1Q,9027:0.05,1.55,0,0,0").endswith(":0")    # AUT_MakePositioning
            assert request("%R1Q,2008:1,1").endswith(":0")               # TMC_DoMeasure (distance)
            reply = request("%R1Q,2108:0,1")                             # TMC_GetSimpleMea
            assert reply.split(":")[1].startswith("0,"), reply
            assert request("%R1Q,23623:0").endswith(":0")                # CAM_TakeImage
        log.close()
        image = server.instrument.images.read(server.instrument.images.files()[-1].name)
    assert path.exists()
    rb, types = read_with_rosbags(path)
    assert types["/geocom"] == "std_msgs/msg/String" and len(rb["/geocom"]) == 5
    assert rb["/geocom"][3][1].data == f"%R1Q,2108:0,1 -> {reply}"
    phi, theta = np.array(rb["/joint_states"][-1][1].position)
    distance = float(reply.split(",")[-1])
    T = np.asarray(rts.truth.tool_pose("edm", phi, theta))
    (_, point), *_ = rb["/edm/point"]
    # The logged point lies on the EDM ray at the pointing, at the distance the client got.
    np.testing.assert_allclose([point.point.x, point.point.y, point.point.z], T[:3, 3] + distance * T[:3, 2],
                               atol=1e-9)
    assert abs(point.point.y - 8.0) < 1e-6  # on the wall: the EDM hit it
    from PIL import Image
    import io

    expected = np.asarray(Image.open(io.BytesIO(image)).convert("L"))
    (_, img), = rb["/camera/image"]
    assert img.encoding == "mono8" and (img.height, img.width) == expected.shape
    np.testing.assert_array_equal(np.asarray(img.data).reshape(expected.shape), expected)
    assert types["/camera/camera_info"] == "sensor_msgs/msg/CameraInfo"
    # The tf tree of the log is the URDF's at the logged pointing.
    tf = {t.child_frame_id: t for t in rb["/tf"][-1][1].transforms}
    expected_alidade = link_poses(joint_origins(rts.truth), phi, theta)["alidade"]
    v = tf["alidade"].transform.translation
    np.testing.assert_allclose([v.x, v.y, v.z], expected_alidade[:3, 3], atol=ROTATION_TOL)


def test_to_mcap_writes_a_recording_file_with_the_models_transforms(tmp_path):
    from rtsceres.cli.commands import main

    rts = rtsceres.VirtualRTS.preset("plt300")
    model = tmp_path / "model.json"
    rtsceres.save_model(rts.truth, str(model))
    csv = tmp_path / "rec.csv"
    rtsceres.record(rts, n_per_joint=3).save_csv(csv)
    out = tmp_path / "rec.mcap"
    assert main(["to-mcap", str(csv), "--model", str(model), "--out", str(out)]) == 0
    assert main(["to-mcap", str(csv), "--out", str(out)]) == 2   # no silent replacement
    recording = rtsceres.Recording.load_csv(csv)
    topics = by_topic(read_mcap(out))
    assert len(topics["/tf"]) == recording.n_positions and len(topics["/tf_static"]) == 1
    k = recording.n_positions - 1
    tf = {t.child_frame_id: t for t in topics["/tf"][k].message.transforms}
    v = tf["alidade"].transform.translation
    expected = link_poses(joint_origins(rts.truth), recording.phi[k], recording.theta[k])["alidade"]
    np.testing.assert_allclose([v.x, v.y, v.z], expected[:3, 3], atol=ROTATION_TOL)
    assert topics["/joint_states"][k].time == float(k)
