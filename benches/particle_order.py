#!/usr/bin/env python3
"""Particle order, fluid density and pressure noise of runs, from their output folders —
the figures of README "Particle shifting" that tests/order.rs does not assert.

  target/pyenv/bin/python benches/particle_order.py DX OUT [OUT ...]

Per run: the worst snapshot's share of fluid particles with a fluid neighbour closer than
DX/2 (as tests/common::crowded_shares counts it), the mean <rho>/rho0 of the fluid in every
fifth snapshot, and for each pressure gauge in gauges.csv the scatter of its samples about
their 9-sample moving average over 2.5 <= t sqrt(g/H) <= 4 (the first impact; H = 0.6 m,
the Marrone case) in rho0 g H. Needs h5py and numpy (scripts/test puts them in
target/pyenv).

Measured (cases/dam_break_2d_marrone.toml with pressure.shifting = 0 and 20, DX = 0.015):
crowded 9.9 % and 6.9 %; P1 scatter 0.26 and 0.12 rho0 g H.
"""
import csv
import os
import sys

import snapshots  # benches/snapshots.py, the shared reader of the per-rank pieces
import numpy as np

RHO0, G, H = 1000.0, 9.81, 0.6


def crowded_share(pos, dx):
    """Share of `pos` (n x d) with another point closer than dx/2 (a cell grid of edge dx/2)."""
    r = 0.5 * dx
    cells = {}
    keys = np.floor(pos / r).astype(np.int64)
    for i, k in enumerate(map(tuple, keys)):
        cells.setdefault(k, []).append(i)
    d = pos.shape[1]
    offsets = np.array(np.meshgrid(*[[-1, 0, 1]] * d)).reshape(d, -1).T
    crowded = 0
    for i, k in enumerate(keys):
        near = [j for o in offsets for j in cells.get(tuple(k + o), ()) if j != i]
        if near and np.min(np.sum((pos[near] - pos[i]) ** 2, axis=1)) < r * r:
            crowded += 1
    return crowded / max(len(pos), 1)


def report(out, dx):
    files = snapshots.steps(out)
    worst, means = 0.0, []
    for n, name in enumerate(files):
        s = snapshots.read(name, fields=("kind", "pos", "rho"))
        kind = s["kind"]
        pos = s["pos"].reshape(len(kind), -1)[kind == 0]
        rho = s["rho"][kind == 0]
        worst = max(worst, crowded_share(pos, dx))
        if n % 5 == 0:
            means.append(rho.mean() / RHO0)
    print(f"{out}: {len(files)} snapshots, worst crowded {100 * worst:.2f} %")
    print("  mean <rho>/rho0:", " ".join(f"{m:.3f}" for m in means))
    gauges = os.path.join(out, "gauges.csv")
    if not os.path.exists(gauges):
        return
    with open(gauges) as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["time_s"]) for r in rows]) * np.sqrt(G / H)
    window = (t >= 2.5) & (t <= 4.0)
    for col in rows[0]:
        if col.endswith("_Pa") and window.any():
            v = np.array([float(r[col]) for r in rows]) / (RHO0 * G * H)
            smooth = np.convolve(v, np.ones(9) / 9, mode="same")
            print(f"  {col[:-3]} scatter over 2.5-4: {np.std((v - smooth)[window]):.2f} rho0 g H")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    for out in sys.argv[2:]:
        report(out, float(sys.argv[1]))
