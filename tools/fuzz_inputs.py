#!/usr/bin/env python3
"""Feeds the built binary broken inputs and reports any that make it panic or hang.

Every bad input must end in a clear error (exit status 1 with a message), never a panic
(status 101), a signal or a hang. Three sweeps, each in a temporary folder, standard library only:

  files  a tiny rendered sequence with one file at a time truncated, emptied, filled with NaN,
         garbage or removed, then read by overlay, export, calibrate and eval (oracle, and the
         network without the points on moving objects)
  gltf   the bundled parking scene with 1-3 random JSON fields replaced or deleted, rendered
  bin    the same scene with random bytes of its .bin buffer flipped, NaN written or cut short
  folder a rig folder (rig.json, images/, scans/) with its files broken, read by every command
         that takes --layout folder; broken eval reports for `confidence fit` and `check`

    python3 tools/fuzz_inputs.py [--binary target/release/unicalib] [--seed 1] [--n 100] [SWEEP ...]

Exit status 1 if any input panicked or hung (its file is kept in the printed folder).
"""
import argparse, copy, json, os, random, re, shutil, struct, subprocess, sys, tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY_RIG = """seed = 3
[camera]
width = 160
height = 48
kitti_p = [90.0, 0, 79.5, 0, 0, 90.0, 23.5, 0, 0, 0, 1, 0]
[lidar]
preset = "vlp16"
columns = 360
"""


