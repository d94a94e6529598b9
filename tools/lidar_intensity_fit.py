#!/usr/bin/env python3
"""Fits the LiDAR intensity of the generated materials and the HDL-64E preset against real
KITTI sweeps (docs/simulator.md, "The simulated HDL-64E beside the real one").

    python3 tools/lidar_intensity_fit.py KITTI/training [START_JSON]   # search from START
    python3 tools/lidar_intensity_fit.py KITTI/training --show [X_JSON] # one setting's table

KITTI/training is an object-detection layout (calib/, velodyne/, label_2/ or label/, frames
numbered from 000000). A setting is the reflectivity of each group of materials (written into
copies of the bundled urban and suburban scenes) and the preset's intensity_gain,
intensity_floor, intensity_noise and intensity_falloff_start_m (a rig file). Each setting
renders 3 frames of both scenes and is scored by the squared log ratios of the intensity rows
of `unicalib lidar compare` (in the image against the real crops; whole sweeps against the
real full sweeps' figures quoted in issue 30), zero shares offset by 0.03. The search is
coordinate-wise in log space, steps from x1.35 halving to x1.04. --show also prints the
per-class split (ground, labelled cars, the rest) of the real crops and the renders.
Needs numpy.
"""
import json, math, os, shutil, subprocess, sys, tempfile
import numpy as np

BIN = os.environ.get("BIN", "target/release/unicalib")
SCENES = "scenes"
REAL_FULL = dict(intensity_mean=0.265, intensity_median=0.28, intensity_p95=0.47,
                 intensity_zero_share=0.095, intensity_zero_share_beyond_40m=0.66)
GROUPS = {"asphalt": ["asphalt"], "paving": ["paving"], "wall": ["wall", "facade"],
          "paint": ["paint"], "veg": ["grass", "leaves"], "concrete": ["concrete"],
          "marking": ["lane_marking"], "post": ["trunk", "pole", "fence"]}
START = {"asphalt": 0.42, "paving": 0.4, "wall": 0.3, "paint": 0.3, "veg": 0.12,
         "concrete": 0.3, "marking": 0.45, "post": 0.4, "gain": 1.6, "floor": 0.075,
         "noise": 0.2, "r0": 25.0}
TMP = tempfile.mkdtemp(prefix="intensity_fit_")


def run(*args):
    return subprocess.run([BIN, *args], check=True, capture_output=True).stdout


def render(x):
    scn = os.path.join(TMP, "scenes")
    shutil.rmtree(scn, ignore_errors=True)
    os.makedirs(scn)
    for s in ["urban", "suburban"]:
        g = json.load(open(f"{SCENES}/{s}.gltf"))
        for m in g["materials"]:
            for k, prefixes in GROUPS.items():
                if any(m.get("name", "").startswith(p) for p in prefixes):
                    m["extras"]["lidar_reflectivity"] = min(x[k], 1.0)
        json.dump(g, open(f"{scn}/{s}.gltf", "w"))
        for f in os.listdir(SCENES):
            if f.startswith(s) and not f.endswith(".gltf"):
                os.symlink(os.path.abspath(f"{SCENES}/{f}"), f"{scn}/{f}")
    rig = os.path.join(TMP, "rig.toml")
    with open(rig, "w") as f:
        f.write(f"[lidar]\npreset = 'hdl64e'\nintensity_gain = {x['gain']}\n"
                f"intensity_floor = {x['floor']}\nintensity_noise = {x['noise']}\n"
                f"intensity_falloff_start_m = {x['r0']}\n")
    outs = {}
    for s in ["urban", "suburban"]:
        out = os.path.join(TMP, s)
        shutil.rmtree(out, ignore_errors=True)
        run("render", "--scene", f"{scn}/{s}.gltf", "--out", out, "--frames", "3", "--rig", rig)
        outs[s] = out
    return outs


def measure(real, outs):
    rows = {}
    for s, out in outs.items():
        a = json.loads(run("lidar", "compare", real, out, "--layout-a", "object", "--in-image", "--json"))
        b = json.loads(run("lidar", "compare", out, out, "--json"))
        rows[s + " in image"] = {k: (a["b"][k], a["a"][k]) for k in REAL_FULL}
        rows[s + " whole sweep"] = {k: (b["a"][k], v) for k, v in REAL_FULL.items()}
    return rows


def loss(rows):
    t = 0.0
    for r in rows.values():
        for k, (a, b) in r.items():
            if "zero" in k:
                a, b = a + 0.03, b + 0.03
            t += math.log(max(a, 1e-3) / max(b, 1e-3)) ** 2
    return t


