"""What a mesh file may cost, checked before trimesh reads it (`Surface.from_file`).

- The bytes: a mesh file and the buffers a glTF file names are at most `MAX_MESH_FILE_BYTES`
  together. Every format read is one whose parsing costs in proportion to its bytes: OBJ, OFF,
  STL, PLY, GLB and glTF. Compressed and archive formats (3MF, ZIP, ...) can expand without a
  bound known beforehand and are refused with what to convert them to.
- The triangles: at most `MAX_MESH_TRIANGLES`. Where the file states its counts before its data
  (a binary STL's triangle count, a PLY's ``element vertex`` / ``element face`` lines) they are
  checked before loading, with the STL's against its size; the count trimesh reads is checked
  again after loading, before anything is built from it.

Every refusal is one line that names the file, what exceeds which bound, and what to do.
"""

from __future__ import annotations

import json
import os
import re

__all__ = ["MAX_MESH_FILE_BYTES", "MAX_MESH_TRIANGLES", "MESH_SUFFIXES", "check_mesh_file", "check_triangles"]

#: 512 MiB: a text OBJ of ~10 million triangles, a binary STL of ~10 million. What the ray caster
#: builds from a mesh is ~100 bytes per triangle, so with `MAX_MESH_TRIANGLES` a mesh costs at
#: most ~1 GiB, a quarter of `rtsceres.common.limits.MAX_OUTPUT_BYTES`.
MAX_MESH_FILE_BYTES = 512 * 2**20
#: Ten million triangles: a laser-scanned statue at millimetre detail has a few million.
MAX_MESH_TRIANGLES = 10_000_000
#: The formats whose reading is bounded by their size.
MESH_SUFFIXES = (".obj", ".off", ".stl", ".ply", ".glb", ".gltf")
_PLY_HEADER_BYTES = 64 * 1024


def _refuse(path: str, what: str) -> ValueError:
    return ValueError(f"mesh file {path!r}: {what}")


def check_triangles(path: str, count: int, what: str = "holds") -> None:
    if count > MAX_MESH_TRIANGLES:
        raise _refuse(path, f"{what} {count} triangles, more than MAX_MESH_TRIANGLES = {MAX_MESH_TRIANGLES}; "
                            "simplify (decimate) the mesh")


def _stl(path: str, size: int) -> None:
    with open(path, "rb") as f:
        head = f.read(84)
    if head[:5].lower() == b"solid" and size != 84 + 50 * int.from_bytes(head[80:84], "little"):
        return  # an ASCII STL: its cost is its size
    if len(head) < 84:
        raise _refuse(path, f"{size} bytes, too short for a binary STL (84 bytes of header)")
    count = int.from_bytes(head[80:84], "little")
    check_triangles(path, count, "declares")
    if size < 84 + 50 * count:
        raise _refuse(path, f"declares {count} triangles ({84 + 50 * count} bytes) but has {size} bytes: truncated?")


def _ply(path: str) -> None:
    with open(path, "rb") as f:
        head = f.read(_PLY_HEADER_BYTES)
    end = head.find(b"end_header")
    if end < 0:
        raise _refuse(path, f"no 'end_header' in its first {_PLY_HEADER_BYTES} bytes: not a PLY file, or a damaged one")
    for kind, count in re.findall(rb"element\s+(\w+)\s+(\d{1,30})", head[:end]):
        n = int(count)
        if kind == b"face":
            check_triangles(path, n, "declares")
        elif n > 3 * MAX_MESH_TRIANGLES:
            raise _refuse(path, f"declares {n} {kind.decode('ascii', 'replace')} elements, more than "
                                f"{3 * MAX_MESH_TRIANGLES}; simplify the mesh")


def _gltf_buffers(path: str, size: int) -> int:
    """The bytes of the external buffers a .gltf names (data: URIs are inside the file)."""
    try:
        with open(path, "rb") as f:
            doc = json.loads(f.read(size))
    except (ValueError, RecursionError):
        raise _refuse(path, "not a glTF JSON document (or nested too deeply)") from None
    total = 0
    for buffer in doc.get("buffers", []) if isinstance(doc, dict) else []:
        uri = buffer.get("uri") if isinstance(buffer, dict) else None
        if isinstance(uri, str) and not uri.startswith("data:"):
            external = os.path.join(os.path.dirname(path), uri)
            total += os.path.getsize(external) if os.path.isfile(external) else 0
    return total


def check_mesh_file(path: str) -> None:
    """ValueError if reading `path` could cost more than the module's bounds (its docstring)."""
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in MESH_SUFFIXES:
        raise _refuse(path, f"format {suffix or '(no suffix)'} is not one of {', '.join(MESH_SUFFIXES)} (formats "
                            "read in proportion to their size); convert it, e.g. to .ply or .obj")
    size = os.path.getsize(path)
    if suffix == ".gltf" and size <= MAX_MESH_FILE_BYTES:
        size += _gltf_buffers(path, size)
    if size > MAX_MESH_FILE_BYTES:
        raise _refuse(path, f"{size} bytes{' with its buffers' if suffix == '.gltf' else ''}, more than "
                            f"MAX_MESH_FILE_BYTES = {MAX_MESH_FILE_BYTES}; simplify (decimate) the mesh")
    if suffix == ".stl":
        _stl(path, size)
    elif suffix == ".ply":
        _ply(path)
