#!/usr/bin/env bash
# Ray throughput beside Embree, interleaved: per round and scene, `unicalib bench render` on 1
# and 2 threads, then tools/bench_embree.py (Embree 4 through Open3D). One line per run.
#   ROUNDS=2 PYTHON=/tmp/benchvenv/bin/python tools/bench-render-side-by-side.sh scenes/urban.gltf /tmp/terrain/terrain.gltf
# The venv: python3 -m venv /tmp/benchvenv && /tmp/benchvenv/bin/pip install numpy open3d-cpu trimesh
set -euo pipefail
cd "$(dirname "$0")/.."
UNICALIB=${UNICALIB:-target/release/unicalib}
PYTHON=${PYTHON:-python3}
ROUNDS=${ROUNDS:-2}
export LD_LIBRARY_PATH=".deps/torch-wheel/torch/lib:.deps/torch-wheel/nvidia/cu13/lib:${LD_LIBRARY_PATH:-}"
[ $# -gt 0 ] || set -- scenes/urban.gltf
ours() {
  "$UNICALIB" --threads "$2" bench render --scene "$1" --frames 6 2>/dev/null | python3 -c "
import json, sys
d = json.load(sys.stdin)
print('unicalib $1 $2 threads: camera %.2f LiDAR %.2f Mrays/s, %.2f frames/s, load %.0f ms' % (
    d['camera_geometry_mrays_per_s'], d['lidar_geometry_mrays_per_s'], d['frames_per_s'], d['scene_load_ms']))"
}
for round in $(seq "$ROUNDS"); do
  for scene in "$@"; do
    ours "$scene" 1
    ours "$scene" 2
    "$PYTHON" tools/bench_embree.py "$scene" | python3 -c "
import json, sys
d = json.load(sys.stdin)
for t in (1, 2):
    print('Embree $scene %d threads: camera %.2f LiDAR %.2f Mrays/s' % (
        t, d['camera_mrays_per_s_%dt' % t], d['lidar_mrays_per_s_%dt' % t]))"
  done
done
