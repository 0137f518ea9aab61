"""FTR over TCP (geocompy for the requests, its parsers where they follow the reference): listing,
block download, deletion, the in-memory image store's bounds, names that are never paths, and the
-v log's reasons."""

import json
import os

import numpy as np
import pytest

import rtsceres
from rtsceres.geocom import GeoComServer
from rtsceres.geocom import image_store
from rtsceres.scene import rendering
from rtsceres.geocom.image_store import ImageStore
from rtsceres.geocom.driver import GeoComRTS
from rtsceres.geocom.rpc_camera import take_picture
from rtsceres.geocom.rpc_file_transfer import MAX_BLOCK_SIZE
from rtsceres.scene.png import encode_png
from rtsceres.scene.scene_file import load_scene

pytest.importorskip("geocompy")
from geocompy.communication import open_socket  # noqa: E402
from geocompy.geo import GeoCom  # noqa: E402
from geocompy.geo.gctypes import GeoComCode  # noqa: E402

CAMERA = rtsceres.CameraIntrinsics(fu=300.0, fv=300.0, cu=31.5, cv=23.5, skew=0.0, width=64, height=48)


def _scene():
    scene = rtsceres.Scene()
    scene.add_quad("wall", (-3.0, 9.5, 3.0), (6.0, 0.0, 0.0), (0.0, 0.0, -6.0), texture=rtsceres.Checkerboard(8, 8))
    return scene


@pytest.fixture()
def served(tmp_path):
    lines = []
    sim = rtsceres.VirtualRTS(camera=CAMERA, scene=_scene())
    with GeoComServer(sim, port=0) as server:
        server.instrument.log = lines.append
        with open_socket("127.0.0.1", server.port, "tcp", timeout=10) as conn:
            yield GeoCom(conn), server, lines


def _block(tps, k):
    return tps.ftr.download(k)   # geocompy's own decoding of a block


def _listing(tps):
    assert tps.ftr.setup_listing().error == GeoComCode.OK
    out, following = [], False
    for _ in range(100):
        r = tps.ftr.list(following)
        assert r.error == GeoComCode.OK
        last, name, size, _ = r.params
        if name:
            out.append((name, size))
        if last:
            break
        following = True
    assert tps.ftr.list(True).error == GeoComCode.FTR_INVALIDINPUT   # read past the end
    assert tps.ftr.abort_listing().error == GeoComCode.OK
    return out


def test_list_download_and_delete_images_kept_in_memory(served):
    tps, server, _ = served
    assert _listing(tps) == []
    for k in range(3):
        assert tps.cam.set_actual_image_name("img", k).error == GeoComCode.OK
        assert tps.cam.take_image().error == GeoComCode.OK
    files = _listing(tps)
    assert [n for n, _ in files] == ["img_0.png", "img_1.png", "img_2.png"]
    blocks = tps.ftr.setup_download("img_1.png", MAX_BLOCK_SIZE)
    assert blocks.error == GeoComCode.OK
    data = b"".join(_block(tps, k).params for k in range(1, blocks.params + 1))
    assert len(data) == dict(files)["img_1.png"] and data[:8] == b"\x89PNG\r\n\x1a\n"
    assert data == server.instrument.images.read("img_1.png")
    assert _block(tps, blocks.params + 1).error == GeoComCode.FTR_WRONGFILEBLOCKNUMBER
    # one download at a time, as on an instrument
    assert tps.ftr.setup_download("img_0.png", 100).error == GeoComCode.NOTOK
    assert tps.ftr.abort_download().error == GeoComCode.OK
    assert _block(tps, 1).error == GeoComCode.FTR_MISSINGSETUP
    assert tps.ftr.setup_download("img_0.png", MAX_BLOCK_SIZE + 1).error == GeoComCode.FTR_INVALIDINPUT
    assert tps.ftr.setup_download("nothere.png", 100).error == GeoComCode.FTR_FILEACCESS
    r = tps.ftr.delete("img_?.png", None)
    assert r.error == GeoComCode.OK and r.params == 3
    assert _listing(tps) == []


@pytest.mark.parametrize("name", ["../x.png", "/etc/passwd", "a/b.png", "..", ".hidden", "a\\\\b"])
def test_ftr_names_are_file_names_never_paths(served, name):
    tps, _, lines = served
    assert tps.ftr.setup_download(name, 100).error == GeoComCode.IVPARAM
    assert tps.ftr.setup_listing(path=name).error == GeoComCode.IVPARAM
    assert tps.ftr.delete(name).error == GeoComCode.IVPARAM
    assert "never a path" in lines[-1]


def test_an_output_directory_serves_only_its_own_plain_files(tmp_path):
    out, outside = tmp_path / "out", tmp_path / "secret.png"
    out.mkdir()
    outside.write_bytes(b"secret")
    os.symlink(outside, out / "link.png")         # a link out of the directory: never served
    (out / "sub").mkdir()
    sim = rtsceres.VirtualRTS(camera=CAMERA, scene=_scene())
    with GeoComServer(sim, port=0, output_dir=out) as server:
        with open_socket("127.0.0.1", server.port, "tcp", timeout=10) as conn:
            tps = GeoCom(conn)
            tps.cam.set_actual_image_name("pic", 4)
            assert tps.cam.take_image().error == GeoComCode.OK
            assert _listing(tps) == [("pic_4.png", (out / "pic_4.png").stat().st_size)]
            assert tps.ftr.setup_download("link.png", 100).error == GeoComCode.FTR_FILEACCESS
            assert tps.ftr.delete("*").params == 1   # its own image only
    assert sorted(os.listdir(out)) == ["link.png", "sub"] and outside.read_bytes() == b"secret"


