#!/usr/bin/env python3
"""Figures of the tsunami cases from their output folders (no h5py needed: gauges.csv and
summary.json only).

  benches/tsunami_report.py runup OUT          R/d of solitary_runup_2d against the law
  benches/tsunami_report.py building OUT       room flooding times, inflow volume, walls
"""
import csv
import json
import math
import sys


def rows(out):
    with open(f"{out}/gauges.csv") as f:
        return list(csv.DictReader(f))


def runup(out, h_over_d=0.0185, cot_beta=19.85, depth=0.2):
    r = rows(out)
    s = [(float(x["time_s"]), float(x["shoreline_m"])) for x in r]
    k = max(range(len(s)), key=lambda i: s[i][1])
    low = min(v for _, v in s[: k + 1])
    law = 2.831 * math.sqrt(cot_beta) * h_over_d ** 1.25
    for name, base in (("from the shoreline before the wave", low), ("from the still shoreline at t = 0", s[0][1])):
        rd = (s[k][1] - base) / cot_beta / depth
        print(f"R/d = {rd:.4f} {name} (law {law:.4f}: {100 * (rd / law - 1):+.1f} %), at t = {s[k][0]:.2f} s")


def building(out):
    r = rows(out)
    for col in [c for c in r[0] if c.startswith("room_")]:
        series = [(float(x["time_s"]), float(x[col])) for x in r]
        first = next((t for t, d in series if d > 0.1), None)
        top = max(d for _, d in series)
        when = f"floods (depth > 0.1 m) at t = {first:.2f} s" if first is not None else "stays dry"
        print(f"{col[:-2]}: {when}, largest flow depth {top:.2f} m")
    s = json.load(open(f"{out}/summary.json"))
    f = s["inflow"]
    print(f"water in {f['volume_in']:.0f} m³ against the record's {f['volume_expected']:.0f} m³ "
          f"({100 * (f['volume_in'] / f['volume_expected'] - 1):+.2f} %), {f['volume_removed']:.0f} m³ out")
    c = s["containment"]
    print(f"fluid through walls: {c['fluid_through_walls']} particle-steps (deepest {c['deepest_behind_face_dx']:.2f} dx), "
          f"{c['fluid_through_walls_at_end']} at the end; {s['steps']} steps in {s['wall_time_s']:.0f} s")


if __name__ == "__main__":
    {"runup": runup, "building": building}[sys.argv[1]](sys.argv[2])
