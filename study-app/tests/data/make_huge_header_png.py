#!/usr/bin/env python3
"""Writes huge-header.png: 70-odd bytes whose header (IHDR) claims a 50,000 x 50,000 RGBA
image (10 GB decoded) over a one-byte image stream. The study app must refuse it from the
header, before decoding. Standard library only:
    python3 study-app/tests/data/make_huge_header_png.py
"""
import pathlib
import struct
import zlib


def chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


ihdr = struct.pack(">IIBBBBB", 50_000, 50_000, 8, 6, 0, 0, 0)  # 8-bit RGBA, no interlace
png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0")) + chunk(b"IEND", b"")
out = pathlib.Path(__file__).with_name("huge-header.png")
out.write_bytes(png)
print(f"wrote {out} ({len(png)} bytes)")