def run(binary, args, cwd, timeout=120):
    """(bad, status, last stderr line): bad when it panicked, died of a signal or hung."""
    try:
        p = subprocess.run([binary] + args, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return True, "timeout", ""
    last = (p.stderr.strip().splitlines() or [""])[-1][:160]
    return p.returncode == 101 or p.returncode < 0 or "panicked" in p.stderr, p.returncode, last


def nan_every(data, stride, offset=0):
    b = bytearray(data)
    for i in range(offset, len(b) - 3, stride):
        b[i:i + 4] = struct.pack("<f", float("nan"))
    return bytes(b)


def run_mutations(binary, work, base, case, mutations, commands, n, words):
    """Each of the first n mutations (file -> change, None to remove it) applied to a copy of
    `base`, then every command run on the copy ("D" in an argument stands for it); a copy that
    made a command panic or hang is kept. `words` of a command name it in the report."""
    failures = 0
    for name, (rel, f) in list(mutations.items())[:n]:
        d = os.path.join(work, case)
        shutil.rmtree(d, ignore_errors=True)
        shutil.copytree(base, d)
        path = os.path.join(d, rel)
        if f is None:
            os.remove(path)
        else:
            data = open(path, "rb").read()
            open(path, "wb").write(f(data))
        case_failures = 0
        for c in commands:
            args = [a.replace("D", d) if a.startswith("D") else a for a in c]
            bad, rc, msg = run(binary, args, work)
            case_failures += report(bad, f"{name}: {' '.join(c[:words])}", rc, msg)
        if case_failures:
            shutil.copytree(d, os.path.join(work, f"failed-{name.replace(' ', '-')}"))
        failures += case_failures
    return failures


def sweep_files(binary, work, rng, n):
    seq = os.path.join(work, "seq")
    bad, rc, msg = run(binary, ["render", "--scene", os.path.join(ROOT, "scenes/urban.gltf"),
                                "--frames", "2", "--out", seq, "--rig", "rig.toml"], work)
    if rc != 0:
        sys.exit(f"rendering the base sequence failed: {msg}")
    scan = "velodyne/000000.bin"
    mutations = {
        "scan truncated": (scan, lambda d: d[:-5]),
        "scan empty": (scan, lambda d: b""),
        "scan NaN": (scan, lambda d: nan_every(d, 16 * 7)),
        "scan zeros": (scan, lambda d: bytes(len(d))),
        "scan garbage": (scan, lambda d: bytes(rng.randrange(256) for _ in range(len(d)))),
        "point times truncated": ("velodyne_meta/000000.bin", lambda d: d[:len(d) // 2 + 3]),
        "image garbage": ("image_2/000000.png", lambda d: b"\x89PNG" + d[40:]),
        "image truncated": ("image_2/000000.png", lambda d: d[:len(d) // 3]),
        "depth truncated": ("depth_2/000000.exr", lambda d: d[:len(d) // 2]),
        "calib empty": ("calib.txt", lambda d: b""),
        "calib NaN": ("calib.txt", lambda d: d.replace(b"Tr: ", b"Tr: nan ", 1)),
        "calib scaled": ("calib.txt", lambda d: re.sub(rb"Tr:.*", b"Tr: 2 0 0 0 0 2 0 0 0 0 2 0", d)),
        "times garbage": ("times.txt", lambda d: b"abc\n"),
        "poses short": ("poses.txt", lambda d: b"1 2 3\n"),
        "sequence.json cut": ("sequence.json", lambda d: d[:len(d) // 2]),
        "instance mask truncated": ("instance_2/000000.png", lambda d: d[:len(d) // 3]),
        "point meta removed": ("velodyne_meta/000000.bin", None),
        "scan removed": (scan, None),
        "image removed": ("image_2/000000.png", None),
    }
    commands = [
        ["overlay", "--data", "D", "--out", "D/o.png"],
        ["export", "--data", "D", "--format", "ply", "--out", "D/x.ply"],
        ["calibrate", "--data", "D"],
        ["calibrate", "--data", "D", "--flow", "model", "--passes", "1"],
        ["eval", "--data", "D", "--protocol", "exp2", "--max-frames", "2", "--per-frame", "1"],
        ["eval", "--data", "D", "--flow", "model", "--passes", "1", "--max-frames", "1",
         "--per-frame", "1", "--drop-moving-points"],
    ]
    return run_mutations(binary, work, seq, "case", mutations, commands, n, words=1)


def sweep_gltf(binary, work, rng, n):
    base = json.load(open(os.path.join(ROOT, "scenes/parking.gltf")))
    for f in os.listdir(os.path.join(ROOT, "scenes")):
        if f.startswith("parking"):
            shutil.copy(os.path.join(ROOT, "scenes", f), work)

    def paths(o, prefix=()):
        items = o.items() if isinstance(o, dict) else enumerate(o) if isinstance(o, list) else None
        if items is None:
            yield prefix
            return
        for k, v in items:
            yield from paths(v, prefix + (k,))

    leaves = list(paths(base))
    values = [0, -1, 1, 3, 7, 200, 545, 2**31, 2**32 + 5, -10**9, 1e308, float("nan"), "x", None,
              [], {}, 0.5, 5120, 5121, 5123, 5125, 5126, "SCALAR", "VEC3", "VEC4", "MAT4",
              "LINEAR", "STEP", "CUBICSPLINE", "translation", "rotation", "scale", "weights"]
    failures = 0
    for i in range(n):
        d = copy.deepcopy(base)
        for _ in range(rng.randint(1, 3)):
            p = rng.choice(leaves)
            node = d
            try:
                for k in p[:-1]:
                    node = node[k]
                if rng.random() < 0.2:
                    del node[p[-1]]
                else:
                    node[p[-1]] = rng.choice(values)
            except (KeyError, IndexError, TypeError):
                pass
        scene = os.path.join(work, "m.gltf")
        json.dump(d, open(scene, "w"))
        bad, rc, msg = run(binary, ["render", "--scene", scene, "--frames", "2", "--out", "o",
                                    "--rig", "rig.toml"], work)
        failures += report(bad, f"gltf {i}", rc, msg)
        if bad:
            shutil.copy(scene, os.path.join(work, f"failed-{i}.gltf"))
    return failures


def sweep_bin(binary, work, rng, n):
    src = os.path.join(ROOT, "scenes/parking.bin")
    base = open(src, "rb").read()
    d = json.load(open(os.path.join(ROOT, "scenes/parking.gltf")))
    d["buffers"][0]["uri"] = "mb.bin"
    json.dump(d, open(os.path.join(work, "mb.gltf"), "w"))
    failures = 0
    for i in range(n):
        b = bytearray(base)
        r = rng.random()
        if r < 0.6:
            for _ in range(rng.randint(1, 50)):
                b[rng.randrange(len(b))] = rng.randrange(256)
        elif r < 0.8:
            b = bytearray(nan_every(b, 4 * rng.randint(50, 5000), 4 * rng.randrange(50)))
        else:
            b = b[:rng.randrange(len(b))]
        open(os.path.join(work, "mb.bin"), "wb").write(b)
        bad, rc, msg = run(binary, ["render", "--scene", "mb.gltf", "--frames", "1", "--out", "o",
                                    "--rig", "rig.toml"], work)
        failures += report(bad, f"bin {i}", rc, msg)
        if bad:
            shutil.copy(os.path.join(work, "mb.bin"), os.path.join(work, f"failed-{i}.bin"))
    return failures


def sweep_folder(binary, work, rng, n):
    """A rig folder (rig.json, images/, scans/) made from a rendered frame, with rig.json,
    the image or the scan broken, read by the commands that take --layout folder; and eval
    reports broken for `confidence fit` / `check`."""
    seq = os.path.join(work, "seq-folder")
    bad, rc, msg = run(binary, ["render", "--scene", os.path.join(ROOT, "scenes/urban.gltf"),
                                "--frames", "1", "--out", seq, "--rig", "rig.toml"], work)
    if rc != 0:
        sys.exit(f"rendering the base sequence failed: {msg}")
    base = os.path.join(work, "folder")
    os.makedirs(os.path.join(base, "images"))
    os.makedirs(os.path.join(base, "scans"))
    shutil.copy(os.path.join(seq, "image_2/000000.png"), os.path.join(base, "images/000000.png"))
    shutil.copy(os.path.join(seq, "velodyne/000000.bin"), os.path.join(base, "scans/000000.bin"))
    rig = {"camera": {"fx": 90.0, "fy": 90.0, "cx": 79.5, "cy": 23.5,
                      "distortion": [-0.2, 0.05, 0.001, -0.001, 0.0]},
           "cam_from_lidar": [0, -1, 0, 0, 0, 0, -1, -0.08, 1, 0, 0, -0.27]}
    json.dump(rig, open(os.path.join(base, "rig.json"), "w"))

    def rig_with(f):
        def change(data):
            r = json.loads(data)
            f(r)
            return json.dumps(r).encode()
        return change
    mutations = {
        "rig.json garbage": ("rig.json", lambda d: b"{\"camera\": [1, "),
        "rig.json empty": ("rig.json", lambda d: b""),
        "rig.json removed": ("rig.json", None),
        "focal length 0": ("rig.json", rig_with(lambda r: r["camera"].update(fx=0.0))),
        "focal length 1e300": ("rig.json", rig_with(lambda r: r["camera"].update(fy=1e300))),
        "principal point outside": ("rig.json", rig_with(lambda r: r["camera"].update(cx=-5e3))),
        "distortion of 3": ("rig.json", rig_with(lambda r: r["camera"].update(distortion=[0.1, 0.2, 0.3]))),
        "distortion huge": ("rig.json", rig_with(lambda r: r["camera"].update(distortion=[1e30, -1e30, 0, 0, 1e30]))),
        "extrinsic of 5": ("rig.json", rig_with(lambda r: r.update(cam_from_lidar=[1, 2, 3, 4, 5]))),
        "extrinsic scaled": ("rig.json", rig_with(lambda r: r.update(cam_from_lidar=[2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0]))),
        "extrinsic removed": ("rig.json", rig_with(lambda r: r.pop("cam_from_lidar"))),
        "unknown field": ("rig.json", rig_with(lambda r: r.update(lens="fisheye"))),
        "image garbage": ("images/000000.png", lambda d: b"\x89PNG" + d[40:]),
        "scan truncated": ("scans/000000.bin", lambda d: d[:-5]),
        "scan removed": ("scans/000000.bin", None),
    }
    commands = [
        ["overlay", "--layout", "folder", "--data", "D", "--out", "D/o.png"],
        ["export", "--layout", "folder", "--data", "D", "--format", "pcd", "--out", "D/x.pcd"],
        ["dataset", "stats", "--layout", "folder", "D"],
        ["calibrate", "--layout", "folder", "--data", "D", "--camera-depth", "learned", "--passes", "1"],
        ["calibrate", "--layout", "folder", "--data", "D", "--gt", "--flow", "oracle", "--out", "D/c"],
        ["eval", "--layout", "folder", "--data", "D", "--flow", "oracle", "--per-frame", "1", "--out", "D/e"],
    ]
    failures = run_mutations(binary, work, base, "case-folder", mutations, commands, n, words=2)
    reports = {
        "report garbage": b"{\"samples\": [1, 2",
        "report without samples": b"{}",
        "samples of the wrong shape": b"{\"samples\": [{\"frame\": 3}]}",
        "report empty": b"",
    }
    for name, data in list(reports.items())[:n]:
        path = os.path.join(work, "report.json")
        open(path, "wb").write(data)
        for c in (["confidence", "fit", "--report", path, "--out", os.path.join(work, "m.json")],
                  ["confidence", "check", "--report", path]):
            bad, rc, msg = run(binary, c, work)
            failures += report(bad, f"{name}: confidence {c[1]}", rc, msg)
    return failures


def report(bad, what, rc, msg):
    if bad or os.environ.get("VERBOSE"):
        print(f"{'PANIC/HANG' if bad else 'ok'}  {what}: status {rc}  {msg}", flush=True)
    return int(bad)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binary", default=os.path.join(ROOT, "target/release/unicalib"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--n", type=int, default=100, help="inputs per sweep")
    ap.add_argument("sweeps", nargs="*", default=["files", "gltf", "bin", "folder"])
    a = ap.parse_args()
    binary = os.path.abspath(a.binary)
    work = tempfile.mkdtemp(prefix="unicalib-fuzz-")
    open(os.path.join(work, "rig.toml"), "w").write(TINY_RIG)
    rng = random.Random(a.seed)
    sweeps = {"files": sweep_files, "gltf": sweep_gltf, "bin": sweep_bin, "folder": sweep_folder}
    failures = 0
    for s in a.sweeps:
        f = sweeps[s](binary, work, rng, a.n)
        print(f"{s}: {f} panics or hangs", flush=True)
        failures += f
    if failures:
        print(f"failing inputs kept in {work}")
        sys.exit(1)
    shutil.rmtree(work)


if __name__ == "__main__":
    main()
