#!/usr/bin/env python3
"""A large-scene anchor for `unicalib bench render` and `tools/bench_embree.py`: a rolling
terrain of about a million triangles (docs/benchmarks.md, "On the AVX-512 machine, and a
million triangles").

    python3 tools/make_terrain.py /tmp/terrain/terrain.gltf [cells_x cells_y]

The heightfield spans x -200..200 m and y -100..100 m (unicalib's world: z up) with the
default 1000 x 500 cells, two triangles each. Its height stays within +-1.1 m, so the
bench rig's sensors (the ego at x = -80 m, y = -2.5 m, the LiDAR 1.73 m up) are above it and
their rays skim it at low angles, as over open ground. Needs numpy only; not a project
dependency (the file is a few tens of MB and not committed).
"""
import json
import os
import sys

import numpy as np

out = sys.argv[1] if len(sys.argv) > 1 else "/tmp/terrain/terrain.gltf"
nx = int(sys.argv[2]) if len(sys.argv) > 2 else 1000
ny = int(sys.argv[3]) if len(sys.argv) > 3 else 500
x = np.linspace(-200.0, 200.0, nx + 1)
y = np.linspace(-100.0, 100.0, ny + 1)
X, Y = np.meshgrid(x, y)  # rows: y, columns: x
Z = 0.8 * np.sin(0.11 * X) * np.cos(0.13 * Y) + 0.3 * np.sin(0.5 * X + 0.3 * Y)
# unicalib world (x, y, z) -> glTF (x, z, -y)
pos = np.stack([X, Z, -Y], -1).reshape(-1, 3).astype(np.float32)
i = np.arange(ny)[:, None] * (nx + 1) + np.arange(nx)[None, :]
a, b, c, d = i, i + 1, i + nx + 1, i + nx + 2
# Counter-clockwise seen from above (+z world; the axis change is a rotation, so +y glTF).
tris = np.stack([np.stack([a, b, c], -1), np.stack([b, d, c], -1)], -2).reshape(-1, 3)
idx = tris.astype(np.uint32)

os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
bin_name = os.path.splitext(os.path.basename(out))[0] + ".bin"
blob = pos.tobytes() + idx.tobytes()
gltf = {
    "asset": {"version": "2.0", "generator": "unicalib tools/make_terrain.py"},
    "scene": 0,
    "scenes": [{"nodes": [0]}],
    "nodes": [{"mesh": 0, "name": "terrain"}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
    "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.45, 0.4, 0.3, 1.0]}}],
    "buffers": [{"uri": bin_name, "byteLength": len(blob)}],
    "bufferViews": [
        {"buffer": 0, "byteOffset": 0, "byteLength": pos.nbytes, "target": 34962},
        {"buffer": 0, "byteOffset": pos.nbytes, "byteLength": idx.nbytes, "target": 34963},
    ],
    "accessors": [
        {"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3",
         "min": pos.min(0).tolist(), "max": pos.max(0).tolist()},
        {"bufferView": 1, "componentType": 5125, "count": idx.size, "type": "SCALAR"},
    ],
}
for path, data in ((os.path.join(os.path.dirname(os.path.abspath(out)), bin_name), blob),
                   (out, (json.dumps(gltf, indent=1) + "\n").encode())):
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)
print(json.dumps({"gltf": out, "triangles": len(idx), "vertices": len(pos)}))
