#!/usr/bin/env python3
"""Water in the rooms of cases/site_flood_3d, counted from a run's snapshots.

    site_report.py OUT        prints, per snapshot, the fluid particles in each room of the
                              two buildings and how many fluid centres are inside a wall
                              (more than dx/2 into a building's walls, partition, floor or
                              roof), and exits 1 if the closed room (B north) ever holds
                              water or a fluid centre is inside a wall.
"""
import json
import os
import sys

import snapshots  # benches/snapshots.py, the shared reader of the per-rank pieces
import numpy as np

out = sys.argv[1]
summary = json.load(open(os.path.join(out, "summary.json")))
dx = summary["options"]["simulation"]["dx_m"]
# interiors (x0, x1, y0, y1): slab top z = 6 m, roof underside z = 18 m
rooms = {
    "A west (door)": (266, 282, 26, 64),
    "A east (via A west)": (288, 304, 26, 64),
    "B south (door)": (336, 364, 66, 92),
    "B north (closed)": (336, 364, 98, 124),
}
# the buildings' solid: footprint minus the rooms, below z = 24 m (openings ignored:
# a centre in a doorway counts as in the wall only if it is not in a room nor outside)
buildings = [(260, 310, 20, 70), (330, 370, 60, 130)]
bad = False
print(f"{'t [s]':>7} " + " ".join(f"{r:>22}" for r in rooms) + f" {'in building walls':>18}")
for name in snapshots.steps(out):
    s = snapshots.read(name, fields=("kind", "pos"))
    kind = s["kind"]
    pos = s["pos"][kind == 0]
    t = float(s["attrs"]["time"])
    x, y, z = pos[:, 0], pos[:, 1], pos[:, 2]
    counts = []
    for (x0, x1, y0, y1) in rooms.values():
        counts.append(int(((x > x0) & (x < x1) & (y > y0) & (y < y1) & (z > 6) & (z < 18)).sum()))
    h = dx / 2
    in_roof_or_slab = np.zeros(len(x), bool)
    in_footprint = np.zeros(len(x), bool)
    for (x0, x1, y0, y1) in buildings:
        fp = (x > x0 + h) & (x < x1 - h) & (y > y0 + h) & (y < y1 - h)
        in_footprint |= fp & (z < 24 - h)
        in_roof_or_slab |= fp & ((z < 6 - h) | ((z > 18 + h) & (z < 24 - h)))
    in_room = np.zeros(len(x), bool)
    for (x0, x1, y0, y1) in rooms.values():
        in_room |= (x > x0 - h) & (x < x1 + h) & (y > y0 - h) & (y < y1 + h)
    # a centre within a footprint, not in a room nor a doorway's reach, or in a slab
    doorways = ((x > 258) & (x < 268) & (y > 38) & (y < 52)) | ((x > 280) & (x < 290) & (y > 38) & (y < 52)) \
        | ((x > 328) & (x < 338) & (y > 72) & (y < 86)) | ((x > 290) & (x < 302) & (y > 18) & (y < 28))
    walled = in_roof_or_slab | (in_footprint & ~in_room & ~doorways)
    in_wall = int(walled.sum())
    for p in pos[walled][:3]:
        print(f"        in a wall at t = {t:.2f}: ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f})")
    print(f"{t:7.2f} " + " ".join(f"{c:>22}" for c in counts) + f" {in_wall:>18}")
    if counts[3] > 0 or in_wall > 0:
        bad = True
w = summary["walls"]
print(f"walls: {w['mode']}, {w['at_start']} wall + dummy particles at the start, {w['peak']} at the peak, "
      f"{w['tiles_made']} of {w['tiles_total']} tiles; peak RSS {summary['peak_memory_bytes'] / 2**20:.1f} MiB; "
      f"{summary['us_per_fluid_particle_step']:.3f} µs per fluid particle-step, {summary['steps']} steps")
sys.exit(1 if bad else 0)