def calib(path):
    d = {}
    for line in open(path):
        if ":" in line:
            k, v = line.split(":", 1)
            d[k] = np.array([float(x) for x in v.split()])
    tr = np.vstack([d["Tr_velo_to_cam"].reshape(3, 4), [0, 0, 0, 1]])
    r0 = np.eye(4)
    r0[:3, :3] = d["R0_rect"].reshape(3, 3)
    return r0 @ tr


def in_boxes(pc, labels):
    """Points (rectified camera frame) inside any labelled box, 10 cm of margin."""
    m = np.zeros(len(pc), bool)
    for line in labels:
        t = line.split()
        if not t or t[0] == "DontCare":
            continue
        h, w, l, x, y, z, ry = map(float, t[8:15])
        p = pc - np.array([x, y, z])
        c, s = np.cos(ry), np.sin(ry)
        bx, bz = c * p[:, 0] - s * p[:, 2], s * p[:, 0] + c * p[:, 2]
        m |= (np.abs(bx) <= l / 2 + 0.1) & (np.abs(bz) <= w / 2 + 0.1) & (p[:, 1] <= 0.1) & (p[:, 1] >= -h - 0.1)
    return m


def classes_real(root):
    parts = [[], [], []]
    labels = "label_2" if os.path.isdir(f"{root}/label_2") else "label"
    for f in sorted(os.listdir(f"{root}/velodyne")):
        k = f[:-4]
        p = np.fromfile(f"{root}/velodyne/{f}", dtype=np.float32).reshape(-1, 4)
        pc = (calib(f"{root}/calib/{k}.txt") @ np.c_[p[:, :3], np.ones(len(p))].T).T[:, :3]
        car = in_boxes(pc, open(f"{root}/{labels}/{k}.txt").read().strip().split("\n"))
        ground = (p[:, 2] < -1.45) & ~car
        for i, m in enumerate((ground, car, ~car & ~ground)):
            parts[i].append(p[m, 3])
    return [np.concatenate(x) for x in parts]


def classes_rendered(out):
    """Ground, moving objects (instance ids) and the rest, within +-40 deg ahead."""
    parts = [[], [], []]
    for f in sorted(os.listdir(f"{out}/velodyne")):
        p = np.fromfile(f"{out}/velodyne/{f}", dtype=np.float32).reshape(-1, 4)
        meta = np.fromfile(f"{out}/velodyne_meta/{f}", dtype=np.uint8)[16:].reshape(-1, 8)
        inst = meta[:, 6].astype(np.uint16) | (meta[:, 7].astype(np.uint16) << 8)
        keep = (p[:, 0] > 0) & (np.abs(np.degrees(np.arctan2(p[:, 1], p[:, 0]))) < 40)
        p, inst = p[keep], inst[keep]
        car = inst > 0
        ground = (p[:, 2] < -1.45) & ~car
        for i, m in enumerate((ground, car, ~car & ~ground)):
            parts[i].append(p[m, 3])
    return [np.concatenate(x) for x in parts]


def show(real, x):
    outs = render(x)
    rows = measure(real, outs)
    print(f"loss {loss(rows):.4f}")
    for g, r in rows.items():
        print(f"{g:22s} " + "  ".join(f"{k.replace('intensity_', '')} {a:.3f}/{b:.3f}" for k, (a, b) in r.items()))
    for name, parts in [("real", classes_real(real))] + [(s, classes_rendered(o)) for s, o in outs.items()]:
        print(name + ": " + "  ".join(
            f"{tag} median {np.median(i):.2f} p95 {np.quantile(i, .95):.2f} zero {(i == 0).mean():.3f}"
            for tag, i in zip(("ground", "cars", "rest"), parts)))


def search(real, x):
    cache = {}

    def f(y):
        key = json.dumps(y, sort_keys=True)
        if key not in cache:
            cache[key] = loss(measure(real, render(y)))
            print(f"{cache[key]:.4f} {json.dumps({k: round(v, 4) for k, v in y.items()})}", flush=True)
        return cache[key]

    best, step = f(x), 0.3
    while step > 0.04:
        improved = False
        for n in list(x):
            for m in (math.exp(step), math.exp(-step)):
                y = dict(x, **{n: x[n] * m})
                if f(y) < best:
                    best, x, improved = f(y), y, True
                    break
        if not improved:
            step /= 2
    print("best", json.dumps(x))


def main():
    args = sys.argv[1:]
    if not args:
        sys.exit(__doc__)
    real, rest = args[0], args[1:]
    if rest and rest[0] == "--show":
        show(real, json.loads(rest[1]) if len(rest) > 1 else START)
    else:
        search(real, json.loads(rest[0]) if rest else START)
    shutil.rmtree(TMP, ignore_errors=True)


if __name__ == "__main__":
    main()
