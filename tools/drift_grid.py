#!/usr/bin/env python3
"""Chooses the tracker's settings on the validation drift runs by replaying their per-frame
estimates (`calibrate --track --track-from`) under each setting of a grid.

    python3 tools/drift_grid.py [RUNS_DIR DATASET ...]   (default: out/drift/val datasets/val-drift)

Several run folders, each with its dataset, pool: out/drift/val datasets/val-drift
out/drift/val-still datasets/val-still-drift scores the changes and the still drives together.
DRIFT_GRID='{"--track-z": [5.0], ...}' replaces those flags' lists (one value each: replay one
setting, e.g. on the test runs). JOBS (default 2) settings are replayed at once.
Ranks settings by: changes missed, then false alarms, then the mean detection delay, then the
mean error at the last frame. The replay keeps each frame's estimate as the run made it
(calibrated from that run's track; the flow is not run again), so the ranking is exact for the tracker and approximate
for the whole loop.
"""
import itertools
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor

BIN = os.environ.get("BIN", "target/release/unicalib")
GRID = {
    "--track-window": [6, 8, 10],
    "--track-z": [3.0, 4.0, 5.0, 6.0],
    "--track-confirm": [2, 3],
    "--track-min-translation-cm": [1.5, 2.0, 2.5, 3.0],
    "--track-serial-correlation": ["true"],
}


def main():
    GRID.update(json.loads(os.environ.get("DRIFT_GRID", "{}")))
    args = sys.argv[1:] or ["out/drift/val", "datasets/val-drift"]
    if len(args) % 2:
        sys.exit("give run folders and datasets in pairs: RUNS_DIR DATASET ...")
    seqs = [(os.path.join(runs, s), os.path.join(data, "sequences", s))
            for runs, data in zip(args[::2], args[1::2])
            for s in sorted(os.listdir(runs)) if os.path.exists(os.path.join(runs, s, "track.json"))]
    keys = list(GRID)
    with tempfile.TemporaryDirectory() as tmp:
        def score(job):
            n, values = job
            flags = [x for k, v in zip(keys, values) for x in (k, str(v))]
            missed = fa = 0
            delays, finals = [], []
            for i, (run, seq) in enumerate(seqs):
                out = os.path.join(tmp, f"{n}-{i}")
                cmd = [BIN, "calibrate", "--data", seq, "--gt",
                       "--init", "0,0,0,0,0,0", "--track", "--track-from",
                       os.path.join(run, "track.json"), "--out", out] + flags
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                with open(os.path.join(out, "track.json")) as f:
                    sc = json.load(f)["score"]
                fa += sc["false_alarms"]
                finals.append(sc["final_error"])
                for c in sc["changes"]:
                    if c["delay_s"] is None:
                        missed += 1
                    else:
                        delays.append(c["delay_s"])
            mean_delay = sum(delays) / len(delays) if delays else float("inf")
            final = [sum(e[i] for e in finals) / len(finals) for i in (0, 1)]
            return (missed, fa, mean_delay, final[1], final[0], " ".join(flags))

        jobs = list(enumerate(itertools.product(*GRID.values())))
        with ThreadPoolExecutor(int(os.environ.get("JOBS", "2"))) as pool:
            results = list(pool.map(score, jobs))
    results.sort()
    print("missed | false alarms | mean delay s | final error cm / deg | settings")
    for r in results[:15]:
        print(f"{r[0]} | {r[1]} | {r[2]:.2f} | {r[3]:.2f} / {r[4]:.3f} | {r[5]}")


if __name__ == "__main__":
    main()
