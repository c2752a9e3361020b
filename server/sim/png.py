"""Minimal 8-bit grayscale PNG encoder (stdlib zlib), so the simulator writes ``gray.png`` without an image library."""

from __future__ import annotations

import struct
import zlib

import numpy as np


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def encode_gray(image: np.ndarray) -> bytes:
    """PNG bytes of an H x W uint8 image."""
    img = np.ascontiguousarray(image)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise ValueError(f"expected an H x W uint8 image, got {img.dtype} {img.shape}")
    h, w = img.shape
    rows = np.hstack([np.zeros((h, 1), np.uint8), img])  # filter type 0 on every scanline
    header = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", header)
        + _chunk(b"IDAT", zlib.compress(rows.tobytes(), 6))
        + _chunk(b"IEND", b"")
    )
