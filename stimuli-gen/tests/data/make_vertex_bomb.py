#!/usr/bin/env python3
"""Writes vertex-bomb.gltf: a valid glTF 2.0 file of a few hundred bytes whose one mesh's
POSITION accessor claims 10^9 vertices over a 36-byte buffer. Reading it naively would
allocate 12 GB; stimuli-gen must refuse it from the declared count. Standard library only:
    python3 stimuli-gen/tests/data/make_vertex_bomb.py
"""
import base64
import json
import pathlib
import struct

triangle = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
document = {
    "asset": {"version": "2.0", "generator": "mien make_vertex_bomb.py"},
    "buffers": [
        {
            "byteLength": len(triangle),
            "uri": "data:application/octet-stream;base64," + base64.b64encode(triangle).decode(),
        }
    ],
    "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(triangle)}],
    "accessors": [
        {
            "bufferView": 0,
            "componentType": 5126,
            "count": 1_000_000_000,
            "type": "VEC3",
            "min": [0, 0, 0],
            "max": [1, 1, 0],
        }
    ],
    "meshes": [{"name": "head", "primitives": [{"attributes": {"POSITION": 0}}]}],
    "nodes": [{"mesh": 0}],
    "scenes": [{"nodes": [0]}],
    "scene": 0,
}
out = pathlib.Path(__file__).with_name("vertex-bomb.gltf")
out.write_text(json.dumps(document, indent=1) + "\n")
print(f"wrote {out} ({out.stat().st_size} bytes)")
