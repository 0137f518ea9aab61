"""What a mesh file may cost (`rtsceres.scene.mesh_limits`): its size, its declared
triangle counts and its format are checked before trimesh reads it, and the count read is
checked before anything is built; each refusal is one line naming the file."""

import json
import struct
import time

import pytest

import rtsceres
from rtsceres.scene import mesh_limits

pytest.importorskip("trimesh")

#: A refusal reads at most a header: far below what loading any of these files would take.
QUICK = 1.0  # s

OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n"


def _refused(path, match):
    scene = rtsceres.Scene()
    start = time.monotonic()
    with pytest.raises(ValueError, match=match) as refused:
        scene.add_mesh_file("m", path)
    assert time.monotonic() - start < QUICK
    message = str(refused.value)
    assert str(path) in message and "\n" not in message, message
    assert not scene.surfaces
    return message


def test_a_small_mesh_still_loads(tmp_path):
    (tmp_path / "m.obj").write_text(OBJ)
    surface = rtsceres.Scene().add_mesh_file("m", tmp_path / "m.obj")
    assert surface.triangles.shape == (2, 3)


def test_a_binary_stl_declaring_more_triangles_than_the_bound_is_refused_unread(tmp_path):
    path = tmp_path / "huge.stl"
    path.write_bytes(b"\0" * 80 + struct.pack("<I", 2**31) + b"\0" * 50)
    _refused(path, f"declares {2**31} triangles, more than MAX_MESH_TRIANGLES")


def test_a_binary_stl_shorter_than_its_declared_triangles_is_refused(tmp_path):
    path = tmp_path / "cut.stl"
    path.write_bytes(b"\0" * 80 + struct.pack("<I", 1000) + b"\0" * 50)
    _refused(path, "truncated")


def test_a_ply_header_declaring_too_many_faces_is_refused_unread(tmp_path):
    path = tmp_path / "huge.ply"
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                     b"property float y\nproperty float z\nelement face 99999999999\n"
                     b"property list uchar int vertex_indices\nend_header\n" + b"\0" * 64)
    _refused(path, "declares 99999999999 triangles")


def test_a_file_beyond_the_byte_bound_is_refused_by_its_size(tmp_path, monkeypatch):
    path = tmp_path / "m.obj"
    path.write_text(OBJ)
    monkeypatch.setattr(mesh_limits, "MAX_MESH_FILE_BYTES", len(OBJ) - 1)
    _refused(path, f"{len(OBJ)} bytes, more than MAX_MESH_FILE_BYTES")


def test_a_gltf_counts_its_external_buffers(tmp_path, monkeypatch):
    (tmp_path / "data.bin").write_bytes(b"\0" * 4096)
    path = tmp_path / "m.gltf"
    path.write_text(json.dumps({"asset": {"version": "2.0"}, "buffers": [{"uri": "data.bin", "byteLength": 4096}]}))
    monkeypatch.setattr(mesh_limits, "MAX_MESH_FILE_BYTES", 4096)
    _refused(path, "with its buffers, more than MAX_MESH_FILE_BYTES")


def test_the_triangles_read_are_counted_before_anything_is_built(tmp_path, monkeypatch):
    path = tmp_path / "m.obj"
    path.write_text(OBJ)
    monkeypatch.setattr(mesh_limits, "MAX_MESH_TRIANGLES", 1)
    _refused(path, "holds 2 triangles, more than MAX_MESH_TRIANGLES = 1")


@pytest.mark.parametrize("suffix", [".3mf", ".zip", ".dae", ""])
def test_formats_whose_cost_is_not_bounded_by_their_size_are_refused(tmp_path, suffix):
    path = tmp_path / f"m{suffix}"
    path.write_bytes(b"PK\3\4" + b"\0" * 100)
    _refused(path, "convert it")


def test_a_scene_file_names_the_field_and_the_mesh_file(tmp_path):
    path = tmp_path / "huge.stl"
    path.write_bytes(b"\0" * 80 + struct.pack("<I", 2**31) + b"\0" * 50)
    (tmp_path / "scene.json").write_text(json.dumps({"surfaces": [{"name": "s", "mesh_file": "huge.stl"}]}))
    with pytest.raises(ValueError) as refused:
        rtsceres.scene.scene_file.load_scene(tmp_path / "scene.json")
    message = str(refused.value)
    assert "scene.json" in message and "huge.stl" in message and "MAX_MESH_TRIANGLES" in message, message
