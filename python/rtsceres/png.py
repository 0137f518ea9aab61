"""A minimal PNG writer for 8- and 16-bit grayscale images (PNG specification, ISO/IEC 15948):
signature, IHDR, one zlib-compressed IDAT of filter-type-0 scanlines, IEND; written atomically."""

from __future__ import annotations

import struct
import zlib

import numpy as np

from rtsceres.atomic_files import atomic_open

__all__ = ["write_png"]

_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def write_png(path, image: np.ndarray, *, overwrite: bool = False) -> None:
    """Write a (H, W) uint8 or uint16 grayscale image to `path` (never replacing a file unless
    `overwrite`)."""
    img = np.asarray(image)
    if img.ndim != 2 or img.shape[0] < 1 or img.shape[1] < 1:
        raise ValueError(f"a grayscale PNG needs an image of shape (H, W), got {img.shape}")
    if img.dtype == np.uint8:
        depth, rows = 8, img
    elif img.dtype == np.uint16:
        depth, rows = 16, img.astype(">u2")   # PNG stores samples big-endian
    else:
        raise TypeError(f"write_png takes uint8 or uint16 images, got {img.dtype}; convert with to_uint")
    h, w = img.shape
    raw = np.empty((h, 1 + rows.nbytes // h), dtype=np.uint8)
    raw[:, 0] = 0                              # filter type 0 (None) on every scanline
    raw[:, 1:] = np.ascontiguousarray(rows).view(np.uint8).reshape(h, -1)
    ihdr = struct.pack(">IIBBBBB", w, h, depth, 0, 0, 0, 0)   # grayscale, deflate, no interlace
    with atomic_open(path, overwrite=overwrite, binary=True) as f:
        f.write(_SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(raw.tobytes(), 6))
                + _chunk(b"IEND", b""))
