#!/usr/bin/env python3
"""Fits the ego body of KITTI's car (`EgoBody::kitti_passat`, crates/sim/src/rig.rs) to the
shadow it casts on real full HDL-64E sweeps (docs/simulator.md, "The simulated HDL-64E beside
the real one").

    python3 tools/ego_body_fit.py KITTI_FULL/training            # search from the start
    python3 tools/ego_body_fit.py KITTI_FULL/training --show X   # one setting's rows (JSON)

KITTI_FULL/training is an object-detection layout whose velodyne/ holds full sweeps (not
cropped to the image), such as the three frames of kuixu/kitti_object_vis on GitHub. The
car is four boxes in the vehicle frame (x forward, y left, z up from the ground; the LiDAR at
1.73 m above x = y = 0): the lower body, the cabin, the cabin's narrower rear and the bar
ahead of the LiDAR; a setting is where the roof ends ahead of and behind the LiDAR and the
bar's place and size. Each setting renders one frame of the bundled urban scene with the
default rig and those boxes, and is scored by the squared difference, in degrees, between the
simulated and the real `lowest_seen_elevation_deg` of `unicalib lidar compare` in every
10-degree sector (the real one clipped at the lowest elevation the simulated laser reaches
without a body), plus 10 x the squared difference of the lowest 8 rings' largest loss. The
search is coordinate-wise, steps from 0.1 m halving to 0.0125 m, within bounds that keep the
boxes a car's. The fitted setting is `EgoBody::kitti_passat`; its boxes are printed last.
The body's return probability is not fitted here (0.01 while searching): `kitti_passat`'s
0.045 puts the returns at 1.5-3 m at the real sweeps' 40 per sweep, measured after the fit.
"""
import atexit, json, os, shutil, subprocess, sys, tempfile

BIN = os.environ.get("BIN", "target/release/unicalib")
TMP = tempfile.mkdtemp(prefix="ego_body_fit_")
atexit.register(shutil.rmtree, TMP, True)
# The car's own shape is KITTI's Passat (4.8 x 1.8 m, roof at 1.47 m, the LiDAR at 1.73 m
# above its middle) and stays fixed; what is fitted is where the roof ends behind the LiDAR
# and ahead of it (its middle part, and behind a narrower part beyond it: a roof's rounded
# rear) and the bar ahead of the LiDAR that carries the cameras.
START = {"roof_front": 1.3, "roof_rear": 0.95, "roof_tail": 1.25, "roof_tail_half": 0.45,
         "bar_x": 0.45, "bar_half": 0.13, "bar_top": 1.665}


def boxes(x):
    return [
        [[-2.75, -0.91, 0.25], [2.02, 0.91, 0.95]],
        [[-x["roof_rear"], -0.74, 0.95], [x["roof_front"], 0.74, 1.47]],
        [[-x["roof_tail"], -x["roof_tail_half"], 0.95], [-x["roof_rear"], x["roof_tail_half"], 1.47]],
        [[x["bar_x"], -x["bar_half"], 1.47], [x["bar_x"] + 0.15, x["bar_half"], x["bar_top"]]],
    ]


def valid(x):
    return (0.3 < x["roof_front"] < 2.0 and 0.3 < x["roof_rear"] < x["roof_tail"] < 2.7 and 0.05 < x["roof_tail_half"] < 0.74
            and 0.0 < x["bar_x"] < 0.9 and 0.02 < x["bar_half"] < 0.9
            and 1.48 < x["bar_top"] < 1.72)


def stats(real, body):
    rig = os.path.join(TMP, "rig.toml")
    with open(rig, "w") as f:
        if body is None:
            f.write("[ego_body]\nkind = 'none'\n")
        else:
            f.write(f"[ego_body]\nkind = 'boxes'\nreturn_prob = 0.01\nboxes = {json.dumps(body)}\n")
    out = os.path.join(TMP, "render")
    shutil.rmtree(out, ignore_errors=True)  # render resumes a folder's finished frames
    subprocess.run([BIN, "render", "--scene", "scenes/urban.gltf", "--rig", rig, "--out", out,
                    "--frames", "1"], check=True, capture_output=True)
    j = json.loads(subprocess.run([BIN, "lidar", "compare", real, out, "--layout-a", "object",
                                   "--json"], check=True, capture_output=True).stdout)
    return j["a"], j["b"]


def score(real_stats, floor, sim):
    s = 0.0
    for r, f, b in zip(real_stats["lowest_seen_elevation_deg"], floor,
                       sim["lowest_seen_elevation_deg"]):
        if r is None or b is None:
            continue
        s += (b - max(r, f)) ** 2
    return s + 10.0 * (sim["lowest_rings_loss"] - real_stats["lowest_rings_loss"]) ** 2


def show(real_stats, floor, sim):
    print("sector  real  target  sim")
    for k, (r, f, b) in enumerate(zip(real_stats["lowest_seen_elevation_deg"], floor,
                                      sim["lowest_seen_elevation_deg"])):
        fmt = lambda v: "  n/a " if v is None else f"{v:6.2f}"
        print(f"{-180 + 10 * k:5d} {fmt(r)} {fmt(None if r is None else max(r, f))} {fmt(b)}")
    for k in ["lowest_rings_loss", "close_returns_per_sweep", "rear_share", "points_per_sweep"]:
        print(f"{k}: real {real_stats[k]:.3f}, sim {sim[k]:.3f}")


def main():
    real = sys.argv[1]
    real_stats, bare = stats(real, None)
    floor = [v if v is not None else -90.0 for v in bare["lowest_seen_elevation_deg"]]
    if "--show" in sys.argv:
        x = dict(START, **json.loads(sys.argv[sys.argv.index("--show") + 1]))
        _, sim = stats(real, boxes(x))
        show(real_stats, floor, sim)
        print(json.dumps(boxes(x)))
        return
    x = dict(START)
    best = score(real_stats, floor, stats(real, boxes(x))[1])
    print(f"start {best:.2f}", flush=True)
    step = 0.1
    while step >= 0.0125:
        improved = True
        while improved:
            improved = False
            for k in x:
                for sign in (1, -1):
                    y = dict(x, **{k: round(x[k] + sign * step, 4)})
                    if not valid(y):
                        continue
                    s = score(real_stats, floor, stats(real, boxes(y))[1])
                    if s < best - 1e-6:
                        x, best, improved = y, s, True
                        print(f"{k} = {y[k]}: {s:.2f}", flush=True)
                        break
        step /= 2
    print(json.dumps(x))
    _, sim = stats(real, boxes(x))
    show(real_stats, floor, sim)
    print(json.dumps(boxes(x)))


if __name__ == "__main__":
    main()