def test_the_memory_store_is_bounded_and_drops_the_oldest(monkeypatch):
    monkeypatch.setattr(image_store, "MAX_STORED_IMAGES", 3)
    monkeypatch.setattr(image_store, "MAX_STORED_BYTES", 1000)
    store = ImageStore()
    for k in range(5):
        store.add(f"a{k}", bytes(100))
    assert [f.name for f in store.files()] == ["a2", "a3", "a4"]     # count bound: oldest dropped
    store.add("big", bytes(950))
    assert [f.name for f in store.files()] == ["big"]                # byte bound
    with pytest.raises(ValueError):
        store.add("huge", bytes(1001))
    with pytest.raises(FileExistsError):
        store.add("big", b"x")


def test_verbose_log_names_each_request_its_code_and_why(served):
    tps, _, lines = served
    tps.tmc.get_simple_measurement()
    assert lines[-1].startswith("2108 TMC_GetSimpleMea -> 1285 TMC_ANGLE_OK: no distance")
    tps.ftr.download(1)
    assert lines[-1].startswith("23304 FTR_Download -> 13060 FTR_MISSINGSETUP: no download set up")
    tps.request(65000)
    assert lines[-1] == "65000 (unknown) -> 3081 COM_PROC_UNAVAIL: this instrument has no such procedure"
    tps.tmc.get_angle()
    assert lines[-1] == "2107 TMC_GetAngle5 -> 0 OK"


def test_take_image_samples_come_from_the_setting(served):
    tps, server, _ = served
    renders = []
    original = rendering.render

    def spy(*args, **kwargs):
        renders.append(kwargs["samples"])
        return original(*args, **kwargs)

    rendering.render = spy
    try:
        tps.cam.set_actual_image_name("s", 0)
        tps.cam.take_image()
        tps.cam.set_camera_properties("R320X240", "JPEG", "BEST")
        tps.cam.take_image()
        server.instrument.image_samples = 9
        tps.cam.take_image()
    finally:
        rendering.render = original
    assert renders == [4, 16, 9]


def test_a_scene_file_that_declares_a_prism_twice_loads_one_prism(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"targets": [{"name": "P7", "xyz": [2.0, 30.0, 1.6]}],
                                "prisms": [{"name": "P7", "centre": [2.0, 30.0, 1.6], "diameter": 0.062}]}))
    scene = load_scene(path)
    assert scene.names == ("P7",) and [p.name for p in scene.prisms] == ["P7"] and scene.is_prism("P7")
    np.testing.assert_array_equal(scene["P7"].xyz, [2.0, 30.0, 1.6])
    path.write_text(json.dumps({"targets": [{"name": "P7", "xyz": [2.0, 30.0, 1.0]}],
                                "prisms": [{"name": "P7", "centre": [2.0, 30.0, 1.6], "diameter": 0.062}]}))
    with pytest.raises(ValueError, match="prisms\\[0\\].*already has a target 'P7'"):
        load_scene(path)


@pytest.mark.parametrize("block_size", [1, 97, MAX_BLOCK_SIZE])
def test_geocompys_own_ftr_download_gets_the_image_byte_exact(served, block_size):
    """geocompy's setup_download / download / abort_download, its own decoding of every block,
    give the bytes of the PNG the served camera renders in process at the same pointing."""
    tps, server, _ = served
    assert tps.aut.turn_to(0.05, 1.55).error == GeoComCode.OK
    assert tps.cam.set_actual_image_name("exact", 0).error == GeoComCode.OK
    assert tps.cam.take_image().error == GeoComCode.OK
    s = server.instrument
    expected = encode_png(take_picture(s, s._zoom_tools[0], s._motion.time.now))
    blocks = tps.ftr.setup_download("exact_0.png", block_size)
    assert blocks.error == GeoComCode.OK and blocks.params == -(-len(expected) // block_size)
    data = bytearray()
    for k in range(1, blocks.params + 1):
        r = tps.ftr.download(k)
        assert r.error == GeoComCode.OK and isinstance(r.params, bytes), r.response[:60]
        data += r.params
    assert tps.ftr.abort_download().error == GeoComCode.OK
    assert bytes(data) == expected


def test_the_driver_downloads_the_image_byte_exact():
    sim = rtsceres.VirtualRTS(camera=CAMERA, scene=_scene())
    with GeoComServer(sim, port=0) as server:
        with GeoComRTS(f"tcp://127.0.0.1:{server.port}") as rts:
            png = rts.image("drv", 3, block_size=100)
        assert png == server.instrument.images.read("drv_3.png") and png[:8] == b"\x89PNG\r\n\x1a\n"
