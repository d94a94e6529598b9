#!/usr/bin/env python3
"""Side-by-side anchors for `unicalib bench pipeline` on the same frame: LiDAR projection in
numpy, IP-Basic's fill_in_fast / fill_in_multiscale written with OpenCV (as its authors do, from
the steps in the reference notes), and OpenCV's solvePnPRansac + solvePnPRefineLM on oracle
correspondences (0.5 px noise, 20% outliers). One thread.

Not a project dependency. Run from a throwaway venv with numpy and opencv-python-headless,
on frame 0 of `make demo`'s output:
    /tmp/benchvenv/bin/python tools/bench_opencv.py out/demo
"""
import json, sys, time
import numpy as np
import cv2

cv2.setNumThreads(1)
seq = sys.argv[1] if len(sys.argv) > 1 else "out/demo"
pts = np.fromfile(f"{seq}/velodyne/000000.bin", dtype=np.float32).reshape(-1, 4)
calib = {}
for line in open(f"{seq}/calib.txt"):
    k, v = line.split(":", 1)
    calib[k] = np.array([float(x) for x in v.split()])
P2 = calib["P2"].reshape(3, 4)
Tr = np.vstack([calib["Tr"].reshape(3, 4), [0, 0, 0, 1]])
K = P2[:, :3]
W, H = 1241, 376

