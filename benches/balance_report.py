#!/usr/bin/env python3
"""One line of benches/balance.sh from a run's balance.csv and summary.json: imbalance of the
measured busy times (max/mean - 1) mean and worst over windows, worst after the warm-up,
time per step (wall over steps) and its spread (max/min - 1 of the per-window means after
the warm-up), and how often the faces moved."""
import csv, json, sys

out, label, warm = sys.argv[1], sys.argv[2], int(sys.argv[3])
s = json.load(open(f"{out}/summary.json"))
rows = list(csv.DictReader(open(f"{out}/balance.csv")))
imb = [float(r["imbalance"]) for r in rows]
late = imb[warm:] or imb
per_step = [float(r["step_seconds"]) for r in rows][warm:] or [0.0]
spread = max(per_step) / min(per_step) - 1 if min(per_step) > 0 else float("nan")
ms = 1e3 * s["wall_time_s"] / max(s["steps"], 1)
moves = s["parallel"]["balance"]["moves"]
print(f"{label:28s} {100*sum(imb)/len(imb):8.1f}% {100*max(imb):8.1f}% {100*max(late):9.1f}% "
      f"{ms:11.1f} {100*spread:8.1f}% {moves:6d}")
