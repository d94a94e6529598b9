#!/usr/bin/env python3
"""Chooses the tracker's settings on the validation drift runs by replaying their per-frame
estimates (`calibrate --track --track-from`) under each setting of a grid.

    python3 tools/drift_grid.py [RUNS_DIR=out/drift/val] [DATASET=datasets/val-drift]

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

BIN = os.environ.get("BIN", "target/release/unicalib")
GRID = {
    "--track-window": [6, 8, 10],
    "--track-z": [2.0, 3.0, 4.0, 5.0, 6.0],
    "--track-confirm": [1, 2],
    "--track-min-translation-cm": [1.0, 1.5, 2.5],
    "--track-serial-correlation": ["false", "true"],
}


def main():
    runs = sys.argv[1] if len(sys.argv) > 1 else "out/drift/val"
    data = sys.argv[2] if len(sys.argv) > 2 else "datasets/val-drift"
    seqs = sorted(s for s in os.listdir(runs) if os.path.exists(os.path.join(runs, s, "track.json")))
    results = []
    keys = list(GRID)
    with tempfile.TemporaryDirectory() as tmp:
        for values in itertools.product(*GRID.values()):
            flags = [x for k, v in zip(keys, values) for x in (k, str(v))]
            missed = fa = 0
            delays, finals = [], []
            for s in seqs:
                out = os.path.join(tmp, s)
                cmd = [BIN, "calibrate", "--data", os.path.join(data, "sequences", s), "--gt",
                       "--init", "0,0,0,0,0,0", "--track", "--track-from",
                       os.path.join(runs, s, "track.json"), "--out", out] + flags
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
            results.append((missed, fa, mean_delay, final[1], final[0], " ".join(flags)))
    results.sort()
    print("missed | false alarms | mean delay s | final error cm / deg | settings")
    for r in results[:15]:
        print(f"{r[0]} | {r[1]} | {r[2]:.2f} | {r[3]:.2f} / {r[4]:.3f} | {r[5]}")


if __name__ == "__main__":
    main()