def med(f, reps=20):
    f()
    ts = []
    for _ in range(reps):
        s = time.perf_counter(); f(); ts.append(time.perf_counter() - s)
    ts.sort()
    return ts[len(ts) // 2] * 1e3

def project(w=W, h=H, x0=0, y0=0):
    pc = (Tr @ np.hstack([pts[:, :3], np.ones((len(pts), 1), np.float32)]).T)[:3]
    front = pc[2] > 0.1
    pc = pc[:, front]
    uv = (P2[:, :3] @ pc)
    u = np.floor(uv[0] / uv[2] + 0.5).astype(np.int64) - x0
    v = np.floor(uv[1] / uv[2] + 0.5).astype(np.int64) - y0
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    d = np.zeros((h, w), np.float32)
    order = np.argsort(-pc[2, ok])  # far first, near overwrites
    d[v[ok][order], u[ok][order]] = pc[2, ok][order]
    return d

FULL5 = np.ones((5, 5), np.uint8); FULL7 = np.ones((7, 7), np.uint8); FULL9 = np.ones((9, 9), np.uint8)
FULL31 = np.ones((31, 31), np.uint8)
DIAMOND5 = np.array([[0,0,1,0,0],[0,1,1,1,0],[1,1,1,1,1],[0,1,1,1,0],[0,0,1,0,0]], np.uint8)
CROSS3 = np.array([[0,1,0],[1,1,1],[0,1,0]], np.uint8)
def cross(n):
    k = np.zeros((n, n), np.uint8); k[n // 2, :] = 1; k[:, n // 2] = 1; return k

def fill_fast(dm, extrapolate=False, blur="bilateral", max_depth=100.0):
    dm = dm.copy()
    valid = dm > 0.1
    dm[valid] = max_depth - dm[valid]
    dm = cv2.dilate(dm, DIAMOND5)
    dm = cv2.morphologyEx(dm, cv2.MORPH_CLOSE, FULL5)
    empty = dm < 0.1
    dil = cv2.dilate(dm, FULL7); dm[empty] = dil[empty]
    if extrapolate:
        top = np.argmax(dm > 0.1, axis=0)
        for c in range(dm.shape[1]):
            dm[0:top[c], c] = dm[top[c], c]
        empty = dm < 0.1
        dil = cv2.dilate(dm, FULL31); dm[empty] = dil[empty]
    dm = cv2.medianBlur(dm, 5)
    if blur == "bilateral":
        dm = cv2.bilateralFilter(dm, 5, 1.5, 2.0)
    elif blur == "gaussian":
        valid = dm > 0.1
        b = cv2.GaussianBlur(dm, (5, 5), 0); dm[valid] = b[valid]
    valid = dm > 0.1
    dm[valid] = max_depth - dm[valid]
    return dm

def fill_multiscale(dm, max_depth=100.0):
    d = dm.copy()
    near = (d > 0.1) & (d <= 15); medm = (d > 15) & (d <= 30); far = d > 30
    inv = d.copy(); v = inv > 0.1; inv[v] = max_depth - inv[v]
    df = cv2.dilate(inv * far, cross(3)); dmd = cv2.dilate(inv * medm, cross(5)); dn = cv2.dilate(inv * near, cross(7))
    s2 = inv.copy()
    for lay in (df, dmd, dn):
        m = lay > 0.1; s2[m] = lay[m]
    s3 = cv2.morphologyEx(s2, cv2.MORPH_CLOSE, FULL5)
    s4 = s3.copy(); b = cv2.medianBlur(s3, 5); v = s3 > 0.1; s4[v] = b[v]
    top = np.argmax(s4 > 0.1, axis=0); mask = np.ones_like(s4, bool)
    for c in range(s4.shape[1]): mask[0:top[c], c] = False
    e = (s4 <= 0.1) & mask; dil = cv2.dilate(s4, FULL9); s5 = s4.copy(); s5[e] = dil[e]
    top = np.argmax(s5 > 0.1, axis=0); mask = np.ones_like(s5, bool)
    for c in range(s5.shape[1]): mask[0:top[c], c] = False
    s7 = s5.copy()
    for _ in range(6):
        e = (s7 < 0.1) & mask; dil = cv2.dilate(s7, FULL5); s7[e] = dil[e]
    b = cv2.medianBlur(s7, 5); v = (s7 > 0.1) & mask; s7[v] = b[v]
    b = cv2.bilateralFilter(s7, 5, 0.5, 2.0); s7[v] = b[v]
    v = s7 > 0.1; s7[v] = max_depth - s7[v]
    return s7

res = {"frame": f"{seq}/velodyne/000000.bin", "opencv": cv2.__version__, "threads": 1}
for name, (w, h, x0, y0) in {"1241x376": (W, H, 0, 0), "960x320": (960, 320, (W - 960) // 2, H - 320)}.items():
    sparse = project(w, h, x0, y0)
    r = {"projection_ms": med(lambda: project(w, h, x0, y0))}
    r["fast_no_blur_ms"] = med(lambda: fill_fast(sparse, False, None))
    r["fast_timed_ms"] = med(lambda: fill_fast(sparse, True, "gaussian"))
    r["fast_bilateral_ms"] = med(lambda: fill_fast(sparse, False, "bilateral"))
    r["multiscale_ms"] = med(lambda: fill_multiscale(sparse), 5)
    res[name] = r

# PnP on oracle correspondences: every projected point, its true pixel + noise / outliers.
rng = np.random.default_rng(0)
ang = np.radians([2.0, -3.0, 1.5]); t = np.array([0.05, -0.08, 0.06])
Rd, _ = cv2.Rodrigues(ang)
Xc = (Tr @ np.hstack([pts[:, :3], np.ones((len(pts), 1), np.float32)]).T)[:3].T
Xi = (Rd.T @ (Xc - t).T).T  # points in the perturbed (initial) camera frame
uvt = (K @ Xc.T).T
keep = (Xc[:, 2] > 1) & (Xi[:, 2] > 1)
uv = uvt[keep, :2] / uvt[keep, 2:3]
inim = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
n = int(sys.argv[2]) if len(sys.argv) > 2 else 16854  # unicalib's LiDAR pixel count on this frame
sel = rng.permutation(int(inim.sum()))[:n]
X = Xi[keep][inim][sel].astype(np.float64)
uv = uv[inim][sel]
uv = uv + rng.normal(0, 0.5, uv.shape)
out = rng.random(len(uv)) < 0.2
uv[out] += rng.uniform(-30, 30, (out.sum(), 2))
def pnp():
    ok, rv, tv, inl = cv2.solvePnPRansac(X, uv, K, None, iterationsCount=100, reprojectionError=3.0, confidence=0.999, flags=cv2.SOLVEPNP_AP3P)
    rv, tv = cv2.solvePnPRefineLM(X[inl[:, 0]], uv[inl[:, 0]], K, None, rv, tv)
    return rv, tv
res["pnp_correspondences"] = int(len(X))
res["pnp_ms"] = med(pnp)
rv, tv = pnp()
Re, _ = cv2.Rodrigues(rv)
res["pnp_rot_err_deg"] = float(np.degrees(np.linalg.norm(cv2.Rodrigues(Re @ Rd.T)[0])))
res["pnp_trans_err_cm"] = float(np.linalg.norm(tv.ravel() - t) * 100)
print(json.dumps(res, indent=2))
