#!/usr/bin/env python3
"""Particle order, fluid density and pressure noise of runs, from their output folders —
the figures of README "Particle shifting" that tests/order.rs does not assert.

  target/pyenv/bin/python benches/particle_order.py [--where] DX OUT [OUT ...]

Per run: the worst snapshot's share of fluid particles with a fluid neighbour closer than
DX/2 (as tests/common::crowded_shares counts it), the mean <rho>/rho0 of the fluid in every
fifth snapshot, and for each pressure gauge in gauges.csv the scatter of its samples about
their 9-sample moving average over 2.5 <= t sqrt(g/H) <= 4 (the first impact; H = 0.6 m,
the Marrone case) in rho0 g H. Needs h5py and numpy (scripts/test puts them in
target/pyenv).

With --where, per snapshot: where the crowded particles are, as shares of the fluid —
splash (fewer than 0.6 of a full support's particles within 2h, walls counted), surface
(otherwise <rho> < beta rho0 or fewer than 0.9 of a full support), wall (otherwise within
2h of a wall particle), interior (the rest) — how many of them have p = 0, and the spread
of the nearest fluid neighbour's distance over non-splash fluid (1st percentile and
standard deviation over dx): a broader order measure than the crowded share.

Measured (cases/dam_break_2d_marrone.toml with pressure.shifting = 0 and 20, DX = 0.015):
crowded 9.9 % and 6.9 %; P1 scatter 0.26 and 0.12 rho0 g H. With shifting_surface = 1:
crowded 0.3 % (README "Particle shifting" has the breakdown).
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


def neighbours_within(pos, others, radius):
    """For each row of `pos`, the indices of `others` within `radius` (a cell grid)."""
    cells = {}
    for j, k in enumerate(map(tuple, np.floor(others / radius).astype(np.int64))):
        cells.setdefault(k, []).append(j)
    d = pos.shape[1]
    offsets = np.array(np.meshgrid(*[[-1, 0, 1]] * d)).reshape(d, -1).T
    out = []
    for x, k in zip(pos, np.floor(pos / radius).astype(np.int64)):
        near = np.array([j for o in offsets for j in cells.get(tuple(k + o), ())], dtype=np.int64)
        if len(near):
            near = near[np.sum((others[near] - x) ** 2, axis=1) < radius * radius]
        out.append(near)
    return out


def where(out, dx, beta=0.95):
    """Prints where the crowded particles of each snapshot are (see the module docs)."""
    for name in snapshots.steps(out):
        s = snapshots.read(name, fields=("kind", "pos", "rho", "p"))
        kind, h = s["kind"], s["attrs"]["h"]
        allpos = s["pos"].reshape(len(kind), -1)
        fluid = kind == 0
        pos, rho, p = allpos[fluid], s["rho"][fluid], s["p"][fluid]
        d = pos.shape[1]
        reach = int(np.ceil(2 * h / dx))
        grid = np.array(np.meshgrid(*[np.arange(-reach, reach + 1) * dx] * d)).reshape(d, -1).T
        full = np.sum(np.sum(grid**2, axis=1) < 4 * h * h) - 1
        support = neighbours_within(pos, allpos, 2 * h)
        count = np.array([len(n) - 1 for n in support])
        near_wall = np.array([np.any(kind[n] == 1) for n in support])
        close = neighbours_within(pos, pos, 2 * dx)
        nearest = np.array([np.min(np.sqrt(np.sum((pos[n[n != i]] - pos[i]) ** 2, axis=1)), initial=np.inf)
                            for i, n in enumerate(close)])
        crowded = nearest < 0.5 * dx
        splash = count < 0.6 * full
        surface = ~splash & ((rho < beta * RHO0) | (count < 0.9 * full))
        wall = ~splash & ~surface & near_wall
        interior = ~(splash | surface | wall)
        n = max(len(pos), 1)
        share = lambda c: 100 * np.sum(crowded & c) / n
        bulk = nearest[~splash & np.isfinite(nearest)] / dx
        print(f"  t = {s['attrs']['time']:.3f} s: crowded {100 * np.sum(crowded) / n:.2f} % = splash {share(splash):.2f}"
              f" + surface {share(surface):.2f} + wall {share(wall):.2f} + interior {share(interior):.2f};"
              f" p = 0: {share(p == 0):.2f}; nearest/dx p1 {np.percentile(bulk, 1):.3f} std {np.std(bulk):.3f}")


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
    args = sys.argv[1:]
    detail = "--where" in args
    args = [a for a in args if a != "--where"]
    if len(args) < 2:
        sys.exit(__doc__)
    for out in args[1:]:
        report(out, float(args[0]))
        if detail:
            where(out, float(args[0]))
