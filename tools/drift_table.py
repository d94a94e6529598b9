#!/usr/bin/env python3
"""The extrinsic tracker's table from `calibrate --track --gt` runs (tools/drift-figures.sh).

    python3 tools/drift_table.py RUNS_DIR DATASET_DIR [--json]

RUNS_DIR holds one folder per sequence with its track.json; DATASET_DIR is the rendered
dataset (its sequences' render_job.json say what change was rendered). Prints one row per
sequence and the totals: detections, delays, false alarms per hour of driving, errors.
"""
import json
import math
import os
import sys


def change_text(job):
    c = job.get("extrinsic_change")
    if not c:
        return "none"
    rot = math.sqrt(sum(v * v for v in c.get("rotation_deg", [0, 0, 0])))
    tr = 100 * math.sqrt(sum(v * v for v in c.get("translation_m", [0, 0, 0])))
    parts = []
    if rot > 0:
        parts.append(f"{rot:.2f} deg")
    if tr > 0:
        parts.append(f"{tr:.1f} cm")
    kind = "jump" if c.get("ramp_s", 0) == 0 else f"ramp over {c['ramp_s']:g} s"
    return f"{' + '.join(parts)} {kind} at {c['at_s']:g} s"


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    if len(args) != 2:
        sys.exit(__doc__)
    runs, data = args
    rows = []
    for name in sorted(os.listdir(runs)):
        path = os.path.join(runs, name, "track.json")
        if not os.path.exists(path):
            continue
        with open(path) as f:
            t = json.load(f)
        with open(os.path.join(data, "sequences", name, "render_job.json")) as f:
            job = json.load(f)
        s = t["score"]
        rows.append((name, change_text(job), s, t))
    if "--json" in sys.argv:
        print(json.dumps([{"sequence": r[0], "change": r[1], "score": r[2]} for r in rows], indent=1))
        return
    print("| sequence | rendered change | detected | delay s | placed at (true) | false alarms | error before: deg / cm | error at the end: deg / cm |")
    print("|---|---|---|---|---|---|---|---|")
    total_s = fa = 0.0
    delays = []
    missed = 0
    for name, what, s, t in rows:
        total_s += s["duration_s"]
        fa += s["false_alarms"]
        det, delay, placed = "-", "-", "-"
        before = "-"
        if s["changes"]:
            c = s["changes"][0]
            first = c["first_frame"]
            errs = [r["error"] for r in t["truth"] if r["frame"] < first]
            if errs:
                before = f"{sum(e[0] for e in errs) / len(errs):.3f} / {sum(e[1] for e in errs) / len(errs):.2f}"
            if c["delay_s"] is None:
                det = "**missed**"
                missed += 1
            else:
                det = "yes"
                delay = f"{c['delay_s']:.1f}"
                delays.append(c["delay_s"])
                ev = [st["event"] for st in t["states"] if st.get("event") and st["frame"] == c["detected_frame"]]
                placed = f"{ev[0]['change_frame']} ({first})" if ev else "-"
        else:
            errs = [r["error"] for r in t["truth"]]
            before = f"{sum(e[0] for e in errs) / len(errs):.3f} / {sum(e[1] for e in errs) / len(errs):.2f}"
        fe = s["final_error"]
        print(f"| {name} | {what} | {det} | {delay} | {placed} | {s['false_alarms']} | {before} | {fe[0]:.3f} / {fe[1]:.2f} |")
    n_changes = sum(1 for r in rows if r[2]["changes"])
    print()
    delay = f"mean delay {sum(delays) / len(delays):.2f} s (max {max(delays):.1f})" if delays else "no delay (none detected)"
    rate = f"{3600 * fa / total_s:.0f} per hour" if total_s else "no driving"
    print(f"changes detected {n_changes - missed} of {n_changes}; {delay}; "
          f"false alarms {fa:.0f} in {total_s:.0f} s of driving ({rate})")


if __name__ == "__main__":
    main()
