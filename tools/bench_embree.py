#!/usr/bin/env python3
"""Side-by-side anchor for `unicalib bench render`: the same camera and LiDAR rays cast with
Embree 4 through Open3D's RaycastingScene (geometry only: no shading, textures or motion).

Not a project dependency. Run it from a throwaway venv:
    python3 -m venv /tmp/benchvenv && /tmp/benchvenv/bin/pip install numpy open3d-cpu trimesh
    /tmp/benchvenv/bin/python tools/bench_embree.py scenes/urban.gltf
It prints JSON with Mrays/s on 1 and 2 threads for the rig of `unicalib bench render` at its
first frame (ego at the scene's start, KITTI sequence 00 camera and extrinsic, HDL-64E).
"""
import json, sys, time
import numpy as np
import open3d as o3d
import trimesh

scene_path = sys.argv[1] if len(sys.argv) > 1 else "scenes/urban.gltf"
mesh = trimesh.load(scene_path, force="mesh")  # glTF frame (y up), all nodes at rest
verts = np.asarray(mesh.vertices, dtype=np.float32)
tris = np.asarray(mesh.faces, dtype=np.uint32)
rs = o3d.t.geometry.RaycastingScene()
rs.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(tris))

def world_to_gltf(v):  # unicalib world (z up) -> glTF (y up): (x, y, z) -> (x, z, -y)
    return np.stack([v[..., 0], v[..., 2], -v[..., 1]], axis=-1)

# KITTI 00 camera 2 and extrinsic, as in crates/core/src/sensor/kitti_00.rs.
tr = np.array([4.276802385584e-04, -9.999672484946e-01, -8.084491683471e-03, -1.198459927713e-02,
               -7.210626507497e-03, 8.081198471645e-03, -9.999413164504e-01, -5.403984729748e-02,
               9.999738645903e-01, 4.859485810390e-04, -7.206933692422e-03, -2.921968648686e-01]).reshape(3, 4)
u, _, vt = np.linalg.svd(tr[:, :3]); R_cl = u @ vt
fx, cx, cy = 718.856, 607.1928, 185.2157
t_cl = tr[:, 3] + np.array([(45.38225 - cx * 0.003779761) / fx, (-0.1130887 - cy * 0.003779761) / fx, 0.003779761])
lidar_pos = np.array([-80.0, -2.5, 1.73])  # ego start + mounting height
R_lc = R_cl.T
cam_pos = lidar_pos + R_lc @ (-t_cl)
W, H = 1241, 376
uu, vv = np.meshgrid(np.arange(W), np.arange(H))
d_cam = np.stack([(uu - cx) / fx, (vv - cy) / fx, np.ones_like(uu, dtype=float)], -1).reshape(-1, 3)
d_world = d_cam @ R_lc.T
cam_rays = np.concatenate([np.broadcast_to(world_to_gltf(cam_pos), d_world.shape), world_to_gltf(d_world)], 1).astype(np.float32)

el = np.concatenate([2.0 - np.arange(32) * (10.33 / 31), -8.83 - np.arange(32) * (15.97 / 31)])
az = np.pi - 2 * np.pi * np.arange(2083) / 2083
E, A = np.meshgrid(np.radians(el), az)
d_l = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
lid_rays = np.concatenate([np.broadcast_to(world_to_gltf(lidar_pos), d_l.shape), world_to_gltf(d_l)], 1).astype(np.float32)

def rate(rays, threads, reps=5):
    t = o3d.core.Tensor(rays)
    rs.cast_rays(t, nthreads=threads)  # warm-up
    best = []
    for _ in range(reps):
        s = time.perf_counter(); out = rs.cast_rays(t, nthreads=threads); best.append(time.perf_counter() - s)
    best.sort()
    return len(rays) / best[len(best) // 2] / 1e6, out

res = {"scene": scene_path, "triangles": int(len(tris)), "engine": "Embree via Open3D " + o3d.__version__}
for th in (1, 2):
    c, out = rate(cam_rays, th)
    l, _ = rate(lid_rays, th)
    res[f"camera_mrays_per_s_{th}t"] = c
    res[f"lidar_mrays_per_s_{th}t"] = l
    res[f"frame_ms_{th}t"] = (len(cam_rays) / c + len(lid_rays) / l) / 1e3
hit = np.isfinite(out["t_hit"].numpy())
res["camera_hit_fraction"] = float(hit.mean())
print(json.dumps(res, indent=2))
