#!/usr/bin/env python3
"""Counts, as a user's script would, the fluid particles of a run's HDF5 snapshots that are
in the walls of its scene: behind a tank face (below its rim) or inside an obstacle; and
those that went over a tank's side wall (outside it, farther than the wall is thick).

    count_walls.py SCENE.toml OUT_DIR [LABEL]

Prints one line: the fluid count (first and last snapshot: conserved?), how many snapshots,
and for the two criteria — a centre behind a wall face, and a centre past the wall particle
layer (dx/2 behind the face, what `summary.json` calls through a wall) — the largest count
in any snapshot, the count at the end and the time of the first snapshot with any; the
deepest centre behind a face (in dx); whether every value is finite. Exit 1 when a particle
is past a wall layer in any snapshot, the fluid count changed or a value is not finite.
Needs h5py and numpy (scripts/test puts them in target/pyenv).
"""
import math
import sys
import tomllib

import snapshots  # benches/snapshots.py, the shared reader of the per-rank pieces
import numpy as np


def locate(x, tanks, obstacles, thickness):
    """Per particle, how far its centre is behind a wall face (<= 0: in front of all), and
    whether it is outside a tank beyond a side wall (farther than the wall is thick,
    below the rim): it went over the wall, it is not in it."""
    n, d = x.shape
    z = x[:, d - 1]
    outside = np.full(n, np.inf) if tanks else np.full(n, -np.inf)
    over = np.zeros(n, dtype=bool)
    for lo, hi in tanks:
        floor = lo[d - 1] - z
        below_rim = z <= hi[d - 1]
        side = np.full(n, -np.inf)
        for k in range(d - 1):
            side = np.maximum(side, np.where(below_rim, np.maximum(lo[k] - x[:, k], x[:, k] - hi[k]), -np.inf))
        # in a side wall: behind its inner face or below its rim, the nearer
        depth = np.maximum(floor, np.minimum(side, hi[d - 1] - z))
        beyond = side > thickness
        over |= beyond
        # outside every tank: the nearest tank (not one it went over) decides
        outside = np.minimum(outside, np.where(beyond, np.inf, depth))
    inside_tank = outside <= 0
    over &= ~inside_tank & ~np.isfinite(outside)
    inside = np.full(n, -np.inf)
    for lo, hi in obstacles:
        inside = np.maximum(inside, np.min(np.minimum(x - lo, hi - x), axis=1))
    depth = np.where((outside > 0) & np.isfinite(outside), outside, inside)
    return np.where(over, -np.inf, depth), over


def main():
    scene_path, out = sys.argv[1], sys.argv[2]
    label = sys.argv[3] if len(sys.argv) > 3 else out
    with open(scene_path, "rb") as f:
        scene = tomllib.load(f)
    dx = scene["simulation"]["dx_m"]
    # boundary layers: a wall particle at dx/2 behind the face and dummies to 2h behind it
    thickness = math.ceil(2.0 * scene["simulation"].get("h_over_dx", 1.4) - 1e-9) * dx
    # the boxes as the code builds them: far faces moved onto the lattice, min + n dx with
    # n = round(length/dx) (`eisph check` warns of each face it moves)
    def built(w):
        lo, hi = np.array(w["min_m"]), np.array(w["max_m"])
        return lo, lo + np.maximum(np.floor((hi - lo) / dx + 0.5), 1.0) * dx  # Rust rounds half away from 0

    tanks = [built(w) for w in scene.get("wall", []) if w["type"] == "tank"]
    obstacles = [built(w) for w in scene.get("wall", []) if w["type"] == "obstacle"]
    files = snapshots.steps(out)
    behind_max = through_max = over_max = 0
    behind_first = through_first = None
    deepest = 0.0
    counts = []
    finite = True
    for name in files:
        s = snapshots.read(name, fields=("kind", "pos", "vel", "p", "rho"))
        t = float(s["attrs"]["time"])
        x = s["pos"][s["kind"] == 0]
        finite &= all(np.isfinite(s[k]).all() for k in ("pos", "vel", "p", "rho"))
        counts.append(len(x))
        depth, over_wall = locate(x, tanks, obstacles, thickness)
        over = int(over_wall.sum())
        over_max = max(over_max, over)
        behind = int((depth > 0).sum())
        through = int((depth > 0.5 * dx).sum())
        deepest = max(deepest, float(depth.max(initial=0.0)) / dx)
        if behind and behind_first is None:
            behind_first = t
        if through and through_first is None:
            through_first = t
        behind_max = max(behind_max, behind)
        through_max = max(through_max, through)
    conserved = len(set(counts)) == 1
    when = lambda t: "never" if t is None else f"first at t = {t:.3f} s"
    print(
        f"{label}: {counts[0]} fluid particles in {len(files)} snapshots to t = {t:.3f} s "
        f"({'conserved' if conserved else f'count changed to {counts[-1]}'}, {'finite' if finite else 'NOT FINITE'}); "
        f"past a wall layer: max {through_max}, at the end {through}, {when(through_first)}; "
        f"behind a face: max {behind_max}, at the end {behind}, {when(behind_first)}; deepest {deepest:.3f} dx; "
        f"over a wall (outside the tank beyond it, below the rim): max {over_max}, at the end {over}"
    )
    sys.exit(0 if through_max == 0 and conserved and finite else 1)


if __name__ == "__main__":
    main()
