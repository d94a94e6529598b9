#!/usr/bin/env python3
"""One markdown row per eval report: samples, failures, means and medians, the passes alone.

    python3 tools/report_rows.py out/default/test-world/report.json ...
"""
import json
import sys

print("| report | samples | failures | mean cm / deg | median norm cm / geodesic deg | passes alone cm / deg | s per frame (network) |")
print("|---|---|---|---|---|---|---|")
for path in sys.argv[1:]:
    o = json.load(open(path))["overall"]
    s, b, t = o["summary"], o["before_edge"], o["mean_times"]
    n = s["count"] + o["failures"]
    passes = f'{b["trans_mean_cm"]:.2f} / {b["rot_mean_deg"]:.3f}' if b else ""
    print(
        f'| {path} | {n} | {o["failures"]} | {s["trans_mean_cm"]:.2f} / {s["rot_mean_deg"]:.3f} '
        f'| {s["trans_norm_cm"]["median"]:.2f} / {s["geodesic_deg"]["median"]:.3f} | {passes} '
        f'| {t["total_ms"] / 1000:.2f} ({t["network_ms"] / 1000:.2f}) |'
    )
